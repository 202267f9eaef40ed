//! `sim_status`: the simulator's ground truth and run statistics, for the `aifnav`
//! supervisor and experiments. The agent never reads it.

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// Ground truth and counters of a simulated run, published every control tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("aifnav::SimStatus")]
pub struct SimStatus {
    /// `sensor_ns` is the simulated time of this status.
    pub stamps: StampChain,
    /// Ground-truth pose in the map frame (metres, radians).
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Distance driven so far, metres.
    pub distance: f64,
    /// Free floor seen by the lidar so far, m².
    pub covered_m2: f64,
    /// Free floor reachable from the start, m².
    pub reachable_m2: f64,
    /// Simulated time, seconds.
    pub sim_time: f64,
    /// Collision episodes so far.
    pub collisions: u32,
    /// Panoramas captured so far (one per agent step).
    pub captures: u32,
}

const _: () = assert!(size_of::<SimStatus>() == 104);
const _: () = assert!(align_of::<SimStatus>() == 8);

impl SimStatus {
    /// Covered share of the reachable floor, in [0, 1].
    pub fn coverage(&self) -> f64 {
        if self.reachable_m2 > 0.0 {
            (self.covered_m2 / self.reachable_m2).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Every value finite; areas and distance non-negative.
    pub fn validate(&self) -> Result<(), MessageError> {
        for (name, v) in [
            ("SimStatus.x", self.x),
            ("SimStatus.y", self.y),
            ("SimStatus.yaw", self.yaw),
            ("SimStatus.sim_time", self.sim_time),
        ] {
            check::finite(FieldName::new(name), v)?;
        }
        for (name, v) in [
            ("SimStatus.distance", self.distance),
            ("SimStatus.covered_m2", self.covered_m2),
            ("SimStatus.reachable_m2", self.reachable_m2),
        ] {
            check::non_negative(FieldName::new(name), v)?;
        }
        Ok(())
    }
}
