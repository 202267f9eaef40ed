//! The Tolman & Honzik detour experiment (SPEC §10) at reduced size: the dominant route
//! per condition, determinism, the `--json` shape, and a second layout.

use aifnav_experiments::rooms::{Condition, Layout};
use aifnav_experiments::tolman::TOLMAN_LAYOUT;
use aifnav_experiments::tolman::{self, RouteCounts, TolmanConfig, TolmanResult};

const AGENTS: usize = 4;
const RUNS: usize = 6;

fn config(seed: u64, threads: usize) -> TolmanConfig {
    TolmanConfig {
        agents: AGENTS,
        runs: RUNS,
        kidnap_every: 20,
        max_steps: 200,
        seed,
        threads,
        trace: false,
        ..TolmanConfig::default()
    }
}

fn describe(result: &TolmanResult) -> String {
    format!("{}\n{:?}", tolman::table(result), result)
}

/// `route` must be chosen more often than each other route and in at least half of all
/// runs, and fewer than half of the runs may fail.
fn assert_dominant(result: &TolmanResult, cond: Condition, route: u8) {
    let c: &RouteCounts = result.conditions.get(cond);
    assert_eq!(
        c.total() as usize,
        AGENTS * RUNS,
        "{cond}: every run is counted once\n{}",
        describe(result)
    );
    let counts = [c.route1, c.route2, c.route3];
    let mine = counts[route as usize - 1];
    for (i, &other) in counts.iter().enumerate() {
        if i + 1 != route as usize {
            assert!(
                mine > other,
                "{cond}: route {route} ({mine} runs) must beat route {} ({other} runs)\n{}",
                i + 1,
                describe(result)
            );
        }
    }
    assert!(
        (mine as usize) * 2 >= AGENTS * RUNS,
        "{cond}: route {route} taken in only {mine} of {} runs\n{}",
        AGENTS * RUNS,
        describe(result)
    );
    assert!(
        (c.failed as usize) * 2 < AGENTS * RUNS,
        "{cond}: {} of {} runs failed (must be under half)\n{}",
        c.failed,
        AGENTS * RUNS,
        describe(result)
    );
    assert_eq!(c.dominant(), Some(route), "{cond}\n{}", describe(result));
}

fn classic() -> Layout {
    Layout::parse(TOLMAN_LAYOUT).expect("the shipped maze parses")
}

#[test]
fn classic_maze_route_choice_follows_the_blocks() {
    let (result, records) = tolman::run(&classic(), &config(1, AGENTS));
    assert_eq!(records.len(), AGENTS);
    assert_dominant(&result, Condition::None, 1);
    assert_dominant(&result, Condition::BlockA, 2);
    assert_dominant(&result, Condition::BlockB, 3);
}

#[test]
fn after_meeting_block_b_most_agents_take_route_3_directly() {
    let (result, records) = tolman::run(&classic(), &config(1, AGENTS));
    let i = result.insight;
    assert_eq!(
        i.never_met_block_b, 0,
        "every agent tries the door of B in block_b: {i:?}"
    );
    assert_eq!(
        i.decided() + i.undecided + i.never_met_block_b,
        AGENTS as u32,
        "one verdict per agent: {i:?}"
    );
    assert!(
        i.route3_share() >= 0.8,
        "insight: route 3 chosen directly by {:.0}% of the agents (target 80%): {i:?}\n{records:?}",
        100.0 * i.route3_share()
    );
}

#[test]
fn same_seed_same_result_whatever_the_threads() {
    let layout = classic();
    let (a, ra) = tolman::run(&layout, &config(7, 1));
    let (b, rb) = tolman::run(&layout, &config(7, AGENTS));
    assert_eq!(a, b, "same seed, different thread counts");
    assert_eq!(ra, rb, "per-run records differ between identical runs");
}

#[test]
fn json_output_has_exactly_the_documented_keys() {
    // A tiny run: the shape does not depend on the numbers.
    let cfg = TolmanConfig {
        agents: 1,
        runs: 1,
        max_steps: 30,
        ..config(3, 1)
    };
    let (result, _) = tolman::run(&classic(), &cfg);
    let v = serde_json::to_value(&result).expect("the result serialises");
    let top = v.as_object().expect("an object");
    assert_eq!(top.keys().collect::<Vec<_>>(), ["conditions", "insight"]);
    let insight = top["insight"].as_object().expect("insight is an object");
    let mut ikeys: Vec<&str> = insight.keys().map(String::as_str).collect();
    ikeys.sort_unstable();
    assert_eq!(
        ikeys,
        [
            "never_met_block_b",
            "route1",
            "route2",
            "route3",
            "undecided"
        ]
    );
    let agents: u64 = insight.values().filter_map(|n| n.as_u64()).sum();
    assert_eq!(agents, 1, "insight counts each agent once: {insight:?}");
    let conds = top["conditions"]
        .as_object()
        .expect("conditions is an object");
    let mut names: Vec<&str> = conds.keys().map(String::as_str).collect();
    names.sort_unstable();
    assert_eq!(names, ["block_a", "block_b", "none"]);
    for (name, c) in conds {
        let c = c.as_object().expect("route counts are an object");
        let mut keys: Vec<&str> = c.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            ["failed", "route1", "route2", "route3"],
            "keys of conditions.{name}: {c:?}"
        );
        for (k, n) in c {
            assert!(n.is_u64(), "conditions.{name}.{k} = {n} is not a count");
        }
        let total: u64 = c.values().filter_map(|n| n.as_u64()).sum();
        assert_eq!(total, 1, "conditions.{name}: one run");
    }
    // And the JSON text itself round-trips to the same value.
    let text = serde_json::to_string(&result).unwrap();
    let back: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(back, v);
}

/// The classic maze mirrored left to right (route 3 runs up the east side, route 2 on the
/// west), one row taller: another layout file in the same format.
const MIRRORED: &str = include_str!("../mazes/tolman_mirrored.txt");

#[test]
fn another_layout_runs_and_shows_the_same_detours() {
    let layout = Layout::parse(MIRRORED).expect("the mirrored maze parses");
    assert_eq!(layout.start(), (10, 4));
    assert_eq!(layout.goal(), (1, 4));
    let (result, _) = tolman::run(&layout, &config(11, AGENTS));
    assert_dominant(&result, Condition::None, 1);
    assert_dominant(&result, Condition::BlockA, 2);
    assert_dominant(&result, Condition::BlockB, 3);
}
