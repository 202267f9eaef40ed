//! aifnav-gateway: the bridge between ROS 2 (over ros2-client / RustDDS) and the stack's
//! iceoryx2 services.
//!
//! - [`ros`]: the ROS 2 message types, for Humble and Jazzy, and their CDR wire format;
//! - [`core`]: the pure translation between ROS messages and the stack's messages, with
//!   validation at this boundary (no I/O, clock, threads or DDS);
//! - [`adapter`]: [`GatewayCore`], the core behind the node's inputs and outputs with the
//!   simulator's capture protocol (clock injected, no DDS or iceoryx2);
//! - [`nav2_action`]: Nav2's `navigate_to_pose` action client, polled from the loop;
//! - [`process`]: the node: ros2-client and iceoryx2 in one WaitSet loop; `src/main.rs`
//!   and `aifnav node gateway` only call it;
//! - [`netns`] and [`sched`]: a network namespace and real-time scheduling of the calling
//!   thread, for benchmarks that run the gateway as a robot PC would.

pub mod adapter;
pub mod core;
pub mod nav2_action;
pub mod netns;
pub mod process;
pub mod ros;
pub mod sched;

pub use crate::adapter::{Channel, GatewayCore, Rejected};
pub use crate::process::{
    GatewayConfig, GatewayError, GatewayHandle, GatewayStats, PublishLatency, run,
};
