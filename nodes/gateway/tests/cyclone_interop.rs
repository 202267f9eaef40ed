//! Interop with an independent DDS implementation: Eclipse Cyclone DDS (PyPI `cyclonedds`,
//! `python/cyclone_peer.py`) plays the robot, under ROS 2's DDS naming (`rt/scan`,
//! `sensor_msgs::msg::dds_::LaserScan_`, …), against ros2-client with the gateway's
//! message types:
//! - Cyclone → ros2-client: LaserScan, Odometry and Image decode to the values sent, and
//!   go through the core's translation; a malformed LaserScan decodes, is rejected by the
//!   core and counted;
//! - ros2-client → Cyclone: a Twist on `/cmd_vel` and the core's MarkerArray on
//!   `/aifnav/map_markers` (transient-local) decode in Cyclone to the values sent.
//!
//! Each test runs inside a network namespace of its own: it re-runs itself under
//! `unshare --net` (with `AIFNAV_IN_NETNS` set), brings up loopback with multicast
//! (discovery needs it) and a multicast route, then starts the peer. Nothing reaches a
//! real network, and tests run side by side. A namespace that cannot be created fails the
//! test, saying so. Nothing sleeps and hopes: writers wait for a matched reader, readers
//! wait for data until a deadline.
//!
//! The Python venv comes from `setup_python.sh` (or `AIFNAV_PYTHON` names a python that
//! has the packages of `fixtures/requirements.txt`).

use std::io::{BufRead, BufReader, Lines};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use aifnav_gateway::core::markers::{
    EdgeView, MapView, MarkerConfig, StateStatus, StateView, map_markers,
};
use aifnav_gateway::core::odom::{OdomConfig, translate_odom};
use aifnav_gateway::core::panorama::{CameraRig, RigConfig};
use aifnav_gateway::core::scan::{ScanConfig, translate_scan};
use aifnav_gateway::core::{RejectKind, RejectionCounters};
use aifnav_gateway::ros::msg::RosMessage;
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::{Quaternion, Twist, Vector3};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_gateway::ros::msg::visualization_msgs::MarkerArray;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

const IN_NETNS: &str = "AIFNAV_IN_NETNS";
const DOMAIN: u16 = 7;
/// How long a run may wait for discovery and delivery before it fails.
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

/// Outside the namespace: runs test `name` again inside a new network namespace, checks
/// it passed there and returns its output. Inside: `None`, the caller does the work.
fn in_own_netns(name: &str) -> Option<String> {
    if std::env::var_os(IN_NETNS).is_some() {
        set_up_loopback();
        return None;
    }
    let python = python();
    let exe = std::env::current_exe().expect("the test binary's path");
    let out = Command::new("unshare")
        .args(["--net", "--"])
        .arg(&exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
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
    println!("{stdout}");
    Some(stdout)
}

/// Inside the namespace: checks loopback is the only interface (a fresh namespace), then
/// brings it up with multicast and routes multicast to it.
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

/// The Cyclone peer; killed when dropped.
struct Peer {
    child: Child,
    lines: Lines<BufReader<ChildStdout>>,
}

impl Peer {
    fn start(args: &[String]) -> Self {
        let script = manifest_dir().join("tests/python/cyclone_peer.py");
        let python = std::env::var_os("AIFNAV_PYTHON").expect("AIFNAV_PYTHON set by the outer run");
        let mut child = Command::new(python)
            .arg(&script)
            .args(["--domain", &DOMAIN.to_string()])
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", script.display()));
        let lines = BufReader::new(child.stdout.take().expect("peer stdout")).lines();
        Self { child, lines }
    }

    /// The next line the peer prints (it prints nothing else on stdout).
    fn line(&mut self) -> String {
        match self.lines.next() {
            Some(Ok(l)) => l,
            other => {
                let status = self.child.wait();
                panic!("the Cyclone peer stopped ({status:?}) without printing a line: {other:?}")
            }
        }
    }

    /// Closes its stdin and checks it exits cleanly.
    fn finish(mut self) {
        drop(self.child.stdin.take());
        let status = self.child.wait().expect("peer exit");
        assert!(status.success(), "the Cyclone peer failed: {status}");
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn qos(transient: bool) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(if transient {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        })
        .history(History::KeepLast { depth: 10 })
}

/// A node with its spinner running on a thread (it tracks which readers matched).
fn node(name: &str) -> Node {
    let context = Context::with_options(ContextOptions::new().domain_id(DOMAIN))
        .expect("ros2-client context");
    let mut node = context
        .new_node(
            NodeName::new("/", name).expect("node name"),
            NodeOptions::new(),
        )
        .expect("node");
    let spinner = node.spinner().expect("spinner");
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    node
}

fn subscription<M: RosMessage + 'static>(
    node: &mut Node,
    ns: &str,
    topic: &str,
) -> Subscription<M> {
    let topic = node
        .create_topic(
            &Name::new(ns, topic).expect("topic name"),
            MessageTypeName::new(M::PACKAGE, M::NAME),
            &qos(false),
        )
        .expect("topic");
    node.create_subscription::<M>(&topic, None)
        .expect("subscription")
}

fn publisher<M: RosMessage>(
    node: &mut Node,
    ns: &str,
    topic: &str,
    transient: bool,
) -> Publisher<M> {
    let topic = node
        .create_topic(
            &Name::new(ns, topic).expect("topic name"),
            MessageTypeName::new(M::PACKAGE, M::NAME),
            &qos(transient),
        )
        .expect("topic");
    node.create_publisher::<M>(&topic, None).expect("publisher")
}

/// Takes `n` messages from `sub`, waiting on its readiness until `deadline`.
fn take<M: DeserializeOwned + 'static>(
    sub: &mut Subscription<M>,
    n: usize,
    deadline: Instant,
) -> Vec<M> {
    let mut poll = Poll::new().expect("poll");
    poll.registry()
        .register(sub, Token(1), Interest::READABLE)
        .expect("register the subscription");
    let mut events = Events::with_capacity(8);
    let mut got = Vec::with_capacity(n);
    loop {
        while let Some((msg, _info)) = sub.take().expect("take from the subscription") {
            got.push(msg);
        }
        if got.len() >= n {
            poll.registry().deregister(sub).expect("deregister");
            return got;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "{} of {n} messages from the Cyclone peer within {DEADLINE:?}",
            got.len()
        );
        poll.poll(&mut events, Some(left)).expect("poll");
    }
}

/// Waits until `publisher` has a matched reader.
fn wait_for_reader<M: Serialize>(publisher: &Publisher<M>, node: &Node, deadline: Instant) {
    while publisher.get_subscription_count(node) == 0 {
        assert!(
            Instant::now() < deadline,
            "no Cyclone reader matched within {DEADLINE:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn sample<M: Serialize>(topic: &str, m: &M) -> String {
    format!(
        "--sample={topic}={}",
        serde_json::to_string(m).expect("JSON")
    )
}

fn from_json<M: DeserializeOwned>(line: &str) -> M {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("the peer's JSON {line}: {e}"))
}

fn header(frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: 1_765_000_000,
            nanosec: 250_000_000,
        },
        frame_id: frame.into(),
    }
}

fn scan() -> LaserScan {
    let n = 360;
    let inc = std::f32::consts::TAU / n as f32;
    LaserScan {
        header: header("base_scan"),
        angle_min: 0.0,
        angle_max: inc * (n - 1) as f32,
        angle_increment: inc,
        time_increment: 0.000_5,
        scan_time: 0.2,
        range_min: 0.12,
        range_max: 3.5,
        ranges: (0..n).map(|i| 0.25 + (i % 90) as f32 * 0.031_25).collect(),
        intensities: (0..n).map(|i| (i % 5) as f32).collect(),
    }
}

fn odometry() -> Odometry {
    let mut o = Odometry {
        header: header("odom"),
        child_frame_id: "base_footprint".into(),
        ..Odometry::default()
    };
    o.pose.pose.position.x = 1.25;
    o.pose.pose.position.y = -0.5;
    o.pose.pose.orientation = Quaternion::from_yaw(0.75);
    o.pose.covariance[0] = 0.01;
    o.twist.twist.linear.x = 0.2;
    o.twist.twist.angular.z = -0.4;
    o.twist.covariance[35] = 0.02;
    o
}

fn camera_image() -> Image {
    let (w, h) = (64u32, 16u32);
    Image {
        header: header("camera"),
        height: h,
        width: w,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect(),
    }
}

#[test]
fn cyclone_sensors_reach_ros2_client() {
    if let Some(out) = in_own_netns("cyclone_sensors_reach_ros2_client") {
        assert!(out.contains("decoded LaserScan"), "{out}");
        return;
    }
    let deadline = Instant::now() + DEADLINE;
    let mut node = node("aifnav_interop_sensors");
    let mut scans = subscription::<LaserScan>(&mut node, "/", "scan");
    let mut odoms = subscription::<Odometry>(&mut node, "/", "odom");
    let mut images = subscription::<Image>(&mut node, "/camera", "image_raw");
    let malformed = LaserScan {
        range_min: 5.0,
        ..scan()
    };
    let mut peer = Peer::start(&[
        "publish".into(),
        sample("scan", &scan()),
        sample("scan", &malformed),
        sample("odom", &odometry()),
        sample("image", &camera_image()),
    ]);

    let got = take(&mut scans, 2, deadline);
    let s = &got[0];
    println!(
        "decoded LaserScan: stamp {}.{:09} frame {:?}, angles [{}, {}] step {}, ranges [{}, {}], {} ranges {:?}..., {} intensities",
        s.header.stamp.sec,
        s.header.stamp.nanosec,
        s.header.frame_id,
        s.angle_min,
        s.angle_max,
        s.angle_increment,
        s.range_min,
        s.range_max,
        s.ranges.len(),
        &s.ranges[..4],
        s.intensities.len()
    );
    assert_eq!(got, [scan(), malformed.clone()]);
    let odom = take(&mut odoms, 1, deadline).remove(0);
    println!(
        "decoded Odometry: frame {:?} child {:?} position ({}, {}) yaw {}",
        odom.header.frame_id,
        odom.child_frame_id,
        odom.pose.pose.position.x,
        odom.pose.pose.position.y,
        odom.pose.pose.orientation.yaw()
    );
    assert_eq!(odom, odometry());
    let image = take(&mut images, 1, deadline).remove(0);
    println!(
        "decoded Image: {} x {} {} step {}, {} bytes",
        image.width,
        image.height,
        image.encoding,
        image.step,
        image.data.len()
    );
    assert_eq!(image, camera_image());

    // Through the core: the good ones translate, the malformed scan is rejected and counted.
    let mut counters = RejectionCounters::default();
    let (stack_scan, _) = translate_scan(&got[0], &ScanConfig::default(), 1).expect("good scan");
    assert_eq!(stack_scan.ranges(), &scan().ranges[..]);
    let e = translate_scan(&got[1], &ScanConfig::default(), 1).expect_err("range_min > range_max");
    assert!(counters.record(&e));
    assert_eq!(counters.count(RejectKind::RangeOrder), 1);
    println!("malformed LaserScan rejected: {e}");
    let stack_odom = translate_odom(&odom, &OdomConfig::default(), 1).expect("odometry");
    assert!((stack_odom.yaw - 0.75).abs() < 1e-12);
    let rig = CameraRig::new(&RigConfig::panoramic(0.0, 64, 16)).expect("rig");
    let (pano, pixels) = rig.join(&[&image], stack_odom.yaw, 1).expect("panorama");
    pano.validate_payload(pixels.len())
        .expect("panorama payload");

    assert_eq!(peer.line(), "matched");
    assert_eq!(peer.line(), "acked");
    peer.finish();
}

#[test]
fn cyclone_reads_cmd_vel_and_map_markers() {
    if let Some(out) = in_own_netns("cyclone_reads_cmd_vel_and_map_markers") {
        assert!(out.contains("Cyclone decoded MarkerArray"), "{out}");
        return;
    }
    let deadline = Instant::now() + DEADLINE;
    let mut node = node("aifnav_interop_outputs");
    let cmd_pub = publisher::<Twist>(&mut node, "/", "cmd_vel", false);
    let marker_pub = publisher::<MarkerArray>(&mut node, "/aifnav", "map_markers", true);
    let view = MapView {
        states: vec![
            StateView {
                id: 0,
                x: 0.0,
                y: 0.0,
                status: StateStatus::Visited,
                observation: Some(0),
            },
            StateView {
                id: 1,
                x: 1.5,
                y: 0.5,
                status: StateStatus::Imagined,
                observation: None,
            },
        ],
        edges: vec![EdgeView {
            from: 0,
            to: 1,
            probability: 0.75,
        }],
        believed: Some(0),
    };
    let markers =
        map_markers(&view, &MarkerConfig::default(), 1_765_000_000_000_000_000).expect("markers");
    // Transient-local: published before the reader exists, it still reaches it.
    marker_pub
        .publish(markers.clone())
        .expect("publish markers");

    let mut markers_peer = Peer::start(&["subscribe".into(), "--topic=markers".into()]);
    assert_eq!(markers_peer.line(), "ready");
    let got: MarkerArray = from_json(&markers_peer.line());
    println!(
        "Cyclone decoded MarkerArray: {} markers, namespaces {:?}",
        got.markers.len(),
        got.markers
            .iter()
            .map(|m| m.ns.as_str())
            .collect::<Vec<_>>()
    );
    assert_eq!(got, markers);
    markers_peer.finish();

    let twist = Twist {
        linear: Vector3 {
            x: 0.22,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -1.25,
        },
    };
    let mut cmd_peer = Peer::start(&["subscribe".into(), "--topic=cmd_vel".into()]);
    assert_eq!(cmd_peer.line(), "ready");
    wait_for_reader(&cmd_pub, &node, deadline);
    cmd_pub.publish(twist).expect("publish cmd_vel");
    let got: Twist = from_json(&cmd_peer.line());
    println!("Cyclone decoded Twist: {got:?}");
    assert_eq!(got, twist);
    cmd_peer.finish();
}
