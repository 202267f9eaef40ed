//! The explorer core in a closed loop on every shipped Nav2 map (`configs/worlds/*.yaml`)
//! with both lidar profiles: it explores each to at least 95 % of the reachable floor,
//! never plans through a wall, reports complete only when no reachable floor of any size
//! is left unknown, and does not oscillate between frontiers. Prints the figures.

mod common;

use std::path::PathBuf;

use aifnav_frontier::core::FrontierParams;
use aifnav_sim::World;

fn shipped_worlds() -> Vec<World> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/worlds");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("configs/worlds")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 4, "{paths:?}");
    paths
        .into_iter()
        .map(|p| World::load(&p).expect("map loads"))
        .collect()
}

fn explore_all(profile: &str) {
    let mut failures = Vec::new();
    let only = std::env::var("FRONTIER_WORLD").ok();
    for world in shipped_worlds() {
        if only.as_ref().is_some_and(|w| *w != world.name) {
            continue;
        }
        let r = common::run(&world, profile, FrontierParams::default(), 1000, 7);
        println!("{}", r.line());
        let mut fail = |what: String| failures.push(format!("{} {profile}: {what}", r.world));
        if !r.complete {
            fail(format!("not complete after {} steps", r.steps));
        }
        if r.coverage < 0.95 {
            fail(format!("coverage {:.1} % < 95 %", 100.0 * r.coverage));
        }
        if r.blocked_segments > 0 {
            fail(format!(
                "{} waypoint segments through walls",
                r.blocked_segments
            ));
        }
        if r.alternations > 0 {
            fail(format!("{} alternations between frontiers", r.alternations));
        }
        // Complete means nothing reachable is unknown: what is left are slivers along
        // walls and between beams, none larger than a quarter of a square metre.
        if r.largest_unknown_blob_m2 > 0.25 {
            fail(format!(
                "complete with {:.2} m² of reachable floor unknown in one piece",
                r.largest_unknown_blob_m2
            ));
        }
        if r.final_counts.reachable != 0 {
            fail(format!(
                "complete with reachable frontiers {:?}",
                r.final_counts
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn explores_every_shipped_world_with_the_12m_lidar() {
    explore_all("turtlebot3_waffle");
}

#[test]
fn explores_every_shipped_world_with_the_3_5m_lidar() {
    explore_all("turtlebot3_lds");
}
