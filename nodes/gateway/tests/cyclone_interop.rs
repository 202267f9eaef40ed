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
//! Each test runs inside a network namespace of its own (see `common`). Nothing sleeps
//! and hopes: writers wait for a matched reader, readers wait for data until a deadline.

mod common;

use std::time::{Duration, Instant};

use common::{
    DEADLINE, DOMAIN, Peer, camera_image, command_twist, from_json, in_own_netns, odometry, sample,
    scan,
};

use aifnav_gateway::core::markers::{
    EdgeView, MapView, MarkerConfig, NS_EDGES, NS_STATES, StateStatus, StateView, map_markers,
};
use aifnav_gateway::core::odom::{OdomConfig, translate_odom};
use aifnav_gateway::core::panorama::{CameraRig, RigConfig};
use aifnav_gateway::core::scan::{ScanConfig, translate_scan};
use aifnav_gateway::core::{RejectKind, RejectionCounters};
use aifnav_gateway::ros::msg::RosMessage;
use aifnav_gateway::ros::msg::geometry_msgs::Twist;
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::visualization_msgs::MarkerArray;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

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
    // The imagined state (translucent) and the edge are among what Cyclone decoded.
    let imagined = got
        .markers
        .iter()
        .find(|m| m.ns == NS_STATES && m.id == 1)
        .expect("the imagined state");
    assert!(imagined.color.a < 1.0, "{imagined:?}");
    let edge = got
        .markers
        .iter()
        .find(|m| m.ns == NS_EDGES)
        .expect("the edge");
    assert_eq!((edge.points[1].x, edge.points[1].y), (1.5, 0.5));
    markers_peer.finish();

    let twist = command_twist();
    let mut cmd_peer = Peer::start(&["subscribe".into(), "--topic=cmd_vel".into()]);
    assert_eq!(cmd_peer.line(), "ready");
    wait_for_reader(&cmd_pub, &node, deadline);
    // A volatile Cyclone reader drops what another vendor's writer sent before the first
    // heartbeat it saw from it, so even after both sides matched the first sample can be
    // lost: a command is a stream, published until the peer shows it.
    let line = loop {
        cmd_pub.publish(twist).expect("publish cmd_vel");
        if let Some(line) = cmd_peer.line_within(Duration::from_millis(50)) {
            break line;
        }
        assert!(
            Instant::now() < deadline,
            "no Twist reached Cyclone within {DEADLINE:?}"
        );
    };
    let got: Twist = from_json(&line);
    println!("Cyclone decoded Twist: {got:?}");
    assert_eq!(got, twist);
    cmd_peer.finish();
}
