//! aifnav control: drives the robot to each goal of inference with the built-in local
//! planner and reports the motion's outcome.
//!
//! - [`planner`]: the local planner, pure logic (no I/O, no clock).
//! - [`node`]: the process around it: validation, the goal sequence, the lock-step
//!   protocol of `aifnav_transport` and the iceoryx2 WaitSet loop. `src/main.rs` only
//!   parses the command line.

#![forbid(unsafe_code)]

pub mod node;
pub mod planner;
pub mod runner;

pub use node::{ControlCore, ControlNode, Exit, Mode, NodeStats, Output};
pub use planner::{AbortReason, BlockedReason, ControlOutput, LocalPlanner, Pose, Status};
