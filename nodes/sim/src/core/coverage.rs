//! Configuration space, reachability and lidar coverage.
//!
//! - **C-space cell**: a free cell whose centre is a valid position for the robot's disc
//!   on the static map (the disc overlaps no non-free cell).
//! - **Reachable floor**: the c-space cells 4-connected to the start, dilated by the
//!   footprint (the free cells the robot's body can cover), i.e. the floor the robot can
//!   physically get to. Its area is the denominator of coverage.
//! - **Seen**: reachable-floor cells crossed by a lidar beam (before its hit, within
//!   `range_max`) in any scan so far. Seen ⊆ reachable, so coverage ≤ 100 %.

use crate::core::map::{CellState, OccupancyGrid};
use std::collections::VecDeque;

/// Offsets (dx, dy) of the cells a disc of `radius_cells` centred on a cell centre overlaps.
pub fn footprint_offsets(radius_cells: f64) -> Vec<(i64, i64)> {
    let n = radius_cells.ceil() as i64 + 1;
    let r2 = radius_cells * radius_cells;
    let mut out = Vec::new();
    for dy in -n..=n {
        for dx in -n..=n {
            let ex = (dx.abs() as f64 - 0.5).max(0.0);
            let ey = (dy.abs() as f64 - 0.5).max(0.0);
            if ex * ex + ey * ey < r2 {
                out.push((dx, dy));
            }
        }
    }
    out
}

/// The c-space of the static map for a disc of `radius` metres (see the module docs).
///
/// Dilates only the boundary of the non-free space (non-free cells with a free
/// 4-neighbour): a digital disc's cells are 4-connected through its centre, so a disc
/// centred on a free cell that overlaps any non-free cell overlaps a boundary one.
pub fn cspace(grid: &OccupancyGrid, radius: f64) -> Vec<bool> {
    let offs = footprint_offsets(radius / grid.resolution());
    let reach = offs
        .iter()
        .map(|&(dx, dy)| dx.abs().max(dy.abs()))
        .max()
        .unwrap_or(0);
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let cells = grid.cells();
    let free = |ix: i64, iy: i64| {
        grid.in_bounds(ix, iy) && cells[(iy * w + ix) as usize] == CellState::Free
    };
    let mut out: Vec<bool> = cells.iter().map(|&c| c == CellState::Free).collect();
    for iy in 0..h {
        for ix in 0..w {
            if free(ix, iy) {
                // Near the edge the outside (unknown) blocks too.
                if ix < reach || iy < reach || ix >= w - reach || iy >= h - reach {
                    let i = (iy * w + ix) as usize;
                    if offs
                        .iter()
                        .any(|&(dx, dy)| !grid.in_bounds(ix + dx, iy + dy))
                    {
                        out[i] = false;
                    }
                }
                continue;
            }
            let boundary =
                free(ix + 1, iy) || free(ix - 1, iy) || free(ix, iy + 1) || free(ix, iy - 1);
            if !boundary {
                continue;
            }
            for &(dx, dy) in &offs {
                let (nx, ny) = (ix + dx, iy + dy);
                if grid.in_bounds(nx, ny) {
                    out[(ny * w + nx) as usize] = false;
                }
            }
        }
    }
    out
}

/// C-space cells 4-connected to the c-space cells within one cell of `(x, y)`.
pub fn reachable_cspace(grid: &OccupancyGrid, cspace: &[bool], x: f64, y: f64) -> Vec<bool> {
    let mut seen = vec![false; grid.len()];
    let (gx, gy) = grid.world_to_grid(x, y);
    if !(gx.is_finite() && gy.is_finite()) {
        return seen;
    }
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let (cx, cy) = (gx.floor() as i64, gy.floor() as i64);
    let mut queue = VecDeque::new();
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (ix, iy) = (cx + dx, cy + dy);
            if grid.in_bounds(ix, iy) {
                let i = (iy * w + ix) as usize;
                if cspace[i] && !seen[i] {
                    seen[i] = true;
                    queue.push_back((ix, iy));
                }
            }
        }
    }
    while let Some((ix, iy)) = queue.pop_front() {
        for (nx, ny) in [(ix + 1, iy), (ix - 1, iy), (ix, iy + 1), (ix, iy - 1)] {
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let i = (ny * w + nx) as usize;
            if cspace[i] && !seen[i] {
                seen[i] = true;
                queue.push_back((nx, ny));
            }
        }
    }
    seen
}

/// The free cells covered by the footprint at any of the `positions` cells.
pub fn dilate_to_floor(grid: &OccupancyGrid, positions: &[bool], radius: f64) -> Vec<bool> {
    let offs = footprint_offsets(radius / grid.resolution());
    let w = grid.width() as i64;
    let cells = grid.cells();
    let mut out = vec![false; grid.len()];
    for (i, _) in positions.iter().enumerate().filter(|(_, p)| **p) {
        let (ix, iy) = ((i as i64) % w, (i as i64) / w);
        for &(dx, dy) in &offs {
            let (nx, ny) = (ix + dx, iy + dy);
            if grid.in_bounds(nx, ny) {
                let j = (ny * w + nx) as usize;
                if cells[j] == CellState::Free {
                    out[j] = true;
                }
            }
        }
    }
    out
}

/// Coverage figures, m².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageStats {
    /// Reachable floor seen by the lidar so far.
    pub seen_m2: f64,
    /// All reachable floor.
    pub reachable_m2: f64,
}

impl CoverageStats {
    /// seen / reachable in [0, 1] (0 when nothing is reachable).
    pub fn fraction(&self) -> f64 {
        if self.reachable_m2 > 0.0 {
            self.seen_m2 / self.reachable_m2
        } else {
            0.0
        }
    }
}

/// Tracks the reachable floor seen by the lidar.
#[derive(Debug, Clone)]
pub struct Coverage {
    reachable: Vec<bool>,
    seen: Vec<bool>,
    seen_count: usize,
    reachable_count: usize,
    cell_area: f64,
    /// Cells newly seen since the last [`Coverage::take_new`], when tracking (a resume
    /// point journals them); `None`: not tracked.
    new_cells: Option<Vec<u32>>,
}

impl Coverage {
    /// Reachable floor from the start position (x, y) for a robot of `radius` metres.
    pub fn new(grid: &OccupancyGrid, x: f64, y: f64, radius: f64) -> Self {
        let cs = cspace(grid, radius);
        let reach = reachable_cspace(grid, &cs, x, y);
        let reachable = dilate_to_floor(grid, &reach, radius);
        let reachable_count = reachable.iter().filter(|&&b| b).count();
        Coverage {
            seen: vec![false; reachable.len()],
            reachable,
            seen_count: 0,
            reachable_count,
            cell_area: grid.cell_area(),
            new_cells: None,
        }
    }

    /// Starts (or stops) keeping the cells newly seen, for [`Coverage::take_new`].
    pub fn track_new(&mut self, on: bool) {
        self.new_cells = on.then(Vec::new);
    }

    /// The cells newly seen since the last call (grid indices, in the order seen); empty
    /// when not tracking.
    pub fn take_new(&mut self) -> Vec<u32> {
        self.new_cells
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// The seen cells (grid indices, ascending).
    pub fn seen_cells(&self) -> Vec<u32> {
        self.seen
            .iter()
            .enumerate()
            .filter(|(_, s)| **s)
            .map(|(i, _)| i as u32)
            .collect()
    }

    /// Marks `cells` (grid indices) seen, as [`Coverage::mark`] would have (a resume
    /// point's). A cell outside the grid or not reachable floor is refused: the cells are
    /// of another map or start, and nothing is marked.
    pub fn restore_seen(&mut self, cells: &[u32]) -> Result<(), u32> {
        if let Some(&bad) = cells
            .iter()
            .find(|&&c| !self.reachable.get(c as usize).copied().unwrap_or(false))
        {
            return Err(bad);
        }
        for &c in cells {
            let i = c as usize;
            if !self.seen[i] {
                self.seen[i] = true;
                self.seen_count += 1;
            }
        }
        Ok(())
    }

    /// Marks a cell as seen (no effect unless it is reachable floor).
    #[inline]
    pub fn mark(&mut self, index: usize) {
        if self.reachable[index] && !self.seen[index] {
            self.seen[index] = true;
            self.seen_count += 1;
            if let Some(n) = &mut self.new_cells {
                n.push(index as u32);
            }
        }
    }

    pub fn stats(&self) -> CoverageStats {
        CoverageStats {
            seen_m2: self.seen_count as f64 * self.cell_area,
            reachable_m2: self.reachable_count as f64 * self.cell_area,
        }
    }

    /// Per-cell reachable-floor mask (grid layout).
    pub fn reachable_mask(&self) -> &[bool] {
        &self.reachable
    }
    /// Per-cell seen mask (grid layout).
    pub fn seen_mask(&self) -> &[bool] {
        &self.seen
    }
    /// Forgets what was seen.
    pub fn reset(&mut self) {
        self.seen.iter_mut().for_each(|s| *s = false);
        self.seen_count = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geom::Pose2;
    use crate::core::robot::grid_circle_collides;
    use rand::{Rng, SeedableRng};

    #[test]
    fn cspace_matches_the_exact_footprint_test() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut g =
            OccupancyGrid::new(60, 45, 0.05, Pose2::new(0.3, -0.2, 0.0), CellState::Free).unwrap();
        for _ in 0..40 {
            let (x, y) = (rng.random_range(0..60), rng.random_range(0..45));
            let s = if rng.random_bool(0.5) {
                CellState::Occupied
            } else {
                CellState::Unknown
            };
            g.set(x, y, s);
        }
        for r in [0.05, 0.12, 0.2, 0.33] {
            let cs = cspace(&g, r);
            for iy in 0..g.height() {
                for ix in 0..g.width() {
                    let (x, y) = g.cell_center(ix, iy);
                    let exact = g.cells()[g.index(ix, iy)] == CellState::Free
                        && !grid_circle_collides(&g, x, y, r);
                    assert_eq!(cs[g.index(ix, iy)], exact, "r {r} cell ({ix}, {iy})");
                }
            }
        }
    }
}
