//! The pure core of the frontier explorer: no I/O, clocks, threads or IPC.
//!
//! - [`params`]: the tunable parameters and the robot geometry.
//! - [`grid`]: the log-odds occupancy grid built from scans at odometry poses.
//! - [`planner`]: configuration space, clearance cost, Dijkstra, line of sight.
//! - [`frontier`]: frontier cells, their grouping and goal points.
//! - [`explorer`]: the step: frontier choice with commitment, set-aside goals, waypoints,
//!   completion.

pub mod explorer;
pub mod frontier;
pub mod grid;
pub mod params;
pub mod planner;

pub use explorer::{
    Decision, Explorer, ExplorerStats, FrontierCounts, MotionReport, Move, NewExplorerError,
    SetAsideReason, StepError, StepReport, SwitchReason, WaitReason,
};
pub use frontier::Frontier;
pub use grid::{Cell, Grid, Pose, ScanError, ScanView};
pub use params::{FrontierParams, ParamsError, ParamsFileError, RobotGeometry};
pub use planner::{CostField, Passage};
