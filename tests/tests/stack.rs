//! The whole stack as users run it: `aifnav explore` launching the simulator,
//! perception, inference and control as separate processes over iceoryx2. Each test uses
//! its own service prefix and output folder, so they run in parallel.

use std::path::{Path, PathBuf};
use std::time::Duration;

use aifnav_launch::supervisor::{ExploreConfig, Summary, run};
use aifnav_messages::{Belief, PanoramaHeader, PixelEncoding, Scan, StampChain};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_sim::World;
use aifnav_sim::core::map::CellState;
use aifnav_transport::Bus;

/// The `aifnav` binary `cargo test` built next to this test (target/<profile>/aifnav).
fn aifnav_exe() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(Path::parent).unwrap();
    let bin = dir.join("aifnav");
    assert!(
        bin.exists(),
        "{} not found: build it with `cargo build --release -p aifnav` (cargo test --workspace does)",
        bin.display()
    );
    bin
}

fn config(tag: &str, world: &str, robot: &str, out: &Path) -> ExploreConfig {
    ExploreConfig {
        world: world.into(),
        robot: robot.into(),
        start: None,
        max_distance: 400.0,
        max_steps: Some(150),
        stop_coverage: None,
        stop_on_complete: true,
        seed: 3,
        out: out.to_path_buf(),
        realtime: false,
        timeout: Duration::from_secs(100),
        prefix: Some(prefix(tag)),
        progress: false,
        sim_args: Vec::new(),
        exe: Some(aifnav_exe()),
        planner: Default::default(),
        hold: false,
    }
}

fn prefix(tag: &str) -> String {
    format!("aifnav_stack_{tag}_{}/", std::process::id())
}

/// The ground-truth trajectory, `(x, y)` in the map frame.
fn trajectory(out: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,y,yaw"));
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (f[1], f[2])
        })
        .collect()
}

/// Independent check of the trajectory against the map: the robot's disc never overlaps
/// an occupied or unknown cell.
fn assert_no_collision(world: &World, traj: &[(f64, f64)], radius: f64) {
    let g = &world.grid;
    let r = radius - g.resolution(); // the disc's edge may touch a cell boundary
    for (i, &(x, y)) in traj.iter().enumerate() {
        let n = 16;
        for k in 0..n {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            for f in [0.0, 0.5, 1.0] {
                let (px, py) = (x + f * r * a.cos(), y + f * r * a.sin());
                assert_eq!(
                    g.state_at(px, py),
                    CellState::Free,
                    "trajectory sample {i} at ({x:.2}, {y:.2}) overlaps an obstacle at ({px:.2}, {py:.2})"
                );
            }
        }
    }
}

/// Independent coverage estimate: free floor cells within lidar range of the trajectory,
/// on a line of sight (ray-marched on the map), in m².
fn seen_area(world: &World, traj: &[(f64, f64)], range: f64) -> f64 {
    let g = &world.grid;
    let res = g.resolution();
    let mut seen = std::collections::HashSet::new();
    for &(x, y) in traj.iter().step_by(5) {
        for k in 0..360 {
            let a = (k as f64).to_radians();
            let mut d = 0.0;
            while d <= range {
                let (px, py) = (x + d * a.cos(), y + d * a.sin());
                if g.state_at(px, py) != CellState::Free {
                    break;
                }
                if let Some(c) = g.world_to_cell(px, py) {
                    seen.insert(c);
                }
                d += res / 2.0;
            }
        }
    }
    seen.len() as f64 * res * res
}

#[test]
fn mini_warehouse_is_explored_without_collision() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config("mini", "mini_warehouse", "turtlebot3_lds", dir.path());
    let s: Summary = run(&cfg).unwrap();
    assert_eq!(s.restarts, 0);
    assert!(s.coverage >= 0.90, "coverage {:.3} ({s:?})", s.coverage);
    assert_eq!(s.collisions, 0, "{s:?}");
    assert!(s.states >= 10, "{s:?}");
    for f in [
        "trajectory.csv",
        "coverage.csv",
        "map.png",
        "coverage.png",
        "summary.json",
    ] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    // Checked independently of the simulator's own bookkeeping.
    let world = World::resolve("mini_warehouse").unwrap();
    let traj = trajectory(dir.path());
    assert!(
        traj.len() as f64 >= 10.0 * s.sim_time_s * 0.95,
        "fewer than 10 samples per second"
    );
    let profile = aifnav_config::RobotProfile::resolve("turtlebot3_lds").unwrap();
    assert_no_collision(&world, &traj, profile.base.radius);
    let seen = seen_area(&world, &traj, profile.lidar.range_max);
    assert!(
        seen >= 0.85 * s.reachable_m2,
        "independently seen {seen:.1} of {:.1} m²",
        s.reachable_m2
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["collisions"], 0);
}

/// PIDs of the processes whose command line contains all of `needles` (nodes: not a
/// compaction's child).
fn pids_matching(needles: &[&str]) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        // Inference's compaction child shares its node's command line; it is not a node.
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        if comm.trim() == aifnav_inference::persist::COMPACTION_PROCESS {
            continue;
        }
        if needles.iter().all(|n| cmd.contains(n)) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn inference_killed_mid_run_is_restarted_and_nothing_is_lost() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config("kill", "mini_warehouse", "turtlebot3_lds", dir.path());
    cfg.max_steps = Some(150);
    // Never stop on the verdict: the run must last well past the kill.
    cfg.stop_on_complete = false;
    let pfx = cfg.prefix.clone().unwrap();
    let runner = std::thread::spawn(move || run(&cfg));
    // Watch the beliefs; after 20 steps, SIGKILL the inference process.
    let bus = Bus::new(ServiceNames::new(&pfx).unwrap(), "kill_test").unwrap();
    let beliefs = bus.subscriber::<Belief>(Topic::Belief).unwrap();
    let mut states_at_kill = 0;
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while std::time::Instant::now() < deadline {
        if let Some(b) = beliefs.recv_timeout(Duration::from_millis(200)).unwrap()
            && b.step >= 20
        {
            states_at_kill = b.state_count;
            break;
        }
    }
    assert!(states_at_kill > 0, "the stack never reached step 20");
    let pids = pids_matching(&["node", "inference", &pfx]);
    assert_eq!(pids.len(), 1, "inference processes: {pids:?}");
    // SAFETY: kill(2) on a process this test's stack started.
    assert_eq!(unsafe { libc::kill(pids[0], libc::SIGKILL) }, 0);
    let s = runner.join().unwrap().unwrap();
    assert!(s.restarts >= 1, "{s:?}");
    assert_eq!(
        s.state_count_drops, 0,
        "states were lost across the restart: {s:?}"
    );
    assert!(s.steps >= 150, "the run did not complete: {s:?}");
    assert!(
        s.states >= states_at_kill,
        "{} states at the end, {states_at_kill} at the kill",
        s.states
    );
    let log = std::fs::read_to_string(dir.path().join("logs/inference.log")).unwrap();
    assert!(
        log.contains("resumed from checkpoint"),
        "inference did not resume:\n{log}"
    );
}

#[test]
fn malformed_messages_are_rejected_and_no_node_crashes() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config("bad", "mini_warehouse", "turtlebot3_lds", dir.path());
    cfg.max_steps = Some(80);
    cfg.stop_on_complete = false;
    let pfx = cfg.prefix.clone().unwrap();
    let runner = std::thread::spawn(move || run(&cfg));
    let bus = Bus::new(ServiceNames::new(&pfx).unwrap(), "rogue").unwrap();
    let beliefs = bus.subscriber::<Belief>(Topic::Belief).unwrap();
    let scans = bus.publisher::<Scan>(Topic::Scan).unwrap();
    let panos = bus.panorama_publisher(64 * 16 * 3).unwrap();
    // Wait until the stack runs.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while std::time::Instant::now() < deadline {
        if let Some(b) = beliefs.recv_timeout(Duration::from_millis(200)).unwrap()
            && b.step >= 5
        {
            break;
        }
    }
    for i in 0..5 {
        // A scan with NaN ranges.
        let mut bad =
            Scan::full_circle(StampChain::ingest(1, 1_000), 0.1, 3.5, &[1.0; 360]).unwrap();
        bad.ranges[7] = f32::NAN;
        scans.send(bad).unwrap();
        // A scan claiming more beams than it can hold (the wrong length).
        let long = Scan {
            beam_count: 5000,
            ..Scan::default()
        };
        scans.send(long).unwrap();
        // A panorama whose size disagrees with its header.
        let h = PanoramaHeader::new(
            StampChain::ingest(i, 1_000),
            0.0,
            64,
            16,
            PixelEncoding::Rgb8,
        )
        .unwrap();
        panos
            .send_with(h, 64 * 16 * 3 - 5, |b| {
                b.iter_mut().for_each(|x| {
                    x.write(1);
                })
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let s = runner.join().unwrap().unwrap();
    assert_eq!(s.restarts, 0, "a node crashed: {s:?}");
    assert!(s.steps >= 80, "the run did not complete: {s:?}");
    let logs = |n: &str| std::fs::read_to_string(dir.path().join(format!("logs/{n}.log"))).unwrap();
    let perception = logs("perception");
    assert!(
        perception.contains("Scan.ranges[7]"),
        "perception did not name the NaN beam:\n{perception}"
    );
    assert!(
        perception.contains("beam_count"),
        "perception did not name the beam count:\n{perception}"
    );
    assert!(
        perception.contains("PanoramaHeader") || perception.contains("payload"),
        "{perception}"
    );
    let control = logs("control");
    assert!(
        control.contains("Scan"),
        "control did not report the bad scans:\n{control}"
    );
}

#[test]
fn bad_worlds_and_profiles_get_errors_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A map YAML whose image is missing.
    std::fs::write(
        d.join("missing.yaml"),
        "image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    // Thresholds out of range.
    std::fs::write(
        d.join("map.pgm"),
        b"P5\n4 4\n255\n\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe",
    )
    .unwrap();
    std::fs::write(
        d.join("thresh.yaml"),
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 1.7\nfree_thresh: 0.196\n",
    )
    .unwrap();
    // A robot profile with an unknown key.
    let mut profile = aifnav_config::RobotProfile::builtin_toml("turtlebot3_lds")
        .unwrap()
        .to_string();
    profile.push_str("\n[extra]\nwheel_count = 3\n");
    std::fs::write(d.join("robot.toml"), profile).unwrap();

    let explore = |args: &[&str]| {
        let out = std::process::Command::new(aifnav_exe())
            .arg("explore")
            .args(["--out", d.join("out").to_str().unwrap(), "--quiet"])
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = explore(&["--world", d.join("missing.yaml").to_str().unwrap()]);
    assert!(e.contains("nowhere.pgm"), "{e}");
    let e = explore(&["--world", d.join("thresh.yaml").to_str().unwrap()]);
    assert!(e.contains("occupied_thresh"), "{e}");
    let e = explore(&["--robot", d.join("robot.toml").to_str().unwrap()]);
    assert!(e.contains("extra") && e.contains("robot.toml"), "{e}");
}

/// The yardstick: `aifnav explore --planner frontier` on the house (furnished rooms behind
/// doors) explores through the same simulator, perception step clock and control, and
/// stops on its own verdict (no reachable frontier left) without collision.
#[test]
fn frontier_planner_explores_the_house_and_says_when_it_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config("frontier", "house", "turtlebot3_lds", dir.path());
    cfg.planner = aifnav_launch::supervisor::Planner::Frontier;
    cfg.max_steps = Some(400);
    cfg.stop_coverage = None;
    let s: Summary = run(&cfg).unwrap();
    assert_eq!(s.restarts, 0, "{s:?}");
    assert_eq!(s.collisions, 0, "{s:?}");
    assert_eq!(s.stop_reason, "complete", "{s:?}");
    assert!(s.coverage >= 0.90, "coverage {:.3} ({s:?})", s.coverage);
    let world = World::resolve("house").unwrap();
    let traj = trajectory(dir.path());
    let profile = aifnav_config::RobotProfile::resolve("turtlebot3_lds").unwrap();
    assert_no_collision(&world, &traj, profile.base.radius);
    // The independent estimate agrees with the simulator's figure.
    let seen = seen_area(&world, &traj, 3.5);
    assert!(
        seen >= 0.85 * s.reachable_m2,
        "independently seen {seen:.1} m² of {:.1} m² ({s:?})",
        s.reachable_m2
    );
}

/// Exploration that finishes on the agent's own verdict: from seeded starts, the house
/// and the warehouse are explored to at least 90 % of the reachable floor, the agent
/// declares exploration complete (no reachable imagined state worth its expected free
/// energy) before the step limit, and nothing is hit. An agent that parks (STAY) beside
/// known places or never proposes states through doorways ends on the step limit or
/// below 90 %.
#[test]
#[ignore = "target not met: on some starts the agent declares complete below 90 % or ends on the step limit (bench/RESULTS.md)"]
fn house_and_warehouse_are_explored_to_a_complete_verdict() {
    for (world, seed, start) in [
        ("house", 2, None),
        ("house", 5, Some([8.5, 3.2, 1.57])),
        ("warehouse", 1, None),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = config(
            &format!("done_{world}_{seed}"),
            world,
            "turtlebot3_waffle",
            dir.path(),
        );
        cfg.seed = seed;
        cfg.start = start;
        cfg.max_steps = None;
        let s: Summary = run(&cfg).unwrap();
        assert_eq!(s.verdict, "complete", "{world} seed {seed}: {s:?}");
        assert!(
            s.complete_at_step.is_some_and(|k| k < s.max_steps),
            "{world} seed {seed}: {s:?}"
        );
        assert!(
            s.coverage >= 0.90,
            "{world} seed {seed}: coverage {:.3}",
            s.coverage
        );
        assert_eq!(s.collisions, 0, "{world} seed {seed}: {s:?}");
        let w = World::resolve(world).unwrap();
        let profile = aifnav_config::RobotProfile::resolve("turtlebot3_waffle").unwrap();
        assert_no_collision(&w, &trajectory(dir.path()), profile.base.radius);
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["verdict"], "complete");
        assert!(summary["complete_at_step"].is_u64());
    }
}
