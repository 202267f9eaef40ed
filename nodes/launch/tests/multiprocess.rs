//! The in-process runtime against the multi-process stack (`aifnav explore`, four OS
//! processes over iceoryx2): the same seed gives the same trajectory, byte for byte, and
//! the multi-process lock-step gives it every time.

mod common;
use common::aifnav_exe;
use std::path::Path;
use std::time::Duration;

use aifnav_launch::supervisor::{ExploreConfig, run, run_in_process};

fn config(out: &Path, tag: &str) -> ExploreConfig {
    ExploreConfig {
        world: "mini_warehouse".into(),
        robot: "turtlebot3_lds".into(),
        start: None,
        max_distance: 400.0,
        max_steps: Some(15),
        stop_coverage: None,
        stop_on_complete: false,
        seed: 4,
        out: out.to_path_buf(),
        realtime: false,
        timeout: Duration::from_secs(100),
        prefix: Some(format!("aifnav_launch_{tag}_{}/", std::process::id())),
        progress: false,
        sim_args: Vec::new(),
        exe: Some(aifnav_exe()),
        planner: Default::default(),
        hold: false,
    }
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

#[test]
fn in_process_and_multi_process_runs_give_the_same_trajectory() {
    let inproc = tempfile::tempdir().unwrap();
    let s = run_in_process(&config(inproc.path(), "in")).unwrap();
    assert_eq!(s.stop_reason, "max_steps", "{s:?}");
    let trajectory = read(inproc.path(), "trajectory.csv");
    assert!(trajectory.lines().count() > 50, "{trajectory}");
    for i in 0..2 {
        let multi = tempfile::tempdir().unwrap();
        let m = run(&config(multi.path(), &format!("multi{i}"))).unwrap();
        assert_eq!(m.restarts, 0, "{m:?}");
        assert_eq!(m.stop_reason, "max_steps", "{m:?}");
        assert_eq!(
            read(multi.path(), "trajectory.csv"),
            trajectory,
            "multi-process run {i} differs from the in-process run"
        );
        assert_eq!(
            read(multi.path(), "coverage.csv"),
            read(inproc.path(), "coverage.csv")
        );
        assert_eq!(
            read(multi.path(), "sim_summary.json"),
            read(inproc.path(), "sim_summary.json")
        );
        assert_eq!(
            (m.steps, m.states, m.observations),
            (s.steps, s.states, s.observations)
        );
    }
}

/// A run that ends on the agent's own verdict ends at the same tick every time: the
/// simulator stops it at the end of the motion of the goal that came with the verdict
/// (the belief is published before its goal), in process and across processes alike.
#[test]
fn a_run_ending_on_the_verdict_replays_exactly() {
    // The mini warehouse with the 3.5 m lidar from its own start: explored fully, then
    // the verdict (83 steps).
    let verdict_config = |out: &Path, tag: &str| ExploreConfig {
        world: "mini_warehouse".into(),
        robot: "turtlebot3_lds".into(),
        start: None,
        max_steps: None,
        stop_on_complete: true,
        seed: 1,
        ..config(out, tag)
    };
    let inproc = tempfile::tempdir().unwrap();
    let s = run_in_process(&verdict_config(inproc.path(), "vin")).unwrap();
    assert_eq!(s.verdict, "complete", "{s:?}");
    let trajectory = read(inproc.path(), "trajectory.csv");
    for i in 0..2 {
        let multi = tempfile::tempdir().unwrap();
        let m = run(&verdict_config(multi.path(), &format!("vmulti{i}"))).unwrap();
        // No node crashed and was restarted on the way (that would show only as a
        // differing trajectory).
        assert_eq!(m.restarts, 0, "{m:?}");
        assert_eq!(m.verdict, "complete", "{m:?}");
        assert_eq!(
            read(multi.path(), "trajectory.csv"),
            trajectory,
            "multi-process run {i} ending on the verdict differs from the in-process run"
        );
        assert_eq!((m.steps, m.states), (s.steps, s.states));
    }
}
