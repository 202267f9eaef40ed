//! `std_msgs`: `Header`, `Empty`, `ColorRGBA`.

use serde::{Deserialize, Serialize};

use super::builtin_interfaces::Time;
use super::ros_message;

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame.
    pub frame_id: String,
}
ros_message!(Header, "std_msgs", "msg", "Header");

/// `std_msgs/msg/Empty`. rosidl gives every empty structure one `uint8` member (C and
/// DDS have no empty structs), so on the wire it is one byte, 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Empty {
    /// rosidl's placeholder member; write 0.
    pub structure_needs_at_least_one_member: u8,
}
ros_message!(Empty, "std_msgs", "msg", "Empty");

/// `std_msgs/msg/ColorRGBA`, components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity.
    pub a: f32,
}
ros_message!(ColorRGBA, "std_msgs", "msg", "ColorRGBA");
