//! What Humble speaks differently from Jazzy: nav2's `NavigateToPose` result is
//! `std_msgs/Empty result` (one placeholder byte on the wire).

use serde::{Deserialize, Serialize};

use super::msg::ros_message;
use super::msg::std_msgs::Empty;

/// Humble's `NavigateToPose` result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NavigateToPoseResult {
    /// Nothing: the outcome is the goal status.
    pub result: Empty,
}
ros_message!(
    NavigateToPoseResult,
    "nav2_msgs",
    "action",
    "NavigateToPose_Result"
);
