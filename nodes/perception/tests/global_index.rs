//! Recall of the global view index: the indexed global pass
//! ([`GlobalSearch::Indexed`]) must give the exhaustive search's answer (same matched id,
//! or both no match) on real images with look-alikes:
//!
//! - the scikit-image photographs of `tests/fixtures/index_set_256x64.pgm`
//!   (`make_fixtures.py`: overlapping crops of 14 photographs stored, re-cropped, noisy,
//!   re-lit and rolled queries, unmatched photographs), plus rolled/noisy copies made here;
//! - panoramas rendered by the simulator in every shipped world (stored on a 0.75 m grid
//!   of free positions, queried from nearby and random poses with a heading error), the
//!   warehouse's repeated aisles being the look-alikes;
//! - a walk through the warehouse (two rounds over a 0.5 m grid, some steps lost) into a
//!   growing memory.
//!
//! Each query is looked up globally (pose unknown, as when lost) and from a predicted
//! pose (local pass, then the global fallback; half of them kidnapped to another place).
//! The recall (agreeing answers / queries) is printed for several candidate counts `K`
//! (the smallest `K` reaching 1 is printed as the margin). At the default `K` it must be 1
//! on the photographs, at least 0.998 on the rendered set (and 1 at K = 32) and at least
//! 0.995 on the walk.

use std::f64::consts::PI;

use aifnav_perception::core::matcher::DEFAULT_GLOBAL_CANDIDATES;
use aifnav_perception::{
    GlobalSearch, GrayImage, MatcherConfig, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor,
    ViewMemory,
};
use aifnav_sim::{
    BUILTIN_WORLDS, CellState, OccupancyGrid, PanoramaParams, PanoramaRenderer, Pose2, World,
};

mod common;
use common::{H, Rng, W, perturb, photograph_tiles};

const KS: [usize; 7] = [1, 2, 4, 8, DEFAULT_GLOBAL_CANDIDATES, 32, 64];

/// The matcher as the perception node configures it from the default robot profile
/// (threshold 0.7, 2 m local radius, ±10° yaw tolerance = ±8 columns).
fn config(global: GlobalSearch) -> MatcherConfig {
    MatcherConfig {
        match_threshold: 0.7,
        local_radius: 2.0,
        max_shift: 8,
        global,
        ..MatcherConfig::default()
    }
}

/// A query: the image, and the predicted pose for the local-first lookup (`None`: only
/// the global lookup).
struct Query {
    image: GrayImage,
    predicted: Option<[f64; 2]>,
}

#[derive(Default)]
struct Tally {
    queries: usize,
    matched: usize,
    agree: [usize; KS.len()],
}

/// Looks every query up in an exhaustive memory and in indexed ones (each `K` of
/// [`KS`]) holding the same stored views; counts the agreeing answers.
fn recall(stored: &[(GrayImage, Option<[f64; 2]>)], queries: &[Query]) -> Tally {
    let fill = |global| {
        let mut m = ViewMemory::new(config(global), W, H).unwrap();
        for (img, pose) in stored {
            m.insert(img, *pose).unwrap();
        }
        m
    };
    let mut exhaustive = fill(GlobalSearch::Exhaustive);
    let mut indexed: Vec<ViewMemory> = KS
        .iter()
        .map(|&k| fill(GlobalSearch::Indexed { candidates: k }))
        .collect();
    let mut t = Tally::default();
    for q in queries {
        let poses = std::iter::once(None).chain(q.predicted.map(Some));
        for pose in poses {
            let truth = exhaustive.lookup(&q.image, pose).unwrap();
            t.queries += 1;
            t.matched += usize::from(truth.id.is_some());
            for (i, m) in indexed.iter_mut().enumerate() {
                let r = m.lookup(&q.image, pose).unwrap();
                if r.id == truth.id {
                    t.agree[i] += 1;
                }
                // A global pass compares at most K views beyond the local ones.
                assert!(r.stats.comparisons <= r.stats.local_candidates + KS[i]);
            }
        }
    }
    t
}

/// Index of the default K in [`KS`].
const DEFAULT: usize = 4;
const _: () = assert!(KS[DEFAULT] == DEFAULT_GLOBAL_CANDIDATES);

fn report(name: &str, t: &Tally) -> f64 {
    let recalls: Vec<String> = KS
        .iter()
        .zip(t.agree)
        .map(|(k, a)| format!("K={k}: {:.4}", a as f64 / t.queries as f64))
        .collect();
    let margin = KS
        .iter()
        .zip(t.agree)
        .find(|&(_, a)| a == t.queries)
        .map_or("none".to_string(), |(k, _)| k.to_string());
    println!(
        "{name}: {} lookups ({} matched by the exhaustive search); recall {}; smallest K with recall 1: {margin}",
        t.queries,
        t.matched,
        recalls.join(", ")
    );
    t.agree[DEFAULT] as f64 / t.queries as f64
}

#[test]
fn photographs_recall_equals_exhaustive() {
    let mut stored = Vec::new();
    let mut queries = Vec::new();
    let mut rng = Rng(0x5EED_1DE8);
    for (img, role) in photograph_tiles() {
        match role.as_str() {
            "stored" => {
                // Made here: a heading error with light noise, and a harder one near the
                // threshold (stronger noise and a gain change).
                let roll = (rng.next() % 17) as isize - 8;
                queries.push(perturb(&img, &mut rng, roll, 1.0, 4.0));
                let roll = (rng.next() % 17) as isize - 8;
                queries.push(perturb(&img, &mut rng, roll, 0.9, 30.0));
                stored.push((img, None));
            }
            "query" | "unmatched" => {
                queries.push(perturb(&img, &mut rng, 0, 1.0, 0.0));
                queries.push(img);
            }
            other => panic!("unknown tile role {other}"),
        }
    }
    assert_eq!(stored.len(), 42);
    let queries: Vec<Query> = queries
        .into_iter()
        .map(|image| Query {
            image,
            predicted: None,
        })
        .collect();
    let t = recall(&stored, &queries);
    let r = report("photographs", &t);
    // Not vacuous: both answers occur in numbers.
    assert!(
        t.matched >= 50 && t.queries - t.matched >= 50,
        "{} of {}",
        t.matched,
        t.queries
    );
    assert_eq!(r, 1.0, "recall at the default K");
}

fn clear(grid: &OccupancyGrid, x: f64, y: f64, r: f64) -> bool {
    (0..16).all(|i| {
        let a = i as f64 * PI / 8.0;
        grid.state_at(x + r * a.cos(), y + r * a.sin()) == CellState::Free
    }) && grid.state_at(x, y) == CellState::Free
}

/// Free positions on a `step` grid with 0.25 m clearance.
fn grid_poses(grid: &OccupancyGrid, step: f64) -> Vec<[f64; 2]> {
    let (ex, ey) = grid.extent();
    let o = grid.origin();
    let mut out = Vec::new();
    let mut y = o.y + step / 2.0;
    while y < o.y + ey {
        let mut x = o.x + step / 2.0;
        while x < o.x + ex {
            if clear(grid, x, y, 0.25) {
                out.push([x, y]);
            }
            x += step;
        }
        y += step;
    }
    out
}

/// Renders the working image seen at `pose` by a robot that believes its yaw is
/// `pose.yaw + yaw_error` (as the perception node preprocesses it).
struct Camera {
    renderer: PanoramaRenderer,
    pre: Preprocessor,
}
impl Camera {
    fn new(world: &World) -> Self {
        let renderer = PanoramaRenderer::new(&world.grid, PanoramaParams::default()).unwrap();
        let w = renderer.params().width as usize;
        let pre = Preprocessor::new(PanoramaConfig {
            out_width: W,
            out_height: H,
            column0_offset: -PI / w as f64,
            ..PanoramaConfig::default()
        })
        .unwrap();
        Self { renderer, pre }
    }
    fn view(&mut self, world: &World, pose: Pose2, yaw_error: f64) -> GrayImage {
        let p = self.renderer.render(&world.grid, &[], &pose);
        let pano = PanoramaRef::new(
            &p.data,
            p.width as usize,
            p.height as usize,
            PixelFormat::Rgb8,
        )
        .unwrap();
        self.pre.process(pano, pose.yaw + yaw_error).unwrap()
    }
}

#[test]
fn rendered_panoramas_recall_equals_exhaustive() {
    let mut total = Tally::default();
    let mut rng = Rng(0xA1F_5EED);
    for name in BUILTIN_WORLDS {
        let world = World::builtin(name).unwrap();
        let mut cam = Camera::new(&world);
        let poses = grid_poses(&world.grid, 0.75);
        let stored: Vec<(GrayImage, Option<[f64; 2]>)> = poses
            .iter()
            .map(|&[x, y]| {
                let yaw = rng.uniform(-PI, PI);
                (cam.view(&world, Pose2::new(x, y, yaw), 0.0), Some([x, y]))
            })
            .collect();
        let mut queries = Vec::new();
        // Near every stored place, seen from another heading with a yaw error.
        for (i, &[x, y]) in poses.iter().enumerate() {
            let (qx, qy) = (x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3));
            if !clear(&world.grid, qx, qy, 0.2) {
                continue;
            }
            let image = cam.view(
                &world,
                Pose2::new(qx, qy, rng.uniform(-PI, PI)),
                rng.uniform(-0.17, 0.17),
            );
            // Half predicted where the robot is, half kidnapped (predicted at another place).
            let predicted = if i % 2 == 0 {
                [qx + rng.uniform(-0.2, 0.2), qy + rng.uniform(-0.2, 0.2)]
            } else {
                poses[(rng.next() % poses.len() as u64) as usize]
            };
            queries.push(Query {
                image,
                predicted: Some(predicted),
            });
        }
        let t = recall(&stored, &queries);
        report(&format!("{name} ({} stored)", stored.len()), &t);
        total.queries += t.queries;
        total.matched += t.matched;
        for (a, b) in total.agree.iter_mut().zip(t.agree) {
            *a += b;
        }
    }
    let r = report("rendered panoramas, all worlds", &total);
    // Recall 1 from K = 32; at the default K at most 1 lookup in 500 may differ (the misses
    // are look-alikes scoring just above the threshold).
    assert_eq!(total.agree[KS.len() - 2], total.queries, "recall at K = 32");
    assert!(
        total.matched >= 150 && total.queries - total.matched >= 150,
        "{} of {}",
        total.matched,
        total.queries
    );
    assert!(r >= 0.998, "recall {r} at the default K");
}

#[test]
fn warehouse_walk_recall() {
    let world = World::builtin("warehouse").unwrap();
    let mut cam = Camera::new(&world);
    let mut rng = Rng(0xC0FFEE);
    let poses = grid_poses(&world.grid, 0.5);
    let mut exhaustive = ViewMemory::new(config(GlobalSearch::Exhaustive), W, H).unwrap();
    let mut indexed = ViewMemory::new(
        config(GlobalSearch::Indexed {
            candidates: DEFAULT_GLOBAL_CANDIDATES,
        }),
        W,
        H,
    )
    .unwrap();
    let (mut steps, mut agree, mut new, mut global) = (0, 0, 0, 0);
    // Twice through the grid positions (row by row), each time from random headings with
    // a yaw error; every 7th step lost (global lookup only). Both memories grow with the
    // exhaustive search's decisions, so every step compares the two on the same memory.
    for round in 0..2 {
        for (i, &[x, y]) in poses.iter().enumerate() {
            let image = cam.view(
                &world,
                Pose2::new(
                    x + rng.uniform(-0.1, 0.1),
                    y + rng.uniform(-0.1, 0.1),
                    rng.uniform(-PI, PI),
                ),
                rng.uniform(-0.17, 0.17),
            );
            let pose = ((i + round) % 7 != 0).then_some([x, y]);
            let truth = exhaustive.lookup(&image, pose).unwrap();
            let r = indexed.lookup(&image, pose).unwrap();
            steps += 1;
            if r.id == truth.id {
                agree += 1;
            } else {
                println!(
                    "warehouse walk, round {round} step {i}: exhaustive {:?} (SSIM {:?}), indexed {:?}",
                    truth.id, truth.best_similarity, r.id
                );
            }
            global += usize::from(truth.stats.global_search);
            if truth.id.is_none() {
                new += 1;
                exhaustive.insert(&image, pose).unwrap();
                indexed.insert(&image, pose).unwrap();
            }
        }
    }
    let recall = agree as f64 / steps as f64;
    println!(
        "warehouse walk: {steps} steps, {new} new views, {global} global passes; recall at K={DEFAULT_GLOBAL_CANDIDATES}: {recall:.4}"
    );
    assert!(new > 50 && global > 100, "{new} new, {global} global");
    // At most 1 step in 200 may differ: the misses are look-alikes scoring just above
    // the threshold (printed above).
    assert!(recall >= 0.995, "recall {recall}");
}
