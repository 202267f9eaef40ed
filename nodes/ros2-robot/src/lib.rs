//! aifnav-ros2-robot: the simulator as a ROS 2 robot, for closed loops over DDS
//! (`aifnav explore --via-ros2`).
//!
//! - [`translate`]: the stack's sensor messages → their ROS 2 messages (the inverse of the
//!   gateway's translation), and ROS commands and `NavigateToPose` goals → the stack's;
//!   pure, no I/O;
//! - [`sim_bridge`]: node `sim-ros2`, the robot's side of the wire: the simulator's
//!   iceoryx2 `scan`, `odom` and `panorama` on one service prefix published over DDS as a
//!   robot's drivers publish them (`LaserScan`, `Odometry`, `Image`, topics, frames and QoS
//!   from the profile's `[topics]`), and `/cmd_vel` from DDS into the simulator;
//! - [`nav2_server`]: node `nav2-stand-in`, a stand-in for Nav2's `navigate_to_pose`
//!   action server with the stack's built-in controller behind it: it takes `/scan` and
//!   `/odom` over DDS, drives each accepted goal by publishing `/cmd_vel` over DDS, sends
//!   feedback, and ends goals SUCCEEDED, ABORTED (blocked) or CANCELED;
//! - [`ros_node`]: the ROS node both run on (domain, spinner thread, shutdown).
//!
//! The gateway stays the only thing in front of the pipeline; these nodes play the robot.

#![forbid(unsafe_code)]

pub mod nav2_server;
pub mod ros_node;
pub mod sim_bridge;
pub mod translate;
