//! `visualization_msgs`: `Marker`, `MarkerArray` and the types inside a marker.
//!
//! The field list is the one of Humble and Jazzy (both have the texture, UV and mesh-file
//! fields; Jazzy only adds the `ARROW_STRIP` type constant, which does not change the
//! wire format).

use serde::{Deserialize, Serialize};

use super::builtin_interfaces::Duration;
use super::geometry_msgs::{Point, Pose, Vector3};
use super::ros_message;
use super::sensor_msgs::CompressedImage;
use super::std_msgs::{ColorRGBA, Header};

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}
ros_message!(UVCoordinate, "visualization_msgs", "msg", "UVCoordinate");

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name (with extension).
    pub filename: String,
    /// File contents.
    #[serde(with = "crate::ros::bytes")]
    pub data: Vec<u8>,
}
ros_message!(MeshFile, "visualization_msgs", "msg", "MeshFile");

/// `visualization_msgs/msg/Marker`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace; with `id`, identifies the marker.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// One of the type constants (`Marker::SPHERE`, …).
    pub r#type: i32,
    /// `Marker::ADD`, `DELETE` or `DELETEALL`.
    pub action: i32,
    /// Pose of the marker.
    pub pose: Pose,
    /// Size (for `LINE_LIST` only `scale.x`, the line width).
    pub scale: Vector3,
    /// Colour (when `colors` is empty).
    pub color: ColorRGBA,
    /// How long the marker stays; 0 = forever.
    pub lifetime: Duration,
    /// Whether the marker follows its frame.
    pub frame_locked: bool,
    /// Points of list types.
    pub points: Vec<Point>,
    /// Per-point colours (empty, or one per point).
    pub colors: Vec<ColorRGBA>,
    /// Texture URI.
    pub texture_resource: String,
    /// Texture image.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of `TEXT_VIEW_FACING`.
    pub text: String,
    /// Mesh URI.
    pub mesh_resource: String,
    /// Embedded mesh.
    pub mesh_file: MeshFile,
    /// Whether to use the mesh's own materials.
    pub mesh_use_embedded_materials: bool,
}
ros_message!(Marker, "visualization_msgs", "msg", "Marker");

impl Marker {
    /// An arrow.
    pub const ARROW: i32 = 0;
    /// A box.
    pub const CUBE: i32 = 1;
    /// A sphere (ellipsoid of `scale`).
    pub const SPHERE: i32 = 2;
    /// A cylinder.
    pub const CYLINDER: i32 = 3;
    /// A polyline through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// Segments between consecutive pairs of `points`.
    pub const LINE_LIST: i32 = 5;
    /// A sphere at each point.
    pub const SPHERE_LIST: i32 = 7;
    /// Camera-facing text.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Add or modify.
    pub const ADD: i32 = 0;
    /// Delete this marker.
    pub const DELETE: i32 = 2;
    /// Delete every marker of the namespace.
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}
ros_message!(MarkerArray, "visualization_msgs", "msg", "MarkerArray");
