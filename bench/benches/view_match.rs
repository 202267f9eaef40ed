//! Global view matching at scale (issue 9): a query that matches no stored view, looked up
//! with the pose unknown (the global pass over the whole memory, as when lost or at a new
//! place with no local match), against 1,000 / 10,000 / 100,000 stored 256×64 views:
//!
//! - `view_match/indexed/N`: `ViewMemory::lookup` with the default
//!   `GlobalSearch::Indexed` (descriptor of the query, scan of N descriptors, top-K, K
//!   SSIM shift searches with exact pruning);
//! - `view_match/exhaustive/N`: the same lookup with `GlobalSearch::Exhaustive` (every
//!   view by SSIM, ordered by mean/std, pruning on), for N ≤ 10,000 only: it grows
//!   linearly (about 2 ms a view on these panoramas), so 100,000 would take minutes per
//!   lookup;
//! - `index/scan_N`: `GlobalIndex::nearest` alone (the scan and the top-K);
//! - `index/describe`: one descriptor of a 256×64 view.
//!
//! Stored views: panoramas rendered by the simulator at random free poses of the
//! warehouse, tolman and mini_warehouse worlds (5,000 renders); beyond that, copies of
//! them rolled by a random number of columns (another heading, > 8 columns away: SSIM sees
//! another view, the descriptor the same) with a random gain and sensor noise. The query:
//! a rendering in the house, which the setup checks matches nothing. Bytes per stored view
//! (index and full view) are printed. Run with
//! `cargo bench -p aifnav-bench --bench view_match` (about 1.6 GB of memory at 100,000).

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Duration;

use aifnav_perception::core::index::PARALLEL_SCAN_MIN;
use aifnav_perception::{
    Describer, GlobalIndex, GlobalSearch, GrayImage, MatcherConfig, PanoramaConfig, PanoramaRef,
    PixelFormat, Preprocessor, ViewMemory,
};
use aifnav_sim::{CellState, PanoramaParams, PanoramaRenderer, Pose2, World};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const W: usize = 256;
const H: usize = 64;
const SIZES: [usize; 3] = [1_000, 10_000, 100_000];
const RENDERS: usize = 5_000;

/// The matcher as the perception node configures it by default.
fn config(global: GlobalSearch) -> MatcherConfig {
    MatcherConfig {
        local_radius: 2.0,
        global,
        ..MatcherConfig::default()
    }
}

struct Camera {
    world: World,
    renderer: PanoramaRenderer,
    pre: Preprocessor,
}

impl Camera {
    fn new(name: &str) -> Self {
        let world = World::builtin(name).expect("shipped world");
        let renderer =
            PanoramaRenderer::new(&world.grid, PanoramaParams::default()).expect("renderer");
        let pre = Preprocessor::new(PanoramaConfig {
            out_width: W,
            out_height: H,
            column0_offset: -PI / renderer.params().width as f64,
            ..PanoramaConfig::default()
        })
        .expect("preprocessor");
        Self {
            world,
            renderer,
            pre,
        }
    }

    /// A working image at a random free pose (0.25 m clearance).
    fn random_view(&mut self, rng: &mut ChaCha8Rng) -> GrayImage {
        let g = &self.world.grid;
        let (ex, ey) = g.extent();
        let o = g.origin();
        loop {
            let (x, y) = (
                o.x + rng.random::<f64>() * ex,
                o.y + rng.random::<f64>() * ey,
            );
            let free = (0..8).all(|i| {
                let a = i as f64 * PI / 4.0;
                g.state_at(x + 0.25 * a.cos(), y + 0.25 * a.sin()) == CellState::Free
            });
            if !free {
                continue;
            }
            let pose = Pose2::new(x, y, rng.random_range(-PI..PI));
            let p = self.renderer.render(g, &[], &pose);
            let pano = PanoramaRef::new(
                &p.data,
                p.width as usize,
                p.height as usize,
                PixelFormat::Rgb8,
            )
            .expect("rendered size");
            return self.pre.process(pano, pose.yaw).expect("preprocess");
        }
    }
}

/// `n` stored views: the renders, then perturbed copies.
fn stored_views(n: usize, renders: &[GrayImage], rng: &mut ChaCha8Rng) -> Vec<GrayImage> {
    (0..n)
        .map(|i| {
            let base = &renders[i % renders.len()];
            if i < renders.len() {
                return base.clone();
            }
            let rolled = base.rolled(rng.random_range(9..(W as i64 - 8)) as isize);
            let gain: f64 = rng.random_range(0.9..1.1);
            let mut out = rolled.clone();
            for p in out.pixels_mut() {
                let noise: f64 = rng.random_range(-3.0..3.0);
                *p = (f64::from(*p) * gain + noise).round().clamp(0.0, 255.0) as u8;
            }
            out
        })
        .collect()
}

fn bench_view_match(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut cams: Vec<Camera> = ["warehouse", "tolman", "mini_warehouse"]
        .into_iter()
        .map(Camera::new)
        .collect();
    let renders: Vec<GrayImage> = (0..RENDERS)
        .map(|i| {
            let k = [0, 0, 1, 2][i % 4];
            cams[k].random_view(&mut rng)
        })
        .collect();
    let query = Camera::new("house").random_view(&mut rng);
    let all = stored_views(*SIZES.iter().max().expect("sizes"), &renders, &mut rng);
    drop(renders);

    let mut describer = Describer::new(W, H).expect("describer");
    let mut qd = Vec::new();
    describer.describe(&query, &mut qd).expect("describe");
    let mut g = c.benchmark_group("index");
    g.bench_function("describe", |b| {
        b.iter(|| {
            describer
                .describe(black_box(&query), &mut qd)
                .expect("describe")
        })
    });
    let mut descs = Vec::new();
    let mut index = GlobalIndex::new(describer.len()).expect("index");
    let mut out = Vec::new();
    let k = match MatcherConfig::default().global {
        GlobalSearch::Indexed { candidates } => candidates,
        GlobalSearch::Exhaustive => unreachable!("the default is indexed"),
    };
    for &n in &SIZES {
        while index.len() < n {
            describer
                .describe(&all[index.len()], &mut descs)
                .expect("describe");
            index.push(&descs).expect("push");
        }
        for threads in [1, 2] {
            index.set_threads(threads).expect("threads");
            // One thread keeps the benchmark's old name, so baselines still compare.
            let name = match threads {
                1 => format!("scan_{n}"),
                t => format!("scan_{n}_{t}threads"),
            };
            if threads > 1 && n < PARALLEL_SCAN_MIN {
                continue;
            }
            g.bench_function(name, |b| {
                b.iter(|| {
                    index
                        .nearest(black_box(&qd), k, |_| false, &mut out)
                        .expect("nearest");
                    out.len()
                })
            });
        }
    }
    g.finish();
    drop(index);

    let mut g = c.benchmark_group("view_match");
    g.sample_size(10).warm_up_time(Duration::from_secs(1));
    let mut memory = ViewMemory::new(config(GlobalSearch::Exhaustive), W, H).expect("memory");
    for &n in &SIZES {
        while memory.len() < n {
            let v = &all[memory.len()];
            memory.insert(v, None).expect("insert");
        }
        for (name, global) in [
            ("indexed", MatcherConfig::default().global),
            ("exhaustive", GlobalSearch::Exhaustive),
        ] {
            if global == GlobalSearch::Exhaustive && n > 10_000 {
                continue;
            }
            memory.set_global_search(global).expect("valid mode");
            let r = memory.lookup(&query, None).expect("lookup");
            assert_eq!(r.id, None, "the query must match no stored view");
            println!(
                "view_match/{name}/{n}: {} SSIM comparisons ({} pruned), best SSIM {:?}; \
                 {} B of index + {} B of full view per stored view",
                r.stats.comparisons,
                r.stats.pruned,
                r.best_similarity,
                memory.index_bytes_per_view(),
                W * H
            );
            g.bench_function(format!("{name}/{n}"), |b| {
                b.iter(|| memory.lookup(black_box(&query), None).expect("lookup"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_view_match);
criterion_main!(benches);
