//! Nav2 map format: loading (YAML + PGM/PNG) with exactly the semantics of Nav2's
//! `map_server` (`nav2_map_server/src/map_io.cpp`), the occupancy grid, and a writer.
//!
//! # Pixel interpretation (as `map_io.cpp`)
//! For each pixel, `shade` is the mean of its R, G, B channels scaled to [0, 1] (a gray
//! image has R = G = B); in **trinary** mode an image with an alpha channel also averages in
//! the alpha value (255 = opaque). The occupancy probability is `p = 1 - shade`, or
//! `p = shade` when `negate` is set — i.e. `p = (255 - pixel) / 255` for a gray 8-bit image.
//! - `trinary` (default): `p > occupied_thresh` → occupied (100); `p < free_thresh` → free
//!   (0); otherwise unknown (-1).
//! - `scale`: a pixel that is not fully opaque → unknown; then as trinary at the ends, and
//!   `rint((p - free_thresh) / (occupied_thresh - free_thresh) · 100)` in between.
//! - `raw`: `round(shade · 255)` if it lies in [0, 100], else unknown (`negate` is ignored).
//!
//! The resulting `nav_msgs/OccupancyGrid`-style values are kept in [`OccupancyGrid::data`].
//! The simulator's [`CellState`] follows Nav2's static costmap layer with its defaults
//! (`lethal_threshold: 100`, `trinary_costmap: true`, `track_unknown_space: true`):
//! -1 → [`CellState::Unknown`], 100 → [`CellState::Occupied`], anything else → free.
//!
//! # Geometry
//! Image row 0 is the **top** of the map (max y): grid row `iy` is image row
//! `height - 1 - iy`, so grid cell (0, 0) is the lower-left pixel. `origin: [x, y, yaw]` is
//! the pose of the lower-left corner of cell (0, 0) in the map frame; the grid's x axis
//! points along `yaw` (CCW). The world position of grid coordinates `(gx, gy)` (in cells,
//! continuous) is `origin.xy + R(yaw) · (gx, gy) · resolution`; the centre of cell
//! `(ix, iy)` is at grid coordinates `(ix + 0.5, iy + 0.5)`.
//!
//! # Extensions
//! Three optional keys that Nav2 ignores carry simulator metadata: `start_pose: [x, y, yaw]`,
//! `goal_pose: [x, y, yaw]` and `landmarks: {name: [x, y] or [x, y, yaw], ...}`.

use crate::core::geom::Pose2;
use serde::Deserialize;
use serde_yaml_ng::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Thresholds the writer puts in the YAML. 0.196 (ROS 1's value) rather than Nav2's
/// saver default 0.25: with 0.25 the gray 205 written for unknown cells
/// (p = 50/255 ≈ 0.196) would reload as *free*.
pub const WRITE_FREE_THRESH: f64 = 0.196;
/// Occupied threshold the writer puts in the YAML (Nav2's default).
pub const WRITE_OCCUPIED_THRESH: f64 = 0.65;
/// Refuse images larger than this many pixels (a 10 km² map at 5 cm).
pub const MAX_PIXELS: u64 = 1 << 32;

/// Occupancy value of an unknown cell (`nav_msgs/OccupancyGrid`).
pub const OCC_UNKNOWN: i8 = -1;
/// Occupancy value of a free cell.
pub const OCC_FREE: i8 = 0;
/// Occupancy value of an occupied cell.
pub const OCC_OCCUPIED: i8 = 100;

/// A problem with a map: every variant names the file and the field or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("cannot read map YAML {path}: {source}")]
    ReadYaml {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: not valid YAML: {message}")]
    Yaml {
        file: String,
        message: String,
        /// The parser's error, when the text is not YAML.
        #[source]
        source: Option<serde_yaml_ng::Error>,
    },
    #[error("{file}: missing required key `{key}`")]
    MissingKey { file: String, key: &'static str },
    #[error("{file}: `{key}` = {value}: {reason}")]
    InvalidValue {
        file: String,
        key: String,
        value: String,
        reason: String,
    },
    #[error("{file}: image file {} (from `image: {image}`) does not exist", path.display())]
    ImageNotFound {
        file: String,
        image: String,
        path: PathBuf,
    },
    #[error("{file}: cannot read image {}: {source}", path.display())]
    ImageUnreadable {
        file: String,
        path: PathBuf,
        /// The read error (as [`image::ImageError::IoError`]) or the decoding error.
        #[source]
        source: image::ImageError,
    },
    #[error("{file}: image {} is empty ({width}x{height} pixels)", path.display())]
    EmptyImage {
        file: String,
        path: PathBuf,
        width: u32,
        height: u32,
    },
    #[error("{file}: image {} is too large ({width}x{height} pixels)", path.display())]
    ImageTooLarge {
        file: String,
        path: PathBuf,
        width: u32,
        height: u32,
    },
    #[error("unknown world `{name}`: expected one of {available}, or a path ending in .yaml")]
    UnknownWorld { name: String, available: String },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("invalid grid: {field} = {value}: {reason}")]
    InvalidGrid {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
}

/// The state of one map cell, as the simulator uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CellState {
    Free = 0,
    Occupied = 1,
    Unknown = 2,
}

impl CellState {
    /// From a `nav_msgs/OccupancyGrid` value (see the module docs).
    #[inline]
    pub fn from_occupancy(v: i8) -> CellState {
        if !(0..=100).contains(&v) {
            CellState::Unknown
        } else if v >= OCC_OCCUPIED {
            CellState::Occupied
        } else {
            CellState::Free
        }
    }

    /// The canonical occupancy value for this state.
    #[inline]
    pub fn occupancy(self) -> i8 {
        match self {
            CellState::Free => OCC_FREE,
            CellState::Occupied => OCC_OCCUPIED,
            CellState::Unknown => OCC_UNKNOWN,
        }
    }
}

/// Nav2's `mode` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MapMode {
    #[default]
    Trinary,
    Scale,
    Raw,
}

impl MapMode {
    pub fn as_str(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// The aifnav extension keys of a map YAML (ignored by Nav2).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapExtras {
    pub start_pose: Option<Pose2>,
    pub goal_pose: Option<Pose2>,
    pub landmarks: BTreeMap<String, Pose2>,
}

/// The validated content of a Nav2 map YAML.
#[derive(Debug, Clone, PartialEq)]
pub struct MapMeta {
    /// The `image` value as written.
    pub image: String,
    /// The image path resolved against the YAML's folder.
    pub image_path: PathBuf,
    pub resolution: f64,
    pub origin: Pose2,
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: MapMode,
    pub extras: MapExtras,
}

/// Everything loaded from a map YAML.
#[derive(Debug, Clone)]
pub struct LoadedMap {
    pub meta: MapMeta,
    pub grid: OccupancyGrid,
}

// ---------------------------------------------------------------------------------------
// YAML parsing
// ---------------------------------------------------------------------------------------

fn invalid(file: &str, key: &str, value: impl std::fmt::Display, reason: &str) -> MapError {
    MapError::InvalidValue {
        file: file.to_string(),
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

fn show(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => format!("{s:?}"),
        Value::Sequence(items) => {
            let inner: Vec<String> = items.iter().map(show).collect();
            format!("[{}]", inner.join(", "))
        }
        other => serde_yaml_ng::to_string(other)
            .map(|s| s.trim().replace('\n', " "))
            .unwrap_or_else(|_| "?".into()),
    }
}

/// A value as written: of the expected type, or anything else, kept so that the error
/// can show it as written.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Field<T> {
    Expected(T),
    Other(Value),
}

/// `negate`: an integer (0 / non-zero) or a boolean, as Nav2.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Negate {
    Bool(bool),
    Int(i64),
}

/// A pose `[x, y, yaw]`, or `[x, y]` (yaw 0) where allowed.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum PoseOrPoint {
    Pose([Field<f64>; 3]),
    Point([Field<f64>; 2]),
}

/// A map YAML: the keys of Nav2's `map_server` and aifnav's extension keys (ignored by
/// Nav2), each `None` when absent or null. Other keys are ignored.
#[derive(Debug, Deserialize)]
struct MapYaml {
    image: Option<Field<String>>,
    resolution: Option<Field<f64>>,
    origin: Option<Field<[Field<f64>; 3]>>,
    negate: Option<Field<Negate>>,
    occupied_thresh: Option<Field<f64>>,
    free_thresh: Option<Field<f64>>,
    mode: Option<Field<MapMode>>,
    start_pose: Option<Field<[Field<f64>; 3]>>,
    goal_pose: Option<Field<[Field<f64>; 3]>>,
    /// Name → pose, in the order written (the first bad one is reported).
    landmarks: Option<Value>,
}

fn number(file: &str, key: &str, f: Field<f64>) -> Result<f64, MapError> {
    match f {
        Field::Expected(x) => Ok(x),
        Field::Other(v) => Err(invalid(file, key, show(&v), "must be a number")),
    }
}

fn finite_number(file: &str, key: &str, f: Field<f64>) -> Result<f64, MapError> {
    let x = number(file, key, f)?;
    if x.is_finite() {
        Ok(x)
    } else {
        Err(invalid(file, key, x, "must be a finite number"))
    }
}

/// The pose of `[x, y, yaw]` or `[x, y]` (each element checked, `key[i]` in errors).
fn pose_of(
    file: &str,
    key: &str,
    elements: impl IntoIterator<Item = Field<f64>>,
) -> Result<Pose2, MapError> {
    let mut xs = [0.0; 3];
    for (i, e) in elements.into_iter().enumerate() {
        xs[i] = finite_number(file, &format!("{key}[{i}]"), e)?;
    }
    Ok(Pose2::new(xs[0], xs[1], xs[2]))
}

/// The error for a pose value that is not a list of the right length.
fn pose_shape_error(file: &str, key: &str, v: &Value, allow_two: bool) -> MapError {
    match v {
        Value::Sequence(seq) => invalid(
            file,
            key,
            show(v),
            &format!(
                "must have {} elements [x, y, yaw], not {}",
                if allow_two { "2 or 3" } else { "3" },
                seq.len()
            ),
        ),
        _ => invalid(file, key, show(v), "must be a list [x, y, yaw] of numbers"),
    }
}

/// A `[x, y, yaw]` pose.
fn pose(file: &str, key: &str, f: Field<[Field<f64>; 3]>) -> Result<Pose2, MapError> {
    match f {
        Field::Expected(xs) => pose_of(file, key, xs),
        Field::Other(v) => Err(pose_shape_error(file, key, &v, false)),
    }
}

/// A `[x, y, yaw]` pose or an `[x, y]` point.
fn pose_or_point(file: &str, key: &str, v: &Value) -> Result<Pose2, MapError> {
    let f = serde_yaml_ng::from_value::<Field<PoseOrPoint>>(v.clone())
        .unwrap_or_else(|_| Field::Other(v.clone()));
    match f {
        Field::Expected(PoseOrPoint::Pose(xs)) => pose_of(file, key, xs),
        Field::Expected(PoseOrPoint::Point(xs)) => pose_of(file, key, xs),
        Field::Other(v) => Err(pose_shape_error(file, key, &v, true)),
    }
}

impl MapMeta {
    /// Parses and validates a map YAML. `file` names the source in errors; a relative
    /// `image` is resolved against `base_dir`.
    pub fn parse(yaml: &str, file: &str, base_dir: &Path) -> Result<MapMeta, MapError> {
        let raw = parse_map_yaml(yaml, file)?;
        let (image, image_path) = image_field(file, base_dir, raw.image)?;
        let resolution = resolution_field(file, raw.resolution)?;
        // origin
        let origin = pose(
            file,
            "origin",
            raw.origin.ok_or_else(|| required(file, "origin"))?,
        )?;
        let (occupied_thresh, free_thresh) =
            threshold_fields(file, raw.occupied_thresh, raw.free_thresh)?;
        let negate = negate_field(file, raw.negate)?;
        let mode = mode_field(file, raw.mode)?;
        let extras = extension_fields(file, raw.start_pose, raw.goal_pose, raw.landmarks)?;
        Ok(MapMeta {
            image,
            image_path,
            resolution,
            origin,
            negate,
            occupied_thresh,
            free_thresh,
            mode,
            extras,
        })
    }
}

/// The error for a required key that is missing.
fn required(file: &str, key: &'static str) -> MapError {
    MapError::MissingKey {
        file: file.to_string(),
        key,
    }
}

/// Parses the YAML text into its raw fields (a mapping of string keys; any values).
fn parse_map_yaml(yaml: &str, file: &str) -> Result<MapYaml, MapError> {
    let yaml_error = |message: String, source| MapError::Yaml {
        file: file.to_string(),
        message,
        source,
    };
    let doc: Value =
        serde_yaml_ng::from_str(yaml).map_err(|e| yaml_error(e.to_string(), Some(e)))?;
    let map = match doc {
        // Only string keys name fields (an integer key is no field index).
        Value::Mapping(m) => Value::Mapping(m.into_iter().filter(|(k, _)| k.is_string()).collect()),
        Value::Null => return Err(yaml_error("the document is empty".into(), None)),
        other => {
            return Err(yaml_error(
                format!("expected a mapping of keys, found {}", show(&other)),
                None,
            ));
        }
    };
    // Every field takes any value (`Field::Other`), so this cannot fail on content.
    serde_yaml_ng::from_value(map).map_err(|e| yaml_error(e.to_string(), Some(e)))
}

/// Validates `image` (a non-empty file name) and resolves it against `base_dir`.
fn image_field(
    file: &str,
    base_dir: &Path,
    f: Option<Field<String>>,
) -> Result<(String, PathBuf), MapError> {
    let image = match f.ok_or_else(|| required(file, "image"))? {
        Field::Expected(s) if !s.trim().is_empty() => s,
        Field::Expected(s) => {
            return Err(invalid(file, "image", format!("{s:?}"), "is empty"));
        }
        Field::Other(v) => return Err(invalid(file, "image", show(&v), "must be a file name")),
    };
    let image_path = if Path::new(&image).is_absolute() {
        PathBuf::from(&image)
    } else {
        base_dir.join(&image)
    };
    Ok((image, image_path))
}

/// Validates `resolution` (finite, > 0 metres per pixel).
fn resolution_field(file: &str, f: Option<Field<f64>>) -> Result<f64, MapError> {
    let resolution = number(
        file,
        "resolution",
        f.ok_or_else(|| required(file, "resolution"))?,
    )?;
    if !(resolution.is_finite() && resolution > 0.0) {
        return Err(invalid(
            file,
            "resolution",
            resolution,
            "must be a finite number > 0 (metres per pixel)",
        ));
    }
    Ok(resolution)
}

/// Validates `occupied_thresh` and `free_thresh` (each in [0, 1], free below occupied).
fn threshold_fields(
    file: &str,
    occupied: Option<Field<f64>>,
    free: Option<Field<f64>>,
) -> Result<(f64, f64), MapError> {
    let thresh = |key: &'static str, f: Option<Field<f64>>| -> Result<f64, MapError> {
        let t = number(file, key, f.ok_or_else(|| required(file, key))?)?;
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            return Err(invalid(file, key, t, "must be between 0 and 1"));
        }
        Ok(t)
    };
    let occupied_thresh = thresh("occupied_thresh", occupied)?;
    let free_thresh = thresh("free_thresh", free)?;
    if free_thresh >= occupied_thresh {
        return Err(invalid(
            file,
            "free_thresh",
            free_thresh,
            &format!("must be smaller than occupied_thresh ({occupied_thresh})"),
        ));
    }
    Ok((occupied_thresh, free_thresh))
}

/// Validates `negate`: an integer (0 / non-zero) or a boolean, as Nav2.
fn negate_field(file: &str, f: Option<Field<Negate>>) -> Result<bool, MapError> {
    Ok(match f.ok_or_else(|| required(file, "negate"))? {
        Field::Expected(Negate::Bool(b)) => b,
        Field::Expected(Negate::Int(i)) => i != 0,
        Field::Other(v) => {
            return Err(invalid(
                file,
                "negate",
                show(&v),
                "must be 0, 1, true or false",
            ));
        }
    })
}

/// Validates the optional `mode` (trinary when absent).
fn mode_field(file: &str, f: Option<Field<MapMode>>) -> Result<MapMode, MapError> {
    Ok(match f {
        None => MapMode::Trinary,
        Some(Field::Expected(m)) => m,
        Some(Field::Other(v)) => {
            return Err(invalid(
                file,
                "mode",
                show(&v),
                "must be one of trinary, scale, raw",
            ));
        }
    })
}

/// Validates the extensions: `start_pose`, `goal_pose` and the `landmarks` mapping.
fn extension_fields(
    file: &str,
    start_pose: Option<Field<[Field<f64>; 3]>>,
    goal_pose: Option<Field<[Field<f64>; 3]>>,
    landmarks: Option<Value>,
) -> Result<MapExtras, MapError> {
    let mut extras = MapExtras::default();
    if let Some(f) = start_pose {
        extras.start_pose = Some(pose(file, "start_pose", f)?);
    }
    if let Some(f) = goal_pose {
        extras.goal_pose = Some(pose(file, "goal_pose", f)?);
    }
    if let Some(v) = landmarks.filter(|v| !v.is_null()) {
        let m = match &v {
            Value::Mapping(m) => m,
            _ => {
                return Err(invalid(
                    file,
                    "landmarks",
                    show(&v),
                    "must be a mapping name: [x, y, yaw]",
                ));
            }
        };
        for (k, p) in m {
            let name = match k {
                Value::String(s) => s.clone(),
                other => {
                    return Err(invalid(
                        file,
                        "landmarks",
                        show(other),
                        "landmark names must be strings",
                    ));
                }
            };
            let pose = pose_or_point(file, &format!("landmarks.{name}"), p)?;
            extras.landmarks.insert(name, pose);
        }
    }
    Ok(extras)
}

/// Loads a map from a YAML text and the image's bytes (e.g. embedded in the binary).
pub fn load_map_from_memory(
    yaml: &str,
    image_bytes: &[u8],
    file: &str,
) -> Result<LoadedMap, MapError> {
    let meta = MapMeta::parse(yaml, file, Path::new(""))?;
    let grid = OccupancyGrid::from_image_bytes(image_bytes, &meta, file)?;
    Ok(LoadedMap { meta, grid })
}

// ---------------------------------------------------------------------------------------
// Occupancy grid
// ---------------------------------------------------------------------------------------

/// A 2-D occupancy grid in the Nav2 / `nav_msgs/OccupancyGrid` layout: row-major, row 0 at
/// the bottom (min y of the grid frame), index `iy * width + ix`.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    resolution: f64,
    origin: Pose2,
    data: Vec<i8>,
    cells: Vec<CellState>,
    cos: f64,
    sin: f64,
}

impl OccupancyGrid {
    /// A grid filled with one state.
    pub fn new(
        width: usize,
        height: usize,
        resolution: f64,
        origin: Pose2,
        fill: CellState,
    ) -> Result<Self, MapError> {
        Self::from_data(
            width,
            height,
            resolution,
            origin,
            vec![fill.occupancy(); width * height],
        )
    }

    /// A grid from `nav_msgs/OccupancyGrid` values (row 0 at the bottom).
    pub fn from_data(
        width: usize,
        height: usize,
        resolution: f64,
        origin: Pose2,
        data: Vec<i8>,
    ) -> Result<Self, MapError> {
        if width == 0 || height == 0 {
            return Err(MapError::InvalidGrid {
                field: "width x height",
                value: format!("{width}x{height}"),
                reason: "must not be empty",
            });
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::InvalidGrid {
                field: "resolution",
                value: resolution.to_string(),
                reason: "must be a finite number > 0",
            });
        }
        if !origin.is_finite() {
            return Err(MapError::InvalidGrid {
                field: "origin",
                value: format!("{origin:?}"),
                reason: "must be finite",
            });
        }
        if data.len() != width * height {
            return Err(MapError::InvalidGrid {
                field: "data.len",
                value: data.len().to_string(),
                reason: "must equal width * height",
            });
        }
        let cells = data.iter().map(|&v| CellState::from_occupancy(v)).collect();
        let (sin, cos) = origin.yaw.sin_cos();
        Ok(OccupancyGrid {
            width,
            height,
            resolution,
            origin,
            data,
            cells,
            cos,
            sin,
        })
    }

    /// Decodes a PGM/PNG image with the thresholds and mode of `meta` (Nav2 semantics).
    pub fn from_image_bytes(bytes: &[u8], meta: &MapMeta, file: &str) -> Result<Self, MapError> {
        let img = decode_map_image(bytes, meta.image_path.clone(), file)?;
        let (w, h) = (img.width(), img.height());
        let color = img.color();
        let has_alpha = color.has_alpha();
        let sixteen = color.bytes_per_pixel() / color.channel_count() >= 2;
        let (width, height) = (w as usize, h as usize);
        let mut data = vec![OCC_UNKNOWN; width * height];
        let (pixels, max) = rgba_pixels(&img, sixteen);
        for row in 0..height {
            for col in 0..width {
                let v = cell_value(meta, pixels[row * width + col], has_alpha, max);
                data[width * (height - row - 1) + col] = v;
            }
        }
        Self::from_data(width, height, meta.resolution, meta.origin, data)
    }

    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// Pose of the lower-left corner of cell (0, 0) in the map frame.
    #[inline]
    pub fn origin(&self) -> Pose2 {
        self.origin
    }
    /// Occupancy values (-1, 0..=100), row 0 at the bottom.
    #[inline]
    pub fn data(&self) -> &[i8] {
        &self.data
    }
    /// Cell states, row 0 at the bottom.
    #[inline]
    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }
    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.cells.len()
    }
    /// Never true (grids have at least one cell); for clippy.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
    /// Area of one cell, m².
    #[inline]
    pub fn cell_area(&self) -> f64 {
        self.resolution * self.resolution
    }

    /// Linear index of an in-bounds cell.
    #[inline]
    pub fn index(&self, ix: usize, iy: usize) -> usize {
        iy * self.width + ix
    }

    /// Cell coordinates of a linear index.
    #[inline]
    pub fn coords(&self, index: usize) -> (usize, usize) {
        (index % self.width, index / self.width)
    }

    #[inline]
    pub fn in_bounds(&self, ix: i64, iy: i64) -> bool {
        ix >= 0 && iy >= 0 && (ix as usize) < self.width && (iy as usize) < self.height
    }

    /// State of a cell; outside the grid is [`CellState::Unknown`].
    #[inline]
    pub fn state(&self, ix: i64, iy: i64) -> CellState {
        if self.in_bounds(ix, iy) {
            self.cells[iy as usize * self.width + ix as usize]
        } else {
            CellState::Unknown
        }
    }

    /// Whether a cell blocks the robot and the sensors (occupied, unknown or outside).
    #[inline]
    pub fn is_solid(&self, ix: i64, iy: i64) -> bool {
        self.state(ix, iy) != CellState::Free
    }

    /// Sets a cell's state (and its occupancy value).
    pub fn set(&mut self, ix: usize, iy: usize, state: CellState) {
        let i = self.index(ix, iy);
        self.cells[i] = state;
        self.data[i] = state.occupancy();
    }

    /// Map-frame point → continuous grid coordinates (cells).
    #[inline]
    pub fn world_to_grid(&self, x: f64, y: f64) -> (f64, f64) {
        let dx = x - self.origin.x;
        let dy = y - self.origin.y;
        (
            (self.cos * dx + self.sin * dy) / self.resolution,
            (-self.sin * dx + self.cos * dy) / self.resolution,
        )
    }

    /// Continuous grid coordinates (cells) → map-frame point.
    #[inline]
    pub fn grid_to_world(&self, gx: f64, gy: f64) -> (f64, f64) {
        let (lx, ly) = (gx * self.resolution, gy * self.resolution);
        (
            self.origin.x + self.cos * lx - self.sin * ly,
            self.origin.y + self.sin * lx + self.cos * ly,
        )
    }

    /// Rotates a map-frame direction into the grid frame.
    #[inline]
    pub fn dir_to_grid(&self, dx: f64, dy: f64) -> (f64, f64) {
        (
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
        )
    }

    /// The cell containing a map-frame point, if inside the grid.
    pub fn world_to_cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (gx, gy) = self.world_to_grid(x, y);
        let (ix, iy) = (gx.floor(), gy.floor());
        if ix.is_finite() && iy.is_finite() && self.in_bounds(ix as i64, iy as i64) {
            Some((ix as usize, iy as usize))
        } else {
            None
        }
    }

    /// Map-frame centre of a cell.
    pub fn cell_center(&self, ix: usize, iy: usize) -> (f64, f64) {
        self.grid_to_world(ix as f64 + 0.5, iy as f64 + 0.5)
    }

    /// State at a map-frame point (outside → unknown).
    pub fn state_at(&self, x: f64, y: f64) -> CellState {
        let (gx, gy) = self.world_to_grid(x, y);
        if !(gx.is_finite() && gy.is_finite()) {
            return CellState::Unknown;
        }
        self.state(gx.floor() as i64, gy.floor() as i64)
    }

    /// Number of cells in a state.
    pub fn count(&self, state: CellState) -> usize {
        self.cells.iter().filter(|&&c| c == state).count()
    }

    /// Area of the cells in a state, m².
    pub fn area(&self, state: CellState) -> f64 {
        self.count(state) as f64 * self.cell_area()
    }

    /// Size of the grid in metres (width, height).
    pub fn extent(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution,
            self.height as f64 * self.resolution,
        )
    }

    // -----------------------------------------------------------------------------------
    // Writer
    // -----------------------------------------------------------------------------------

    /// The grid as a binary PGM (P5) in Nav2's `map_saver` trinary encoding with this
    /// crate's thresholds: free (value ≤ 20) → 254, occupied (≥ 65) → 0, anything else
    /// (unknown, in between) → 205. Row 0 of the image is the top of the map.
    pub fn to_pgm(&self) -> Vec<u8> {
        let free_int = (WRITE_FREE_THRESH * 100.0).round_ties_even() as i32;
        let occ_int = (WRITE_OCCUPIED_THRESH * 100.0).round_ties_even() as i32;
        let header = format!("P5\n{} {}\n255\n", self.width, self.height);
        let mut out = Vec::with_capacity(header.len() + self.cells.len());
        out.extend_from_slice(header.as_bytes());
        for row in 0..self.height {
            let iy = self.height - 1 - row;
            for ix in 0..self.width {
                let v = i32::from(self.data[iy * self.width + ix]);
                let px = if !(0..=100).contains(&v) {
                    205
                } else if v <= free_int {
                    254
                } else if v >= occ_int {
                    0
                } else {
                    205
                };
                out.push(px);
            }
        }
        out
    }

    /// The Nav2 YAML for this grid, naming `image` and carrying `extras`.
    pub fn to_yaml(&self, image: &str, extras: &MapExtras) -> String {
        let p = |v: f64| -> String {
            // Display of f64 is the shortest round-trip form; keep "-0" out.
            if v == 0.0 { "0".into() } else { format!("{v}") }
        };
        let mut s = String::new();
        let _ = writeln!(s, "image: {image}");
        let _ = writeln!(s, "mode: trinary");
        let _ = writeln!(s, "resolution: {}", p(self.resolution));
        let o = self.origin;
        let _ = writeln!(s, "origin: [{}, {}, {}]", p(o.x), p(o.y), p(o.yaw));
        let _ = writeln!(s, "negate: 0");
        let _ = writeln!(s, "occupied_thresh: {WRITE_OCCUPIED_THRESH}");
        let _ = writeln!(s, "free_thresh: {WRITE_FREE_THRESH}");
        let pose = |q: &Pose2| format!("[{}, {}, {}]", p(q.x), p(q.y), p(q.yaw));
        if extras.start_pose.is_some() || extras.goal_pose.is_some() || !extras.landmarks.is_empty()
        {
            let _ = writeln!(s, "# aifnav extensions (ignored by Nav2 map_server)");
        }
        if let Some(q) = &extras.start_pose {
            let _ = writeln!(s, "start_pose: {}", pose(q));
        }
        if let Some(q) = &extras.goal_pose {
            let _ = writeln!(s, "goal_pose: {}", pose(q));
        }
        if !extras.landmarks.is_empty() {
            let _ = writeln!(s, "landmarks:");
            for (name, q) in &extras.landmarks {
                let _ = writeln!(s, "  {name}: {}", pose(q));
            }
        }
        s
    }
}

/// Decodes the image's bytes, refusing an empty, unreadable or too large image.
fn decode_map_image(
    bytes: &[u8],
    path: PathBuf,
    file: &str,
) -> Result<image::DynamicImage, MapError> {
    if bytes.is_empty() {
        return Err(MapError::EmptyImage {
            file: file.to_string(),
            path,
            width: 0,
            height: 0,
        });
    }
    let img = image::load_from_memory(bytes).map_err(|e| MapError::ImageUnreadable {
        file: file.to_string(),
        path: path.clone(),
        source: e,
    })?;
    let (w, h) = (img.width(), img.height());
    if w == 0 || h == 0 {
        return Err(MapError::EmptyImage {
            file: file.to_string(),
            path,
            width: w,
            height: h,
        });
    }
    if u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(MapError::ImageTooLarge {
            file: file.to_string(),
            path,
            width: w,
            height: h,
        });
    }
    Ok(img)
}

/// The image's pixels as RGBA in [0, max], and max (16 or 8 bits a channel).
fn rgba_pixels(img: &image::DynamicImage, sixteen: bool) -> (Vec<[u32; 4]>, f64) {
    if sixteen {
        let buf = img.to_rgba16();
        (
            buf.pixels().map(|p| p.0.map(u32::from)).collect::<Vec<_>>(),
            65535.0,
        )
    } else {
        let buf = img.to_rgba8();
        (
            buf.pixels().map(|p| p.0.map(u32::from)).collect::<Vec<_>>(),
            255.0,
        )
    }
}

/// The occupancy value of one RGBA pixel under `meta`'s mode, thresholds and negation.
fn cell_value(meta: &MapMeta, [r, g, b, a]: [u32; 4], has_alpha: bool, max: f64) -> i8 {
    let max_u = max as u32;
    let trinary_alpha = meta.mode == MapMode::Trinary && has_alpha;
    let (sum, n) = if trinary_alpha {
        (r + g + b + a, 4.0)
    } else {
        (r + g + b, 3.0)
    };
    let shade = f64::from(sum) / n / max;
    let occ = if meta.negate { shade } else { 1.0 - shade };
    match meta.mode {
        MapMode::Trinary => {
            if meta.occupied_thresh < occ {
                OCC_OCCUPIED
            } else if occ < meta.free_thresh {
                OCC_FREE
            } else {
                OCC_UNKNOWN
            }
        }
        MapMode::Scale => {
            if has_alpha && a != max_u {
                OCC_UNKNOWN
            } else if meta.occupied_thresh < occ {
                OCC_OCCUPIED
            } else if occ < meta.free_thresh {
                OCC_FREE
            } else {
                ((occ - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh) * 100.0)
                    .round_ties_even() as i8
            }
        }
        MapMode::Raw => {
            let pct = (shade * 255.0).round();
            if (0.0..=100.0).contains(&pct) {
                pct as i8
            } else {
                OCC_UNKNOWN
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_grid_roundtrip_with_yaw() {
        let g = OccupancyGrid::new(10, 5, 0.1, Pose2::new(1.0, 2.0, 0.5), CellState::Free).unwrap();
        let (x, y) = g.grid_to_world(3.3, 1.7);
        let (gx, gy) = g.world_to_grid(x, y);
        assert!((gx - 3.3).abs() < 1e-12 && (gy - 1.7).abs() < 1e-12);
        let (cx, cy) = g.cell_center(4, 2);
        assert_eq!(g.world_to_cell(cx, cy), Some((4, 2)));
    }
}
