//! Interop with an independent DDS implementation: Eclipse Cyclone DDS (PyPI `cyclonedds`,
//! `python/cyclone_peer.py`) plays the robot and publishes a LaserScan on `rt/scan` as
//! `sensor_msgs::msg::dds_::LaserScan_`; a ros2-client subscriber with the gateway's
//! message type receives it and must decode the same values.
//!
//! Everything DDS runs inside a network namespace of its own: the test re-runs itself
//! under `unshare -n` (with `AIFNAV_IN_NETNS` set), brings up loopback with multicast
//! (discovery needs it) and a multicast route, starts the Cyclone peer and subscribes.
//! Nothing reaches a real network, and runs can go side by side. A namespace that cannot
//! be created fails the test, saying so.
//!
//! The Python venv comes from `setup_python.sh` (or `AIFNAV_PYTHON` names a python that
//! has the packages of `fixtures/requirements.txt`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use aifnav_gateway::ros::msg::RosMessage;
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::sensor_msgs::LaserScan;
use aifnav_gateway::ros::msg::std_msgs::Header;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};

const IN_NETNS: &str = "AIFNAV_IN_NETNS";
const DOMAIN: u16 = 7;
/// How long the run may wait for discovery and delivery before it fails.
const DEADLINE: Duration = Duration::from_secs(30);

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The venv's python: `AIFNAV_PYTHON`, or the one `setup_python.sh` makes (idempotent).
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("AIFNAV_PYTHON") {
        return p.into();
    }
    let script = manifest_dir().join("tests/setup_python.sh");
    let out = Command::new("bash")
        .arg(&script)
        .stderr(Stdio::inherit())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "{} failed ({}): the Python environment of the interop tests is missing",
        script.display(),
        out.status
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// Runs this test again inside a new network namespace and checks it passed there.
fn run_in_netns(test: &str) -> String {
    let python = python();
    let exe = std::env::current_exe().expect("the test binary's path");
    let out = Command::new("unshare")
        .args(["--net", "--"])
        .arg(&exe)
        .args([test, "--exact", "--nocapture", "--test-threads=1"])
        .env(IN_NETNS, "1")
        .env("AIFNAV_PYTHON", &python)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot create a network namespace: `unshare` did not run: {e}")
        });
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if stderr.contains("unshare failed") {
        panic!(
            "cannot create a network namespace (`unshare --net` needs CAP_SYS_ADMIN, e.g. root): {stderr}"
        );
    }
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "the run inside the network namespace failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
    stdout
}

/// Inside the namespace: loopback up, multicast on, multicast routed to it. Checks first
/// that loopback is the only interface (a fresh namespace).
fn set_up_loopback() {
    let links = Command::new("ip")
        .args(["-o", "link", "show"])
        .output()
        .expect("ip link");
    let links = String::from_utf8_lossy(&links.stdout);
    assert!(
        links.lines().count() == 1 && links.contains(": lo:"),
        "not in a fresh network namespace; interfaces:\n{links}"
    );
    for args in [
        &["link", "set", "lo", "up"][..],
        &["link", "set", "lo", "multicast", "on"],
        &["route", "add", "224.0.0.0/4", "dev", "lo"],
    ] {
        let out = Command::new("ip")
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("cannot run `ip {}`: {e}", args.join(" ")));
        assert!(
            out.status.success(),
            "cannot set up loopback in the network namespace: `ip {}`: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// The peer process; killed when dropped.
struct Peer(Child);

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_peer(args: &[&str]) -> Peer {
    let script = manifest_dir().join("tests/python/cyclone_peer.py");
    let python = std::env::var_os("AIFNAV_PYTHON").expect("AIFNAV_PYTHON is set by the outer run");
    let child = Command::new(python)
        .arg(&script)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", Path::new(&script).display()));
    Peer(child)
}

fn scan() -> LaserScan {
    let n = 360;
    let inc = std::f32::consts::TAU / n as f32;
    LaserScan {
        header: Header {
            stamp: Time {
                sec: 1_765_000_000,
                nanosec: 250_000_000,
            },
            frame_id: "base_scan".into(),
        },
        angle_min: 0.0,
        angle_max: inc * (n - 1) as f32,
        angle_increment: inc,
        time_increment: 0.000_5,
        scan_time: 0.2,
        range_min: 0.12,
        range_max: 3.5,
        ranges: (0..n).map(|i| 0.25 + (i % 90) as f32 * 0.03125).collect(),
        intensities: (0..n).map(|i| (i % 5) as f32).collect(),
    }
}

/// Subscribes `/scan` and returns the first LaserScan that arrives.
fn receive_scan(deadline: Instant) -> LaserScan {
    let context = Context::with_options(ContextOptions::new().domain_id(DOMAIN))
        .expect("ros2-client context");
    let mut node = context
        .new_node(
            NodeName::new("/", "aifnav_interop_probe").expect("node name"),
            NodeOptions::new(),
        )
        .expect("node");
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 });
    let topic = node
        .create_topic(
            &Name::new("/", "scan").expect("topic name"),
            MessageTypeName::new(LaserScan::PACKAGE, LaserScan::NAME),
            &qos,
        )
        .expect("topic");
    let mut sub = node
        .create_subscription::<LaserScan>(&topic, None)
        .expect("subscription");
    let mut poll = Poll::new().expect("poll");
    poll.registry()
        .register(&mut sub, Token(1), Interest::READABLE)
        .expect("register the subscription");
    let mut events = Events::with_capacity(8);
    loop {
        if let Some((msg, _info)) = sub.take().expect("take from the subscription") {
            return msg;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no LaserScan from the Cyclone DDS peer within {DEADLINE:?}"
        );
        poll.poll(&mut events, Some(left)).expect("poll");
    }
}

#[test]
fn cyclone_scan_reaches_ros2_client() {
    if std::env::var_os(IN_NETNS).is_none() {
        let out = run_in_netns("cyclone_scan_reaches_ros2_client");
        println!("{out}");
        assert!(out.contains("decoded LaserScan"), "{out}");
        return;
    }
    set_up_loopback();
    let expected = scan();
    let value = serde_json::to_string(&expected).expect("the scan as JSON");
    let deadline = Instant::now() + DEADLINE;
    let mut peer = start_peer(&[
        "publish-scan",
        "--domain",
        &DOMAIN.to_string(),
        "--topic",
        "rt/scan",
        "--value",
        &value,
    ]);
    let got = receive_scan(deadline);
    println!(
        "decoded LaserScan: stamp {}.{:09} frame {:?}, angles [{}, {}] step {}, ranges [{}, {}], {} ranges {:?}..., {} intensities",
        got.header.stamp.sec,
        got.header.stamp.nanosec,
        got.header.frame_id,
        got.angle_min,
        got.angle_max,
        got.angle_increment,
        got.range_min,
        got.range_max,
        got.ranges.len(),
        &got.ranges[..4],
        got.intensities.len()
    );
    assert_eq!(got, expected);
    // The peer saw our acknowledgement; closing its stdin lets it exit.
    let stdout = peer.0.stdout.take().expect("peer stdout");
    let lines: Vec<String> = BufReader::new(stdout)
        .lines()
        .take(2)
        .map_while(Result::ok)
        .collect();
    assert_eq!(lines, ["matched", "acked"]);
    drop(peer.0.stdin.take());
    let status = peer.0.wait().expect("peer exit");
    assert!(status.success(), "the Cyclone peer failed: {status}");
}
