//! aifnav-gateway: the bridge between ROS 2 (over ros2-client / RustDDS) and the stack's
//! iceoryx2 services.
//!
//! - [`ros`]: the ROS 2 message types, for Humble and Jazzy, and their CDR wire format;
//! - [`core`]: the pure translation between ROS messages and the stack's messages, with
//!   validation at this boundary (no I/O, clock, threads or DDS).

#![forbid(unsafe_code)]

pub mod core;
pub mod ros;
