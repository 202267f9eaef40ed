//! The gateway node against a robot played by Cyclone DDS (`python/cyclone_peer.py`), each
//! test inside a network namespace of its own (see `common`). The gateway runs in this
//! process on a thread (`aifnav_gateway::run`) with a unique iceoryx2 prefix, or as the
//! `aifnav-gateway` binary:
//!
//! - sensors: the peer publishes LaserScan, Odometry and Image under ROS 2 naming; iceoryx2
//!   subscribers see the Scan, Odom and panorama the simulator would publish, with the
//!   values sent; malformed messages (NaN ranges, `range_min > range_max`, a NaN angle
//!   increment, a non-unit quaternion, short image data, an unknown encoding) are counted
//!   per kind and the gateway goes on; a motion result makes the next image a capture;
//! - a camera rig: three cameras on topics of their own are joined, one image of each
//!   since the trigger, into one panorama in the order of their mount yaw; a mono camera
//!   beside colour ones is counted and the capture waits for the next images;
//! - commands, belief and map: a CmdVel, a Belief and a map message published into
//!   iceoryx2 reach the peer as a Twist on `/cmd_vel`, a PoseWithCovarianceStamped on
//!   `/aifnav/pose` and a MarkerArray on `/aifnav/map_markers` with the map's visited and
//!   imagined states and its edges in place of the belief's trail (transient-local: read
//!   by a peer that joins afterwards); a NaN command is counted and not sent; on stop the gateway sends a zero
//!   Twist; with `cmd_vel_stamped` the commands are TwistStamped in the profile's base
//!   frame, stamped when sent;
//! - goals: PoseStamped goals from the peer reach a goal service served by the test as
//!   pose requests with the values sent and the profile's radius; a goal in another frame,
//!   a NaN one and one with a non-unit quaternion are counted per kind and not sent;
//!   inference's replies (accepted, rejected) are counted;
//! - goal pictures: a 300 KB Image from the peer on `/aifnav/goal_image` (larger than the
//!   camera's, sent in DDS fragments) reaches the stack's goal_image topic as the flipped
//!   RGB panorama with the picture's size; a short one and one of an unknown encoding are
//!   counted and never published;
//! - Nav2 mode: inference's goals reach a stand-in `navigate_to_pose` server (ros2-client's
//!   ActionServer in this process: there is no Cyclone action server in Python) only once
//!   it is there, with the odometry frame and the heading's quaternion; its SUCCEEDED and
//!   ABORTED results (the result type of the build's distro; on Jazzy one with a Nav2
//!   error code, which is counted) come back as Reached and Blocked motion results; a goal
//!   replaced by the next is canceled and its CANCELED result reports nothing; all of it
//!   with the enhanced (Fast DDS) and the Cyclone service mapping;
//! - the binary: on the DDS domain of `ROS_DOMAIN_ID`, READY=1 to a `NOTIFY_SOCKET`, a
//!   clean exit on SIGTERM.
//!
//! Nothing sleeps and hopes: discovery is waited for on both sides (the peer's "matched",
//! the gateway's own match counts), data on its port, each until a deadline.

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use aifnav_config::{RobotProfile, RosServiceMapping};
use aifnav_gateway::adapter::{Channel, GatewayCore};
use aifnav_gateway::core::RejectKind;
use aifnav_gateway::core::belief::{PoseConfig, translate_belief};
use aifnav_gateway::core::markers::{NS_BELIEVED, NS_EDGES, NS_STATES};
use aifnav_gateway::core::odom::{OdomConfig, translate_odom};
use aifnav_gateway::core::panorama::{CameraRig, RigConfig};
use aifnav_gateway::core::scan::{ScanConfig, translate_scan};
use aifnav_gateway::process::{Exit, GatewaySummary};
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::{
    PoseStamped, PoseWithCovarianceStamped, Quaternion, Twist, TwistStamped,
};
use aifnav_gateway::ros::msg::nav2_msgs::{NavigateToPoseFeedback, NavigateToPoseGoal};
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::visualization_msgs::MarkerArray;
use aifnav_gateway::ros::{Distro, humble, jazzy};
use aifnav_gateway::{GatewayConfig, GatewayError, GatewayHandle, GatewayStats, run};
use aifnav_messages::{
    Belief, CmdVel, CognitiveMap, Goal, GoalReply, GoalRequest, MapEdge, MapState, MapStateStatus,
    Mode, MotionOutcome, MotionResult, Odom, PixelEncoding, Scan, ServiceNames, StampChain, Topic,
};
use aifnav_transport::{Bus, GoalServer, PanoramaSub};
use common::{
    DEADLINE, DOMAIN, Peer, camera_image, command_twist, from_json, odometry, ran_in_own_netns,
    sample, scan,
};
use ros2_client::action::{
    ActionServer, CancelGoalResponse, GetResultResponse, GoalId, GoalStatusEnum, SendGoalResponse,
};
use ros2_client::action_msgs::CancelGoalResponseEnum;
use ros2_client::service::RmwRequestId;
use ros2_client::{
    ActionTypeName, Context, ContextOptions, Message, Name, NodeName, NodeOptions, ServiceMapping,
};

/// The robot of these tests: a 64 × 16 panoramic camera whose column 0 looks 0.5 rad left,
/// a deeper camera queue than the default (the peer sends three images in a burst), the
/// default topic names and QoS otherwise.
const PROFILE: &str = r#"
name = "cyclone_robot"

[camera]
panoramic = true
width = 64
height = 16
mount_yaw = 0.5

[topics.qos.camera]
reliability = "best_effort"
durability = "volatile"
depth = 8
"#;

fn profile() -> RobotProfile {
    RobotProfile::from_toml_str(PROFILE, "cyclone_robot.toml").expect("test profile")
}

fn prefix(name: &str) -> String {
    format!("aifnav_gwtest_{}_{name}/", std::process::id())
}

/// The gateway on a thread of this process.
struct Gateway {
    handle: GatewayHandle,
    names: ServiceNames,
    thread: Option<JoinHandle<Result<GatewaySummary, GatewayError>>>,
    deadline: Instant,
}

impl Gateway {
    fn start(name: &str) -> Self {
        Self::start_with(name, profile())
    }

    fn start_with(name: &str, profile: RobotProfile) -> Self {
        let names = ServiceNames::new(&prefix(name)).expect("prefix");
        let cfg = GatewayConfig {
            names: names.clone(),
            profile,
            domain_id: DOMAIN,
            node_name: "aifnav_gateway_test".into(),
        };
        let handle = GatewayHandle::new();
        let h = handle.clone();
        let thread = std::thread::spawn(move || run(&cfg, Some(&h)));
        let mut gw = Self {
            handle,
            names,
            thread: Some(thread),
            deadline: Instant::now() + DEADLINE,
        };
        gw.wait("the gateway is ready", |s| s.ready);
        gw
    }

    /// Waits until `done` holds for the gateway's counters; fails (with them) at the
    /// deadline, or with the gateway's error if it ended.
    fn wait(&mut self, what: &str, done: impl Fn(&GatewayStats) -> bool) -> GatewayStats {
        let left = self.deadline.saturating_duration_since(Instant::now());
        let s = self.handle.wait_for(left, |s| {
            done(s) || self.thread.as_ref().is_none_or(|t| t.is_finished())
        });
        if !done(&s) {
            // Stopped first: a gateway still running would never be joined.
            self.handle.stop();
            let ended = self.thread.take().map(|t| t.join());
            panic!("{what}: not within {DEADLINE:?}; gateway ended: {ended:?}; counters: {s:#?}");
        }
        s
    }

    fn stop(mut self) -> GatewaySummary {
        self.handle.stop();
        self.thread
            .take()
            .expect("running")
            .join()
            .expect("the gateway thread does not panic")
            .expect("the gateway ends cleanly")
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        self.handle.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The next panorama on `sub` (header and pixels), waiting on its listener; also the
/// goal-image topic's next picture (the same message).
fn next_panorama(
    sub: &PanoramaSub,
    deadline: Instant,
) -> (aifnav_messages::PanoramaHeader, Vec<u8>) {
    loop {
        let mut got = None;
        sub.drain(|h, px| {
            if got.is_none() {
                got = Some((*h, px.to_vec()));
            }
        })
        .expect("receive a panorama");
        if let Some(g) = got {
            return g;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no panorama (or goal picture) on iceoryx2 within {DEADLINE:?}"
        );
        let _ = sub.listener().timed_wait(|_| {}, left);
    }
}

/// How often a stream is repeated until the peer shows it.
const STREAM_PERIOD: Duration = Duration::from_millis(50);

/// Calls `send` every [`STREAM_PERIOD`] until the peer prints a line, and returns it.
///
/// A volatile Cyclone reader drops what a writer of another vendor sent before the first
/// heartbeat it saw from that writer (it cannot tell history from live data yet), so a
/// first sample can be lost even after both sides matched. Commands and poses are streams
/// (control sends at its rate, inference every step), and so they are here.
fn stream_until_received(peer: &mut Peer, what: &str, mut send: impl FnMut()) -> String {
    let deadline = Instant::now() + DEADLINE;
    loop {
        send();
        if let Some(line) = peer.line_within(STREAM_PERIOD) {
            return line;
        }
        assert!(
            Instant::now() < deadline,
            "{what}: nothing reached the Cyclone peer within {DEADLINE:?}"
        );
    }
}

#[test]
fn gateway_publishes_cyclone_sensors_into_iceoryx2_as_the_simulator_does() {
    if ran_in_own_netns(
        "gateway_publishes_cyclone_sensors_into_iceoryx2_as_the_simulator_does",
        "step capture: mono8 64 x 16",
    ) {
        return;
    }
    let mut gw = Gateway::start("sensors");
    let bus = Bus::new(gw.names.clone(), "gwtest_sensors").expect("iceoryx2");
    let scans = bus
        .subscriber::<Scan>(Topic::Scan)
        .expect("scan subscriber");
    let odoms = bus
        .subscriber::<Odom>(Topic::Odom)
        .expect("odom subscriber");
    let panoramas = bus.panorama_subscriber().expect("panorama subscriber");
    let motion = bus
        .publisher::<MotionResult>(Topic::MotionResult)
        .expect("motion_result publisher");

    let mut nan_ranges = scan();
    nan_ranges.ranges[3] = f32::NAN;
    nan_ranges.ranges[200] = f32::NAN;
    let range_order = LaserScan {
        range_min: 5.0,
        ..scan()
    };
    let nan_increment = LaserScan {
        angle_increment: f32::NAN,
        ..scan()
    };
    let mut bad_quaternion = odometry();
    bad_quaternion.pose.pose.orientation.w *= 2.0;
    let mut short = camera_image();
    short.data.truncate(100);
    let yuv = Image {
        encoding: "yuv422".into(),
        ..camera_image()
    };
    let mono = Image {
        encoding: "mono8".into(),
        step: 64,
        data: (0..64 * 16).map(|i| (i % 253) as u8).collect(),
        ..camera_image()
    };
    let mut peer = Peer::start(&[
        "publish".into(),
        "--sample=wait".into(),
        sample("odom", &odometry()),
        sample("odom", &bad_quaternion),
        sample("scan", &scan()),
        sample("scan", &nan_ranges),
        sample("scan", &range_order),
        sample("scan", &nan_increment),
        sample("image", &camera_image()),
        sample("image", &short),
        sample("image", &yuv),
        "--sample=wait".into(),
        sample("image", &mono),
    ]);
    // Discovery both ways before anything is written (best-effort readers drop what
    // comes before they know the writer).
    assert_eq!(peer.line(), "matched");
    gw.wait("the gateway's readers match the peer's writers", |s| {
        let m = s.matched;
        m.scan_publishers >= 1 && m.odom_publishers >= 1 && m.camera_publishers >= 1
    });
    assert_eq!(peer.line(), "waiting");
    peer.go();
    let s = gw.wait("every sample of the first round is handled", |s| {
        let c = &s.core;
        c.odoms == 1
            && c.rejected(Channel::Odom) == 1
            && c.scans == 2
            && c.rejected(Channel::Scan) == 2
            && c.images == 1
            && c.rejected(Channel::Image) == 2
            && c.panoramas == 1
    });
    let c = &s.core;
    for (kind, n) in [
        (RejectKind::RangeOrder, 1),
        (RejectKind::NotFinite, 1),
        (RejectKind::NonUnitQuaternion, 1),
        (RejectKind::ShortImageData, 1),
        (RejectKind::UnknownEncoding, 1),
    ] {
        assert_eq!(c.rejections.count(kind), n, "{kind:?}: {c:#?}");
    }
    assert_eq!(c.rejections.total(), 5);
    assert_eq!(c.invalid_beams, 2, "the NaN ranges became 'no measurement'");
    println!(
        "gateway counted: {:?}",
        c.rejections
            .nonzero()
            .map(|(k, n)| (k.name(), n))
            .collect::<Vec<_>>()
    );

    // What the stack sees is what the core makes of the values sent.
    let deadline = Instant::now() + DEADLINE;
    let left = || deadline.saturating_duration_since(Instant::now());
    let odom = odoms.recv_timeout(left()).expect("odom").expect("an odom");
    let odom_cfg = OdomConfig {
        frame_id: Some("odom".into()),
        ..OdomConfig::default()
    };
    let want = translate_odom(&odometry(), &odom_cfg, odom.stamps.ingest_ns).expect("odom");
    assert_eq!(odom, want);
    assert!(odom.stamps.ingest_ns > 0);
    assert!(
        odoms.next().expect("odom").is_none(),
        "the bad one is not sent"
    );
    let got = [
        scans.recv_timeout(left()).expect("scan").expect("a scan"),
        scans
            .recv_timeout(left())
            .expect("scan")
            .expect("a second scan"),
    ];
    assert!(
        scans.next().expect("scan").is_none(),
        "the bad ones are not sent"
    );
    for (got, sent) in got.iter().zip([scan(), nan_ranges]) {
        let (want, _) =
            translate_scan(&sent, &ScanConfig::default(), got.stamps.ingest_ns).expect("scan");
        assert!(*got == *want, "scan differs from the core's translation");
    }
    assert_eq!(got[0].ranges(), &scan().ranges[..]);
    assert_eq!((got[1].ranges()[3], got[1].ranges()[200]), (0.0, 0.0));
    assert_eq!(got[1].ranges()[4], scan().ranges[4]);
    let (header, pixels) = next_panorama(&panoramas, deadline);
    let rig = CameraRig::new(&RigConfig::panoramic(0.5, 64, 16)).expect("rig");
    let (want_header, want_pixels) = rig
        .join(&[&camera_image()], odom.yaw, header.stamps.ingest_ns)
        .expect("panorama");
    assert_eq!(header, want_header);
    assert!(pixels == want_pixels, "panorama pixels differ");
    assert_eq!(header.encoding().expect("encoding"), PixelEncoding::Rgb8);
    assert!(
        (header.heading - (0.75 + 0.5)).abs() < 1e-9,
        "{}",
        header.heading
    );
    println!(
        "start capture: {} x {} heading {:.3}, sensor stamp {}",
        header.width, header.height, header.heading, header.stamps.sensor_ns
    );

    // The next step: a motion result arms a capture, and the next image is it.
    let goal = Goal {
        seq: 1,
        ..Goal::default()
    };
    let result = MotionResult::for_goal(&goal, MotionOutcome::Reached, (1.25, -0.5, 0.75), 0.4, 1);
    motion.send(result).expect("send motion_result");
    gw.wait("the motion result arms a capture", |s| {
        s.core.captures_triggered == 1
    });
    assert_eq!(peer.line(), "waiting");
    peer.go();
    assert_eq!(peer.line(), "acked");
    gw.wait(
        "the image after the motion result is the step's capture",
        |s| s.core.panoramas == 2 && s.core.images == 2,
    );
    let (header, pixels) = next_panorama(&panoramas, deadline);
    let (want_header, want_pixels) = rig
        .join(&[&mono], odom.yaw, header.stamps.ingest_ns)
        .expect("panorama");
    assert_eq!(header, want_header);
    assert!(pixels == want_pixels, "mono panorama pixels differ");
    assert_eq!(header.encoding().expect("encoding"), PixelEncoding::Mono8);
    println!(
        "step capture: mono8 {} x {}, first pixels {:?}",
        header.width,
        header.height,
        &pixels[..4]
    );
    peer.finish();

    let summary = gw.stop();
    assert_eq!(summary.exit, Exit::Requested);
    let s = summary.stats;
    assert_eq!((s.ros_read_errors, s.ipc_errors), (0, 0));
    assert_eq!(s.core.rejections.total(), 5);
}

/// A rig of three cameras a third of a turn apart (front, left, right), 32 × 16 each.
const RIG_PROFILE: &str = r#"
name = "cyclone_rig"

[camera]
panoramic = true
width = 32
height = 16
mount_yaws = [0.0, 2.0943951023931953, -2.0943951023931953]

[topics]
cameras = ["/rig/front/image_raw", "/rig/left/image_raw", "/rig/right/image_raw"]

[topics.qos.camera]
reliability = "best_effort"
durability = "volatile"
depth = 8
"#;

/// A 32 × 16 camera image in `enc` whose bytes depend on `k`.
fn rig_image(enc: &str, k: u32) -> Image {
    let (w, h) = (32u32, 16u32);
    let ch = if enc == "mono8" { 1 } else { 3 };
    Image {
        encoding: enc.into(),
        width: w,
        height: h,
        step: w * ch,
        data: (0..w * h * ch)
            .map(|i| ((i * 7 + k * 31) % 251) as u8)
            .collect(),
        ..camera_image()
    }
}

#[test]
fn gateway_joins_a_rig_of_cyclone_cameras_into_one_panorama() {
    if ran_in_own_netns(
        "gateway_joins_a_rig_of_cyclone_cameras_into_one_panorama",
        "rig capture: 96 x 16",
    ) {
        return;
    }
    let profile = RobotProfile::from_toml_str(RIG_PROFILE, "cyclone_rig.toml").expect("rig");
    let rig_cfg = RigConfig {
        mount_yaws: profile.camera.mount_yaws.clone(),
        image_size: Some((32, 16)),
        frame_id: None,
    };
    let mut gw = Gateway::start_with("rig", profile);
    let bus = Bus::new(gw.names.clone(), "gwtest_rig").expect("iceoryx2");
    let panoramas = bus.panorama_subscriber().expect("panorama subscriber");
    let motion = bus
        .publisher::<MotionResult>(Topic::MotionResult)
        .expect("motion_result publisher");
    // Round 1 (the start capture): one image of each camera, bgr8 and rgb8 mixed.
    let first = [
        rig_image("bgr8", 1),
        rig_image("rgb8", 2),
        rig_image("bgr8", 3),
    ];
    // Round 2, after a motion result: a mono front camera beside colour ones cannot be
    // joined; round 3 then makes the step's capture.
    let mixed = [
        rig_image("mono8", 4),
        rig_image("rgb8", 5),
        rig_image("rgb8", 6),
    ];
    let third = [
        rig_image("rgb8", 7),
        rig_image("rgb8", 8),
        rig_image("bgr8", 9),
    ];
    let topics = ["rig_front", "rig_left", "rig_right"];
    let mut args = vec![
        "publish".into(),
        "--sample=wait".into(),
        sample("odom", &odometry()),
    ];
    for (round, images) in [&first, &mixed, &third].into_iter().enumerate() {
        if round > 0 {
            args.push("--sample=wait".into());
        }
        // Left and right first: the capture waits for the front camera.
        for i in [1, 2, 0] {
            args.push(sample(topics[i], &images[i]));
        }
    }
    let mut peer = Peer::start(&args);
    assert_eq!(peer.line(), "matched");
    gw.wait("the gateway's three camera readers match the peer", |s| {
        s.matched.camera_publishers >= 1 && s.matched.odom_publishers >= 1
    });
    assert_eq!(peer.line(), "waiting");
    peer.go();
    let deadline = Instant::now() + DEADLINE;
    let (header, pixels) = next_panorama(&panoramas, deadline);
    let rig = CameraRig::new(&rig_cfg).expect("rig");
    let odom_yaw = 0.75;
    let joined = |images: &[Image; 3], ingest_ns| {
        rig.join(&[&images[0], &images[1], &images[2]], odom_yaw, ingest_ns)
            .expect("join")
    };
    let (want_header, want_pixels) = joined(&first, header.stamps.ingest_ns);
    assert_eq!(header, want_header);
    assert_eq!((header.width, header.height), (96, 16));
    assert!(pixels == want_pixels, "rig panorama pixels differ");
    println!(
        "rig capture: {} x {} heading {:.3}",
        header.width, header.height, header.heading
    );

    // The next step: the mixed round is counted and dropped, the third is the capture.
    let goal = Goal {
        seq: 1,
        ..Goal::default()
    };
    let result = MotionResult::for_goal(&goal, MotionOutcome::Reached, (0.0, 0.0, 0.75), 0.4, 1);
    motion.send(result).expect("send motion_result");
    gw.wait("the motion result arms a capture", |s| {
        s.core.captures_triggered == 1
    });
    assert_eq!(peer.line(), "waiting");
    peer.go();
    gw.wait("the mono camera beside colour ones is counted", |s| {
        s.core.rejected(Channel::Image) == 1 && s.core.images == 6
    });
    assert_eq!(peer.line(), "waiting");
    peer.go();
    assert_eq!(peer.line(), "acked");
    let s = gw.wait("the third round is the step's capture", |s| {
        s.core.panoramas == 2 && s.core.images == 9
    });
    assert_eq!(s.core.rejections.count(RejectKind::Inconsistent), 1);
    let (header, pixels) = next_panorama(&panoramas, deadline);
    let (want_header, want_pixels) = joined(&third, header.stamps.ingest_ns);
    assert_eq!(header, want_header);
    assert!(
        pixels == want_pixels,
        "the step's rig panorama pixels differ"
    );
    peer.finish();
    let summary = gw.stop();
    assert_eq!(summary.exit, Exit::Requested);
    assert_eq!(summary.stats.core.panoramas, 2);
}

/// Starts a peer reading the gateway's commands as `topic` (the peer's name for the
/// message type on `rt/cmd_vel`), waits until it matches, checks that a NaN command is
/// rejected and never reaches it, then sends [`command_twist`] until the peer prints
/// it; the peer (still reading) and the line it printed.
fn command_read_by_peer(
    gw: &mut Gateway,
    cmd: &aifnav_transport::Pub<CmdVel>,
    topic: &str,
) -> (Peer, String) {
    let mut peer = Peer::start(&[
        "subscribe".into(),
        format!("--topic={topic}"),
        "--count=100000".into(),
    ]);
    assert_eq!(peer.line(), "ready");
    gw.wait(&format!("the peer's {topic} reader matches"), |s| {
        s.matched.cmd_vel_subscribers >= 1
    });
    let stamps = StampChain::ingest(1_765_000_000_250_000_000, 10).controlled(11);
    cmd.send(CmdVel::new(stamps, f64::NAN, 0.5)).expect("send");
    gw.wait("the NaN command is rejected", |s| {
        s.core.rejected(Channel::CmdVel) == 1
    });
    let t = command_twist();
    let line = stream_until_received(&mut peer, topic, || {
        cmd.send(CmdVel::new(stamps, t.linear.x, t.angular.z))
            .expect("send");
    });
    (peer, line)
}

#[test]
fn gateway_sends_iceoryx2_commands_and_belief_to_cyclone() {
    if ran_in_own_netns(
        "gateway_sends_iceoryx2_commands_and_belief_to_cyclone",
        "Cyclone decoded the stop Twist",
    ) {
        return;
    }
    let mut gw = Gateway::start("outputs");
    let bus = Bus::new(gw.names.clone(), "gwtest_outputs").expect("iceoryx2");
    let cmd = bus
        .publisher::<CmdVel>(Topic::CmdVel)
        .expect("cmd_vel publisher");
    let belief = bus
        .publisher::<Belief>(Topic::Belief)
        .expect("belief publisher");
    let map_pub = bus.map_publisher().expect("map publisher");

    // cmd_vel: the peer prints every Twist it reads, until it is killed.
    let (mut cmd_peer, line) = command_read_by_peer(&mut gw, &cmd, "cmd_vel");
    let got: Twist = from_json(&line);
    let command = command_twist();
    assert_eq!(got, command);
    println!("Cyclone decoded Twist: {got:?}");

    // The believed pose (volatile: the peer's reader is matched first).
    let mut pose_peer = Peer::start(&["subscribe".into(), "--topic=pose".into()]);
    assert_eq!(pose_peer.line(), "ready");
    gw.wait("the peer's pose reader matches", |s| {
        s.matched.pose_subscribers >= 1
    });
    let mut b = Belief {
        stamps: StampChain::ingest(1_765_000_001_000_000_000, 20).decided(21),
        step: 7,
        x: 1.5,
        y: -0.5,
        yaw: 0.3,
        state_count: 4,
        ..Belief::default()
    };
    b.set_top([(3, 0.6), (1, 0.2)]);
    b.set_mode(Mode::Explore);
    let line = stream_until_received(&mut pose_peer, "pose", || {
        belief.send(b).expect("send belief");
    });
    let got: PoseWithCovarianceStamped = from_json(&line);
    let pose_cfg = PoseConfig {
        frame_id: "odom".into(),
        ..PoseConfig::default()
    };
    assert_eq!(got, translate_belief(&b, &pose_cfg).expect("pose"));
    println!(
        "Cyclone decoded PoseWithCovarianceStamped: ({}, {}) in {:?}, var x {}",
        got.pose.pose.position.x,
        got.pose.pose.position.y,
        got.header.frame_id,
        got.pose.covariance[0]
    );
    pose_peer.finish();

    // The map, as inference sends it: visited and imagined states, edges, the believed
    // state. Its markers are transient-local: a reader that joins afterwards gets them.
    use MapStateStatus::{Imagined, Visited};
    let map = CognitiveMap {
        stamps: b.stamps,
        step: 7,
        believed: Some(3),
        total_states: 4,
        total_edges: 3,
        edge_floor: 0.05,
        states: vec![
            MapState::new(1, Visited, Some(0), 0.0, 0.0),
            MapState::new(3, Visited, Some(1), 1.5, -0.5),
            MapState::new(2, Imagined, None, 2.5, -0.5),
            MapState::new(0, Imagined, None, 1.5, 0.5),
        ],
        edges: vec![
            MapEdge::new(1, 3, 0.9),
            MapEdge::new(3, 2, 0.3),
            MapEdge::new(3, 0, 0.05),
        ],
        ..CognitiveMap::default()
    };
    // The belief drew the trail (no map yet); the map replaces it.
    gw.wait("the trail is drawn", |s| s.core.marker_arrays == 1);
    map_pub.send_map(&map).expect("send map");
    gw.wait("the map's markers are published", |s| {
        s.core.marker_arrays == 2
    });
    let mut markers_peer = Peer::start(&[
        "subscribe".into(),
        "--topic=markers".into(),
        "--count=100000".into(),
    ]);
    assert_eq!(markers_peer.line(), "ready");
    // RustDDS may hand the late reader the trail's array too, before the map's (which
    // replaces it: it starts with a DELETEALL); the map's is the one with edges.
    let mut got: MarkerArray = from_json(&markers_peer.line());
    let mut skipped = 0;
    while !got.markers.iter().any(|m| m.ns == NS_EDGES) {
        assert!(skipped < 1, "more than the trail before the map: {got:?}");
        skipped += 1;
        got = from_json(&markers_peer.line());
    }
    let mut core = GatewayCore::from_profile(&profile()).expect("core");
    let mut want = core
        .on_map(&map.header(), &map.payload(), 0)
        .expect("markers");
    for m in got.markers.iter_mut().chain(want.markers.iter_mut()) {
        m.header.stamp = Time::default();
    }
    assert_eq!(got, want);
    // What Cyclone decoded has the imagined states (translucent) and the edges.
    let states: Vec<_> = got.markers.iter().filter(|m| m.ns == NS_STATES).collect();
    let imagined: Vec<i32> = states
        .iter()
        .filter(|m| m.color.a < 1.0)
        .map(|m| m.id)
        .collect();
    assert_eq!((states.len(), imagined), (4, vec![2, 0]));
    let edges: Vec<_> = got.markers.iter().filter(|m| m.ns == NS_EDGES).collect();
    assert_eq!(edges.len(), 3);
    assert!(edges.iter().all(|m| m.points.len() == 2));
    assert!(edges[0].scale.x > edges[1].scale.x && edges[1].scale.x > edges[2].scale.x);
    assert_eq!((edges[1].points[1].x, edges[1].points[1].y), (2.5, -0.5));
    let believed: Vec<_> = got.markers.iter().filter(|m| m.ns == NS_BELIEVED).collect();
    assert_eq!(believed.len(), 1);
    assert_eq!(believed[0].pose.position.x, 1.5);
    println!(
        "Cyclone decoded MarkerArray (joined late, {skipped} trail array before it): {} markers, {} states ({} imagined), {} edges",
        got.markers.len(),
        states.len(),
        states.iter().filter(|m| m.color.a < 1.0).count(),
        edges.len()
    );
    // It reads on until killed.
    drop(markers_peer);

    let summary = gw.stop();
    assert_eq!(summary.exit, Exit::Requested);
    // After the streamed command (copies may still be in flight), the zero of the stop.
    loop {
        let t: Twist = from_json(&cmd_peer.line());
        if t == Twist::default() {
            break;
        }
        assert_eq!(t, command, "only the command, then the stop");
    }
    println!("Cyclone decoded the stop Twist sent on shutdown");
    drop(cmd_peer);
    let s = &summary.stats;
    let c = &s.core;
    assert!(c.cmd_vels >= 1 && c.poses >= 1, "{c:#?}");
    assert_eq!(
        c.marker_arrays, 2,
        "the trail of the same belief once, then the map"
    );
    assert_eq!(c.rejected(Channel::Map), 0);
    assert_eq!(c.rejected(Channel::CmdVel), 1);
    assert_eq!(c.rejections.count(RejectKind::NotFinite), 1);
    assert_eq!((s.ros_write_errors, s.ipc_errors), (0, 0));
}

/// Datagrams on `sock` until one holds `line`; fails at `deadline`.
fn wait_notify(sock: &UnixDatagram, line: &str, deadline: Instant) -> Vec<String> {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no {line} on the notify socket within {DEADLINE:?}: {got:?}"
        );
        sock.set_read_timeout(Some(left)).expect("timeout");
        if let Ok(n) = sock.recv(&mut buf) {
            let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
            let done = msg.lines().any(|l| l == line);
            got.push(msg);
            if done {
                return got;
            }
        }
    }
}

/// `[topics] cmd_vel_stamped`: the commands go out as TwistStamped (what Jazzy's Nav2
/// and ros2_control take), in the profile's base frame, stamped when sent.
#[test]
fn gateway_sends_stamped_cmd_vel_to_cyclone() {
    if ran_in_own_netns(
        "gateway_sends_stamped_cmd_vel_to_cyclone",
        "Cyclone decoded the stop TwistStamped",
    ) {
        return;
    }
    let profile = RobotProfile::from_toml_str(
        &format!("{PROFILE}\n[topics]\ncmd_vel_stamped = true\nbase_frame = \"base_footprint\"\n"),
        "stamped_robot.toml",
    )
    .expect("stamped profile");
    assert!(profile.topics.cmd_vel_stamped);
    let base_frame = profile.topics.base_frame.clone();
    assert_eq!(base_frame, "base_footprint", "not the default base_link");
    let mut gw = Gateway::start_with("stamped", profile);
    let bus = Bus::new(gw.names.clone(), "gwtest_stamped").expect("iceoryx2");
    let cmd = bus
        .publisher::<CmdVel>(Topic::CmdVel)
        .expect("cmd_vel publisher");
    // The peer reads rt/cmd_vel as geometry_msgs/TwistStamped: a Twist would not match
    // its type (and could not decode as one).
    let before = aifnav_runtime::now_ns();
    let (mut peer, line) = command_read_by_peer(&mut gw, &cmd, "cmd_vel_stamped");
    let after = aifnav_runtime::now_ns();
    let got: TwistStamped = from_json(&line);
    let command = command_twist();
    assert_eq!(got.twist, command);
    assert_eq!(got.header.frame_id, base_frame);
    // Stamped by the gateway when it sent it (not the command's sensor stamp).
    let stamp_ns = got.header.stamp.sec as u64 * 1_000_000_000 + got.header.stamp.nanosec as u64;
    assert!(stamp_ns > 0, "zero stamp: {got:?}");
    assert!(
        (before..=after).contains(&stamp_ns),
        "stamp {stamp_ns} not between {before} and {after}: {got:?}"
    );
    println!("Cyclone decoded TwistStamped: {got:?}");

    let summary = gw.stop();
    assert_eq!(summary.exit, Exit::Requested);
    // After the streamed command (copies may still be in flight), the zero of the stop,
    // stamped too.
    loop {
        let t: TwistStamped = from_json(&peer.line());
        assert_eq!(t.header.frame_id, base_frame);
        assert!(t.header.stamp.sec > 0, "zero stamp: {t:?}");
        if t.twist == Twist::default() {
            println!("Cyclone decoded the stop TwistStamped: {t:?}");
            break;
        }
        assert_eq!(t.twist, command, "only the command, then the stop");
    }
    let s = summary.stats;
    assert_eq!(s.core.rejected(Channel::CmdVel), 1);
    assert_eq!((s.ros_write_errors, s.ipc_errors), (0, 0));
}

#[test]
fn gateway_binary_joins_ros_domain_id_reports_ready_and_stops_on_sigterm() {
    if ran_in_own_netns(
        "gateway_binary_joins_ros_domain_id_reports_ready_and_stops_on_sigterm",
        "stopped on SIGTERM",
    ) {
        return;
    }
    let deadline = Instant::now() + DEADLINE;
    let dir = tempfile::tempdir().expect("tempdir");
    let robot = dir.path().join("cyclone_robot.toml");
    std::fs::write(&robot, PROFILE).expect("write the profile");
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).expect("notify socket");
    let mut child = Command::new(env!("CARGO_BIN_EXE_aifnav-gateway"))
        .args(["--prefix", &prefix("binary"), "--robot"])
        .arg(&robot)
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("NOTIFY_SOCKET", &sock_path)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start aifnav-gateway");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, log) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let pid = child.id();
    let (exit_tx, exited) = mpsc::channel();
    let waiter = std::thread::spawn(move || {
        let _ = exit_tx.send(child.wait());
    });

    let ready = wait_notify(&sock, "READY=1", deadline);
    println!("notify: {ready:?}");
    // On domain ROS_DOMAIN_ID: a peer on that domain matches its scan reader.
    let mut peer = Peer::start(&["publish".into(), sample("scan", &scan())]);
    assert_eq!(peer.line(), "matched");
    assert_eq!(peer.line(), "acked");
    peer.finish();

    let kill = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    wait_notify(&sock, "STOPPING=1", deadline);
    let status = exited
        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        .expect("the gateway exits after SIGTERM")
        .expect("wait");
    waiter.join().expect("waiter");
    reader.join().expect("reader");
    let lines: Vec<String> = log.try_iter().collect();
    let text = lines.join("\n");
    assert!(status.success(), "exit {status}:\n{text}");
    assert!(text.contains("gateway node ready"), "{text}");
    assert!(text.contains("domain=7"), "{text}");
    assert!(
        text.contains("gateway node stopped") && text.contains("exit=Signal"),
        "{text}"
    );
    println!("aifnav-gateway stopped on SIGTERM ({status})");
}

/// Serves the goal service until `want` requests were answered or the deadline passes,
/// answering each with `reply(n)` (`n` counts from 0); returns the requests.
fn serve_goals(
    server: &GoalServer,
    want: usize,
    deadline: Instant,
    mut reply: impl FnMut(usize) -> GoalReply,
) -> Vec<GoalRequest> {
    let mut got = Vec::new();
    while got.len() < want {
        server
            .serve(|r| {
                got.push(*r);
                reply(got.len() - 1)
            })
            .expect("serve the goal service");
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero() || got.len() >= want,
            "{} of {want} goal requests within {DEADLINE:?}: {got:?}",
            got.len()
        );
        if got.len() < want {
            let _ = server
                .listener()
                .timed_wait(|_| {}, left.min(Duration::from_millis(100)));
        }
    }
    got
}

#[test]
fn gateway_passes_cyclone_goal_poses_to_the_goal_service() {
    if ran_in_own_netns(
        "gateway_passes_cyclone_goal_poses_to_the_goal_service",
        "goal service got (2.50, -1.25)",
    ) {
        return;
    }
    // The stack's goal service, served here in place of inference (the gateway's prefix is
    // this test's own).
    let names = ServiceNames::new(&prefix("goals")).expect("prefix");
    let bus = Bus::new(names, "gwtest_goals").expect("iceoryx2");
    let server = bus.goal_server().expect("goal server");
    let mut gw = Gateway::start("goals");

    let goal = |frame: &str, x: f64, y: f64, yaw: f64| {
        let mut g = PoseStamped {
            header: common::header(frame),
            ..PoseStamped::default()
        };
        g.pose.position.x = x;
        g.pose.position.y = y;
        g.pose.orientation = Quaternion::from_yaw(yaw);
        g
    };
    let in_map = goal("map", 1.0, 1.0, 0.0);
    let nan = goal("odom", f64::NAN, 1.0, 0.0);
    let mut not_unit = goal("odom", 1.0, 1.0, 0.0);
    not_unit.pose.orientation.w = 0.5;
    let mut peer = Peer::start(&[
        "publish".into(),
        sample("goal_pose", &in_map),
        sample("goal_pose", &nan),
        sample("goal_pose", &not_unit),
        sample("goal_pose", &goal("odom", 2.5, -1.25, 1.0)),
        "--sample=wait".into(),
        sample("goal_pose", &goal("odom", -3.0, 4.0, -2.0)),
    ]);
    assert_eq!(peer.line(), "matched");
    gw.wait("the gateway's goal reader matches the peer's writer", |s| {
        s.matched.goal_pose_publishers >= 1
    });
    let deadline = Instant::now() + DEADLINE;
    let first = serve_goals(&server, 1, deadline, |_| GoalReply::accepted(17));
    assert_eq!(first, vec![GoalRequest::odometry_pose(2.5, -1.25, 0.75)]);
    println!(
        "goal service got ({:.2}, {:.2}) radius {:.2}",
        first[0].x, first[0].y, first[0].radius
    );
    let s = gw.wait("the reply is counted, the malformed goals too", |s| {
        s.goals.accepted == 1 && s.core.rejected(Channel::GoalPose) == 3
    });
    let c = &s.core;
    for kind in [
        RejectKind::FrameMismatch,
        RejectKind::NotFinite,
        RejectKind::NonUnitQuaternion,
    ] {
        assert_eq!(c.rejections.count(kind), 1, "{kind:?}: {c:#?}");
    }
    assert_eq!((c.goal_poses, s.goals.sent), (1, 1));

    // A goal inference refuses is counted as such.
    assert_eq!(peer.line(), "waiting");
    peer.go();
    let second = serve_goals(&server, 1, deadline, |_| {
        GoalReply::rejected(18, "the test refuses")
    });
    assert_eq!(second, vec![GoalRequest::odometry_pose(-3.0, 4.0, 0.75)]);
    assert_eq!(peer.line(), "acked");
    peer.finish();
    gw.wait("the refusal is counted", |s| s.goals.rejected == 1);
    let s = gw.stop().stats;
    assert_eq!(
        (
            s.goals.sent,
            s.goals.accepted,
            s.goals.rejected,
            s.goals.failed
        ),
        (2, 1, 1, 0)
    );
    assert_eq!(s.core.rejections.total(), 3);
    assert_eq!((s.ros_read_errors, s.ipc_errors), (0, 0));
}

#[test]
fn gateway_passes_cyclone_goal_images_to_perception() {
    if ran_in_own_netns(
        "gateway_passes_cyclone_goal_images_to_perception",
        "goal_image got rgb8 640 x 160",
    ) {
        return;
    }
    let mut gw = Gateway::start("goal_images");
    // Perception's side of the stack's goal_image topic (the gateway's prefix is this
    // test's own).
    let bus = Bus::new(gw.names.clone(), "gwtest_goal_images").expect("iceoryx2");
    let pictures = bus.goal_image_subscriber().expect("goal_image subscriber");

    // A 360° picture far larger than the robot's 64 x 16 camera (the publisher's pool
    // grows) and than a UDP datagram (DDS sends it in fragments, reliably), BGR, rows
    // padded by 4 bytes.
    let (w, h) = (640u32, 160u32);
    let step = w * 3 + 4;
    let good = Image {
        header: common::header("goal_camera"),
        height: h,
        width: w,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step,
        data: (0..step * h).map(|i| (i * 11 % 241) as u8).collect(),
    };
    let mut short = good.clone();
    short.data.truncate(1000);
    // Small, to fit on the peer's command line.
    let yuv = Image {
        header: common::header("goal_camera"),
        height: 2,
        width: 8,
        encoding: "yuv422".into(),
        is_bigendian: 0,
        step: 16,
        data: vec![128; 32],
    };
    let good_json = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("gwtest_goal_image_{}.json", std::process::id()));
    let mut peer = Peer::start(&[
        "publish".into(),
        sample("goal_image", &short),
        sample("goal_image", &yuv),
        "--sample=wait".into(),
        common::sample_in_file("goal_image", &good, &good_json),
    ]);
    assert_eq!(peer.line(), "matched");
    // Read by the peer before it matched.
    let _ = std::fs::remove_file(&good_json);
    gw.wait(
        "the gateway's goal image reader matches the peer's writer",
        |s| s.matched.goal_image_publishers >= 1,
    );
    assert_eq!(peer.line(), "waiting");
    let s = gw.wait("the malformed pictures are counted", |s| {
        s.core.rejected(Channel::GoalImage) == 2
    });
    let c = &s.core;
    assert_eq!(c.rejections.count(RejectKind::ShortImageData), 1, "{c:#?}");
    assert_eq!(c.rejections.count(RejectKind::UnknownEncoding), 1, "{c:#?}");
    assert_eq!(c.goal_images, 0);
    let mut early = 0;
    pictures.drain(|_, _| early += 1).expect("receive");
    assert_eq!(early, 0, "a malformed picture reached perception's topic");

    peer.go();
    assert_eq!(peer.line(), "acked");
    let deadline = Instant::now() + DEADLINE;
    let (header, pixels) = next_panorama(&pictures, deadline);
    assert_eq!((header.width, header.height), (w, h));
    assert_eq!(header.encoding().expect("encoding"), PixelEncoding::Rgb8);
    header.validate_payload(pixels.len()).expect("payload");
    // Each row flipped (the panorama's column 0 is the picture's rightmost), BGR as RGB,
    // the padding dropped.
    let mut want = Vec::with_capacity((w * h * 3) as usize);
    for r in 0..h as usize {
        for c in (0..w as usize).rev() {
            let at = r * step as usize + c * 3;
            want.extend([good.data[at + 2], good.data[at + 1], good.data[at]]);
        }
    }
    assert!(pixels == want, "goal picture pixels differ");
    assert_eq!(header.stamps.sensor_ns, 1_765_000_000_250_000_000);
    assert!(header.stamps.ingest_ns > 0);
    println!(
        "goal_image got rgb8 {} x {}, first pixels {:?}",
        header.width,
        header.height,
        &pixels[..6]
    );
    let s = gw.wait("the good picture is counted", |s| s.core.goal_images == 1);
    let mut more = 0;
    pictures.drain(|_, _| more += 1).expect("receive");
    assert_eq!(more, 0, "only the good picture reaches perception's topic");
    peer.finish();

    let s2 = gw.stop().stats;
    assert_eq!(s2.core.goal_images, 1);
    assert_eq!(s2.core.rejected(Channel::GoalImage), 2);
    assert_eq!(s2.core.rejections.total(), 2);
    assert_eq!((s2.core.images, s2.core.panoramas), (0, 0));
    assert_eq!((s.ros_read_errors, s.ipc_errors), (0, 0));
    assert_eq!((s2.ros_read_errors, s2.ipc_errors), (0, 0));
}

/// What the stand-in Nav2 server tells the test.
#[derive(Debug)]
enum Nav2Seen {
    /// A goal (numbered in order of arrival), accepted.
    Goal(usize, NavigateToPoseGoal),
    /// A cancel request for goal `usize`, answered and the goal ended CANCELED.
    Cancel(usize),
}

/// A `NavigateToPose` result of one distro, as the stand-in sends it.
trait StandInResult: Message + Clone + Send + 'static {
    /// The result of a goal that ends with Nav2 error `code` and `msg`: Jazzy's carries
    /// them, Humble's (`std_msgs/Empty`) cannot.
    fn with_error(error: Option<(u16, &str)>) -> Self;
}

impl StandInResult for jazzy::NavigateToPoseResult {
    fn with_error(error: Option<(u16, &str)>) -> Self {
        let (error_code, error_msg) = error.unwrap_or((Self::NONE, ""));
        Self {
            error_code,
            error_msg: error_msg.into(),
        }
    }
}

impl StandInResult for humble::NavigateToPoseResult {
    fn with_error(_: Option<(u16, &str)>) -> Self {
        Self::default()
    }
}

/// How the stand-in ends goal `i`: its status and the Nav2 error its result carries.
type Finish = (usize, GoalStatusEnum, Option<(u16, &'static str)>);

/// A stand-in for Nav2's `navigate_to_pose` server on its own ros2-client node, with the
/// service mapping `mapping` and the result type of the distro this build speaks
/// ([`Distro::DEFAULT`]: a gateway expecting the other distro's result fails to decode
/// it): it accepts every goal and sends one feedback for it, ends goal `i` as the test
/// sends on `finish`, and answers a cancel by ending the goal CANCELED. Runs until
/// `finish` is closed.
fn nav2_stand_in(
    mapping: ServiceMapping,
    finish: mpsc::Receiver<Finish>,
    seen: mpsc::Sender<Nav2Seen>,
) -> JoinHandle<()> {
    match Distro::DEFAULT {
        Distro::Jazzy => std::thread::spawn(move || {
            serve_navigate_to_pose::<jazzy::NavigateToPoseResult>(mapping, &finish, &seen)
        }),
        Distro::Humble => std::thread::spawn(move || {
            serve_navigate_to_pose::<humble::NavigateToPoseResult>(mapping, &finish, &seen)
        }),
    }
}

fn serve_navigate_to_pose<R: StandInResult>(
    mapping: ServiceMapping,
    finish: &mpsc::Receiver<Finish>,
    seen: &mpsc::Sender<Nav2Seen>,
) {
    let context =
        Context::with_options(ContextOptions::new().domain_id(DOMAIN)).expect("stand-in context");
    let mut node = context
        .new_node(
            NodeName::new("/", "nav2_stand_in").expect("name"),
            NodeOptions::new(),
        )
        .expect("stand-in node");
    let qos = aifnav_gateway::nav2_action::server_qos();
    let server: ActionServer<NavigateToPoseGoal, R, NavigateToPoseFeedback> = node
        .create_action_server(
            mapping,
            &Name::new("/", "navigate_to_pose").expect("name"),
            &ActionTypeName::new("nav2_msgs", "NavigateToPose"),
            qos,
        )
        .expect("stand-in action server");
    let mut goals: Vec<GoalId> = Vec::new();
    let mut result_requests: Vec<(GoalId, RmwRequestId)> = Vec::new();
    let mut to_end: Vec<Finish> = Vec::new();
    let deadline = Instant::now() + DEADLINE;
    loop {
        match finish.try_recv() {
            Ok(f) => to_end.push(f),
            Err(mpsc::TryRecvError::Disconnected) => return,
            Err(mpsc::TryRecvError::Empty) => {}
        }
        assert!(
            Instant::now() < deadline,
            "the stand-in ran past {DEADLINE:?}"
        );
        while let Some((req, g)) = server.receive_goal().expect("receive goal") {
            server
                .send_goal_response(
                    req,
                    SendGoalResponse {
                        accepted: true,
                        stamp: ros2_client::builtin_interfaces::Time::ZERO,
                    },
                )
                .expect("goal response");
            server
                .send_feedback(
                    g.goal_id,
                    NavigateToPoseFeedback {
                        current_pose: g.goal.pose.clone(),
                        distance_remaining: 1.5,
                        ..NavigateToPoseFeedback::default()
                    },
                )
                .expect("feedback");
            goals.push(g.goal_id);
            let _ = seen.send(Nav2Seen::Goal(goals.len() - 1, g.goal));
        }
        while let Some((req, r)) = server.receive_result_request().expect("result request") {
            result_requests.push((r.goal_id, req));
        }
        while let Some((req, c)) = server.receive_cancel_request().expect("cancel request") {
            // ros2-client keeps the request's goal id private; its Debug shows it.
            let text = format!("{c:?}");
            let i = goals
                .iter()
                .position(|id| text.contains(&format!("{id:?}")))
                .expect("a cancel for a goal the stand-in has");
            server
                .send_cancel_response(
                    req,
                    CancelGoalResponse {
                        return_code: CancelGoalResponseEnum::None,
                        goals_canceling: Vec::new(),
                    },
                )
                .expect("cancel response");
            to_end.push((i, GoalStatusEnum::Canceled, None));
            let _ = seen.send(Nav2Seen::Cancel(i));
        }
        to_end.retain(|&(i, status, error)| {
            let Some(&(_, req)) = goals
                .get(i)
                .and_then(|id| result_requests.iter().find(|(g, _)| g == id))
            else {
                return true;
            };
            server
                .send_result(
                    req,
                    GetResultResponse {
                        status,
                        result: R::with_error(error),
                    },
                )
                .expect("result");
            false
        });
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A Nav2 error the stand-in's Jazzy result carries (nav2_msgs' `NO_VALID_PATH` of
/// ComputePathToPose; any nonzero code is an error).
const NAV2_ERROR: (u16, &str) = (104, "stand-in: no valid path");

#[test]
fn gateway_drives_through_a_navigate_to_pose_server_and_reports_motion_results() {
    if ran_in_own_netns(
        "gateway_drives_through_a_navigate_to_pose_server_and_reports_motion_results",
        "Nav2 got goal 1 at (1.50, -2.00)",
    ) {
        return;
    }
    drives_through_a_navigate_to_pose_server("nav2", RosServiceMapping::Enhanced);
}

/// The same with the service mapping of rmw_cyclonedds (`[topics] service_mapping =
/// "cyclone"`): the goal, result and cancel services carry Cyclone's request header.
#[test]
fn gateway_drives_through_a_navigate_to_pose_server_with_the_cyclone_service_mapping() {
    if ran_in_own_netns(
        "gateway_drives_through_a_navigate_to_pose_server_with_the_cyclone_service_mapping",
        "Nav2 (service mapping Cyclone) got goal 1 at (1.50, -2.00)",
    ) {
        return;
    }
    drives_through_a_navigate_to_pose_server("nav2_cyclone", RosServiceMapping::Cyclone);
}

fn drives_through_a_navigate_to_pose_server(name: &str, service_mapping: RosServiceMapping) {
    let mapping_name = match service_mapping {
        RosServiceMapping::Enhanced => "enhanced",
        RosServiceMapping::Cyclone => "cyclone",
        RosServiceMapping::Basic => "basic",
    };
    let profile = RobotProfile::from_toml_str(
        &format!(
            "{PROFILE}\n[control]\nbackend = \"nav2\"\n[topics]\nservice_mapping = \"{mapping_name}\"\n"
        ),
        "nav2_robot.toml",
    )
    .expect("nav2 profile");
    assert_eq!(profile.topics.service_mapping, service_mapping);
    let mapping = match service_mapping {
        RosServiceMapping::Enhanced => ServiceMapping::Enhanced,
        RosServiceMapping::Cyclone => ServiceMapping::Cyclone,
        RosServiceMapping::Basic => ServiceMapping::Basic,
    };
    let mut gw = Gateway::start_with(name, profile);
    let bus = Bus::new(gw.names.clone(), &format!("gwtest_{name}")).expect("iceoryx2");
    let goals = bus.publisher::<Goal>(Topic::Goal).expect("goal publisher");
    let results = bus
        .subscriber::<MotionResult>(Topic::MotionResult)
        .expect("motion_result subscriber");
    let goal = |seq: u64, x: f64, y: f64, yaw: f64| Goal {
        seq,
        x,
        y,
        yaw,
        tolerance: 0.2,
        action: 2,
        ..Goal::default()
    };
    let deadline = Instant::now() + DEADLINE;
    let left = || deadline.saturating_duration_since(Instant::now());
    // Nav2 owns cmd_vel: the stack's commands are not forwarded.
    let cmd = bus
        .publisher::<CmdVel>(Topic::CmdVel)
        .expect("cmd_vel publisher");
    cmd.send(CmdVel::new(StampChain::default(), 0.1, 0.0))
        .expect("send");
    let s = gw.wait("the command is dropped", |s| s.cmd_vels_dropped == 1);
    assert_eq!(s.core.cmd_vels, 0);

    // The first goal comes before the server: it waits for it.
    goals.send(goal(1, 1.5, -2.0, 0.8)).expect("send goal");
    let s = gw.wait("the gateway takes the goal", |s| s.nav2.goals == 1);
    assert!(s.nav2.enabled && !s.nav2.server_ready, "{:?}", s.nav2);
    let (finish, finish_rx) = mpsc::channel();
    let (seen_tx, seen) = mpsc::channel();
    let server = nav2_stand_in(mapping, finish_rx, seen_tx);
    gw.wait("the gateway sees the action server", |s| {
        s.nav2.server_ready
    });
    let Nav2Seen::Goal(0, g) = seen.recv_timeout(left()).expect("goal at Nav2") else {
        panic!("expected the first goal");
    };
    assert_eq!(g.pose.header.frame_id, "odom");
    let p = g.pose.pose;
    assert_eq!((p.position.x, p.position.y, p.position.z), (1.5, -2.0, 0.0));
    let q = p.orientation;
    assert!((q.norm_squared() - 1.0).abs() < 1e-12 && (q.yaw() - 0.8).abs() < 1e-12);
    assert_eq!((q.x, q.y), (0.0, 0.0));
    assert_eq!(g.behavior_tree, "");
    println!(
        "Nav2{} got goal 1 at ({:.2}, {:.2}) yaw {:.2}",
        if mapping == ServiceMapping::Cyclone {
            " (service mapping Cyclone)"
        } else {
            ""
        },
        p.position.x,
        p.position.y,
        q.yaw()
    );
    gw.wait("Nav2 accepted it and its feedback arrived", |s| {
        s.nav2.server_ready && s.nav2.accepted == 1 && s.nav2.feedbacks >= 1
    });
    finish
        .send((0, GoalStatusEnum::Succeeded, None))
        .expect("finish");
    let next_result = || {
        let r = results
            .recv_timeout(left())
            .expect("motion_result")
            .expect("a motion result");
        (r.seq, r.outcome().expect("outcome"), r)
    };
    let (seq, outcome, r) = next_result();
    assert_eq!((seq, outcome), (1, MotionOutcome::Reached));
    r.validate().expect("a valid motion result");

    // A goal replaced by the next: canceled at Nav2, its result reports nothing; the next
    // ends ABORTED, which is Blocked.
    goals.send(goal(2, 3.0, 0.0, 0.0)).expect("send goal");
    assert!(matches!(
        seen.recv_timeout(left()).expect("goal 2"),
        Nav2Seen::Goal(1, _)
    ));
    gw.wait("Nav2 accepted the second goal", |s| s.nav2.accepted == 2);
    goals.send(goal(3, -1.0, 2.0, -3.0)).expect("send goal");
    let mut cancel = None;
    let mut third = None;
    for _ in 0..2 {
        match seen.recv_timeout(left()).expect("cancel and goal 3") {
            Nav2Seen::Cancel(i) => cancel = Some(i),
            Nav2Seen::Goal(i, g) => third = Some((i, g)),
        }
    }
    assert_eq!(cancel, Some(1), "the replaced goal is canceled");
    let (i, g) = third.expect("the third goal");
    assert_eq!(
        (i, g.pose.pose.position.x, g.pose.pose.position.y),
        (2, -1.0, 2.0)
    );
    gw.wait("the canceled goal's result came back", |s| {
        s.nav2.results == 2 && s.nav2.cancels_answered == 1 && s.nav2.accepted == 3
    });
    finish
        .send((2, GoalStatusEnum::Aborted, None))
        .expect("finish");
    let (seq, outcome, _) = next_result();
    assert_eq!(
        (seq, outcome),
        (3, MotionOutcome::Blocked),
        "nothing for the canceled goal 2, Blocked for 3"
    );

    // ABORTED with a Nav2 error (Jazzy's result carries it; Humble's cannot): Blocked,
    // and the error is counted (and logged).
    goals.send(goal(4, 0.5, 0.5, 1.0)).expect("send goal");
    assert!(matches!(
        seen.recv_timeout(left()).expect("goal 4"),
        Nav2Seen::Goal(3, _)
    ));
    gw.wait("Nav2 accepted the fourth goal", |s| s.nav2.accepted == 4);
    finish
        .send((3, GoalStatusEnum::Aborted, Some(NAV2_ERROR)))
        .expect("finish");
    let (seq, outcome, _) = next_result();
    assert_eq!((seq, outcome), (4, MotionOutcome::Blocked));
    let s = gw.stop().stats;
    assert_eq!(results.next().expect("motion_result"), None);
    let n = s.nav2;
    assert_eq!(
        (
            n.goals,
            n.accepted,
            n.rejected,
            n.cancels,
            n.results,
            n.motion_results,
            n.errors
        ),
        (4, 4, 0, 1, 4, 3, 0),
        "{n:?}"
    );
    let want_errors = match Distro::DEFAULT {
        Distro::Jazzy => (1, NAV2_ERROR.0),
        Distro::Humble => (0, 0),
    };
    assert_eq!((n.result_errors, n.last_error_code), want_errors, "{n:?}");
    println!(
        "{} result of goal 4: Blocked, Nav2 errors counted {} (last code {})",
        Distro::DEFAULT,
        n.result_errors,
        n.last_error_code
    );
    drop(finish);
    server.join().expect("the stand-in does not panic");
}
