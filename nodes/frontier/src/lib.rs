//! aifnav frontier explorer (Yamauchi 1997), the yardstick for the active-inference
//! planner: an occupancy grid from the same lidar scans, frontiers, a goal chosen by path
//! cost on the grid, and the next waypoint for the stack's control node.
//!
//! - [`core`]: the pure explorer (no I/O, clocks, threads or IPC).
//! - [`adapter`]: [`FrontierNode`], messages in, goal and belief out (clock injected).
//! - [`process`]: the iceoryx2 process loop; `src/main.rs` only calls it.

#![forbid(unsafe_code)]

pub mod adapter;
pub mod core;
pub mod process;

pub use crate::adapter::{FrontierNode, NodeError, StepTrigger};
pub use crate::core::{
    Decision, Explorer, FrontierParams, MotionReport, Move, Pose, RobotGeometry,
};
