//! `sensor_msgs`: `LaserScan`, `Image`, `CompressedImage`.

use serde::{Deserialize, Serialize};

use super::ros_message;
use super::std_msgs::Header;

/// `sensor_msgs/msg/LaserScan`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaserScan {
    /// Acquisition time of the first ray; frame of the sensor.
    pub header: Header,
    /// Start angle, rad.
    pub angle_min: f32,
    /// End angle, rad.
    pub angle_max: f32,
    /// Angle between measurements, rad.
    pub angle_increment: f32,
    /// Time between measurements, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Minimum range, m.
    pub range_min: f32,
    /// Maximum range, m.
    pub range_max: f32,
    /// Ranges, m.
    pub ranges: Vec<f32>,
    /// Intensities (device units), empty or one per range.
    pub intensities: Vec<f32>,
}
ros_message!(LaserScan, "sensor_msgs", "msg", "LaserScan");

/// `sensor_msgs/msg/Image`: an uncompressed image.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition time; optical frame of the camera.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `mono8`, …).
    pub encoding: String,
    /// Non-zero when multi-byte channels are big-endian.
    pub is_bigendian: u8,
    /// Bytes a row.
    pub step: u32,
    /// Pixels, `step * height` bytes.
    #[serde(with = "crate::ros::bytes")]
    pub data: Vec<u8>,
}
ros_message!(Image, "sensor_msgs", "msg", "Image");

/// `sensor_msgs/msg/CompressedImage` (a field of `visualization_msgs/Marker`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Acquisition time and frame.
    pub header: Header,
    /// `jpeg`, `png`, …
    pub format: String,
    /// Compressed bytes.
    #[serde(with = "crate::ros::bytes")]
    pub data: Vec<u8>,
}
ros_message!(CompressedImage, "sensor_msgs", "msg", "CompressedImage");
