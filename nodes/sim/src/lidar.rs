//! Ray casting against the occupancy grid (exact grid traversal, Amanatides & Woo 1987) and
//! box obstacles, and the 360° lidar built on it.
//!
//! A ray stops at the first cell that is not free (occupied, unknown, or outside the grid)
//! or at the first box face, whichever is nearer. Distances are exact for the grid geometry
//! (the ray's entry point into the blocking cell), not quantised to cells.

use crate::error::SimError;
use crate::geom::{BoxHit, BoxObstacle, Pose2};
use crate::map::{CellState, OccupancyGrid};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Capacity of the `scan` message: the most beams a scan may have.
pub const MAX_BEAMS: usize = 2048;

/// Which family of grid lines a ray crossed to enter the blocking cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// A line of constant grid x (the face's normal is along the grid x axis).
    X,
    /// A line of constant grid y.
    Y,
}

/// A ray's hit on a blocking grid cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellHit {
    /// The blocking cell (may lie outside the grid, which counts as unknown).
    pub ix: i64,
    pub iy: i64,
    pub axis: Axis,
    /// Whether the ray travelled in the negative direction of `axis` (it hit the cell's
    /// face that looks towards +axis).
    pub negative: bool,
    /// Position of the hit point along the face, in metres of grid-frame coordinate
    /// (grid y for [`Axis::X`] faces, grid x for [`Axis::Y`] faces): continuous along a
    /// straight wall, so textures indexed by it do not jump from cell to cell.
    pub along: f64,
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HitTarget {
    Cell(CellHit),
    Box { index: usize, hit: BoxHit },
}

/// A ray in the map frame: origin (`ox`, `oy`) and unit direction (`dx`, `dy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub ox: f64,
    pub oy: f64,
    pub dx: f64,
    pub dy: f64,
}

impl Ray {
    /// From an origin and a unit direction.
    pub fn new(ox: f64, oy: f64, dx: f64, dy: f64) -> Self {
        Ray { ox, oy, dx, dy }
    }
    /// From an origin and an angle (radians, CCW from map +x).
    pub fn from_angle(ox: f64, oy: f64, angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Ray::new(ox, oy, c, s)
    }
}

/// A ray's first hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Metres from the ray origin.
    pub distance: f64,
    pub target: HitTarget,
}

/// Casts a ray through the grid, up to `max_range` metres. Calls `visit(index)` for every free cell the ray
/// passes through before it stops (including the start cell), in order. Returns the first
/// non-free cell entered within `max_range`, with the distance to its entry point.
#[inline]
pub fn cast_grid<F: FnMut(usize)>(
    grid: &OccupancyGrid,
    ray: &Ray,
    max_range: f64,
    mut visit: F,
) -> Option<(f64, CellHit)> {
    let Ray { ox, oy, dx, dy } = *ray;
    let res = grid.resolution();
    let (gx, gy) = grid.world_to_grid(ox, oy);
    let (rx, ry) = grid.dir_to_grid(dx, dy);
    if !(gx.is_finite() && gy.is_finite() && rx.is_finite() && ry.is_finite()) {
        return None;
    }
    let w = grid.width() as i64;
    let h = grid.height() as i64;
    let cells = grid.cells();
    let max_t = max_range / res;

    let mut ix = gx.floor() as i64;
    let mut iy = gy.floor() as i64;
    let solid = |ix: i64, iy: i64| -> bool {
        ix < 0 || iy < 0 || ix >= w || iy >= h || cells[(iy * w + ix) as usize] != CellState::Free
    };
    if solid(ix, iy) {
        return Some((
            0.0,
            CellHit {
                ix,
                iy,
                axis: Axis::X,
                negative: rx < 0.0,
                along: gy * res,
            },
        ));
    }
    let step_x: i64 = if rx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if ry > 0.0 { 1 } else { -1 };
    let t_delta_x = if rx != 0.0 {
        1.0 / rx.abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if ry != 0.0 {
        1.0 / ry.abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_x = if rx > 0.0 {
        ((ix + 1) as f64 - gx) * t_delta_x
    } else if rx < 0.0 {
        (gx - ix as f64) * t_delta_x
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if ry > 0.0 {
        ((iy + 1) as f64 - gy) * t_delta_y
    } else if ry < 0.0 {
        (gy - iy as f64) * t_delta_y
    } else {
        f64::INFINITY
    };

    loop {
        visit((iy * w + ix) as usize);
        let (t, axis) = if t_max_x < t_max_y {
            let t = t_max_x;
            ix += step_x;
            t_max_x += t_delta_x;
            (t, Axis::X)
        } else {
            let t = t_max_y;
            iy += step_y;
            t_max_y += t_delta_y;
            (t, Axis::Y)
        };
        if t > max_t {
            return None;
        }
        if solid(ix, iy) {
            let along = match axis {
                Axis::X => (gy + t * ry) * res,
                Axis::Y => (gx + t * rx) * res,
            };
            let negative = match axis {
                Axis::X => step_x < 0,
                Axis::Y => step_y < 0,
            };
            return Some((
                t * res,
                CellHit {
                    ix,
                    iy,
                    axis,
                    negative,
                    along,
                },
            ));
        }
    }
}

/// The nearest box hit within `max_range`.
#[inline]
pub fn cast_boxes(boxes: &[BoxObstacle], ray: &Ray, max_range: f64) -> Option<(usize, BoxHit)> {
    let mut best: Option<(usize, BoxHit)> = None;
    for (i, b) in boxes.iter().enumerate() {
        if let Some(hit) = b.ray_hit(ray.ox, ray.oy, ray.dx, ray.dy)
            && hit.t <= max_range
            && best.is_none_or(|(_, h)| hit.t < h.t)
        {
            best = Some((i, hit));
        }
    }
    best
}

/// Casts a ray against the grid and the boxes (see [`cast_grid`]); `visit` sees only the
/// free cells before the nearest hit.
#[inline]
pub fn cast<F: FnMut(usize)>(
    grid: &OccupancyGrid,
    boxes: &[BoxObstacle],
    ray: &Ray,
    max_range: f64,
    visit: F,
) -> Option<RayHit> {
    let b = cast_boxes(boxes, ray, max_range);
    let limit = b.map_or(max_range, |(_, h)| h.t);
    match cast_grid(grid, ray, limit, visit) {
        Some((distance, c)) if b.is_none_or(|(_, h)| distance < h.t) => Some(RayHit {
            distance,
            target: HitTarget::Cell(c),
        }),
        _ => b.map(|(index, hit)| RayHit {
            distance: hit.t,
            target: HitTarget::Box { index, hit },
        }),
    }
}

fn default_beams() -> usize {
    360
}
fn default_range_min() -> f64 {
    0.12
}
fn default_range_max() -> f64 {
    12.0
}
fn default_noise() -> f64 {
    0.01
}

/// Lidar parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarParams {
    /// Beams per 360° revolution (1..=2048).
    #[serde(default = "default_beams")]
    pub beams: usize,
    /// Metres; a true range below this reads `0.0` ("too close": below `range_min`, so
    /// an invalid reading to ignore, as the `scan` message expects).
    #[serde(default = "default_range_min")]
    pub range_min: f64,
    /// Metres; no return within this reads `+inf`.
    #[serde(default = "default_range_max")]
    pub range_max: f64,
    /// Standard deviation of the Gaussian range noise, metres.
    #[serde(default = "default_noise")]
    pub noise_std: f64,
    /// Angle of beam 0 relative to the robot's heading, radians (CCW). Beam `i` looks at
    /// `angle_min + i · 2π / beams`.
    #[serde(default)]
    pub angle_min: f64,
}

impl Default for LidarParams {
    fn default() -> Self {
        LidarParams {
            beams: default_beams(),
            range_min: default_range_min(),
            range_max: default_range_max(),
            noise_std: default_noise(),
            angle_min: 0.0,
        }
    }
}

impl LidarParams {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(1..=MAX_BEAMS).contains(&self.beams) {
            return Err(SimError::param(
                "lidar.beams",
                self.beams,
                format!("must be between 1 and {MAX_BEAMS}"),
            ));
        }
        if !(self.range_min.is_finite() && self.range_min >= 0.0) {
            return Err(SimError::param(
                "lidar.range_min",
                self.range_min,
                "must be >= 0",
            ));
        }
        if !(self.range_max.is_finite() && self.range_max > self.range_min) {
            return Err(SimError::param(
                "lidar.range_max",
                self.range_max,
                "must be finite and > lidar.range_min",
            ));
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(SimError::param(
                "lidar.noise_std",
                self.noise_std,
                "must be >= 0",
            ));
        }
        if !self.angle_min.is_finite() {
            return Err(SimError::param(
                "lidar.angle_min",
                self.angle_min,
                "must be finite",
            ));
        }
        Ok(())
    }

    /// Angle between consecutive beams, radians.
    pub fn angle_increment(&self) -> f64 {
        TAU / self.beams as f64
    }
}

/// One lidar scan in the layout of `sensor_msgs/LaserScan`: beam `i` looks at
/// `angle_min + i · angle_increment` CCW from the robot's heading; ranges in metres,
/// `+inf` = no return within `range_max`, `0.0` = closer than `range_min` (invalid, to be
/// ignored; REP 117's `-inf` is not used because the `scan` message rejects it). Valid
/// readings lie in `[range_min, range_max]` (noise is clamped into that interval).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scan {
    /// Simulated time of the scan, nanoseconds.
    pub stamp_ns: u64,
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
}

impl Scan {
    /// Angle of the last beam.
    pub fn angle_max(&self) -> f32 {
        self.angle_min + self.angle_increment * (self.ranges.len().saturating_sub(1)) as f32
    }
}

/// A 360° lidar at the robot's centre.
#[derive(Debug, Clone)]
pub struct Lidar {
    params: LidarParams,
    /// (cos, sin) of each beam's angle relative to the heading.
    dirs: Vec<(f64, f64)>,
}

impl Lidar {
    pub fn new(params: LidarParams) -> Result<Self, SimError> {
        params.validate()?;
        let inc = params.angle_increment();
        let dirs = (0..params.beams)
            .map(|i| {
                let a = params.angle_min + inc * i as f64;
                (a.cos(), a.sin())
            })
            .collect();
        Ok(Lidar { params, dirs })
    }

    pub fn params(&self) -> &LidarParams {
        &self.params
    }

    /// Casts every beam from `pose`; `noise` adds Gaussian range noise when given, and
    /// `visit` sees each free cell a beam crosses (for coverage). Writes into `out`.
    pub fn scan_into<R: Rng, F: FnMut(usize)>(
        &self,
        grid: &OccupancyGrid,
        boxes: &[BoxObstacle],
        pose: &Pose2,
        mut noise: Option<&mut R>,
        mut visit: F,
        out: &mut Scan,
    ) {
        let p = &self.params;
        out.angle_min = p.angle_min as f32;
        out.angle_increment = p.angle_increment() as f32;
        out.range_min = p.range_min as f32;
        out.range_max = p.range_max as f32;
        out.ranges.clear();
        out.ranges.reserve(self.dirs.len());
        let (s, c) = pose.yaw.sin_cos();
        for &(bc, bs) in &self.dirs {
            let dx = c * bc - s * bs;
            let dy = s * bc + c * bs;
            let ray = Ray::new(pose.x, pose.y, dx, dy);
            let hit = cast(grid, boxes, &ray, p.range_max, &mut visit);
            let r = match hit {
                None => f32::INFINITY,
                Some(h) if h.distance < p.range_min => 0.0,
                Some(h) => {
                    let mut d = h.distance;
                    if let Some(rng) = noise.as_deref_mut()
                        && p.noise_std > 0.0
                    {
                        let z: f64 = rng.sample(StandardNormal);
                        d += p.noise_std * z;
                    }
                    d.clamp(p.range_min, p.range_max) as f32
                }
            };
            out.ranges.push(r);
        }
    }
}
