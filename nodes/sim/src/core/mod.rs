//! The pure core of the simulator: the 2-D world, the robot and its sensors, in lock-step
//! simulated time (no IPC, threads or clocks).
//!
//! - [`map`]: Nav2 map YAML + PGM/PNG parsing with `map_server` semantics, the
//!   [`OccupancyGrid`], and its Nav2 YAML and PGM text (reading and writing the files is
//!   [`crate::map_files`]'s).
//! - [`worlds`]: [`World`] (map + start / goal / landmarks), the built-in worlds
//!   (`warehouse`, `house`, `mini_warehouse`, `tolman`) and their generators.
//! - [`robot`]: differential drive with limits and a circular footprint that collides
//!   with non-free cells and boxes.
//! - [`lidar`]: exact grid ray casting (Amanatides–Woo) + ray-vs-box, the 360° lidar.
//! - [`panorama`]: the 360° RGB panorama renderer.
//! - [`odometry`]: drifting wheel odometry in its own frame.
//! - [`coverage`]: c-space, reachable floor and lidar coverage.
//! - [`geom`]: poses, boxes, angles.
//! - [`sim`]: the [`Simulator`] tying it together, in lock-step simulated time.
//! - [`error`](mod@error): the error type, [`SimError`].

pub mod coverage;
pub mod error;
pub mod geom;
pub mod lidar;
pub mod map;
pub mod odometry;
pub mod panorama;
pub mod robot;
pub mod sim;
pub mod worlds;

pub use coverage::{Coverage, CoverageStats};
pub use error::SimError;
pub use geom::{BoxObstacle, Pose2, wrap_angle};
pub use lidar::{Lidar, LidarParams, Scan};
pub use map::{CellState, MapError, MapMeta, MapMode, OccupancyGrid};
pub use odometry::{OdomReading, Odometry, OdometryFault, OdometryParams, OdometryState};
pub use panorama::{Panorama, PanoramaParams, PanoramaRenderer};
pub use robot::{CmdVel, RobotParams};
pub use sim::{
    Event, EventRecord, FiredState, LidarFaultState, ScheduledEvent, Sector, SimParams, SimState,
    Simulator, Trigger, VisitedTrigger,
};
pub use worlds::{BUILTIN_WORLDS, World};
