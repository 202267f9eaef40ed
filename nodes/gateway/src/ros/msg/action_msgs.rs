//! `action_msgs`: goal info and status, and the cancel service.

use serde::{Deserialize, Serialize};

use super::builtin_interfaces::Time;
use super::ros_message;
use super::unique_identifier_msgs::UUID;

/// `action_msgs/msg/GoalInfo`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GoalInfo {
    /// The goal's id.
    pub goal_id: UUID,
    /// When the server accepted it.
    pub stamp: Time,
}
ros_message!(GoalInfo, "action_msgs", "msg", "GoalInfo");

/// `action_msgs/msg/GoalStatus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GoalStatus {
    /// Which goal.
    pub goal_info: GoalInfo,
    /// One of the `STATUS_*` constants.
    pub status: i8,
}
ros_message!(GoalStatus, "action_msgs", "msg", "GoalStatus");

impl GoalStatus {
    /// Unknown.
    pub const STATUS_UNKNOWN: i8 = 0;
    /// Accepted, not yet executing.
    pub const STATUS_ACCEPTED: i8 = 1;
    /// Executing.
    pub const STATUS_EXECUTING: i8 = 2;
    /// A cancel was requested and accepted.
    pub const STATUS_CANCELING: i8 = 3;
    /// Ended successfully.
    pub const STATUS_SUCCEEDED: i8 = 4;
    /// Ended by a cancel request.
    pub const STATUS_CANCELED: i8 = 5;
    /// Ended by the server without a cancel request.
    pub const STATUS_ABORTED: i8 = 6;
}

/// `action_msgs/msg/GoalStatusArray`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GoalStatusArray {
    /// The status of every goal the server tracks.
    pub status_list: Vec<GoalStatus>,
}
ros_message!(GoalStatusArray, "action_msgs", "msg", "GoalStatusArray");

/// `action_msgs/srv/CancelGoal` request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CancelGoalRequest {
    /// The goal (or, with a zero id and stamp, all goals) to cancel.
    pub goal_info: GoalInfo,
}
ros_message!(
    CancelGoalRequest,
    "action_msgs",
    "srv",
    "CancelGoal_Request"
);

/// `action_msgs/srv/CancelGoal` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CancelGoalResponse {
    /// One of the `ERROR_*` constants.
    pub return_code: i8,
    /// The goals that are now canceling.
    pub goals_canceling: Vec<GoalInfo>,
}
ros_message!(
    CancelGoalResponse,
    "action_msgs",
    "srv",
    "CancelGoal_Response"
);

impl CancelGoalResponse {
    /// The request was accepted.
    pub const ERROR_NONE: i8 = 0;
    /// The request was rejected.
    pub const ERROR_REJECTED: i8 = 1;
    /// No goal with that id.
    pub const ERROR_UNKNOWN_GOAL_ID: i8 = 2;
    /// The goal had already ended.
    pub const ERROR_GOAL_TERMINATED: i8 = 3;
}
