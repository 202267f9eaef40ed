//! `aifnav-sim`: the built-in 2-D simulator, and the `aifnav-sim` process around it.
//!
//! - [`core`]: the pure simulator (no I/O, IPC, threads or clocks): Nav2 maps, the built-in
//!   worlds, the robot, lidar, panorama, odometry, coverage and the [`Simulator`].
//! - [`config`]: the command line and the resolved configuration of the process (world,
//!   robot profile, start pose, scenario, timing).
//! - [`adapter`]: [`SimCore`], the simulator behind the stack's messages: the
//!   control-tick clock, the messages of a tick, panorama captures, command validation
//!   (no IPC; tests drive it directly).
//! - [`map_files`]: reading a Nav2 map from disk and writing one (the core parses and
//!   renders the bytes).
//! - [`output`]: the `--out DIR` files (trajectory, coverage, summary).
//! - [`picture`]: the panorama the camera would capture at a map pose (goal pictures).
//! - [`process`]: the iceoryx2 process loop; `src/main.rs` only calls it.
//! - [`resume`]: the resume point (`--resume`): a restarted process continues the world.
//!
//! # Frames and units
//! SI units (metres, seconds, radians), ROS REP 103 axes. The **map frame** is the Nav2
//! map's frame (`origin` in the YAML); ground truth, boxes, teleports and landmarks are in
//! it. The **odometry frame** has its origin at the robot's start pose: the first odometry
//! reading is (0, 0, 0), and the agent never sees map coordinates. Yaw is CCW from +x.
//! Lidar beam `i` and panorama column `c` look at `yaw + angle_min + i·2π/beams` and
//! `yaw + 2π·c/width`, CCW.
//! Everything outside the free cells (occupied, unknown, outside the grid) is solid for
//! the robot, the lidar and the camera.

#![forbid(unsafe_code)]

pub mod adapter;
pub mod config;
pub mod core;
pub mod map_files;
pub mod output;
pub mod picture;
pub mod process;
pub mod resume;
pub mod scenario;

pub use crate::adapter::{SimCore, Throttle, TickMessages};
pub use crate::config::{
    Args, AwaitSubscribers, MIN_TRAJECTORY_HZ, Mode, NodeConfig, StopRules, check_teleports,
    has_camera_section, load_scenario, parse_await, parse_pose, parse_scenario,
};
pub use crate::core::{
    BUILTIN_WORLDS, BoxObstacle, CellState, CmdVel, Coverage, CoverageStats, Event, EventRecord,
    Lidar, LidarParams, MapError, MapMeta, MapMode, OccupancyGrid, OdomReading, Odometry,
    OdometryFault, OdometryParams, Panorama, PanoramaParams, PanoramaRenderer, Pose2, RobotParams,
    Scan, ScheduledEvent, Sector, SimError, SimParams, Simulator, Trigger, VisitedTrigger, World,
    wrap_angle,
};
pub use crate::map_files::{load_map, write_builtin_worlds};
pub use crate::output::{
    COVERAGE_FILE, COVERAGE_HEADER, OutputFiles, SUMMARY_FILE, Summary, TRAJECTORY_FILE,
    TRAJECTORY_HEADER,
};
pub use crate::picture::{PictureError, render_picture};
pub use crate::process::{RunSummary, StopHandle, StopReason, run};
pub use crate::scenario::{BUILTIN_SCENARIOS, Scenario, ScenarioError};
