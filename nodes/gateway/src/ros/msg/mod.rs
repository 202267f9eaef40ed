//! The ROS 2 message types the gateway speaks whose wire format is the same on Humble and
//! Jazzy, as serde structs with the fields in the order of the distro's `.msg` files (CDR
//! has no field names: the order is the format). Each implements ros2-client's
//! [`Message`](ros2_client::Message) and [`RosMessage`] (its ROS type name).
//!
//! What differs between the distros lives in [`crate::ros::humble`] and
//! [`crate::ros::jazzy`].

pub mod action_msgs;
pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod nav2_msgs;
pub mod nav_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod unique_identifier_msgs;
pub mod visualization_msgs;

/// A ROS 2 interface type: its package and name, from which the DDS type name follows
/// (`sensor_msgs/msg/LaserScan` travels as `sensor_msgs::msg::dds_::LaserScan_`).
pub trait RosMessage: ros2_client::Message {
    /// The ROS package, e.g. `"sensor_msgs"`.
    const PACKAGE: &'static str;
    /// The interface kind: `"msg"`, `"srv"` or `"action"`.
    const KIND: &'static str;
    /// The type name within the package as rosidl names it, e.g. `"LaserScan"`,
    /// `"CancelGoal_Request"`, `"NavigateToPose_Goal"`.
    const NAME: &'static str;

    /// `package/kind/Name`, as in `.msg` files and rosbag2 (e.g. `sensor_msgs/msg/LaserScan`).
    fn ros_type() -> String {
        format!("{}/{}/{}", Self::PACKAGE, Self::KIND, Self::NAME)
    }

    /// The name the type travels under in DDS (e.g. `sensor_msgs::msg::dds_::LaserScan_`).
    fn dds_type() -> String {
        format!("{}::{}::dds_::{}_", Self::PACKAGE, Self::KIND, Self::NAME)
    }
}

/// Implements [`ros2_client::Message`] and [`RosMessage`] for a type.
macro_rules! ros_message {
    ($ty:ty, $package:literal, $kind:literal, $name:literal) => {
        impl ros2_client::Message for $ty {}

        impl $crate::ros::msg::RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const KIND: &'static str = $kind;
            const NAME: &'static str = $name;
        }
    };
}
pub(crate) use ros_message;
