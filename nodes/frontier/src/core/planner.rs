//! Path planning on the grid: the configuration space, the clearance cost, Dijkstra from
//! the robot, path extraction and line of sight.
//!
//! - **Distance to obstacles**: an exact Euclidean distance transform (Felzenszwalb &
//!   Huttenlocher 2012) of the occupied and undecided cells, between cell centres.
//! - **Traversable** cells: free cells whose clearance (distance to the nearest occupied
//!   or undecided cell centre less half a cell diagonal: a lower bound of the distance to
//!   that cell) is at least the inflation radius (robot radius + control safety distance +
//!   margin), and whose clearance from unknown space is at least the inflation radius too
//!   (the disc stays on observed cells; unknown pockets of fewer
//!   than [`SPECKLE_CELLS`] cells, gaps between far beams, do not count). Frontier goal
//!   points therefore sit an inflation radius back from the unknown.
//! - **Escape zone**: when the robot itself stands on a non-traversable cell (too close to
//!   a wall, or on unmapped floor), the non-occupied cells within the inflation radius +
//!   one goal radius of it that are free or unknown are traversable at a high cost, so it
//!   can always leave. When no frontier is reachable otherwise (the robot on an island of
//!   traversable cells, the passage it came by since mapped narrower than the inflation
//!   radius; or so far from traversable floor that the base zone does not reach it), the
//!   explorer plans once more with [`CostField::escaping`]: free cells where the robot's
//!   disc fits, within [`MAX_ESCAPE`], are traversable at the escape cost too.
//! - **Cost** of a step between 8-neighbours: its length times
//!   `1 + clearance_weight · ((band − e) / band)²` for an excess clearance `e` (beyond the
//!   inflation radius) below `clearance_band`: paths keep off walls where there is room.
//!   Diagonal steps need both orthogonal neighbours traversable (no corner cutting).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::grid::{Cell, Grid};
use super::params::{FrontierParams, RobotGeometry};

/// Squared-distance value standing for "no obstacle".
const FAR: f64 = 1e18;
/// Half the diagonal of a cell, in cells: the clearance of a cell centre from another
/// cell is at least their centres' distance less this (the nearest corner).
const HALF_DIAGONAL: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// Cost multiplier inside the escape zone.
const ESCAPE_FACTOR: f64 = 10.0;
/// Radius of the escape zone of [`CostField::escaping`], metres.
const MAX_ESCAPE: f64 = 3.0;

/// 1-D squared distance transform of `f` into `d` (Felzenszwalb & Huttenlocher).
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates from -inf: replace it.
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *out = dq * dq + f[p];
    }
}

/// Squared Euclidean distance (cells²) from every cell centre to the nearest cell for
/// which `obstacle` is true (`FAR` when there is none).
pub fn distance_transform(w: usize, h: usize, obstacle: impl Fn(usize) -> bool) -> Vec<f64> {
    let mut grid: Vec<f64> = (0..w * h)
        .map(|i| if obstacle(i) { 0.0 } else { FAR })
        .collect();
    let n = w.max(h);
    let (mut f, mut d) = (vec![0.0; n], vec![0.0; n]);
    let (mut v, mut z) = (vec![0usize; n], vec![0.0; n + 1]);
    for x in 0..w {
        for y in 0..h {
            f[y] = grid[y * w + x];
        }
        edt_1d(&f[..h], &mut d[..h], &mut v, &mut z);
        for y in 0..h {
            grid[y * w + x] = d[y];
        }
    }
    for y in 0..h {
        f[..w].copy_from_slice(&grid[y * w..(y + 1) * w]);
        edt_1d(&f[..w], &mut d[..w], &mut v, &mut z);
        grid[y * w..(y + 1) * w].copy_from_slice(&d[..w]);
    }
    grid
}

/// Unknown pockets smaller than this many cells are not unexplored space to keep clear of.
pub const SPECKLE_CELLS: usize = 16;

/// Per cell: unknown, in a 4-connected unknown region of at least [`SPECKLE_CELLS`] cells.
fn unknown_pockets(grid: &Grid) -> Vec<bool> {
    let n = grid.len();
    let mut out = vec![false; n];
    let mut done = vec![false; n];
    let mut stack = Vec::new();
    let mut region = Vec::new();
    for s in 0..n {
        if done[s] || grid.cell_at(s) != Cell::Unknown {
            continue;
        }
        done[s] = true;
        stack.push(s);
        region.clear();
        while let Some(i) = stack.pop() {
            region.push(i);
            let (ix, iy) = grid.coords(i);
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (nx, ny) = (ix + dx, iy + dy);
                if grid.in_bounds(nx, ny) {
                    let j = grid.index(nx, ny);
                    if !done[j] && grid.cell_at(j) == Cell::Unknown {
                        done[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if region.len() >= SPECKLE_CELLS {
            for &i in &region {
                out[i] = true;
            }
        }
    }
    out
}

/// How a cell may be used by a path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Passage {
    /// Not traversable.
    Blocked,
    /// Traversable.
    Open,
    /// Traversable only to leave the escape zone around the robot.
    Escape,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    cost: f64,
    index: usize,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .cost
            .total_cmp(&self.cost)
            .then_with(|| other.index.cmp(&self.index))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The plan of one step: the cost field from the robot over the grid of that step.
#[derive(Debug, Clone)]
pub struct CostField {
    w: i64,
    h: i64,
    res: f64,
    passage: Vec<Passage>,
    /// Clearance of each cell, metres (a lower bound of the distance to the nearest
    /// occupied or undecided cell).
    clearance: Vec<f64>,
    /// Path cost from the robot, metres (weighted); infinite where not reached.
    cost: Vec<f64>,
    /// Predecessor on the cheapest path (`usize::MAX` for the start or unreached).
    prev: Vec<usize>,
    start: usize,
}

impl CostField {
    /// Plans from the robot at odometry-frame `(x, y)` over `grid`.
    pub fn new(
        grid: &Grid,
        params: &FrontierParams,
        robot: &RobotGeometry,
        x: f64,
        y: f64,
    ) -> Option<Self> {
        Self::build(grid, params, robot, (x, y), false)
    }

    /// [`CostField::new`] with an escape zone of [`MAX_ESCAPE`] over the free cells around
    /// the robot whether or not it stands on a traversable cell: for a robot on an island
    /// of traversable cells (a passage it came through has since been mapped narrower
    /// than the inflation radius), so that it can leave the way it came.
    pub fn escaping(
        grid: &Grid,
        params: &FrontierParams,
        robot: &RobotGeometry,
        x: f64,
        y: f64,
    ) -> Option<Self> {
        Self::build(grid, params, robot, (x, y), true)
    }

    fn build(
        grid: &Grid,
        params: &FrontierParams,
        robot: &RobotGeometry,
        (x, y): (f64, f64),
        island: bool,
    ) -> Option<Self> {
        let (w, h) = (grid.width(), grid.height());
        if w == 0 || h == 0 {
            return None;
        }
        let (sx, sy) = grid.cell_of(x, y);
        if !grid.in_bounds(sx, sy) {
            return None;
        }
        let res = grid.resolution();
        let sq = distance_transform(w, h, |i| {
            matches!(grid.cell_at(i), Cell::Occupied | Cell::Undecided)
        });
        let clearance: Vec<f64> = sq
            .iter()
            .map(|&d2| {
                if d2 >= FAR {
                    f64::INFINITY
                } else {
                    d2.sqrt() * res - HALF_DIAGONAL * res
                }
            })
            .collect();
        // Clearance from unexplored space: the robot's disc stays on observed cells, so a
        // path cannot graze a wall corner nobody has seen. Pockets of fewer than
        // `SPECKLE_CELLS` unknown cells (between the beams of a far scan) do not count.
        let pockets = unknown_pockets(grid);
        let usq = distance_transform(w, h, |i| pockets[i]);
        let inflation = robot.inflation_radius(params);
        let escape = inflation + params.goal_radius;
        let (cx, cy) = grid.center(sx, sy);
        let mut passage = vec![Passage::Blocked; w * h];
        for (i, p) in passage.iter_mut().enumerate() {
            let c = grid.cell_at(i);
            let unknown_clearance = if usq[i] >= FAR {
                f64::INFINITY
            } else {
                usq[i].sqrt() * res - HALF_DIAGONAL * res
            };
            if c == Cell::Free && clearance[i] >= inflation && unknown_clearance >= inflation {
                *p = Passage::Open;
            }
        }
        let start = grid.index(sx, sy);
        let stuck = passage[start] != Passage::Open;
        let mut field = Self {
            w: w as i64,
            h: h as i64,
            res,
            passage,
            clearance,
            cost: vec![f64::INFINITY; w * h],
            prev: vec![usize::MAX; w * h],
            start,
        };
        if stuck {
            field.passage[start] = Passage::Escape;
            field.mark_escape(grid, (sx, sy), (cx, cy), escape, None);
        }
        if island {
            // Beyond the base zone only free cells where the robot's disc fits.
            field.mark_escape(grid, (sx, sy), (cx, cy), MAX_ESCAPE, Some(robot.radius));
        }
        field.dijkstra(inflation, params);
        Some(field)
    }

    /// Makes the blocked cells within `radius` of the robot's cell centre `(cx, cy)`
    /// passable at the escape cost: with `fits = None` the free and unknown ones, with
    /// `Some(r)` the free ones whose clearance is at least `r`.
    fn mark_escape(
        &mut self,
        grid: &Grid,
        (sx, sy): (i64, i64),
        (cx, cy): (f64, f64),
        radius: f64,
        fits: Option<f64>,
    ) {
        let n = (radius / self.res).ceil() as i64;
        for dy in -n..=n {
            for dx in -n..=n {
                let (ix, iy) = (sx + dx, sy + dy);
                if !grid.in_bounds(ix, iy) {
                    continue;
                }
                let (px, py) = grid.center(ix, iy);
                let i = grid.index(ix, iy);
                let cell = grid.cell_at(i);
                let usable = match fits {
                    None => matches!(cell, Cell::Free | Cell::Unknown),
                    Some(r) => cell == Cell::Free && self.clearance[i] >= r,
                };
                if (px - cx).hypot(py - cy) <= radius
                    && self.passage[i] == Passage::Blocked
                    && usable
                {
                    self.passage[i] = Passage::Escape;
                }
            }
        }
    }

    /// Whether the cost field reaches a traversable (not escape) cell.
    pub fn reaches_open(&self) -> bool {
        self.passage
            .iter()
            .zip(&self.cost)
            .any(|(p, c)| *p == Passage::Open && c.is_finite())
    }

    fn factor(&self, i: usize, inflation: f64, params: &FrontierParams) -> f64 {
        match self.passage[i] {
            Passage::Blocked => f64::INFINITY,
            Passage::Escape => ESCAPE_FACTOR * (1.0 + params.clearance_weight),
            Passage::Open => {
                let excess = self.clearance[i] - inflation;
                let band = params.clearance_band;
                if excess >= band {
                    1.0
                } else {
                    let t = (band - excess.max(0.0)) / band;
                    1.0 + params.clearance_weight * t * t
                }
            }
        }
    }

    fn dijkstra(&mut self, inflation: f64, params: &FrontierParams) {
        let factors: Vec<f64> = (0..self.passage.len())
            .map(|i| self.factor(i, inflation, params))
            .collect();
        let mut heap = BinaryHeap::new();
        self.cost[self.start] = 0.0;
        heap.push(Entry {
            cost: 0.0,
            index: self.start,
        });
        const DIAG: f64 = std::f64::consts::SQRT_2;
        while let Some(Entry { cost, index }) = heap.pop() {
            if cost > self.cost[index] {
                continue;
            }
            let (ix, iy) = (index as i64 % self.w, index as i64 / self.w);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (ix + dx, iy + dy);
                if nx < 0 || ny < 0 || nx >= self.w || ny >= self.h {
                    continue;
                }
                let j = (ny * self.w + nx) as usize;
                if !factors[j].is_finite() {
                    continue;
                }
                let len = if dx != 0 && dy != 0 {
                    let a = (iy * self.w + nx) as usize;
                    let b = (ny * self.w + ix) as usize;
                    if !factors[a].is_finite() || !factors[b].is_finite() {
                        continue;
                    }
                    DIAG
                } else {
                    1.0
                };
                let c = cost + len * self.res * 0.5 * (factors[index] + factors[j]);
                if c < self.cost[j] {
                    self.cost[j] = c;
                    self.prev[j] = index;
                    heap.push(Entry { cost: c, index: j });
                }
            }
        }
    }

    /// Index of the robot's cell.
    pub fn start(&self) -> usize {
        self.start
    }

    /// Path cost from the robot to cell `i` (infinite when unreachable).
    pub fn cost(&self, i: usize) -> f64 {
        self.cost[i]
    }

    /// How cell `i` may be used.
    pub fn passage(&self, i: usize) -> Passage {
        self.passage[i]
    }

    /// Clearance of cell `i`, metres.
    pub fn clearance(&self, i: usize) -> f64 {
        self.clearance[i]
    }

    /// Whether a path may use cell `(ix, iy)`.
    pub fn passable(&self, ix: i64, iy: i64) -> bool {
        ix >= 0
            && iy >= 0
            && ix < self.w
            && iy < self.h
            && self.passage[(iy * self.w + ix) as usize] != Passage::Blocked
    }

    /// The cells from the robot to `goal` (both included), or `None` when unreachable.
    pub fn path(&self, goal: usize) -> Option<Vec<usize>> {
        if !self.cost[goal].is_finite() {
            return None;
        }
        let mut out = vec![goal];
        let mut i = goal;
        while i != self.start {
            i = self.prev[i];
            if i == usize::MAX {
                return None;
            }
            out.push(i);
        }
        out.reverse();
        Some(out)
    }

    /// Whether the straight segment between the centres of cells `a` and `b` crosses only
    /// cells accepted by `ok` (supercover traversal: every cell the segment touches).
    pub fn segment_clear(&self, a: usize, b: usize, ok: impl Fn(i64, i64) -> bool) -> bool {
        let (ax, ay) = (a as i64 % self.w, a as i64 / self.w);
        let (bx, by) = (b as i64 % self.w, b as i64 / self.w);
        segment_cells(ax, ay, bx, by, ok)
    }

    /// Whether the segment between cells `a` and `b` stays on passable cells.
    pub fn line_of_sight(&self, a: usize, b: usize) -> bool {
        self.segment_clear(a, b, |x, y| self.passable(x, y))
    }
}

/// Visits every cell the segment between the centres of `(ax, ay)` and `(bx, by)` touches
/// (including both ends, and both cells at an exact corner crossing); stops and returns
/// false as soon as `ok` refuses one.
pub fn segment_cells(
    ax: i64,
    ay: i64,
    bx: i64,
    by: i64,
    mut ok: impl FnMut(i64, i64) -> bool,
) -> bool {
    let (dx, dy) = (bx - ax, by - ay);
    let (nx, ny) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    let (mut x, mut y) = (ax, ay);
    if !ok(x, y) {
        return false;
    }
    let (mut ix, mut iy) = (0i64, 0i64);
    while ix < nx || iy < ny {
        // Compare (0.5 + ix) / nx with (0.5 + iy) / ny without division.
        let lhs = (1 + 2 * ix) * ny;
        let rhs = (1 + 2 * iy) * nx;
        match lhs.cmp(&rhs) {
            Ordering::Less => {
                x += sx;
                ix += 1;
            }
            Ordering::Greater => {
                y += sy;
                iy += 1;
            }
            Ordering::Equal => {
                // Through a corner: both side cells are touched.
                if !ok(x + sx, y) || !ok(x, y + sy) {
                    return false;
                }
                x += sx;
                y += sy;
                ix += 1;
                iy += 1;
            }
        }
        if !ok(x, y) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(w: usize, h: usize, obs: &[bool]) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                obs.iter()
                    .enumerate()
                    .filter(|(_, o)| **o)
                    .map(|(j, _)| {
                        let (a, b) = ((j % w) as f64, (j / w) as f64);
                        (x - a).powi(2) + (y - b).powi(2)
                    })
                    .fold(FAR, f64::min)
            })
            .collect()
    }

    proptest! {
        #[test]
        fn distance_transform_is_exact(w in 1usize..12, h in 1usize..12, seed in any::<u64>()) {
            let obs: Vec<bool> = (0..w * h).map(|i| (seed >> (i % 64)) & 1 == 1 && (i * 7 + seed as usize).is_multiple_of(3)).collect();
            let fast = distance_transform(w, h, |i| obs[i]);
            let slow = brute(w, h, &obs);
            for (a, b) in fast.iter().zip(&slow) {
                prop_assert!((a - b).abs() < 1e-9 || (*a >= FAR && *b >= FAR), "{a} vs {b}");
            }
        }

        #[test]
        fn segments_touch_both_ends_and_are_connected(ax in -20i64..20, ay in -20i64..20, bx in -20i64..20, by in -20i64..20) {
            let mut cells = Vec::new();
            segment_cells(ax, ay, bx, by, |x, y| { cells.push((x, y)); true });
            prop_assert_eq!(cells[0], (ax, ay));
            prop_assert_eq!(*cells.last().unwrap(), (bx, by));
            let n = (bx - ax).abs().max((by - ay).abs()) as usize;
            prop_assert!(cells.len() > n);
        }
    }

    /// A robot at the far end of a narrow wedge of observed floor (a lidar fan into the
    /// unknown), more than the base escape radius from any cell with full clearance,
    /// reaches nothing traversable on the plain field, and plans back along the wedge's
    /// free cells on the escaping one.
    #[test]
    fn a_robot_far_from_traversable_floor_escapes_along_free_cells() {
        use crate::core::grid::{Pose, ScanView};
        let p = FrontierParams::default();
        let robot = RobotGeometry {
            radius: 0.15,
            safety_distance: 0.0,
            lidar_x: 0.0,
            lidar_yaw: 0.0,
            n_headings: 12,
        };
        let mut g = Grid::new(&p);
        let n = 720;
        let inc = std::f64::consts::TAU / n as f64;
        // A free disc of 1.5 m around the origin, then a 4° wedge out to 3.3 m along +x.
        for (range_max, half_width) in [(1.5, std::f64::consts::PI), (3.3, 2f64.to_radians())] {
            let ranges: Vec<f32> = (0..n)
                .map(|i| {
                    let a = i as f64 * inc;
                    let a = if a > std::f64::consts::PI {
                        a - std::f64::consts::TAU
                    } else {
                        a
                    };
                    if a.abs() <= half_width {
                        f32::INFINITY
                    } else {
                        f32::NAN
                    }
                })
                .collect();
            let scan = ScanView {
                ranges: &ranges,
                angle_min: 0.0,
                angle_increment: inc,
                range_min: 0.1,
                range_max,
            };
            g.integrate(&scan, Pose::default(), &robot).unwrap();
        }
        let (rx, ry) = (3.0, 0.0);
        assert_eq!(g.cell_at_point(rx, ry), Cell::Free);
        let plain = CostField::new(&g, &p, &robot, rx, ry).unwrap();
        assert!(
            !plain.reaches_open(),
            "the base escape zone reaches traversable floor: the test's premise fails"
        );
        let field = CostField::escaping(&g, &p, &robot, rx, ry).unwrap();
        assert!(field.reaches_open());
        let (ox, oy) = g.cell_of(0.0, 0.0);
        let origin = g.index(ox, oy);
        assert_eq!(field.passage(origin), Passage::Open);
        assert!(field.cost(origin).is_finite());
        let path = field.path(origin).expect("a path back to the disc");
        assert_eq!(path[0], field.start());
    }

    #[test]
    fn a_blocked_cell_stops_the_segment() {
        let ok = segment_cells(0, 0, 10, 3, |x, y| (x, y) != (5, 2));
        assert!(!ok);
        let ok = segment_cells(0, 0, 10, 0, |x, y| (x, y) != (5, 2));
        assert!(ok);
        // An exact diagonal touches both cells beside each corner.
        let mut cells = Vec::new();
        segment_cells(0, 0, 2, 2, |x, y| {
            cells.push((x, y));
            true
        });
        assert!(
            cells.contains(&(1, 0)) && cells.contains(&(0, 1)),
            "{cells:?}"
        );
    }
}
