//! The pure translation between ROS 2 messages and the stack's messages: no I/O, no
//! clock (every stamp comes in as `now_ns`), no DDS, no iceoryx2.
//!
//! ROS → stack: [`scan`] (LaserScan → Scan), [`odom`] (Odometry → Odom), [`panorama`]
//! (Images → panorama; a goal picture → a panorama, through the same checks), [`goal`]
//! (PoseStamped → a goal request). Stack → ROS: [`nav2`] (Goal → NavigateToPose goal, its result →
//! MotionResult), [`cmd_vel`] (CmdVel → Twist/TwistStamped), [`belief`] (Belief →
//! PoseWithCovarianceStamped), [`markers`] (the map → MarkerArray). Everything that comes
//! from outside is checked here; a failure is a [`Rejection`] naming the field and value,
//! counted per kind by [`RejectionCounters`].

pub mod belief;
pub mod cmd_vel;
pub mod goal;
pub mod markers;
pub mod nav2;
pub mod odom;
pub mod panorama;
mod reject;
pub mod scan;

pub use reject::{RejectKind, Rejection, RejectionCounters};
