//! `aifnav-sim`: the built-in 2-D simulator as a library (pure logic, no IPC, no clocks),
//! and in [`node`] the simulator process around it (iceoryx2, files, wall clock).
//!
//! - [`map`]: Nav2 map YAML + PGM/PNG loading with `map_server` semantics, the
//!   [`OccupancyGrid`], and a Nav2 writer.
//! - [`worlds`]: [`World`] (map + start / goal / landmarks), the built-in worlds
//!   (`warehouse`, `house`, `mini_warehouse`, `tolman`) and their generators.
//! - [`robot`]: differential drive with limits and a circular footprint that collides
//!   with non-free cells and boxes.
//! - [`lidar`]: exact grid ray casting (Amanatides–Woo) + ray-vs-box, the 360° lidar.
//! - [`panorama`]: the 360° RGB panorama renderer.
//! - [`odometry`]: drifting wheel odometry in its own frame.
//! - [`coverage`]: c-space, reachable floor and lidar coverage.
//! - [`sim`]: the [`Simulator`] tying it together, in lock-step simulated time.
//! - [`node`]: the `aifnav-sim` process (the only module that does I/O).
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

pub mod coverage;
pub mod error;
pub mod geom;
pub mod lidar;
pub mod map;
pub mod node;
pub mod odometry;
pub mod panorama;
pub mod robot;
pub mod scenario;
pub mod sim;
pub mod worlds;

pub use coverage::{Coverage, CoverageStats};
pub use error::SimError;
pub use geom::{BoxObstacle, Pose2, wrap_angle};
pub use lidar::{Lidar, LidarParams, Scan};
pub use map::{CellState, MapError, MapMeta, MapMode, OccupancyGrid, load_map};
pub use odometry::{OdomReading, Odometry, OdometryFault, OdometryParams};
pub use panorama::{Panorama, PanoramaParams, PanoramaRenderer};
pub use robot::{CmdVel, RobotParams};
pub use scenario::{BUILTIN_SCENARIOS, Scenario, ScenarioError};
pub use sim::{Event, EventRecord, ScheduledEvent, Sector, SimParams, Simulator, Trigger};
pub use worlds::{BUILTIN_WORLDS, World};
