//! Frontiers (Yamauchi 1997): free cells next to unknown space, grouped by
//! 8-connectivity, each with its length and a goal point the robot can drive to.
//!
//! - A **frontier cell** is a free cell with an unknown (never observed) 4-neighbour
//!   (outside the grid counts as unknown). Undecided cells (observed, evidence both ways)
//!   are not unexplored space.
//! - A **frontier** is an 8-connected group of frontier cells; its length is its cell
//!   count times the resolution.
//! - Its **goal point**: for each of its cells, the nearest traversable reachable cell
//!   within `goal_radius` in line of sight of it over free or unknown cells (the cell
//!   itself when the robot fits there: the robot drives onto the frontier); of these, the
//!   cheapest on the cost field of the step. The
//!   centroid is not used: it may lie in a wall or in a room the frontier only borders.
//!   Goal cells are fully traversable (not in the robot's escape zone).

use std::collections::VecDeque;

use super::grid::{Cell, Grid};
use super::planner::{CostField, Passage, segment_cells};

/// One frontier of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Frontier {
    /// Its cells (grid indices).
    pub cells: Vec<usize>,
    /// Length, metres (cells × resolution).
    pub length: f64,
    /// Centroid of the cells, odometry frame (for reports only).
    pub centroid: (f64, f64),
    /// The goal cell and its path cost, when one is reachable.
    pub goal: Option<(usize, f64)>,
}

/// Whether the free cell `(ix, iy)` borders unknown space.
pub fn is_frontier_cell(grid: &Grid, ix: i64, iy: i64) -> bool {
    grid.cell(ix, iy) == Cell::Free
        && [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .any(|&(dx, dy)| grid.cell(ix + dx, iy + dy) == Cell::Unknown)
}

/// The frontiers of `grid` (no goal points yet), in order of their first cell's index.
pub fn find_frontiers(grid: &Grid) -> Vec<Frontier> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let mut is_f = vec![false; grid.len()];
    for iy in 0..h {
        for ix in 0..w {
            if is_frontier_cell(grid, ix, iy) {
                is_f[grid.index(ix, iy)] = true;
            }
        }
    }
    let mut done = vec![false; grid.len()];
    let mut out = Vec::new();
    let mut queue = VecDeque::new();
    for seed in 0..grid.len() {
        if !is_f[seed] || done[seed] {
            continue;
        }
        done[seed] = true;
        queue.push_back(seed);
        let mut cells = Vec::new();
        while let Some(i) = queue.pop_front() {
            cells.push(i);
            let (ix, iy) = grid.coords(i);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (ix + dx, iy + dy);
                    if grid.in_bounds(nx, ny) {
                        let j = grid.index(nx, ny);
                        if is_f[j] && !done[j] {
                            done[j] = true;
                            queue.push_back(j);
                        }
                    }
                }
            }
        }
        let n = cells.len() as f64;
        let (sx, sy) = cells.iter().fold((0.0, 0.0), |(sx, sy), &i| {
            let (ix, iy) = grid.coords(i);
            let (x, y) = grid.center(ix, iy);
            (sx + x, sy + y)
        });
        out.push(Frontier {
            length: n * grid.resolution(),
            centroid: (sx / n, sy / n),
            cells,
            goal: None,
        });
    }
    out
}

/// Offsets of the cells within `radius` cells of a cell, nearest first.
pub fn disc_offsets(radius: f64) -> Vec<(i64, i64)> {
    let n = radius.ceil() as i64;
    let mut out: Vec<(i64, i64)> = (-n..=n)
        .flat_map(|dy| (-n..=n).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= radius * radius)
        .collect();
    out.sort_by_key(|&(dx, dy)| dx * dx + dy * dy);
    out
}

/// Sets the goal point of `frontier` on `field` (see the module docs); `offsets` are
/// [`disc_offsets`] of the goal radius in cells.
pub fn assign_goal(
    grid: &Grid,
    field: &CostField,
    offsets: &[(i64, i64)],
    frontier: &mut Frontier,
) {
    let mut best: Option<(usize, f64)> = None;
    for &c in &frontier.cells {
        let (cx, cy) = grid.coords(c);
        // The nearest usable cell to this frontier cell (the offsets are nearest first).
        let approach = offsets.iter().find_map(|&(dx, dy)| {
            let (ix, iy) = (cx + dx, cy + dy);
            if !grid.in_bounds(ix, iy) {
                return None;
            }
            let i = grid.index(ix, iy);
            let cost = field.cost(i);
            if !cost.is_finite() || field.passage(i) != Passage::Open {
                return None;
            }
            segment_cells(ix, iy, cx, cy, |x, y| {
                matches!(grid.cell(x, y), Cell::Free | Cell::Unknown)
            })
            .then_some((i, cost))
        });
        if let Some((i, cost)) = approach
            && best.is_none_or(|(_, b)| cost < b)
        {
            best = Some((i, cost));
        }
    }
    frontier.goal = best;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::grid::{Pose, ScanView};
    use crate::core::params::{FrontierParams, RobotGeometry};

    #[test]
    fn a_single_beam_fan_makes_one_frontier_at_its_end() {
        let p = FrontierParams::default();
        let robot = RobotGeometry {
            radius: 0.1,
            safety_distance: 0.0,
            lidar_x: 0.0,
            lidar_yaw: 0.0,
            n_headings: 12,
        };
        let mut g = Grid::new(&p);
        // A 90° fan of no-return beams, 2 m: free quarter disc bordered by unknown.
        let n = 720;
        let ranges: Vec<f32> = (0..n)
            .map(|i| if i < n / 4 { f32::INFINITY } else { f32::NAN })
            .collect();
        let scan = ScanView {
            ranges: &ranges,
            angle_min: 0.0,
            angle_increment: std::f64::consts::TAU / n as f64,
            range_min: 0.1,
            range_max: 2.0,
        };
        g.integrate(&scan, Pose::default(), &robot).unwrap();
        let fs = find_frontiers(&g);
        let long: Vec<_> = fs.iter().filter(|f| f.length > 0.5).collect();
        assert_eq!(
            long.len(),
            1,
            "{:?}",
            fs.iter().map(|f| f.length).collect::<Vec<_>>()
        );
        // Arc (π/2 · 2 m ≈ 3.1 m) plus the two straight edges (2 × 2 m): ~7 m of cells.
        assert!(
            long[0].length > 4.0 && long[0].length < 9.0,
            "{}",
            long[0].length
        );
        let field = CostField::new(&g, &p, &robot, 0.3, 0.3).unwrap();
        let offsets = disc_offsets(p.goal_radius / p.resolution);
        let mut f = long[0].clone();
        assign_goal(&g, &field, &offsets, &mut f);
        let (goal, cost) = f.goal.expect("a reachable goal");
        assert!(cost.is_finite());
        let (ix, iy) = g.coords(goal);
        assert_eq!(g.cell(ix, iy), Cell::Free);
    }

    #[test]
    fn disc_offsets_are_sorted_and_round() {
        let d = disc_offsets(2.0);
        assert_eq!(d[0], (0, 0));
        assert_eq!(d.len(), 13);
        assert!(
            d.windows(2).all(|w| {
                w[0].0 * w[0].0 + w[0].1 * w[0].1 <= w[1].0 * w[1].0 + w[1].1 * w[1].1
            })
        );
    }
}
