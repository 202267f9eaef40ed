//! 360° RGB panorama renderer (a cylindrical camera at the robot's centre).
//!
//! # Image layout
//! `width` columns cover 360°: **column `c` looks at `yaw + 2π·c/width`**, angles measured
//! CCW (so column 0 is straight ahead, column `width/4` is to the robot's left and
//! `width/2` behind it). Rotating the robot by one column's angle CCW shifts the image by
//! one column to the left (towards column 0) — perception can roll images to a common
//! heading. Rows run top to bottom; the horizon (camera height) is between rows
//! `height/2 - 1` and `height/2`. Pixels are RGB8, row-major.
//!
//! # Projection
//! One ray per column (the lidar's grid caster). A wall at horizontal distance `d` spans
//! the heights `[0, wall_height]`; row `r` sees height `camera_height + s_r · d` with
//! `s_r = (height/2 - r - 0.5) / f`, `f = (height/2) / tan(vertical_fov/2)`, so the wall's
//! height on screen is ∝ 1/d. Above the wall: ceiling; below: floor. Boxes are drawn in
//! front of the wall with their own height (a low box leaves the wall visible above it).
//! Colours darken with distance (`fog_distance`).
//!
//! # Textures (deterministic)
//! Non-free cells are split into **fixtures** — 8-connected components of non-free cells
//! that do not touch the map edge, are not the largest component, are at least
//! `fixture_min_thickness` thick and at most `fixture_max_area` large: shelves, pillars,
//! furniture islands — and **structure** (everything else: outer and room walls, wall
//! pieces between doors, the rock between a maze's corridors).
//! - Structure walls: the cell's region (cell coordinates divided by `region_size`) is
//!   hashed to pick a palette colour, a second colour and a pattern (plain with dado rail,
//!   vertical stripes, bricks, panels), indexed by the hit position along the wall and the
//!   height — distinct places look distinct.
//! - Fixtures: one shelving texture everywhere (uprights, beams, goods whose colour depends
//!   on the bay position along the shelf only) — repeated aisles look alike.
//! - Boxes: cardboard with a tape band and dark edges.

use crate::core::error::SimError;
use crate::core::geom::{BoxHit, BoxObstacle, Pose2};
use crate::core::lidar::{Axis, CellHit, Ray, cast_grid};
use crate::core::map::{CellState, OccupancyGrid};
use aifnav_config::{PerceptionParams, RenderParams};
use aifnav_messages::ByteSink;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Panorama parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PanoramaParams {
    /// Columns for 360° (1..=8192).
    pub width: u32,
    /// Rows (1..=4096).
    pub height: u32,
    /// How it is drawn: the robot profile's `[sim.render]` (field of view, camera and
    /// wall heights, range, textures, fog, fixtures).
    pub render: RenderParams,
}

impl Default for PanoramaParams {
    /// The default profile's renderer at perception's default working size (see
    /// [`PanoramaParams::from_profile`]).
    fn default() -> Self {
        let p = PerceptionParams::default();
        Self::from_profile(
            &RenderParams::default(),
            p.panorama_width,
            p.panorama_height,
        )
    }
}

impl PanoramaParams {
    /// A profile's `[sim.render]` at `width × height` pixels.
    pub fn from_profile(render: &RenderParams, width: u32, height: u32) -> Self {
        PanoramaParams {
            width,
            height,
            render: render.clone(),
        }
    }
}

impl PanoramaParams {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(1..=8192).contains(&self.width) {
            return Err(SimError::param(
                "panorama.width",
                self.width,
                "must be between 1 and 8192",
            ));
        }
        if !(1..=4096).contains(&self.height) {
            return Err(SimError::param(
                "panorama.height",
                self.height,
                "must be between 1 and 4096",
            ));
        }
        self.render.validate()?;
        Ok(())
    }
}

/// A rendered panorama: RGB8, row-major, `width × height × 3` bytes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panorama {
    pub width: u32,
    pub height: u32,
    /// Heading of column 0, radians. The renderer writes the pose's yaw (map frame);
    /// [`crate::Simulator::panorama`] writes the *odometry* yaw, what a real robot knows.
    pub heading: f64,
    /// Simulated time, nanoseconds (0 from the bare renderer).
    pub stamp_ns: u64,
    pub data: Vec<u8>,
}

impl Panorama {
    /// The pixel at column `c`, row `r`.
    pub fn pixel(&self, c: u32, r: u32) -> [u8; 3] {
        let i = ((r * self.width + c) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// As an `image` buffer (copies).
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_raw(self.width, self.height, self.data.clone())
            .expect("panorama buffer has width*height*3 bytes")
    }
}

const PALETTE: [[u8; 3]; 12] = [
    [196, 78, 64],   // brick red
    [66, 122, 184],  // steel blue
    [84, 158, 88],   // green
    [222, 188, 72],  // mustard
    [146, 96, 172],  // purple
    [232, 136, 56],  // orange
    [72, 170, 170],  // teal
    [196, 196, 184], // light gray
    [122, 88, 58],   // brown
    [230, 146, 170], // pink
    [56, 76, 132],   // navy
    [168, 204, 104], // lime
];
const FLOOR: [f64; 3] = [118.0, 112.0, 104.0];
const CEILING: [f64; 3] = [214.0, 214.0, 222.0];
const CARDBOARD: [f64; 3] = [176.0, 132.0, 84.0];
const TAPE: [f64; 3] = [214.0, 196.0, 152.0];
const SHELF_POST: [f64; 3] = [44.0, 64.0, 124.0];
const SHELF_BEAM: [f64; 3] = [232.0, 118.0, 32.0];
const GOODS: [[f64; 3]; 4] = [
    [176.0, 132.0, 84.0],
    [150.0, 112.0, 70.0],
    [206.0, 200.0, 186.0],
    [98.0, 130.0, 152.0],
];

#[inline]
fn mix64(mut z: u64) -> u64 {
    // splitmix64 finaliser
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[inline]
fn hash2(a: i64, b: i64, salt: u64) -> u64 {
    mix64(
        (a as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (b as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ salt,
    )
}

#[inline]
fn frac(x: f64) -> f64 {
    x - x.floor()
}

#[inline]
fn scale(c: [f64; 3], k: f64) -> [f64; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn rgb(c: [u8; 3]) -> [f64; 3] {
    [c[0] as f64, c[1] as f64, c[2] as f64]
}

/// Precomputed renderer for one map.
#[derive(Debug, Clone)]
pub struct PanoramaRenderer {
    params: PanoramaParams,
    /// Per cell: 1 = fixture, 0 = structure (free cells 0).
    fixture: Vec<u8>,
    /// Slope (height per metre of distance) seen by each row.
    slopes: Vec<f64>,
    /// (cos, sin) of each column's angle relative to the heading.
    dirs: Vec<(f64, f64)>,
    /// Floor or ceiling colour of each row (where no wall or box is seen).
    background: Vec<[f64; 3]>,
    region_cells: i64,
}

impl PanoramaRenderer {
    pub fn new(grid: &OccupancyGrid, params: PanoramaParams) -> Result<Self, SimError> {
        params.validate()?;
        let h = params.height as usize;
        let f = (h as f64 / 2.0) / (params.render.vertical_fov_deg.to_radians() / 2.0).tan();
        let slopes = (0..h)
            .map(|r| (h as f64 / 2.0 - r as f64 - 0.5) / f)
            .collect();
        let w = params.width as usize;
        let dirs = (0..w)
            .map(|c| {
                let a = TAU * c as f64 / w as f64;
                (a.cos(), a.sin())
            })
            .collect();
        let region_cells = ((params.render.region_size / grid.resolution()).round() as i64).max(1);
        let mut r = PanoramaRenderer {
            fixture: classify_fixtures(
                grid,
                params.render.fixture_min_thickness,
                params.render.fixture_max_area,
            ),
            params,
            slopes,
            dirs,
            background: Vec::new(),
            region_cells,
        };
        let p = &r.params;
        r.background = r
            .slopes
            .iter()
            .map(|&sl| {
                if sl < 0.0 {
                    scale(FLOOR, r.fog_factor(p.render.camera_height / -sl))
                } else if sl > 0.0 {
                    scale(
                        CEILING,
                        r.fog_factor((p.render.wall_height - p.render.camera_height) / sl),
                    )
                } else {
                    scale(FLOOR, r.fog_factor(f64::INFINITY))
                }
            })
            .collect();
        Ok(r)
    }

    pub fn params(&self) -> &PanoramaParams {
        &self.params
    }

    /// Renders from `pose` into a new panorama.
    pub fn render(&self, grid: &OccupancyGrid, boxes: &[BoxObstacle], pose: &Pose2) -> Panorama {
        let mut p = Panorama::default();
        self.render_into(grid, boxes, pose, &mut p);
        p
    }

    /// Renders from `pose` into `out` (reusing its buffer).
    pub fn render_into(
        &self,
        grid: &OccupancyGrid,
        boxes: &[BoxObstacle],
        pose: &Pose2,
        out: &mut Panorama,
    ) {
        let p = &self.params;
        out.width = p.width;
        out.height = p.height;
        out.heading = pose.yaw;
        out.stamp_ns = 0;
        out.data.resize(self.byte_len(), 0);
        self.fill(grid, boxes, pose, &mut out.data);
    }

    /// Bytes of one rendered panorama: `width × height × 3` (RGB8).
    pub fn byte_len(&self) -> usize {
        self.params.width as usize * self.params.height as usize * 3
    }

    /// Renders from `pose` straight into `out`, RGB8 row-major (for example a loaned
    /// shared-memory buffer); column 0 looks along `pose.yaw`. Fails, leaving `out`
    /// untouched, unless `out.len()` is [`PanoramaRenderer::byte_len`].
    pub fn render_slice<O: ByteSink + ?Sized>(
        &self,
        grid: &OccupancyGrid,
        boxes: &[BoxObstacle],
        pose: &Pose2,
        out: &mut O,
    ) -> Result<(), SimError> {
        if out.len() != self.byte_len() {
            return Err(SimError::param(
                "panorama buffer length",
                out.len(),
                format!(
                    "must be width x height x 3 = {} x {} x 3 = {}",
                    self.params.width,
                    self.params.height,
                    self.byte_len()
                ),
            ));
        }
        self.fill(grid, boxes, pose, out);
        Ok(())
    }

    /// Writes every pixel of `out` (`byte_len()` bytes).
    fn fill<O: ByteSink + ?Sized>(
        &self,
        grid: &OccupancyGrid,
        boxes: &[BoxObstacle],
        pose: &Pose2,
        out: &mut O,
    ) {
        let p = &self.params;
        let w = p.width as usize;
        let (s, c) = pose.yaw.sin_cos();
        let mut box_hits: Vec<(f64, usize, BoxHit)> = Vec::with_capacity(boxes.len());
        for (col, &(dc, ds)) in self.dirs.iter().enumerate() {
            let dx = c * dc - s * ds;
            let dy = s * dc + c * ds;
            let wall = cast_grid(
                grid,
                &Ray::new(pose.x, pose.y, dx, dy),
                p.render.max_range,
                |_| {},
            )
            .map(|(d, hit)| (d, self.wall_style(&hit, grid)));
            let wall_d = wall.as_ref().map_or(f64::INFINITY, |(d, _)| *d);
            box_hits.clear();
            for (i, b) in boxes.iter().enumerate() {
                if let Some(hit) = b.ray_hit(pose.x, pose.y, dx, dy)
                    && hit.t < wall_d
                {
                    box_hits.push((hit.t, i, hit));
                }
            }
            // far to near, so nearer boxes overwrite
            box_hits.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            let wall_k = self.fog_factor(wall_d);
            for (row, &sl) in self.slopes.iter().enumerate() {
                let mut colr = self.background[row];
                if let Some((d, style)) = &wall {
                    let z = p.render.camera_height + sl * d;
                    if (0.0..=p.render.wall_height).contains(&z) {
                        colr = scale(style.texel(z), wall_k);
                    }
                }
                for (t, i, hit) in &box_hits {
                    let z = p.render.camera_height + sl * t;
                    let b = &boxes[*i];
                    if (0.0..=b.height).contains(&z) {
                        colr = scale(box_texel(b, hit, z), self.fog_factor(*t));
                    }
                }
                let o = (row * w + col) * 3;
                out.set(o, colr[0].clamp(0.0, 255.0) as u8);
                out.set(o + 1, colr[1].clamp(0.0, 255.0) as u8);
                out.set(o + 2, colr[2].clamp(0.0, 255.0) as u8);
            }
        }
    }

    #[inline]
    fn fog_factor(&self, d: f64) -> f64 {
        let f = self.params.render.fog_distance;
        if d.is_finite() {
            0.3 + 0.7 * f / (f + d)
        } else {
            0.3
        }
    }

    /// How a wall hit is textured (per column).
    fn wall_style(&self, hit: &CellHit, grid: &OccupancyGrid) -> WallStyle {
        let is_fixture = grid.in_bounds(hit.ix, hit.iy)
            && self.fixture[grid.index(hit.ix as usize, hit.iy as usize)] == 1;
        let side = if hit.axis == Axis::Y { 0.82 } else { 1.0 };
        if is_fixture {
            return WallStyle {
                u: hit.along,
                side,
                pattern: Pattern::Shelf,
                base: [0.0; 3],
                second: [0.0; 3],
            };
        }
        let rx = hit.ix.div_euclid(self.region_cells);
        let ry = hit.iy.div_euclid(self.region_cells);
        let hsh = hash2(rx, ry, 0x5eed_a1f0);
        let first = (hsh % 12) as usize;
        let mut second = ((hsh >> 8) % 12) as usize;
        if second == first {
            second = (second + 5) % 12;
        }
        let pattern = match (hsh >> 16) % 4 {
            0 => Pattern::Dado,
            1 => Pattern::Stripes,
            2 => Pattern::Bricks,
            _ => Pattern::Panels,
        };
        WallStyle {
            u: hit.along,
            side,
            pattern,
            base: rgb(PALETTE[first]),
            second: rgb(PALETTE[second]),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pattern {
    Dado,
    Stripes,
    Bricks,
    Panels,
    Shelf,
}

/// The texture of the wall seen in one column.
#[derive(Debug, Clone, Copy)]
struct WallStyle {
    /// Position along the wall, metres.
    u: f64,
    /// Face shading.
    side: f64,
    pattern: Pattern,
    base: [f64; 3],
    second: [f64; 3],
}

impl WallStyle {
    /// Colour at height `z` (before fog).
    #[inline]
    fn texel(&self, z: f64) -> [f64; 3] {
        let (u, base, second) = (self.u, self.base, self.second);
        let c = match self.pattern {
            Pattern::Dado => {
                if (0.9..0.98).contains(&z) {
                    [235.0, 235.0, 228.0]
                } else if z < 0.9 {
                    second
                } else {
                    base
                }
            }
            Pattern::Stripes => {
                if frac(u / 0.8) < 0.5 {
                    base
                } else {
                    scale(second, 0.9)
                }
            }
            Pattern::Bricks => {
                let row = (z / 0.25).floor();
                let off = if (row as i64) % 2 == 0 { 0.0 } else { 0.25 };
                let bu = (u + off) / 0.5;
                if frac(z / 0.25) < 0.12 || frac(bu) < 0.06 {
                    [205.0, 200.0, 192.0]
                } else {
                    let k = 0.85 + 0.15 * (hash2(row as i64, bu.floor() as i64, 7) % 2) as f64;
                    scale(base, k)
                }
            }
            Pattern::Panels => {
                if frac(u) < 0.04 {
                    [40.0, 40.0, 44.0]
                } else if (1.2..1.5).contains(&z) {
                    second
                } else {
                    base
                }
            }
            Pattern::Shelf => shelf_texel(u, z),
        };
        scale(c, self.side)
    }
}

fn shelf_texel(u: f64, z: f64) -> [f64; 3] {
    const BAY: f64 = 1.2;
    if frac(u / BAY) < 0.06 {
        return SHELF_POST;
    }
    for level in [0.08, 0.7, 1.3, 1.9] {
        if (level..level + 0.08).contains(&z) {
            return SHELF_BEAM;
        }
    }
    if z > 2.35 {
        return scale(SHELF_POST, 1.2);
    }
    let bay = (u / BAY).floor() as i64;
    let level = (((z - 0.08) / 0.6).floor() as i64).max(0);
    let g = GOODS[(hash2(bay, level, 0x5e1f) % 4) as usize];
    // gaps between goods inside a bay
    if frac(u / (BAY / 3.0)) < 0.05 {
        scale(g, 0.55)
    } else {
        g
    }
}

fn box_texel(b: &BoxObstacle, hit: &BoxHit, z: f64) -> [f64; 3] {
    let face_len = if hit.face < 2 { b.size_y } else { b.size_x };
    let edge = hit.along < 0.03 || hit.along > face_len - 0.03 || z > b.height - 0.03;
    let side = if hit.face < 2 { 1.0 } else { 0.85 };
    let c = if edge {
        scale(CARDBOARD, 0.6)
    } else if (b.height * 0.45..b.height * 0.55).contains(&z) {
        TAPE
    } else {
        CARDBOARD
    };
    scale(c, side)
}

/// Marks fixture cells (see the module docs).
fn classify_fixtures(grid: &OccupancyGrid, min_thickness: f64, max_area: f64) -> Vec<u8> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let cells = grid.cells();
    let n = grid.len();
    // chessboard distance (in cells) from each non-free cell to the nearest free cell
    let mut dist = vec![u32::MAX; n];
    let mut queue = std::collections::VecDeque::new();
    for (i, c) in cells.iter().enumerate() {
        if *c == CellState::Free {
            dist[i] = 0;
            queue.push_back(i);
        }
    }
    while let Some(i) = queue.pop_front() {
        let (ix, iy) = ((i as i64) % w, (i as i64) / w);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (nx, ny) = (ix + dx, iy + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                if dist[j] == u32::MAX {
                    dist[j] = dist[i] + 1;
                    queue.push_back(j);
                }
            }
        }
    }
    // components
    let mut label = vec![u32::MAX; n];
    let mut sizes: Vec<usize> = Vec::new();
    let mut edge: Vec<bool> = Vec::new();
    let mut depth: Vec<u32> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..n {
        if cells[start] == CellState::Free || label[start] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        sizes.push(0);
        edge.push(false);
        depth.push(0);
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let k = id as usize;
            sizes[k] += 1;
            depth[k] = depth[k].max(dist[i]);
            let (ix, iy) = ((i as i64) % w, (i as i64) / w);
            if ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1 {
                edge[k] = true;
            }
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (ix + dx, iy + dy);
                    if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let j = (ny * w + nx) as usize;
                    if cells[j] != CellState::Free && label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
    }
    let largest = sizes
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i as u32);
    let res = grid.resolution();
    let is_fixture: Vec<bool> = (0..sizes.len())
        .map(|k| {
            Some(k as u32) != largest
                && !edge[k]
                // a component of thickness t has cells about t/2 from free space
                && (depth[k] as f64) * res >= 0.5 * min_thickness
                && sizes[k] as f64 * res * res <= max_area
        })
        .collect();
    label
        .iter()
        .map(|&l| u8::from(l != u32::MAX && is_fixture[l as usize]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geom::Pose2;

    #[test]
    fn fixtures_are_thick_small_islands() {
        let mut g = OccupancyGrid::new(100, 100, 0.05, Pose2::default(), CellState::Free).unwrap();
        let mut fill = |x0: usize, y0: usize, x1: usize, y1: usize| {
            for iy in y0..y1 {
                for ix in x0..x1 {
                    g.set(ix, iy, CellState::Occupied);
                }
            }
        };
        fill(0, 0, 100, 2); // wall along the edge: structure
        fill(10, 10, 30, 26); // 1.0 x 0.8 m block: fixture
        fill(40, 10, 80, 13); // 2 m x 0.15 m free-standing wall piece: structure
        fill(10, 40, 90, 95); // 4 x 2.75 m = 11 m² island: structure
        let f = classify_fixtures(&g, 0.4, 6.0);
        assert_eq!(f[g.index(20, 18)], 1);
        assert_eq!(f[g.index(50, 11)], 0);
        assert_eq!(f[g.index(50, 1)], 0);
        assert_eq!(f[g.index(50, 50)], 0);
        assert_eq!(f[g.index(5, 5)], 0, "free");
    }
}
