//! The vocabulary the model and the planner share: state ids, their status, and goals.

use serde::{Deserialize, Serialize};

/// Index of a state. States are only ever added; an index is stable.
pub type StateId = u32;

/// Whether a state has been reached by the robot, or only predicted from the lidar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StateStatus {
    Visited,
    Imagined,
}

/// A goal: a preferred observation, a preferred pose with a radius (Gaussian), or both.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub observation: Option<u32>,
    /// `(x, y, radius)` in the odometry frame, metres.
    pub pose: Option<[f64; 3]>,
}

impl Goal {
    pub fn observation(o: u32) -> Self {
        Self {
            observation: Some(o),
            pose: None,
        }
    }
    pub fn pose(x: f64, y: f64, radius: f64) -> Self {
        Self {
            observation: None,
            pose: Some([x, y, radius]),
        }
    }
}
