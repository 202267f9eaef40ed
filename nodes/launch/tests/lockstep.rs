//! The in-process lock-step runtime: the same seed gives the same run, a recording replays
//! bit for bit, and a damaged recording is refused. Short runs on the mini warehouse.

use std::path::Path;

use aifnav_launch::lockstep::{Hosts, RunSpec, Runtime, Target, run};
use aifnav_launch::record::{RECORDING_FILE, Recorder};
use aifnav_launch::replay::{Recording, ReplayError, ReplayOptions, ReplayOutcome, replay};
use aifnav_launch::supervisor::{ExploreConfig, Planner, run_in_process, run_in_process_with};

fn spec(seed: u64, steps: u64) -> RunSpec {
    RunSpec {
        stop_on_complete: false,
        world: "mini_warehouse".into(),
        robot: "turtlebot3_lds".into(),
        start: None,
        seed,
        scenario: None,
        max_steps: steps,
        max_distance: 400.0,
        stop_coverage: None,
        planner: Default::default(),
    }
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

/// `summary.json` of the CLI's in-process run, without what the wall clock measured (the
/// run's time and the nodes' compute, see [`compute_rows`]).
fn summary_without_wall_time(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&read(dir, "summary.json")).unwrap();
    let o = v.as_object_mut().unwrap();
    let wall = o.remove("wall_time_s");
    assert!(wall.is_some(), "summary.json has no wall_time_s: {v}");
    let compute = o.remove("compute").expect("summary.json has no compute");
    let steps = o["steps"].as_u64().unwrap();
    assert_eq!(
        compute["planner"]["samples"].as_u64(),
        Some(steps),
        "{compute}"
    );
    v
}

/// `compute.csv` of an in-process run: `(step, states, perception_ms, planner_ms)`,
/// checked to hold one row per decision in step order, each with a time of each node.
fn compute_rows(dir: &Path) -> Vec<(u64, u32, f64, f64)> {
    let text = read(dir, "compute.csv");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("step,states,perception_ms,planner_ms"));
    let rows: Vec<(u64, u32, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 4, "{l}");
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            )
        })
        .collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.0, i as u64 + 1, "row {i}: {r:?}");
        assert!(
            r.2 > 0.0 && r.3 > 0.0,
            "row {i} without a node's time: {r:?}"
        );
    }
    rows
}

fn explore_config(dir: &Path, seed: u64, steps: u64) -> ExploreConfig {
    ExploreConfig {
        world: "mini_warehouse".into(),
        robot: "turtlebot3_lds".into(),
        start: None,
        max_distance: 400.0,
        max_steps: Some(steps),
        stop_coverage: None,
        stop_on_complete: false,
        seed,
        out: dir.to_path_buf(),
        realtime: false,
        timeout: std::time::Duration::from_secs(100),
        prefix: None,
        progress: false,
        sim_args: Vec::new(),
        exe: None,
        planner: Default::default(),
        hold: false,
    }
}

/// Asserts that two runs wrote the same trajectory (of some length), coverage and
/// summaries; returns the trajectory.
fn assert_same_files(a: &Path, b: &Path) -> String {
    let traj = read(a, "trajectory.csv");
    assert!(traj.lines().count() > 50, "{traj}");
    assert_eq!(traj, read(b, "trajectory.csv"));
    for f in ["coverage.csv", "sim_summary.json"] {
        assert_eq!(read(a, f), read(b, f), "{f} differs");
    }
    assert_eq!(summary_without_wall_time(a), summary_without_wall_time(b));
    traj
}

#[test]
fn the_same_seed_gives_byte_identical_trajectory_and_summary() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sa = run_in_process(&explore_config(a.path(), 5, 12)).unwrap();
    let sb = run_in_process(&explore_config(b.path(), 5, 12)).unwrap();
    assert_eq!(sa.steps, 12, "{sa:?}");
    assert_eq!(sa.stop_reason, "max_steps");
    assert_eq!((sb.steps, sb.states), (sa.steps, sa.states));
    assert!(sa.distance_m > 1.0, "the robot hardly moved: {sa:?}");
    let traj = assert_same_files(a.path(), b.path());
    for f in ["map.png", "coverage.png", "model.ckpt", RECORDING_FILE] {
        assert!(a.path().join(f).is_file(), "{f} missing");
    }
    let rows = compute_rows(a.path());
    assert_eq!(rows.len() as u64, sa.steps);
    assert_eq!(rows.last().map(|r| r.1), Some(sa.states));
    assert!(
        rows.windows(2).all(|w| w[0].1 <= w[1].1),
        "states shrank: {rows:?}"
    );
    // Another seed is another run (the comparison can fail).
    let c = tempfile::tempdir().unwrap();
    run_in_process(&explore_config(c.path(), 6, 12)).unwrap();
    assert_ne!(traj, read(c.path(), "trajectory.csv"));
}

fn frontier_config(dir: &Path, seed: u64, steps: u64) -> ExploreConfig {
    ExploreConfig {
        planner: Planner::Frontier,
        ..explore_config(dir, seed, steps)
    }
}

#[test]
fn a_run_without_recording_writes_everything_else() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sa = run_in_process(&explore_config(a.path(), 5, 12)).unwrap();
    let sb = run_in_process_with(&explore_config(b.path(), 5, 12), false).unwrap();
    assert!(!b.path().join(RECORDING_FILE).exists());
    assert_same_files(a.path(), b.path());
    assert_eq!(compute_rows(b.path()).len() as u64, sb.steps);
    assert_eq!((sb.steps, sb.states), (sa.steps, sa.states));
}

#[test]
fn frontier_runs_in_process_are_byte_identical_and_replay() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sa = run_in_process(&frontier_config(a.path(), 5, 10)).unwrap();
    let sb = run_in_process(&frontier_config(b.path(), 5, 10)).unwrap();
    assert_eq!((sa.planner.as_str(), sa.steps), ("frontier", 10), "{sa:?}");
    assert_eq!(sa.stop_reason, "max_steps");
    assert!(sa.distance_m > 1.0, "the robot hardly moved: {sa:?}");
    assert_eq!(sb.steps, sa.steps);
    let traj = assert_same_files(a.path(), b.path());
    // The frontier explorer keeps no checkpoint.
    assert!(!a.path().join("model.ckpt").exists());
    // The recording names its planner and replays bit for bit.
    let file = a.path().join(RECORDING_FILE);
    let rec = Recording::open(&file).unwrap();
    assert_eq!(rec.spec.planner, Planner::Frontier);
    match rec.replay(ReplayOptions::default()).unwrap() {
        ReplayOutcome::Identical { inputs, recorded } => {
            assert_eq!(inputs, recorded);
            assert!(inputs > 100, "{inputs} inputs");
        }
        other => panic!("the frontier run did not replay: {other}"),
    }
    // Another seed is another run (the comparison can fail).
    let c = tempfile::tempdir().unwrap();
    run_in_process(&frontier_config(c.path(), 6, 10)).unwrap();
    assert_ne!(traj, read(c.path(), "trajectory.csv"));
}

#[test]
fn an_in_process_frontier_run_ends_on_its_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let s = run_in_process(&frontier_config(dir.path(), 1, 300)).unwrap();
    assert_eq!(s.stop_reason, "complete", "{s:?}");
    assert!(s.steps < 300, "{s:?}");
    // The recording's end record keeps why the run ended.
    let rec = Recording::open(&dir.path().join(RECORDING_FILE)).unwrap();
    assert_eq!(rec.stop_reason, "complete");
}

#[test]
fn a_recording_replays_bit_for_bit_and_can_stop_at_a_step() {
    let dir = tempfile::tempdir().unwrap();
    let report = run(&spec(2, 8), dir.path(), true).unwrap();
    let file = report.recording.clone().unwrap();
    assert!(report.inputs > 100, "{report:?}");
    let outcome = replay(&file, ReplayOptions::default()).unwrap();
    assert_eq!(
        outcome,
        ReplayOutcome::Identical {
            inputs: report.inputs,
            recorded: report.inputs
        }
    );
    assert_eq!(
        outcome.to_string(),
        format!("replayed {} inputs bit for bit", report.inputs)
    );
    let part = replay(
        &file,
        ReplayOptions {
            until_step: Some(40),
        },
    )
    .unwrap();
    assert_eq!(
        part,
        ReplayOutcome::Identical {
            inputs: 41,
            recorded: report.inputs
        }
    );
}

#[test]
fn a_replay_that_differs_names_the_step_adapter_and_message() {
    // Inputs and outputs of a seed-2 run, filed under seed 3: the fresh simulator's lidar
    // noise differs from the first tick on.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(RECORDING_FILE);
    let cfg = spec(2, 3).node_config(Some(dir.path())).unwrap();
    let recorder = Recorder::create(&path, &spec(3, 3)).unwrap();
    let mut rt = Runtime::new(
        Hosts::new(&cfg, Default::default()).unwrap(),
        Some(recorder),
    );
    rt.run().unwrap();
    rt.finish(dir.path(), 2).unwrap();
    match replay(&path, ReplayOptions::default()).unwrap() {
        ReplayOutcome::Diverged(d) => {
            assert_eq!((d.step, d.adapter, d.input), (0, Target::Sim, "start"));
            assert!(d.detail.contains("scan"), "{d}");
        }
        other => panic!("expected a divergence, got {other}"),
    }
}

#[test]
fn corrupted_and_truncated_recordings_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = run(&spec(2, 3), dir.path(), true)
        .unwrap()
        .recording
        .unwrap();
    let bytes = std::fs::read(&file).unwrap();

    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = replay(&truncated, ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, ReplayError::Incomplete { .. }), "{e}");
    assert!(e.to_string().contains("truncated.mcap"), "{e}");

    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x5a;
    let corrupted = dir.path().join("corrupted.mcap");
    std::fs::write(&corrupted, &flipped).unwrap();
    let e = replay(&corrupted, ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, ReplayError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("corrupted"), "{e}");

    let text = dir.path().join("text.mcap");
    std::fs::write(&text, "not a recording").unwrap();
    let e = replay(&text, ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, ReplayError::Incomplete { .. }), "{e}");
}
