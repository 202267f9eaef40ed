//! The shipped worlds: generated deterministically, committed, embedded, loadable.

use aifnav_sim::core::coverage::{cspace, reachable_cspace};
use aifnav_sim::core::map::{CellState, OccupancyGrid};
use aifnav_sim::core::worlds::{self, BUILTIN_WORLDS, World};
use aifnav_sim::{BoxObstacle, MapError, Pose2, SimParams, Simulator};
use std::collections::VecDeque;
use std::path::PathBuf;

fn worlds_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/worlds")
}

#[test]
fn committed_worlds_match_their_generators() {
    let dir = worlds_dir();
    if std::env::var_os("AIFNAV_WRITE_WORLDS").is_some() {
        aifnav_sim::write_builtin_worlds(&dir).unwrap();
    }
    for g in worlds::generate_all() {
        // deterministic: two runs give the same bytes
        let again = worlds::generate(g.name).unwrap();
        assert_eq!(
            g.pgm(),
            again.pgm(),
            "{} generator is not deterministic",
            g.name
        );
        assert_eq!(g.yaml(), again.yaml());
        let yaml = std::fs::read_to_string(dir.join(format!("{}.yaml", g.name))).unwrap();
        let pgm = std::fs::read(dir.join(format!("{}.pgm", g.name))).unwrap();
        assert!(
            yaml == g.yaml() && pgm == g.pgm(),
            "configs/worlds/{}.* differ from the generator; rerun this test with \
             AIFNAV_WRITE_WORLDS=1 to regenerate",
            g.name
        );
    }
}

#[test]
fn written_worlds_load_back_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let paths = aifnav_sim::write_builtin_worlds(tmp.path()).unwrap();
    assert_eq!(paths.len(), BUILTIN_WORLDS.len());
    for (g, p) in worlds::generate_all().iter().zip(&paths) {
        let w = World::load(p).unwrap();
        assert_eq!(w.grid.cells(), g.grid.cells(), "{}", g.name);
        assert_eq!(w.grid.origin(), g.grid.origin());
        assert_eq!(w.start, g.extras.start_pose.unwrap());
        assert_eq!(w.landmarks, g.extras.landmarks);
    }
}

#[test]
fn builtin_and_resolve() {
    for name in BUILTIN_WORLDS {
        let w = World::builtin(name).unwrap();
        assert_eq!(w.name, name);
        assert!((w.grid.resolution() - 0.05).abs() < 1e-12);
        let r = World::resolve(name).unwrap();
        assert_eq!(r.grid.cells(), w.grid.cells());
        // the start and goal are free for the default robot
        let sim = Simulator::new(w.clone(), SimParams::default(), 0).unwrap();
        assert!(sim.is_free(&w.goal.unwrap()), "{name} goal");
        for (lm, p) in &w.landmarks {
            if !lm.starts_with("block") && lm != "movable_box" {
                assert!(sim.is_free(p), "{name} landmark {lm} is not free");
            }
        }
    }
    let by_path = World::resolve(worlds_dir().join("house.yaml").to_str().unwrap()).unwrap();
    assert_eq!(
        by_path.grid.cells(),
        World::builtin("house").unwrap().grid.cells()
    );
    match World::resolve("castle") {
        Err(MapError::UnknownWorld { name, available }) => {
            assert_eq!(name, "castle");
            assert!(available.contains("tolman"));
        }
        other => panic!("expected UnknownWorld, got {other:?}"),
    }
    assert!(matches!(
        World::resolve("/nonexistent/map.yaml"),
        Err(MapError::ReadYaml { .. })
    ));
}

fn floor_area(g: &OccupancyGrid) -> f64 {
    // the floor is the bounding box of free cells
    let w = g.width();
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, c) in g.cells().iter().enumerate() {
        if *c == CellState::Free {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
    }
    ((x1 - x0 + 1) * (y1 - y0 + 1)) as f64 * g.cell_area()
}

#[test]
fn world_sizes() {
    let wh = World::builtin("warehouse").unwrap();
    assert!((floor_area(&wh.grid) - 280.0).abs() < 1e-6);
    let free = wh.grid.area(CellState::Free);
    assert!((200.0..280.0).contains(&free), "warehouse free {free}");
    let mini = World::builtin("mini_warehouse").unwrap();
    assert!((floor_area(&mini.grid) - 36.0).abs() < 1e-6);
    let house = World::builtin("house").unwrap();
    assert!((floor_area(&house.grid) - 108.0).abs() < 1e-6);
    for name in BUILTIN_WORLDS {
        let g = World::builtin(name).unwrap().grid;
        assert!(g.len() < 200_000, "{name} is {} cells", g.len());
    }
}

/// Shortest 4-connected c-space path length (metres) from `a` to `b`, with boxes added as
/// occupied cells.
fn shortest_path(world: &World, boxes: &[BoxObstacle], a: Pose2, b: Pose2) -> Option<f64> {
    let mut g = world.grid.clone();
    for iy in 0..g.height() {
        for ix in 0..g.width() {
            let (x, y) = g.cell_center(ix, iy);
            if boxes
                .iter()
                .any(|bx| bx.overlaps_circle(x, y, 0.5 * g.resolution()))
            {
                g.set(ix, iy, CellState::Occupied);
            }
        }
    }
    let cs = cspace(&g, 0.2);
    let reach = reachable_cspace(&g, &cs, a.x, a.y);
    let (bx, by) = g.world_to_cell(b.x, b.y)?;
    if !reach[g.index(bx, by)] {
        return None;
    }
    let (ax, ay) = g.world_to_cell(a.x, a.y)?;
    let w = g.width();
    let mut dist = vec![u32::MAX; g.len()];
    let mut q = VecDeque::new();
    dist[g.index(ax, ay)] = 0;
    q.push_back(g.index(ax, ay));
    while let Some(i) = q.pop_front() {
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
            if g.in_bounds(nx, ny) {
                let j = ny as usize * w + nx as usize;
                if cs[j] && dist[j] == u32::MAX {
                    dist[j] = dist[i] + 1;
                    q.push_back(j);
                }
            }
        }
    }
    let d = dist[g.index(bx, by)];
    (d != u32::MAX).then(|| d as f64 * g.resolution())
}

#[test]
fn tolman_routes() {
    let w = World::builtin("tolman").unwrap();
    let (s, goal) = (w.start, w.goal.unwrap());
    // start at the bottom, goal at the top
    assert!(goal.y > s.y + 10.0);
    let r1 = shortest_path(&w, &[], s, goal).unwrap();
    let r2 = shortest_path(&w, &[worlds::tolman_block_a()], s, goal).unwrap();
    let r3 = shortest_path(&w, &[worlds::tolman_block_b()], s, goal).unwrap();
    // 4-connected paths measure |dx| + |dy|: with axis-aligned corridors that is about the
    // centreline length (the robot's centre may hug the inner side, 0.3 m from the middle)
    assert!((r1 - 11.75).abs() < 1.0, "route 1 {r1}");
    assert!((r2 - 18.75).abs() < 1.0, "route 2 {r2}");
    assert!((r3 - 24.75).abs() < 1.0, "route 3 {r3}");
    assert!(r1 < r2 && r2 < r3);
    // both blocks together leave route 3
    let r = shortest_path(
        &w,
        &[worlds::tolman_block_a(), worlds::tolman_block_b()],
        s,
        goal,
    )
    .unwrap();
    assert!((r - r3).abs() < 1e-9);
    // block B on its own cuts routes 1 and 2: junction 2 -> goal must go back via route 3
    let j2 = w.landmark("junction_2").unwrap();
    let via = shortest_path(&w, &[worlds::tolman_block_b()], j2, goal).unwrap();
    assert!(via > 20.0, "{via}");
}

#[test]
fn mini_warehouse_box_closes_its_aisle() {
    let w = World::builtin("mini_warehouse").unwrap();
    let bx = worlds::mini_warehouse_box();
    assert_eq!(w.landmark("movable_box").unwrap(), bx.pose);
    // the box is not in the map
    let (cx, cy) = w.grid.world_to_cell(bx.pose.x, bx.pose.y).unwrap();
    assert_eq!(w.grid.state(cx as i64, cy as i64), CellState::Free);
    // from the bottom of the right aisle to its top, the box forces a detour
    let (a, b) = (Pose2::new(5.4, 1.0, 0.0), Pose2::new(5.4, 5.55, 0.0));
    let open = shortest_path(&w, &[], a, b).unwrap();
    let closed = shortest_path(&w, &[bx], a, b).unwrap();
    assert!((open - 4.55).abs() < 0.1, "{open}");
    assert!(closed > open + 3.0, "{closed}");
}

/// `aifnav world generate warehouse`: deterministic from its seed, refused outside its
/// sizes, a Nav2 map that loads back, with a free start from which most of the floor
/// is reachable.
#[test]
fn generated_warehouses_are_deterministic_loadable_and_mostly_reachable() {
    use aifnav_sim::core::worlds::{GenerateError, WarehouseSpec, generate_warehouse};
    let spec = |width, height, seed| WarehouseSpec {
        width,
        height,
        seed,
    };
    let a = generate_warehouse(&spec(100.0, 100.0, 1)).unwrap();
    let b = generate_warehouse(&spec(100.0, 100.0, 1)).unwrap();
    let c = generate_warehouse(&spec(100.0, 100.0, 2)).unwrap();
    assert!(a.grid.to_pgm() == b.grid.to_pgm(), "same seed, same map");
    assert!(
        a.grid.to_pgm() != c.grid.to_pgm(),
        "another seed, another map"
    );
    // 100 m of floor, 0.4 m of wall and margin on each side, 0.05 m cells.
    assert_eq!((a.grid.width(), a.grid.height()), (2016, 2016));
    for (w, h) in [(19.9, 50.0), (50.0, 200.5), (f64::NAN, 50.0), (-1.0, 30.0)] {
        let e = generate_warehouse(&spec(w, h, 1)).unwrap_err();
        assert!(matches!(e, GenerateError::Size { .. }), "{e}");
        assert!(e.to_string().contains("between 20 and 200 m"), "{e}");
    }
    // Written and read back as `explore --world FILE.yaml` reads it.
    let dir = tempfile::tempdir().unwrap();
    let (yaml, _) = a.grid.write_nav2(dir.path(), "big", &a.extras).unwrap();
    let world = World::load(&yaml).unwrap();
    assert_eq!(world.grid.to_pgm(), a.grid.to_pgm());
    let start = world.start;
    assert_eq!((start.x, start.y), (1.0, 1.2), "the YAML's start pose");
    let radius = 0.27;
    assert!(aifnav_sim::core::robot::footprint_free(
        &world.grid,
        &[],
        &[],
        start.x,
        start.y,
        radius
    ));
    let reach = aifnav_sim::Coverage::new(&world.grid, start.x, start.y, radius)
        .stats()
        .reachable_m2;
    let free = world
        .grid
        .cells()
        .iter()
        .filter(|c| **c == CellState::Free)
        .count() as f64
        * 0.05
        * 0.05;
    assert!(
        reach > 0.9 * free && free > 6000.0,
        "{reach:.0} m² reachable of {free:.0} m² free"
    );
}
