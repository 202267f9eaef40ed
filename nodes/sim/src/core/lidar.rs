//! Ray casting against the occupancy grid (exact grid traversal, Amanatides & Woo 1987) and
//! box obstacles, and the 360° lidar built on it.
//!
//! A ray stops at the first cell that is not free (occupied, unknown, or outside the grid)
//! or at the first box face, whichever is nearer. Distances are exact for the grid geometry
//! (the ray's entry point into the blocking cell), not quantised to cells.
//!
//! The lidar's parameters are the robot profile's `[lidar]` section ([`LidarParams`]):
//! beam 0 looks along `mount_yaw` from the robot's heading; `mount_x` and `rate_hz` are not
//! simulated (the sensor sits at the base centre and scans on every control tick).

use crate::core::error::SimError;
use crate::core::geom::{BoxHit, BoxObstacle, Pose2};
use crate::core::map::{CellState, OccupancyGrid};
pub use aifnav_config::LidarParams;
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::TAU;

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

/// Angle between consecutive beams of `p`, radians.
fn angle_increment(p: &LidarParams) -> f64 {
    TAU / f64::from(p.beams)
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
        let inc = angle_increment(&params);
        let dirs = (0..params.beams)
            .map(|i| {
                let a = params.mount_yaw + inc * f64::from(i);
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
        out.angle_min = p.mount_yaw as f32;
        out.angle_increment = angle_increment(p) as f32;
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
