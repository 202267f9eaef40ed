//! `nav2_msgs/action/NavigateToPose`: the goal and the feedback, which Humble and Jazzy
//! share. The result differs: [`crate::ros::humble::NavigateToPoseResult`],
//! [`crate::ros::jazzy::NavigateToPoseResult`].

use serde::{Deserialize, Serialize};

use super::builtin_interfaces::Duration;
use super::geometry_msgs::PoseStamped;
use super::ros_message;

/// The package and action name (`nav2_msgs/action/NavigateToPose`).
pub const NAVIGATE_TO_POSE: (&str, &str) = ("nav2_msgs", "NavigateToPose");

/// `NavigateToPose` goal.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavigateToPoseGoal {
    /// Where to go, in the frame of its header.
    pub pose: PoseStamped,
    /// Behaviour tree XML file to use; empty = Nav2's default.
    pub behavior_tree: String,
}
ros_message!(
    NavigateToPoseGoal,
    "nav2_msgs",
    "action",
    "NavigateToPose_Goal"
);

/// `NavigateToPose` feedback.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavigateToPoseFeedback {
    /// Where the robot is.
    pub current_pose: PoseStamped,
    /// Time since the goal started.
    pub navigation_time: Duration,
    /// Nav2's estimate of the time to go.
    pub estimated_time_remaining: Duration,
    /// Recoveries so far.
    pub number_of_recoveries: i16,
    /// Path length to go, metres.
    pub distance_remaining: f32,
}
ros_message!(
    NavigateToPoseFeedback,
    "nav2_msgs",
    "action",
    "NavigateToPose_Feedback"
);
