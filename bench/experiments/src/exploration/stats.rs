//! The figures of the exploration benchmark: per run (distance to a share of the floor,
//! stalls, clearance to obstacles) and over runs (median and range, with runs that never
//! reached a level counted as infinitely far).

use aifnav_sim::core::map::OccupancyGrid;

/// Median of values (`+inf` allowed); the mean of the two middle values when even.
pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() || v.iter().any(|x| x.is_nan()) {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else if s[n / 2 - 1].is_infinite() || s[n / 2].is_infinite() {
        // (a + inf) / 2 is inf; keep it exact rather than relying on the arithmetic.
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

/// Median, smallest and largest of a set of runs' values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
    /// Runs.
    pub n: usize,
    /// Runs with a finite value (that reached the level, for [`Spread::censored`]).
    pub finite: usize,
}

impl Spread {
    /// Of finite or infinite values (`None` when empty or any is NaN).
    pub fn of(v: &[f64]) -> Option<Self> {
        let median = median(v)?;
        Some(Self {
            median,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            n: v.len(),
            finite: v.iter().filter(|x| x.is_finite()).count(),
        })
    }

    /// Of values that some runs never reached (`None`): those count as `+inf`, so the
    /// median is infinite once half the runs or more did not reach it.
    pub fn censored(v: &[Option<f64>]) -> Option<Self> {
        let all: Vec<f64> = v.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
        Self::of(&all)
    }
}

/// Distance driven when `share` of the reachable floor was first seen (`samples`:
/// `(distance m, seen m²)` in driving order).
pub fn distance_to(samples: &[(f64, f64)], reachable_m2: f64, share: f64) -> Option<f64> {
    aifnav_launch::render::distance_to_share(samples, reachable_m2, share)
}

/// The longest stretch driven without new floor, before the run first saw `until_share`
/// of the reachable floor (or to its end, if it never did).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stall {
    /// Metres driven over the stretch.
    pub distance_m: f64,
    /// Distance driven at its start.
    pub from_m: f64,
    /// Share of the reachable floor seen at its start.
    pub share: f64,
}

/// The longest [`Stall`]: a stretch over which less than `min_gain_m2` of new floor was
/// seen. `samples` as in [`distance_to`].
pub fn longest_stall(
    samples: &[(f64, f64)],
    reachable_m2: f64,
    until_share: f64,
    min_gain_m2: f64,
) -> Stall {
    let end = samples
        .iter()
        .position(|s| reachable_m2 > 0.0 && s.1 / reachable_m2 >= until_share)
        .map_or(samples.len(), |i| i + 1);
    let s = &samples[..end];
    let mut best = Stall::default();
    let mut j = 0;
    for i in 0..s.len() {
        // First sample with enough new floor since sample i (or the prefix's end).
        j = j.max(i);
        while j < s.len() && s[j].1 - s[i].1 < min_gain_m2 {
            j += 1;
        }
        let until = if j < s.len() {
            s[j].0
        } else {
            s[s.len() - 1].0
        };
        let d = until - s[i].0;
        if d > best.distance_m {
            best = Stall {
                distance_m: d,
                from_m: s[i].0,
                share: if reachable_m2 > 0.0 {
                    s[i].1 / reachable_m2
                } else {
                    0.0
                },
            };
        }
    }
    best
}

/// Distance from `(x, y)` to the nearest cell that is not free (occupied, unknown or
/// outside the map), metres, searched up to `max_m` (returned when nothing is nearer).
pub fn obstacle_distance(grid: &OccupancyGrid, x: f64, y: f64, max_m: f64) -> f64 {
    let (gx, gy) = grid.world_to_grid(x, y);
    if !(gx.is_finite() && gy.is_finite()) {
        return 0.0;
    }
    let (cx, cy) = (gx.floor() as i64, gy.floor() as i64);
    let max_cells = max_m / grid.resolution();
    let kmax = max_cells.ceil() as i64 + 1;
    let mut best = max_cells;
    let dist = |ix: i64, iy: i64| {
        let (fx, fy) = (ix as f64, iy as f64);
        let dx = (fx - gx).max(gx - (fx + 1.0)).max(0.0);
        let dy = (fy - gy).max(gy - (fy + 1.0)).max(0.0);
        dx.hypot(dy)
    };
    for k in 0..=kmax {
        // Every cell of ring k is at least k - 1 cells from a point in the centre cell.
        if (k - 1) as f64 >= best {
            break;
        }
        let mut visit = |ix: i64, iy: i64| {
            if grid.is_solid(ix, iy) {
                best = best.min(dist(ix, iy));
            }
        };
        if k == 0 {
            visit(cx, cy);
            continue;
        }
        for d in -k..=k {
            visit(cx + d, cy - k);
            visit(cx + d, cy + k);
        }
        for d in -k + 1..k {
            visit(cx - k, cy + d);
            visit(cx + k, cy + d);
        }
    }
    best * grid.resolution()
}

/// The smallest clearance between a disc of radius `radius` along `trajectory` (map
/// frame) and the obstacles of `grid`, metres: negative when the disc overlapped one.
/// `None` for an empty trajectory.
pub fn min_clearance(grid: &OccupancyGrid, trajectory: &[(f64, f64)], radius: f64) -> Option<f64> {
    let search = radius + 2.0;
    trajectory
        .iter()
        .map(|&(x, y)| obstacle_distance(grid, x, y, search) - radius)
        .reduce(f64::min)
}

/// The share seen at distance `d` of one run's curve (`(distance, share)`, driving order):
/// the last sample at or before `d`; a run that ended before `d` keeps its final share.
pub fn share_at(curve: &[(f64, f64)], d: f64) -> f64 {
    let i = curve.partition_point(|p| p.0 <= d);
    if i == 0 { 0.0 } else { curve[i - 1].1 }
}

/// The median over runs of [`share_at`], at `n + 1` distances evenly from 0 to `x_max`.
pub fn median_curve(curves: &[Vec<(f64, f64)>], x_max: f64, n: usize) -> Vec<(f64, f64)> {
    if curves.is_empty() || n == 0 {
        return Vec::new();
    }
    (0..=n)
        .map(|k| {
            let d = x_max * k as f64 / n as f64;
            let v: Vec<f64> = curves.iter().map(|c| share_at(c, d)).collect();
            (d, median(&v).unwrap_or(0.0))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_sim::Pose2;
    use aifnav_sim::core::map::CellState;

    #[test]
    fn median_of_odd_even_and_infinite_sets() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[1.0, f64::INFINITY, 2.0]), Some(2.0));
        assert_eq!(median(&[1.0, f64::INFINITY]), Some(f64::INFINITY));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn censored_spread_counts_unreached_runs_as_infinitely_far() {
        let s = Spread::censored(&[Some(30.0), None, Some(10.0), Some(20.0), None]).unwrap();
        assert_eq!((s.median, s.min, s.max), (30.0, 10.0, f64::INFINITY));
        assert_eq!((s.n, s.finite), (5, 3));
        let s = Spread::censored(&[None, None, Some(5.0)]).unwrap();
        assert!(s.median.is_infinite());
        let s = Spread::of(&[0.9, 1.0, 0.5, 0.7]).unwrap();
        assert!((s.median - 0.8).abs() < 1e-12 && s.min == 0.5 && s.max == 1.0);
    }

    #[test]
    fn distance_to_a_share_and_stalls() {
        // 100 m² reachable: 50 m² by 10 m, nothing new until 45 m, then 95 m² at 60 m.
        let s = [
            (0.0, 5.0),
            (10.0, 50.0),
            (20.0, 50.2),
            (45.0, 50.5),
            (50.0, 80.0),
            (60.0, 95.0),
            (90.0, 95.0),
        ];
        assert_eq!(distance_to(&s, 100.0, 0.8), Some(50.0));
        assert_eq!(distance_to(&s, 100.0, 0.9), Some(60.0));
        assert_eq!(distance_to(&s, 100.0, 0.99), None);
        let st = longest_stall(&s, 100.0, 0.9, 1.0);
        assert_eq!((st.distance_m, st.from_m), (40.0, 10.0));
        assert!((st.share - 0.5).abs() < 1e-12);
        // The 30 m without new floor after 90 % do not count.
        let st = longest_stall(&s[..6], 100.0, 0.9, 1.0);
        assert_eq!(st.distance_m, 40.0);
        // A run that never reaches 90 % and ends on a long stall.
        let t = [(0.0, 0.0), (5.0, 60.0), (70.0, 60.4)];
        let st = longest_stall(&t, 100.0, 0.9, 1.0);
        assert_eq!((st.distance_m, st.from_m), (65.0, 5.0));
    }

    /// A 10 m × 4 m room (0.05 m cells) with walls one cell thick.
    fn room() -> OccupancyGrid {
        let (w, h) = (200, 80);
        let mut g =
            OccupancyGrid::new(w, h, 0.05, Pose2::new(0.0, 0.0, 0.0), CellState::Free).unwrap();
        for iy in 0..h {
            for ix in 0..w {
                if ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1 {
                    g.set(ix, iy, CellState::Occupied);
                }
            }
        }
        g.set(100, 40, CellState::Occupied); // a post at (5.0–5.05, 2.0–2.05)
        g
    }

    #[test]
    fn obstacle_distance_and_clearance_are_exact() {
        let g = room();
        // 1 m from the left wall (its inner face at x = 0.05), far from the rest.
        let d = obstacle_distance(&g, 1.05, 1.2, 3.0);
        assert!((d - 1.0).abs() < 1e-9, "{d}");
        // Diagonal to the post's corner (5.0, 2.0) from (4.7, 1.6): 0.5 m.
        let d = obstacle_distance(&g, 4.7, 1.6, 3.0);
        assert!((d - 0.5).abs() < 1e-9, "{d}");
        // Beyond the search radius the radius is returned.
        let d = obstacle_distance(&g, 2.5, 1.0, 0.3);
        assert!((d - 0.3).abs() < 1e-9, "{d}");
        let c = min_clearance(&g, &[(1.05, 1.2), (4.7, 1.6), (2.5, 2.0)], 0.2).unwrap();
        assert!((c - 0.3).abs() < 1e-9, "{c}");
        // Overlapping the wall: negative.
        let c = min_clearance(&g, &[(0.15, 2.0)], 0.2).unwrap();
        assert!((c + 0.1).abs() < 1e-9, "{c}");
        assert_eq!(min_clearance(&g, &[], 0.2), None);
    }

    #[test]
    fn median_curve_holds_each_run_at_its_final_share() {
        let a = vec![(0.0, 0.0), (10.0, 0.5), (20.0, 1.0)];
        let b = vec![(0.0, 0.0), (5.0, 0.2), (10.0, 0.3)];
        let c = vec![(0.0, 0.1), (30.0, 0.9)];
        assert_eq!(share_at(&a, 15.0), 0.5);
        assert_eq!(share_at(&b, 100.0), 0.3);
        let m = median_curve(&[a, b, c], 30.0, 3);
        assert_eq!(m.len(), 4);
        assert_eq!(m[0], (0.0, 0.0));
        assert_eq!(m[1], (10.0, 0.3)); // 0.5, 0.3, 0.1
        assert_eq!(m[2], (20.0, 0.3)); // 1.0, 0.3, 0.1
        assert_eq!(m[3], (30.0, 0.9)); // 1.0, 0.3, 0.9
    }
}
