//! `aifnav run --robot FILE` end to end, in a network namespace of its own: a Cyclone DDS
//! peer (`nodes/gateway/tests/python/cyclone_peer.py robot`) plays a robot publishing
//! `/scan`, `/odom` and a 360° camera image; the supervised stack (gateway, perception,
//! inference, control) must come up, send the believed pose back to the peer over DDS,
//! stop on a terminal's Ctrl-C (SIGINT to its whole process group) with exit status 0,
//! the nodes stopped in the supervisor's order, leave `summary.json` and the inference
//! checkpoint, and leave no node process behind.

#[path = "../../gateway/tests/common/mod.rs"]
mod common;
mod stack;

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use aifnav_gateway::ros::msg::geometry_msgs::PoseWithCovarianceStamped;
use common::{DOMAIN, Peer, from_json};
use stack::node_pids;

/// A TurtleBot3 Waffle with a 360° camera (the shipped profile has none).
fn robot_file(dir: &Path) -> std::path::PathBuf {
    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robots/turtlebot3_waffle.toml");
    let text = std::fs::read_to_string(&shipped).expect("the shipped profile");
    assert!(text.contains("panoramic = false"), "the profile changed");
    let text = text
        .replace("name = \"turtlebot3_waffle\"", "name = \"waffle_360\"")
        .replace("panoramic = false", "panoramic = true");
    let path = dir.join("waffle_360.toml");
    std::fs::write(&path, text).expect("write the profile");
    path
}

#[test]
fn run_drives_a_cyclone_robot_and_stops_cleanly_on_sigint() {
    if common::ran_in_own_netns(
        "run_drives_a_cyclone_robot_and_stops_cleanly_on_sigint",
        "aifnav run stopped cleanly",
    ) {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let robot = robot_file(dir.path());
    let out = dir.path().join("run");
    let prefix = format!("run_robot_test_{}/", std::process::id());
    let mut peer = Peer::start(&[
        "robot".into(),
        "--rate".into(),
        "5".into(),
        "--image-size".into(),
        "512x128".into(),
        "--topic".into(),
        "pose".into(),
        "--count".into(),
        "1".into(),
        "--deadline".into(),
        "120".into(),
    ]);
    let log = std::fs::File::create(dir.path().join("aifnav.log")).expect("log");
    let mut aifnav = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["run", "--robot"])
        .arg(&robot)
        .arg("--out")
        .arg(&out)
        .args([
            "--prefix",
            &prefix,
            "--ros-domain-id",
            &DOMAIN.to_string(),
            "--quiet",
        ])
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        // A process group of its own, as a shell runs a foreground job.
        .process_group(0)
        .spawn()
        .expect("start aifnav run");
    let show_logs = || {
        for name in [
            "aifnav.log",
            "run/logs/gateway.log",
            "run/logs/perception.log",
        ] {
            let text = std::fs::read_to_string(dir.path().join(name)).unwrap_or_default();
            eprintln!("--- {name}\n{}", &text[text.len().saturating_sub(4000)..]);
        }
    };

    // The gateway's readers match the robot's topics, and the believed pose comes back.
    let matched = peer.line_within(Duration::from_secs(120));
    if matched.as_deref() != Some("matched") {
        show_logs();
        panic!("the robot's topics were not matched: {matched:?}");
    }
    let Some(line) = peer.line_within(Duration::from_secs(120)) else {
        show_logs();
        panic!("no /aifnav/pose at the robot within 120 s");
    };
    let pose: PoseWithCovarianceStamped = from_json(&line);
    assert_eq!(pose.header.frame_id, "odom", "{line}");
    let p = &pose.pose.pose.position;
    assert!(p.x.is_finite() && p.y.is_finite(), "{line}");
    let pids = node_pids(&prefix);
    assert_eq!(
        pids.len(),
        4,
        "gateway, perception, inference, control: {pids:?}"
    );

    // Ctrl-C: SIGINT to the whole foreground group, as a terminal sends it.
    let t = Instant::now();
    stack::signal_group(aifnav.id(), libc::SIGINT);
    let status = loop {
        if let Some(s) = aifnav.try_wait().expect("wait") {
            break s;
        }
        if t.elapsed() > Duration::from_secs(60) {
            let _ = aifnav.kill();
            show_logs();
            panic!("aifnav run did not stop within 60 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stdout = String::new();
    use std::io::Read;
    aifnav
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut stdout)
        .expect("read stdout");
    if !status.success() {
        show_logs();
        panic!("aifnav run exited with {status}:\n{stdout}");
    }
    assert!(stdout.contains("ran waffle_360 (interrupted)"), "{stdout}");

    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json is JSON");
    assert_eq!(summary["robot"], "waffle_360", "{summary}");
    assert_eq!(summary["stop_reason"], "interrupted", "{summary}");
    assert!(summary["beliefs"].as_u64().unwrap() >= 1, "{summary}");
    assert!(summary["steps"].as_u64().unwrap() >= 1, "{summary}");
    assert!(summary["observations"].as_u64().unwrap() >= 1, "{summary}");
    assert!(summary["states"].as_u64().unwrap() >= 1, "{summary}");
    // Read back from the checkpoint inference wrote when it was stopped.
    assert!(
        summary["visited_states"].as_u64().unwrap() >= 1,
        "{summary}"
    );
    assert_eq!(summary["restarts"], 0, "{summary}");
    let ckpt = out.join("model.ckpt");
    let len = std::fs::metadata(&ckpt).map(|m| m.len()).unwrap_or(0);
    assert!(len > 0, "no checkpoint at {}", ckpt.display());

    // No node outlives the supervisor, and only the supervisor got the SIGINT: it stopped
    // the nodes one after the other, in its order.
    let left = node_pids(&prefix);
    assert!(left.is_empty(), "node processes left: {left:?}");
    stack::assert_stopped_in_order(
        &out.join("logs"),
        &aifnav_launch::supervisor::ROBOT_STOP_ORDER,
    );
    peer.finish();
    println!("aifnav run stopped cleanly");
}
