//! What Jazzy speaks differently from Humble: nav2's `NavigateToPose` result carries an
//! error code and message.

use serde::{Deserialize, Serialize};

use super::msg::ros_message;

/// Jazzy's `NavigateToPose` result.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NavigateToPoseResult {
    /// [`NavigateToPoseResult::NONE`] on success, else a nav2 error code.
    pub error_code: u16,
    /// Human-readable error, empty on success.
    pub error_msg: String,
}
ros_message!(
    NavigateToPoseResult,
    "nav2_msgs",
    "action",
    "NavigateToPose_Result"
);

impl NavigateToPoseResult {
    /// No error.
    pub const NONE: u16 = 0;
}
