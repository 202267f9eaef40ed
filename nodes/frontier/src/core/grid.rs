//! The log-odds occupancy grid, built from laser scans at odometry poses.
//!
//! Cells are `resolution` metres square; cell `(ix, iy)` covers
//! `[ox + ix·res, ox + (ix+1)·res) × [oy + iy·res, oy + (iy+1)·res)` in the odometry frame.
//! The grid starts empty and grows (in blocks of [`BLOCK`] cells, on a lattice fixed at
//! the odometry origin, so a cell never moves) to hold every scan's reach, up to
//! `max_extent` metres along either axis.
//!
//! Each beam is traced with an exact grid traversal (Amanatides & Woo 1987) from the
//! sensor: cells it crosses get `log_odds_miss`, the cell of a return gets
//! `log_odds_hit`. Range semantics follow the `Scan` message (REP 117): a return
//! (`range_min <= r <= range_max`) clears up to `r` and marks an obstacle at `r`; `+inf`
//! (no return) clears up to `range_max` and marks nothing; NaN, `-inf`, finite values above
//! `range_max` and values below `range_min` are skipped. Beam `i` points at
//! `yaw + mount_yaw + angle_min + i·angle_increment`, from the sensor at `mount_x` ahead of
//! the base centre.

use std::f64::consts::TAU;

use super::params::{FrontierParams, RobotGeometry};

/// Growth step of the grid, cells.
pub const BLOCK: i64 = 64;

/// What a cell is believed to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cell {
    /// Never observed (no beam crossed or ended in it).
    Unknown,
    /// Observed free (log-odds at or below `free_threshold`).
    Free,
    /// Observed occupied (log-odds at or above `occupied_threshold`).
    Occupied,
    /// Observed, with evidence both ways that decides neither (typically the row of cells
    /// in front of a wall, where noisy returns end on either side of the face). Not
    /// unexplored space (no frontier borders it) and not floor (paths avoid it, like an
    /// obstacle).
    Undecided,
}

/// A scan or pose the grid cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScanError {
    /// A scan or pose field is not finite or out of range.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        /// The field, e.g. `Scan.angle_increment` or `pose.x`.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// Holding the scan would make the grid larger than `frontier.max_extent`.
    #[error(
        "a scan at ({x:.1}, {y:.1}) would grow the grid to {extent:.0} m, more than frontier.max_extent = {max:.0} m"
    )]
    TooLarge {
        /// Sensor position, metres.
        x: f64,
        /// Sensor position, metres.
        y: f64,
        /// The extent the grid would need, metres.
        extent: f64,
        /// The limit.
        max: f64,
    },
}

/// One laser scan in the sensor frame (the fields of a `LaserScan` that matter).
#[derive(Debug, Clone, Copy)]
pub struct ScanView<'a> {
    /// Ranges, metres (see the module docs for their semantics).
    pub ranges: &'a [f32],
    /// Angle of beam 0, radians.
    pub angle_min: f64,
    /// Angle between beams, radians.
    pub angle_increment: f64,
    /// Shortest valid range, metres.
    pub range_min: f64,
    /// Longest valid range, metres.
    pub range_max: f64,
}

/// A planar pose in the odometry frame, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Checks that every coordinate is finite.
    pub fn validate(&self) -> Result<(), ScanError> {
        for (field, v) in [
            ("pose.x", self.x),
            ("pose.y", self.y),
            ("pose.yaw", self.yaw),
        ] {
            if !v.is_finite() {
                return Err(ScanError::Invalid {
                    field,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }
}

/// The log-odds occupancy grid.
#[derive(Debug, Clone)]
pub struct Grid {
    res: f64,
    /// Cell index of the grid's lower-left cell on the global lattice.
    x0: i64,
    y0: i64,
    w: i64,
    h: i64,
    logodds: Vec<f32>,
    /// Whether a beam ever crossed or ended in the cell.
    seen: Vec<bool>,
    hit: f32,
    miss: f32,
    lo: f32,
    hi: f32,
    occ: f32,
    free: f32,
    max_cells: i64,
    /// Cells that went from unknown to known, ever (a cheap change counter).
    revealed: u64,
}

impl Grid {
    /// An empty grid (no cells) with the parameters' resolution and log-odds model.
    pub fn new(params: &FrontierParams) -> Self {
        Self {
            res: params.resolution,
            x0: 0,
            y0: 0,
            w: 0,
            h: 0,
            logodds: Vec::new(),
            seen: Vec::new(),
            hit: params.log_odds_hit as f32,
            miss: params.log_odds_miss as f32,
            lo: params.log_odds_min as f32,
            hi: params.log_odds_max as f32,
            occ: params.occupied_threshold as f32,
            free: params.free_threshold as f32,
            max_cells: (params.max_extent / params.resolution).ceil() as i64,
            revealed: 0,
        }
    }

    pub fn resolution(&self) -> f64 {
        self.res
    }
    pub fn width(&self) -> usize {
        self.w as usize
    }
    pub fn height(&self) -> usize {
        self.h as usize
    }
    pub fn len(&self) -> usize {
        self.logodds.len()
    }
    pub fn is_empty(&self) -> bool {
        self.logodds.is_empty()
    }
    /// Cells observed for the first time since the grid was made.
    pub fn revealed(&self) -> u64 {
        self.revealed
    }

    /// Odometry-frame position of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> (f64, f64) {
        (self.x0 as f64 * self.res, self.y0 as f64 * self.res)
    }

    /// Index of cell `(ix, iy)` (grid coordinates, in bounds).
    pub fn index(&self, ix: i64, iy: i64) -> usize {
        (iy * self.w + ix) as usize
    }

    /// Grid coordinates of an index.
    pub fn coords(&self, i: usize) -> (i64, i64) {
        (i as i64 % self.w, i as i64 / self.w)
    }

    pub fn in_bounds(&self, ix: i64, iy: i64) -> bool {
        ix >= 0 && iy >= 0 && ix < self.w && iy < self.h
    }

    /// The cell holding odometry-frame point `(x, y)` (may be out of bounds).
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        let (ox, oy) = self.origin();
        (
            ((x - ox) / self.res).floor() as i64,
            ((y - oy) / self.res).floor() as i64,
        )
    }

    /// Odometry-frame centre of cell `(ix, iy)`.
    pub fn center(&self, ix: i64, iy: i64) -> (f64, f64) {
        (
            (ix + self.x0) as f64 * self.res + 0.5 * self.res,
            (iy + self.y0) as f64 * self.res + 0.5 * self.res,
        )
    }

    /// The cell's log-odds (0 outside the grid).
    pub fn log_odds(&self, ix: i64, iy: i64) -> f32 {
        if self.in_bounds(ix, iy) {
            self.logodds[self.index(ix, iy)]
        } else {
            0.0
        }
    }

    fn classify(&self, l: f32, seen: bool) -> Cell {
        if !seen {
            Cell::Unknown
        } else if l >= self.occ {
            Cell::Occupied
        } else if l <= self.free {
            Cell::Free
        } else {
            Cell::Undecided
        }
    }

    /// What cell `(ix, iy)` is believed to be (unknown outside the grid).
    pub fn cell(&self, ix: i64, iy: i64) -> Cell {
        if self.in_bounds(ix, iy) {
            self.cell_at(self.index(ix, iy))
        } else {
            Cell::Unknown
        }
    }

    /// The cell at index `i`.
    pub fn cell_at(&self, i: usize) -> Cell {
        self.classify(self.logodds[i], self.seen[i])
    }

    /// What the cell holding `(x, y)` is believed to be.
    pub fn cell_at_point(&self, x: f64, y: f64) -> Cell {
        let (ix, iy) = self.cell_of(x, y);
        self.cell(ix, iy)
    }

    /// Number of cells in each class: `(free, occupied)`.
    pub fn counts(&self) -> (usize, usize) {
        let mut free = 0;
        let mut occ = 0;
        for i in 0..self.logodds.len() {
            match self.cell_at(i) {
                Cell::Free => free += 1,
                Cell::Occupied => occ += 1,
                Cell::Unknown | Cell::Undecided => {}
            }
        }
        (free, occ)
    }

    /// Observed cells within the square of half-side `half` metres
    /// around `(x, y)`.
    pub fn known_around(&self, x: f64, y: f64, half: f64) -> u32 {
        let (ax, ay) = self.cell_of(x - half, y - half);
        let (bx, by) = self.cell_of(x + half, y + half);
        let mut n = 0;
        for iy in ay.max(0)..=by.min(self.h - 1) {
            for ix in ax.max(0)..=bx.min(self.w - 1) {
                if self.seen[self.index(ix, iy)] {
                    n += 1;
                }
            }
        }
        n
    }

    /// Grows the grid so that the square of half-side `half` around `(x, y)` lies inside.
    fn ensure(&mut self, x: f64, y: f64, half: f64) -> Result<(), ScanError> {
        let lo_x = ((x - half) / self.res).floor() as i64 - 1;
        let lo_y = ((y - half) / self.res).floor() as i64 - 1;
        let hi_x = ((x + half) / self.res).ceil() as i64 + 1;
        let hi_y = ((y + half) / self.res).ceil() as i64 + 1;
        let inside = !self.logodds.is_empty()
            && lo_x >= self.x0
            && lo_y >= self.y0
            && hi_x < self.x0 + self.w
            && hi_y < self.y0 + self.h;
        if inside {
            return Ok(());
        }
        let down = |v: i64| v.div_euclid(BLOCK) * BLOCK;
        let up = |v: i64| (v.div_euclid(BLOCK) + 1) * BLOCK;
        let (mut nx0, mut ny0, mut nx1, mut ny1) = (down(lo_x), down(lo_y), up(hi_x), up(hi_y));
        if !self.logodds.is_empty() {
            nx0 = nx0.min(self.x0);
            ny0 = ny0.min(self.y0);
            nx1 = nx1.max(self.x0 + self.w);
            ny1 = ny1.max(self.y0 + self.h);
        }
        let (nw, nh) = (nx1 - nx0, ny1 - ny0);
        if nw > self.max_cells || nh > self.max_cells {
            return Err(ScanError::TooLarge {
                x,
                y,
                extent: nw.max(nh) as f64 * self.res,
                max: self.max_cells as f64 * self.res,
            });
        }
        let mut data = vec![0.0f32; (nw * nh) as usize];
        let mut seen = vec![false; (nw * nh) as usize];
        for iy in 0..self.h {
            let src = (iy * self.w) as usize;
            let dst = ((iy + self.y0 - ny0) * nw + (self.x0 - nx0)) as usize;
            let n = self.w as usize;
            data[dst..dst + n].copy_from_slice(&self.logodds[src..src + n]);
            seen[dst..dst + n].copy_from_slice(&self.seen[src..src + n]);
        }
        self.logodds = data;
        self.seen = seen;
        (self.x0, self.y0, self.w, self.h) = (nx0, ny0, nw, nh);
        Ok(())
    }

    fn add(&mut self, ix: i64, iy: i64, delta: f32) {
        let i = self.index(ix, iy);
        self.logodds[i] = (self.logodds[i] + delta).clamp(self.lo, self.hi);
        if !self.seen[i] {
            self.seen[i] = true;
            self.revealed += 1;
        }
    }

    /// Marks the cells under a disc of `radius` at `(x, y)` free (the robot stands there).
    pub fn clear_disc(&mut self, x: f64, y: f64, radius: f64) -> Result<(), ScanError> {
        Pose::new(x, y, 0.0).validate()?;
        self.ensure(x, y, radius + self.res)?;
        let (cx, cy) = self.cell_of(x, y);
        let n = (radius / self.res).ceil() as i64;
        for dy in -n..=n {
            for dx in -n..=n {
                let (ix, iy) = (cx + dx, cy + dy);
                let (px, py) = self.center(ix, iy);
                if (px - x).hypot(py - y) <= radius {
                    let i = self.index(ix, iy);
                    let l = self.logodds[i];
                    if l > self.miss || !self.seen[i] {
                        self.add(ix, iy, (self.miss - l).min(0.0));
                    }
                }
            }
        }
        Ok(())
    }

    /// Integrates one scan taken at robot pose `pose` with the lidar mounted as `robot`
    /// says. Returns the number of beams used. On error the grid is unchanged.
    pub fn integrate(
        &mut self,
        scan: &ScanView<'_>,
        pose: Pose,
        robot: &RobotGeometry,
    ) -> Result<usize, ScanError> {
        pose.validate()?;
        let invalid = |field, value, reason| {
            Err(ScanError::Invalid {
                field,
                value,
                reason,
            })
        };
        if !scan.angle_min.is_finite() {
            return invalid("Scan.angle_min", scan.angle_min, "must be finite");
        }
        if !(scan.angle_increment.is_finite() && scan.angle_increment > 0.0) {
            return invalid("Scan.angle_increment", scan.angle_increment, "must be > 0");
        }
        if !(scan.range_min.is_finite() && scan.range_min >= 0.0) {
            return invalid("Scan.range_min", scan.range_min, "must be >= 0");
        }
        if !(scan.range_max.is_finite() && scan.range_max > scan.range_min) {
            return invalid(
                "Scan.range_max",
                scan.range_max,
                "must be finite and > Scan.range_min",
            );
        }
        let (s, c) = pose.yaw.sin_cos();
        let sx = pose.x + robot.lidar_x * c;
        let sy = pose.y + robot.lidar_x * s;
        self.ensure(sx, sy, scan.range_max + 2.0 * self.res)?;
        let base = pose.yaw + robot.lidar_yaw + scan.angle_min;
        let mut used = 0;
        let (rmin, rmax) = (scan.range_min as f32, scan.range_max as f32);
        for (i, &r) in scan.ranges.iter().enumerate() {
            let (length, hit) = if r == f32::INFINITY {
                (scan.range_max, false)
            } else if r >= rmin && r <= rmax {
                (f64::from(r), true)
            } else {
                continue; // NaN, -inf, too short, or finite beyond range_max
            };
            let a = (base + i as f64 * scan.angle_increment).rem_euclid(TAU);
            self.trace(sx, sy, a, length, hit);
            used += 1;
        }
        Ok(used)
    }

    /// Traces one beam from `(sx, sy)` along `angle` for `length` metres.
    fn trace(&mut self, sx: f64, sy: f64, angle: f64, length: f64, hit: bool) {
        let (dy, dx) = angle.sin_cos();
        let (ox, oy) = self.origin();
        let gx = (sx - ox) / self.res;
        let gy = (sy - oy) / self.res;
        let t_end = length / self.res;
        let (mut ix, mut iy) = (gx.floor() as i64, gy.floor() as i64);
        let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
        let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
        let next = |g: f64, i: i64, d: f64, step: i64| -> (f64, f64) {
            if d.abs() < 1e-12 {
                (f64::INFINITY, f64::INFINITY)
            } else {
                let boundary = if step > 0 { (i + 1) as f64 } else { i as f64 };
                ((boundary - g) / d, 1.0 / d.abs())
            }
        };
        let (mut tx, dtx) = next(gx, ix, dx, step_x);
        let (mut ty, dty) = next(gy, iy, dy, step_y);
        loop {
            let t_next = tx.min(ty);
            let last = t_next >= t_end;
            if !self.in_bounds(ix, iy) {
                return; // cannot happen: the grid holds the whole reach
            }
            if last {
                if hit {
                    self.add(ix, iy, self.hit);
                } else {
                    self.add(ix, iy, self.miss);
                }
                return;
            }
            self.add(ix, iy, self.miss);
            if tx < ty {
                ix += step_x;
                tx += dtx;
            } else {
                iy += step_y;
                ty += dty;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> RobotGeometry {
        RobotGeometry {
            radius: 0.2,
            safety_distance: 0.05,
            lidar_x: 0.0,
            lidar_yaw: 0.0,
            n_headings: 12,
        }
    }

    fn scan(ranges: &[f32], range_max: f64) -> ScanView<'_> {
        ScanView {
            ranges,
            angle_min: 0.0,
            angle_increment: TAU / ranges.len() as f64,
            range_min: 0.1,
            range_max,
        }
    }

    #[test]
    fn a_return_clears_then_marks() {
        let p = FrontierParams::default();
        let mut g = Grid::new(&p);
        // One beam along +x hitting at 1.02 m.
        let r = [1.02f32, f32::NAN, f32::NAN, f32::NAN];
        assert_eq!(
            g.integrate(&scan(&r, 3.5), Pose::default(), &robot())
                .unwrap(),
            1
        );
        for k in 0..20 {
            let x = 0.025 + 0.05 * k as f64;
            assert_eq!(g.cell_at_point(x, 0.01), Cell::Free, "x = {x}");
        }
        assert_eq!(g.cell_at_point(1.02, 0.01), Cell::Occupied);
        assert_eq!(g.cell_at_point(1.1, 0.01), Cell::Unknown);
        assert_eq!(g.cell_at_point(0.0, 0.5), Cell::Unknown);
    }

    #[test]
    fn max_range_clears_without_marking_and_bad_beams_are_skipped() {
        let p = FrontierParams::default();
        let mut g = Grid::new(&p);
        // +x: no return; +y: finite beyond range_max (invalid); -x: too short; -y: NaN.
        let r = [f32::INFINITY, 9.0, 0.05, f32::NAN];
        assert_eq!(
            g.integrate(&scan(&r, 2.0), Pose::default(), &robot())
                .unwrap(),
            1
        );
        assert_eq!(g.cell_at_point(1.97, 0.01), Cell::Free);
        assert_eq!(g.counts().1, 0, "no obstacle from a max-range beam");
        assert_eq!(g.cell_at_point(2.1, 0.01), Cell::Unknown);
        assert_eq!(g.cell_at_point(0.01, 1.0), Cell::Unknown);
        assert_eq!(g.cell_at_point(-0.5, 0.01), Cell::Unknown);
    }

    #[test]
    fn pose_and_mount_turn_the_beams() {
        let p = FrontierParams::default();
        let mut g = Grid::new(&p);
        let mut rb = robot();
        rb.lidar_yaw = std::f64::consts::FRAC_PI_2;
        rb.lidar_x = 0.5;
        let r = [1.02f32, f32::NAN, f32::NAN, f32::NAN];
        // Robot at (3.02, -2) facing +x; sensor 0.5 m ahead, its beam 0 points at +y.
        g.integrate(&scan(&r, 3.5), Pose::new(3.02, -2.0, 0.0), &rb)
            .unwrap();
        assert_eq!(g.cell_at_point(3.52, -1.5), Cell::Free);
        assert_eq!(g.cell_at_point(3.52, -0.99), Cell::Occupied);
        // Facing +y instead: the beam points at -x from (3.02, -1.52).
        let mut g = Grid::new(&p);
        let r = [1.04f32, f32::NAN, f32::NAN, f32::NAN];
        g.integrate(
            &scan(&r, 3.5),
            Pose::new(3.02, -2.02, std::f64::consts::FRAC_PI_2),
            &rb,
        )
        .unwrap();
        assert_eq!(g.cell_at_point(2.5, -1.52), Cell::Free);
        assert_eq!(g.cell_at_point(1.97, -1.52), Cell::Occupied);
    }

    #[test]
    fn grows_in_every_direction_and_keeps_cells() {
        let p = FrontierParams::default();
        let mut g = Grid::new(&p);
        let r = [1.02f32; 8];
        g.integrate(&scan(&r, 1.5), Pose::default(), &robot())
            .unwrap();
        let before = g.len();
        g.integrate(&scan(&r, 1.5), Pose::new(-20.0, 15.0, 0.3), &robot())
            .unwrap();
        assert!(g.len() > before);
        assert_eq!(g.cell_at_point(1.02, 0.01), Cell::Occupied);
        assert_eq!(g.cell_at_point(-19.0, 16.5), Cell::Unknown);
        let (s, c) = 0.3f64.sin_cos();
        assert_eq!(g.cell_at_point(-20.0 + 0.5 * c, 15.0 + 0.5 * s), Cell::Free);
        assert_eq!(
            g.cell_at_point(-20.0 + 1.02 * c, 15.0 + 1.02 * s),
            Cell::Occupied
        );
    }

    #[test]
    fn invalid_input_is_refused_and_leaves_the_grid() {
        let p = FrontierParams {
            max_extent: 10.0,
            ..FrontierParams::default()
        };
        let mut g = Grid::new(&p);
        let r = [1.02f32; 8];
        let e = g
            .integrate(&scan(&r, 1.5), Pose::new(f64::NAN, 0.0, 0.0), &robot())
            .unwrap_err();
        assert!(e.to_string().contains("pose.x = NaN"), "{e}");
        let mut s = scan(&r, 1.5);
        s.angle_increment = 0.0;
        let e = g.integrate(&s, Pose::default(), &robot()).unwrap_err();
        assert!(e.to_string().contains("Scan.angle_increment"), "{e}");
        g.integrate(&scan(&r, 1.5), Pose::default(), &robot())
            .unwrap();
        let e = g
            .integrate(&scan(&r, 1.5), Pose::new(50.0, 0.0, 0.0), &robot())
            .unwrap_err();
        assert!(matches!(e, ScanError::TooLarge { .. }), "{e}");
        assert_eq!(g.cell_at_point(1.02, 0.01), Cell::Occupied);
    }

    #[test]
    fn clearing_the_footprint() {
        let p = FrontierParams::default();
        let mut g = Grid::new(&p);
        g.clear_disc(1.0, 1.0, 0.2).unwrap();
        assert_eq!(g.cell_at_point(1.0, 1.0), Cell::Free);
        assert_eq!(g.cell_at_point(1.15, 1.0), Cell::Free);
        assert_eq!(g.cell_at_point(1.3, 1.0), Cell::Unknown);
        assert!(g.revealed() > 40);
    }
}
