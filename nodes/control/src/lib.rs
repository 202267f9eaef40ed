//! aifnav control: drives the robot to each goal of inference with the built-in local
//! planner and reports the motion's outcome.
//!
//! - [`core`]: the local planner, pure logic (no I/O, clock, threads or IPC).
//! - [`adapter`]: [`ControlCore`], messages in (goal, scan, odometry, motion results),
//!   commands and motion results out: validation, the goal sequence and the lock-step
//!   protocol of `aifnav_transport` (clock injected).
//! - [`process`]: [`ControlNode`], the iceoryx2 ports and WaitSet loop around the adapter;
//!   `src/main.rs` only calls it.

#![forbid(unsafe_code)]

pub mod adapter;
pub mod core;
pub mod process;

pub use crate::adapter::{ControlCore, Mode, NodeStats, Output};
pub use crate::core::{AbortReason, BlockedReason, ControlOutput, LocalPlanner, Pose, Status};
pub use crate::process::{ControlNode, Exit};
