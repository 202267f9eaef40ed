//! The pure core of control: no I/O, clock, threads or IPC.
//!
//! - [`planner`]: the built-in local planner: goal tracking, obstacle detours, stays, and
//!   the reached / blocked / aborted verdicts.

pub mod planner;

pub use planner::{AbortReason, BlockedReason, ControlOutput, LocalPlanner, Pose, Status};
