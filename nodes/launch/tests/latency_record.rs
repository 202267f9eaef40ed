//! The per-decision record of a run as processes (`latency.csv`, `latency.png`): one row
//! a decision, host-clock latencies, state counts as the beliefs gave them, the nodes'
//! resident memory; and none from a run in process, whose clock is simulated.

mod common;
use common::aifnav_exe;
use std::path::Path;
use std::time::Duration;

use aifnav_launch::decisions::{LATENCY_CSV, LATENCY_HEADER, LATENCY_PNG};
use aifnav_launch::supervisor::{ExploreConfig, run, run_in_process};

fn config(out: &Path, tag: &str, steps: u64) -> ExploreConfig {
    ExploreConfig {
        world: "mini_warehouse".into(),
        robot: "turtlebot3_lds".into(),
        start: None,
        max_distance: 400.0,
        max_steps: Some(steps),
        stop_coverage: None,
        stop_on_complete: false,
        seed: 2,
        out: out.to_path_buf(),
        realtime: false,
        timeout: Duration::from_secs(100),
        prefix: Some(format!(
            "aifnav_latency_record_{tag}_{}/",
            std::process::id()
        )),
        progress: false,
        sim_args: Vec::new(),
        exe: Some(aifnav_exe()),
        planner: Default::default(),
        hold: false,
    }
}

/// The fields of `latency.csv`'s rows, by column name.
fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join(LATENCY_CSV)).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(LATENCY_HEADER));
    let names: Vec<&str> = LATENCY_HEADER.split(',').collect();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), names.len(), "{l}");
            names
                .iter()
                .zip(f)
                .map(|(n, v)| (n.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, name: &str) -> f64 {
    row[name]
        .parse()
        .unwrap_or_else(|e| panic!("{name} = {:?}: {e}", row[name]))
}

#[test]
fn a_run_as_processes_records_every_decision_with_its_latency_and_memory() {
    let dir = tempfile::tempdir().unwrap();
    let s = run(&config(dir.path(), "multi", 40)).unwrap();
    assert_eq!(
        (s.restarts, s.stop_reason.as_str()),
        (0, "max_steps"),
        "{s:?}"
    );
    let rows = rows(dir.path());
    // One row a decision: every step of the run, in order.
    assert_eq!(rows.len() as u64, s.steps, "{s:?}");
    let record = s
        .decision_record
        .expect("a run as processes keeps a record");
    assert_eq!(record.decisions, rows.len());
    let mut last_states = 0.0;
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(num(r, "decision"), (i + 1) as f64);
        assert_eq!(num(r, "step"), (i + 1) as f64, "{r:?}");
        let total = num(r, "sensor_to_goal_ms");
        let (obs, inf) = (num(r, "observation_ms"), num(r, "inference_ms"));
        assert!(total > 0.0 && obs > 0.0 && inf > 0.0, "{r:?}");
        // The two hops make up the chain (each rounded to 0.1 µs in the file).
        assert!((obs + inf - total).abs() < 1e-3, "{r:?}");
        let states = num(r, "states");
        assert!(states >= last_states && states > 0.0, "{r:?}");
        last_states = states;
        for m in ["rss_perception_kb", "rss_planner_kb", "anon_planner_kb"] {
            assert!(num(r, m) > 0.0, "{m}: {r:?}");
        }
        // The four nodes together hold more than either of two of them.
        assert!(
            num(r, "rss_nodes_kb") > num(r, "rss_perception_kb") + num(r, "rss_planner_kb"),
            "{r:?}"
        );
    }
    assert_eq!(record.states_last as f64, last_states);
    assert_eq!(
        record.states_last, s.states,
        "the last belief against the model left"
    );
    let png = image::open(dir.path().join(LATENCY_PNG)).unwrap();
    assert_eq!((png.width(), png.height()), (1400, 1140));
}

#[test]
fn a_run_in_process_draws_no_latency_and_leaves_none_of_an_earlier_run() {
    let dir = tempfile::tempdir().unwrap();
    for f in [LATENCY_CSV, LATENCY_PNG] {
        std::fs::write(dir.path().join(f), "an earlier run's").unwrap();
    }
    let s = run_in_process(&config(dir.path(), "in", 10)).unwrap();
    assert!(s.steps > 0 && s.decision_record.is_none(), "{s:?}");
    for f in [LATENCY_CSV, LATENCY_PNG] {
        assert!(!dir.path().join(f).exists(), "{f} left behind");
    }
}
