//! Everything that crosses a process boundary in aifnav: the messages of every iceoryx2
//! service ([`messages`]), the service names ([`services`]), and the configuration
//! schema, robot profiles ([`config`]).

pub mod config;
pub mod ipc;
pub mod messages;
pub mod node_args;
pub mod services;

pub use config::{ConfigError, ModelParams, ProfileError, RobotProfile};
pub use messages::{
    Belief, CmdVel, FieldName, Goal, MessageError, Mode, MotionOutcome, MotionResult, Observation,
    Odom, OdomFrame, PanoramaHeader, PixelEncoding, Scan, StampChain,
};
pub use services::{ServiceNames, Topic};
