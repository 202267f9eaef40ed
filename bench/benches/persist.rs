//! What persisting one step costs, on warehouse maps of 1,000 and 100,000 states, side by
//! side in one run (files in the target folder's tmp dir, on the build's disk: every write
//! is fsynced, so this measures the disk too).
//!
//! - `persist/whole_checkpoint/N`: what inference did before every goal until now — the
//!   whole node (`InferenceNode::save_checkpoint`: snapshot, write, fsync, rename, fsync
//!   of the folder). It is now the compaction, every 1000 steps by default and at
//!   shutdown.
//! - `persist/journal_step/N`: what it does now before every goal — the step's journal
//!   entry (its inputs, `persist::encode_entry`) appended and fdatasync'ed.
//! - `persist/view_append`: perception's cost per *new* view — a 256×64 working image
//!   appended to the view journal and fdatasync'ed (a known view costs nothing).
//!
//! Run with `cargo bench -p aifnav-bench --bench persist`.

use std::hint::black_box;
use std::time::Duration;

use aifnav_experiments::step::{PreparedStep, prepare_step, warehouse_params};
use aifnav_inference::MotionOutcome;
use aifnav_inference::adapter::{Entry, InferenceNode, StepRecord};
use aifnav_inference::persist::{STEP_JOURNAL, encode_entry};
use aifnav_perception::GrayImage;
use aifnav_perception::store::{VIEW_JOURNAL, ViewRecord, encode};
use aifnav_runtime::journal::Journal;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

const SIZES: [usize; 2] = [1_000, 100_000];
const SEED: u64 = 42;

fn dir() -> std::path::PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("persist_bench");
    std::fs::create_dir_all(&d).expect("bench folder");
    d
}

fn persist(c: &mut Criterion) {
    let dir = dir();
    let mut g = c.benchmark_group("persist");
    g.sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(4));
    for n in SIZES {
        let p: PreparedStep = prepare_step(warehouse_params(), n, SEED);
        let mut node = InferenceNode::with_model(p.model.clone());
        let ckpt = dir.join(format!("model_{n}.ckpt"));
        node.save_checkpoint(&ckpt).expect("checkpoint");
        eprintln!(
            "persist/{n}: {} states, checkpoint {} bytes",
            p.model.n_states(),
            std::fs::metadata(&ckpt).map(|m| m.len()).unwrap_or(0)
        );
        g.bench_with_input(BenchmarkId::new("whole_checkpoint", n), &n, |b, _| {
            b.iter(|| node.save_checkpoint(black_box(&ckpt)).expect("checkpoint"));
        });
        let entry = Entry::Step(StepRecord {
            seq: 1,
            observation: p.observation,
            free_distance: p.free_distance.clone(),
            sensor_range: p.map.sensor_range,
            odometry_delta: p.odometry_delta,
            motion: MotionOutcome::Reached,
            odom: [1.0, 2.0],
            heading_offset: 0.0,
            heading_error: Some(0.01),
        });
        let jpath = dir.join(format!("model_{n}.ckpt.journal"));
        let mut journal = Journal::create(&jpath, STEP_JOURNAL, 0).expect("journal");
        let mut lsn = 0u64;
        eprintln!(
            "persist/{n}: journal entry {} bytes",
            encode_entry(1, &entry).len() + 8
        );
        g.bench_with_input(BenchmarkId::new("journal_step", n), &n, |b, _| {
            b.iter(|| {
                lsn += 1;
                journal
                    .append(&encode_entry(lsn, black_box(&entry)))
                    .expect("append");
            });
        });
    }
    let image = GrayImage::from_fn(256, 64, |x, y| ((x * 7 + y * 13) % 251) as u8).expect("image");
    let mut views = Journal::create(&dir.join("views.journal"), VIEW_JOURNAL, 0).expect("journal");
    let mut buf = Vec::new();
    let mut id = 0u32;
    g.bench_function("view_append", |b| {
        b.iter(|| {
            encode(
                &ViewRecord::Stored {
                    id,
                    pose: Some([1.0, 2.0]),
                    image: image.clone(),
                },
                &mut buf,
            );
            id += 1;
            views.append(black_box(&buf)).expect("append");
        });
    });
    g.finish();
}

criterion_group!(benches, persist);
criterion_main!(benches);
