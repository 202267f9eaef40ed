//! Seeded start poses for the exploration benchmark: uniform over the floor the robot can
//! reach from the world's own start, where its disc keeps a clearance to every obstacle,
//! spread apart, rounded to centimetres and centiradians (so a start printed in a replay
//! command is the start that ran).

use aifnav_sim::World;
use aifnav_sim::core::coverage::{cspace, reachable_cspace};
use aifnav_sim::core::robot::footprint_free;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Draws per start before the spread rule is dropped (a small floor may not fit them all).
const TRIES_PER_START: usize = 2_000;

/// Why no start poses could be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartsError {
    /// Nowhere reachable keeps the clearance.
    #[error(
        "world {world}: no pose reachable from the world's start keeps {clearance} m between a robot of radius {radius} m and the obstacles"
    )]
    NoFreePose {
        world: String,
        radius: f64,
        clearance: f64,
    },
    /// A parameter is out of range.
    #[error("{0}")]
    Invalid(String),
}

/// What the sampler needs to know.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartRules {
    /// The robot's radius, metres.
    pub radius: f64,
    /// Free space kept around the robot's disc, metres.
    pub clearance: f64,
    /// Starts are at least this far apart where the floor allows, metres.
    pub min_separation: f64,
}

/// A stable 64-bit hash (FNV-1a) of a world's name: each world gets its own stream.
fn name_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// `v` to two decimals: the `f64` nearest the decimal, so it prints as that decimal.
fn round2(v: f64) -> f64 {
    format!("{v:.2}")
        .parse()
        .expect("a formatted number parses")
}

/// `n` start poses `[x, y, yaw]` (map frame) on `world`, reproducible from `seed`.
pub fn sample_starts(
    world: &World,
    rules: StartRules,
    n: usize,
    seed: u64,
) -> Result<Vec<[f64; 3]>, StartsError> {
    let StartRules {
        radius,
        clearance,
        min_separation,
    } = rules;
    for (name, v) in [
        ("radius", radius),
        ("clearance", clearance),
        ("min_separation", min_separation),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(StartsError::Invalid(format!(
                "start {name} = {v}: must be a finite number of metres >= 0"
            )));
        }
    }
    let grid = &world.grid;
    let reach = reachable_cspace(grid, &cspace(grid, radius), world.start.x, world.start.y);
    let safe = cspace(grid, radius + clearance);
    let candidates: Vec<usize> = (0..grid.len()).filter(|&i| reach[i] && safe[i]).collect();
    let none = || StartsError::NoFreePose {
        world: world.name.clone(),
        radius,
        clearance,
    };
    if candidates.is_empty() {
        return Err(none());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ name_hash(&world.name));
    let fits = |x: f64, y: f64| {
        footprint_free(grid, &[], &[], x, y, radius + clearance)
            && grid
                .world_to_cell(x, y)
                .is_some_and(|(ix, iy)| reach[grid.index(ix, iy)])
    };
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(n);
    while out.len() < n {
        let mut placed = false;
        for attempt in 0..2 * TRIES_PER_START {
            let i = candidates[rng.random_range(0..candidates.len())];
            let (ix, iy) = grid.coords(i);
            let (cx, cy) = grid.cell_center(ix, iy);
            let (x, y) = (round2(cx), round2(cy));
            let yaw = round2(rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
            let spread = attempt >= TRIES_PER_START
                || out
                    .iter()
                    .all(|p| (p[0] - x).hypot(p[1] - y) >= min_separation);
            if spread && fits(x, y) {
                out.push([x, y, yaw]);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(none());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_sim::core::map::{CellState, OccupancyGrid};
    use aifnav_sim::{Coverage, Pose2};

    const RULES: StartRules = StartRules {
        radius: 0.22,
        clearance: 0.3,
        min_separation: 1.5,
    };

    /// Independent check: no solid cell centre within `r` of the point (coarser than the
    /// exact square test, so it can only pass where the exact test passes).
    fn clear_of_cells(grid: &OccupancyGrid, x: f64, y: f64, r: f64) -> bool {
        (0..grid.height()).all(|iy| {
            (0..grid.width()).all(|ix| {
                let (cx, cy) = grid.cell_center(ix, iy);
                grid.cells()[grid.index(ix, iy)] == CellState::Free || (cx - x).hypot(cy - y) > r
            })
        })
    }

    #[test]
    fn shipped_worlds_get_free_reachable_spread_reproducible_starts() {
        for name in ["mini_warehouse", "house", "warehouse"] {
            let world = World::builtin(name).unwrap();
            let s = sample_starts(&world, RULES, 5, 1).unwrap();
            assert_eq!(s.len(), 5, "{name}");
            assert_eq!(s, sample_starts(&world, RULES, 5, 1).unwrap(), "{name}");
            assert_ne!(s, sample_starts(&world, RULES, 5, 2).unwrap(), "{name}");
            let reach_from_start = Coverage::new(&world.grid, world.start.x, world.start.y, 0.22)
                .stats()
                .reachable_m2;
            for (k, p) in s.iter().enumerate() {
                // The clearance holds (with half a cell of margin for the centre test).
                assert!(
                    clear_of_cells(&world.grid, p[0], p[1], 0.22 + 0.3 + 0.025),
                    "{name} start {k} {p:?} is within clearance of an obstacle"
                );
                // Same connected floor as the world's own start.
                let reach = Coverage::new(&world.grid, p[0], p[1], 0.22)
                    .stats()
                    .reachable_m2;
                assert!(
                    (reach - reach_from_start).abs() < 1e-9,
                    "{name} start {k}: reachable {reach} vs {reach_from_start}"
                );
                assert!(p[2].abs() <= std::f64::consts::PI + 0.01, "{p:?}");
                for v in p {
                    // Printed as at most two decimals (what a replay command shows).
                    let shown = v.to_string();
                    let decimals = shown.split('.').nth(1).map_or(0, str::len);
                    assert!(decimals <= 2, "{p:?} prints as {shown}");
                }
                for q in &s[..k] {
                    let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                    assert!(d >= 1.5 - 1e-9, "{name}: starts {p:?} {q:?} {d} m apart");
                }
            }
        }
    }

    /// Two rooms with no door: starts stay in the room of the world's start.
    #[test]
    fn starts_stay_on_the_floor_reachable_from_the_world_start() {
        let (w, h) = (120, 40);
        let mut grid =
            OccupancyGrid::new(w, h, 0.05, Pose2::new(0.0, 0.0, 0.0), CellState::Free).unwrap();
        for iy in 0..h {
            for ix in 0..w {
                let wall = ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1 || ix == 60;
                grid.set(
                    ix,
                    iy,
                    if wall {
                        CellState::Occupied
                    } else {
                        CellState::Free
                    },
                );
            }
        }
        let world = World::from_grid("two_rooms", grid, Pose2::new(1.0, 1.0, 0.0));
        let s = sample_starts(&world, RULES, 20, 7).unwrap();
        assert_eq!(s.len(), 20);
        for p in &s {
            assert!(p[0] < 3.0 - 0.52 + 1e-9, "{p:?} is not in the left room");
            assert!(p[0] > 0.05 + 0.52 - 1e-9 && p[1] > 0.52 && p[1] < 1.95 - 0.52 + 1e-9);
        }
    }

    #[test]
    fn no_room_for_the_clearance_is_an_error() {
        let world = World::builtin("mini_warehouse").unwrap();
        let e = sample_starts(
            &world,
            StartRules {
                clearance: 5.0,
                ..RULES
            },
            1,
            1,
        )
        .unwrap_err();
        assert!(matches!(e, StartsError::NoFreePose { .. }), "{e}");
        let e = sample_starts(
            &world,
            StartRules {
                clearance: f64::NAN,
                ..RULES
            },
            1,
            1,
        )
        .unwrap_err();
        assert!(e.to_string().contains("clearance"), "{e}");
    }
}
