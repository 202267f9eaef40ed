//! `aifnav explore --via-ros2` end to end: the closed loop over ROS 2 on the mini
//! warehouse (3.5 m lidar, seed 1, the world's start, 16 m of driving), in both modes:
//! the built-in controller behind the gateway, and Nav2 mode with the stand-in
//! `navigate_to_pose` server. Each run is in a network namespace of its own (`unshare
//! --net`, loopback up with multicast and a multicast route), on its own iceoryx2 prefix
//! and DDS domain. A namespace that cannot be made fails the test.
//!
//! Checked for each mode against the iceoryx2-only run (`aifnav explore`, lock-step, the
//! same world, robot, seed, start and distance):
//! - the floor seen is within [`COVERAGE_MARGIN`] of it. From its start the robot sees a
//!   third of the floor (32.5 %), so a loop whose commands do not reach the simulator
//!   stays far below; the iceoryx2-only run sees 97.9 % (measured 23 December);
//! - no collision, and the run ended by driving its distance (or on the agent's verdict),
//!   not on the wall-clock limit;
//! - the data went over DDS: the robot's side published what the simulator produced
//!   (scans and odometry at every tick, its camera stream), the gateway received nearly
//!   all of it (best effort on loopback), and the commands that reached the simulator are
//!   those the gateway (or, in Nav2 mode, the stand-in server) sent (reliable), with the
//!   pipeline and the simulator on different iceoryx2 prefixes, so there is no other way.

use std::path::Path;
use std::process::{Command, Stdio};

use serde_json::Value;

/// How far below the iceoryx2-only run's coverage a run over ROS 2 may end, as a share of
/// the reachable floor. Real time varies the trajectory: at 16 m the runs measured on 23
/// December saw 94.5, 98.5 and 91.0 % (plain) and 100.0 and 100.0 % (Nav2 mode)
/// against the iceoryx2-only run's 97.9 %; a loop that never moves stays at the start's
/// 32.5 %.
const COVERAGE_MARGIN: f64 = 0.15;
/// Metres each run drives.
const DISTANCE: &str = "16";
/// Wall-clock limit of a run over ROS 2 (about 100 s are needed), seconds.
const TIMEOUT: &str = "300";
/// Share of a best-effort stream that must arrive on loopback.
const MIN_DELIVERED: f64 = 0.9;

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number {key:?} in {v}"))
}

fn show_logs(out: &Path) {
    for name in [
        "sim",
        "sim-ros2",
        "nav2-stand-in",
        "gateway",
        "perception",
        "inference",
        "control",
    ] {
        let text = std::fs::read_to_string(out.join("logs").join(format!("{name}.log")))
            .unwrap_or_default();
        eprintln!(
            "--- {name}.log\n{}",
            &text[text.len().saturating_sub(3000)..]
        );
    }
}

/// `aifnav explore` on the mini warehouse with `extra` flags; its `summary.json`. With
/// `netns`, inside a network namespace of its own.
fn explore(out: &Path, extra: &[&str], netns: bool) -> Value {
    let aifnav = env!("CARGO_BIN_EXE_aifnav");
    let args = [
        "explore",
        "--world",
        "mini_warehouse",
        "--robot",
        "turtlebot3_lds",
        "--seed",
        "1",
        "--max-distance",
        DISTANCE,
        "--quiet",
    ];
    let mut cmd = if netns {
        aifnav_gateway::netns::command_in_own_netns(aifnav)
    } else {
        Command::new(aifnav)
    };
    cmd.args(args)
        .args(extra)
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null());
    let r = cmd.output().expect("cannot run aifnav explore");
    let stdout = String::from_utf8_lossy(&r.stdout);
    let stderr = String::from_utf8_lossy(&r.stderr);
    if !r.status.success() {
        show_logs(out);
        panic!(
            "aifnav explore {extra:?} failed ({}):\n{stdout}\n{}",
            r.status,
            &stderr[stderr.len().saturating_sub(4000)..]
        );
    }
    println!("{extra:?}: {stdout}");
    read_json(&out.join("summary.json"))
}

/// The namespace can be made, or the test fails saying why.
fn require_netns() {
    let r = Command::new("unshare")
        .args(["--net", "--", "ip", "link", "set", "lo", "up"])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot create a network namespace: `unshare` did not run: {e}")
        });
    assert!(
        r.status.success(),
        "cannot create a network namespace (`unshare --net` needs CAP_SYS_ADMIN, e.g. root, and `ip`): {}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// `got` came out of `sent` over a best-effort stream: most of it, never more.
fn delivered(what: &str, got: f64, sent: f64) {
    assert!(sent > 0.0, "{what}: nothing was sent");
    assert!(
        got <= sent && got >= MIN_DELIVERED * sent,
        "{what}: {got} received of {sent} sent"
    );
}

/// Commands over a reliable topic: all of them, plus at most the last stop the sender
/// sends on its way out (not counted by it).
fn commands(what: &str, got: f64, sent: f64) {
    assert!(sent > 0.0, "{what}: no command was sent");
    assert!(
        got >= MIN_DELIVERED * sent && got <= sent + 1.0,
        "{what}: {got} commands reached the simulator of {sent} sent"
    );
}

fn check_run(out: &Path, s: &Value, baseline: f64, nav2: bool) {
    let coverage = num(s, "coverage");
    let verdict = s["verdict"].as_str().unwrap_or_default();
    println!(
        "nav2 {nav2}: coverage {:.1} % (iceoryx2 only: {:.1} %), {} steps, {:.1} m, verdict {verdict}",
        100.0 * coverage,
        100.0 * baseline,
        s["steps"],
        num(s, "distance_m")
    );
    let ok = coverage >= baseline - COVERAGE_MARGIN
        && num(s, "collisions") == 0.0
        && matches!(verdict, "distance_limit" | "complete");
    if !ok {
        show_logs(out);
    }
    assert!(
        coverage >= baseline - COVERAGE_MARGIN,
        "coverage {coverage:.3} is more than {COVERAGE_MARGIN} below the iceoryx2-only run's {baseline:.3}"
    );
    assert_eq!(num(s, "collisions"), 0.0, "collisions");
    assert!(
        matches!(verdict, "distance_limit" | "complete"),
        "the run ended on {verdict:?}, not by driving its distance"
    );

    let dds = &s["dds"];
    assert_eq!(dds["nav2"].as_bool(), Some(nav2), "{dds}");
    let (gw, robot) = (&dds["gateway"], &dds["robot"]);
    let sim = read_json(&out.join("sim_summary.json"));
    // The robot's side published what the simulator produced: a scan and odometry every
    // tick, each frame of its camera stream.
    let ticks = num(&sim, "ticks");
    for key in ["scans", "odoms"] {
        let n = num(robot, key);
        assert!(
            n <= ticks + 1.0 && n >= MIN_DELIVERED * ticks,
            "the robot published {n} {key} over DDS for {ticks} ticks"
        );
        delivered(&format!("gateway {key}"), num(gw, key), n);
    }
    let images = num(robot, "images");
    assert!(images <= num(&sim, "captures"), "{robot}");
    delivered("gateway images", num(gw, "images"), images);
    // Every step's panorama was a capture from the DDS camera stream.
    let steps = num(s, "steps");
    assert!(
        num(gw, "panoramas") >= steps,
        "{} captures for {steps} steps",
        gw["panoramas"]
    );
    for v in [gw, robot] {
        for key in ["ros_read_errors", "ros_write_errors"] {
            assert_eq!(num(v, key), 0.0, "{key}: {v}");
        }
    }
    if nav2 {
        let server = &dds["nav2_server"];
        assert_eq!(
            num(gw, "cmd_vels"),
            0.0,
            "the gateway drives nothing in nav2 mode"
        );
        commands(
            "from the navigate_to_pose server",
            num(robot, "cmd_vels"),
            num(server, "cmd_vels"),
        );
        // Every goal of the agent went through the action and came back as a motion result,
        // but the last one the gateway sent: the run ends on the simulator's distance limit
        // while that goal may still be on its way over DDS (measured: the server accepted 17
        // of 18 once under the full test run's load, and all 18 in three runs alone), as the
        // last motion result may be missing (below).
        let (accepted, sent) = (num(server, "accepted"), num(gw, "nav2_goals"));
        assert!(
            accepted == sent || accepted + 1.0 == sent,
            "the server accepted {accepted} of the gateway's {sent} goals: {server}"
        );
        assert!(num(server, "succeeded") >= 1.0, "{server}");
        assert!(num(gw, "nav2_motion_results") >= steps - 1.0, "{gw}");
        assert!(num(gw, "nav2_feedbacks") >= 1.0, "{gw}");
    } else {
        commands(
            "from the gateway",
            num(robot, "cmd_vels"),
            num(gw, "cmd_vels"),
        );
    }
}

#[test]
fn both_modes_over_ros2_reach_the_coverage_of_the_iceoryx2_run_without_collisions() {
    require_netns();
    let dir = tempfile::tempdir().expect("tempdir");
    let base = explore(&dir.path().join("iceoryx2"), &[], false);
    assert_eq!(num(&base, "collisions"), 0.0);
    let baseline = num(&base, "coverage");
    // A baseline that a loop stuck at the start could match would prove nothing.
    assert!(baseline > 0.9, "the iceoryx2-only run saw only {baseline}");
    for (mode, nav2, domain) in [("plain", false, "21"), ("nav2", true, "22")] {
        let out = dir.path().join(mode);
        let prefix = format!("via_ros2_test_{}_{mode}/", std::process::id());
        let mut extra = vec![
            "--via-ros2",
            "--ros-domain-id",
            domain,
            "--prefix",
            &prefix,
            "--timeout",
            TIMEOUT,
        ];
        if nav2 {
            extra.push("--nav2");
        }
        let s = explore(&out, &extra, true);
        check_run(&out, &s, baseline, nav2);
    }
}
