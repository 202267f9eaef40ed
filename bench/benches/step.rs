//! One step of the model on warehouse maps of 100 to 100,000 states.
//!
//! - `full_step/N`: `Model::update` (infer, learn, grow, plan with 200 simulations and
//!   lookahead 14) right after the robot reached a neighbouring visited state.
//! - `belief_update/update_without_planning/N`: the same step with the planner reduced to
//!   one simulation of depth one, i.e. inference + learning + growth.
//!
//! Each timed step runs on a fresh clone of the prepared model; the clone and its drop
//! happen outside the timing. Run with `cargo bench -p aifnav-bench --bench step`.

use std::hint::black_box;
use std::time::Duration;

use aifnav_config::ModelParams;
use aifnav_experiments::step::{
    PreparedStep, planning_free_params, prepare_step, warehouse_params,
};
use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};

const SIZES: [usize; 4] = [100, 1_000, 10_000, 100_000];
const SEED: u64 = 42;

fn batch_size(n: usize) -> BatchSize {
    // Large models: one clone per timed step, so at most one extra model is alive.
    if n >= 100_000 {
        BatchSize::PerIteration
    } else {
        BatchSize::LargeInput
    }
}

fn bench_group(c: &mut Criterion, group: &str, id: &str, params: fn() -> ModelParams) {
    let mut g = c.benchmark_group(group);
    g.sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for n in SIZES {
        let t0 = std::time::Instant::now();
        let p: PreparedStep = prepare_step(params(), n, SEED);
        let built = t0.elapsed();
        eprintln!(
            "{group}/{n}: {} states ({} visited), built in {:.2} s, {:.0} bytes/state, step {} -> {} ({:?})",
            p.model.n_states(),
            p.model.n_visited(),
            built.as_secs_f64(),
            p.model.heap_bytes() as f64 / p.model.n_states() as f64,
            p.from,
            p.to,
            p.action,
        );
        let input = p.input();
        g.bench_with_input(BenchmarkId::new(id, n), &n, |b, _| {
            b.iter_batched(
                || p.model.clone(),
                |mut m| {
                    let d = m.update(black_box(&input));
                    // Returned so that the model is dropped outside the timing.
                    (m, black_box(d))
                },
                batch_size(n),
            );
        });
    }
    g.finish();
}

fn full_step(c: &mut Criterion) {
    bench_group(c, "full_step", "update", warehouse_params);
}

fn belief_update(c: &mut Criterion) {
    bench_group(
        c,
        "belief_update",
        "update_without_planning",
        planning_free_params,
    );
}

criterion_group!(benches, full_step, belief_update);
criterion_main!(benches);
