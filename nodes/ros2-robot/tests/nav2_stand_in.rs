//! The stand-in `navigate_to_pose` server against the gateway's own action client
//! (`aifnav_gateway::nav2_action::Nav2Action`), over DDS in a network namespace of its own
//! (the test re-runs itself under `unshare --net`; a namespace that cannot be made fails
//! it). The test plays the robot: it publishes `/odom` and `/scan` at 20 Hz (open space, the
//! robot where the test puts it) and takes `/cmd_vel`. Checked: a goal where the robot
//! stands ends SUCCEEDED; a goal ahead is driven (a forward command over DDS, feedback)
//! until its cancel, answered, ends it CANCELED; a goal the robot never gets closer to ends
//! ABORTED (blocked) after `control.blocked_timeout_s`; a goal in another frame is refused.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_gateway::core::nav2::{Nav2Config, navigate_goal};
use aifnav_gateway::nav2_action::{ActionEvent, Nav2Action};
use aifnav_gateway::process::{publisher, ros_name, subscription};
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::{Quaternion, Twist};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::LaserScan;
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_messages::Goal;
use aifnav_ros2_robot::nav2_server::{ServerConfig, run};
use aifnav_ros2_robot::ros_node::RosNode;
use ros2_client::ServiceMapping;

const IN_NETNS: &str = "AIFNAV_IN_NETNS";
const DOMAIN: u16 = 31;
/// How long one phase may take before the test fails.
const PHASE: Duration = Duration::from_secs(30);
/// The robot's sensor rate (the test's stream, not a wait for discovery).
const SENSOR_PERIOD: Duration = Duration::from_millis(50);

/// Outside the namespace: re-runs `name` inside one and checks it passed; `true` then.
fn ran_in_own_netns(name: &str) -> bool {
    if std::env::var_os(IN_NETNS).is_some() {
        return false;
    }
    let exe = std::env::current_exe().expect("the test binary");
    let out = aifnav_gateway::netns::command_in_own_netns(&exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .env(IN_NETNS, "1")
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot create a network namespace: `unshare` did not run: {e}")
        });
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("unshare failed"),
        "cannot create a network namespace (`unshare --net` needs CAP_SYS_ADMIN, e.g. root): {stderr}"
    );
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "the run inside the network namespace failed ({}):\n{stdout}\n{stderr}",
        out.status
    );
    println!("{stdout}");
    true
}

struct Robot {
    node: RosNode,
    odom: ros2_client::Publisher<Odometry>,
    scan: ros2_client::Publisher<LaserScan>,
    cmd: ros2_client::Subscription<Twist>,
    action: Nav2Action,
    events: Vec<ActionEvent>,
    /// Forward commands seen (linear > 0).
    forward: u64,
    t_ns: u64,
}

impl Robot {
    /// One sensor period: odometry at (x, y, 0) and an open scan, the action polled, the
    /// commands taken.
    fn tick(&mut self, x: f64, y: f64) {
        self.t_ns += SENSOR_PERIOD.as_nanos() as u64;
        let header = |frame: &str| Header {
            stamp: Time::from_nanos(self.t_ns),
            frame_id: frame.into(),
        };
        let mut o = Odometry {
            header: header("odom"),
            child_frame_id: "base_footprint".into(),
            ..Odometry::default()
        };
        o.pose.pose.position.x = x;
        o.pose.pose.position.y = y;
        o.pose.pose.orientation = Quaternion::from_yaw(0.0);
        self.odom.publish(o).expect("publish odometry");
        let n = 360;
        let inc = std::f32::consts::TAU / n as f32;
        self.scan
            .publish(LaserScan {
                header: header("base_scan"),
                angle_min: -std::f32::consts::PI,
                angle_max: -std::f32::consts::PI + inc * (n - 1) as f32,
                angle_increment: inc,
                range_min: 0.12,
                range_max: 3.5,
                ranges: vec![3.0; n],
                ..LaserScan::default()
            })
            .expect("publish a scan");
        self.action.poll(&self.node.node, true, &mut self.events);
        while let Ok(Some((t, _))) = self.cmd.take() {
            if t.linear.x > 0.0 {
                self.forward += 1;
            }
        }
        std::thread::sleep(SENSOR_PERIOD);
    }

    /// Ticks at (x, y) until an event `want` picks arrives; returns what it picked.
    fn until<T>(
        &mut self,
        what: &str,
        x: f64,
        y: f64,
        mut want: impl FnMut(&ActionEvent) -> Option<T>,
    ) -> T {
        let deadline = Instant::now() + PHASE;
        loop {
            let mut pending = std::mem::take(&mut self.events).into_iter();
            while let Some(e) = pending.next() {
                println!("event: {e:?}");
                if let Some(t) = want(&e) {
                    // The rest is for the next phase.
                    self.events.extend(pending);
                    return t;
                }
            }
            assert!(Instant::now() < deadline, "no {what} within {PHASE:?}");
            self.tick(x, y);
        }
    }

    fn send(&mut self, seq: u64, x: f64, y: f64, frame: &str) {
        let goal = Goal {
            seq,
            x,
            y,
            yaw: 0.0,
            tolerance: 0.2,
            action: 0,
            ..Goal::default()
        };
        let cfg = Nav2Config {
            frame_id: frame.into(),
            ..Nav2Config::default()
        };
        let g = navigate_goal(&goal, &cfg, self.t_ns).expect("a goal");
        self.action.send(seq, g, &mut self.events);
    }
}

/// GoalStatus codes (action_msgs/msg/GoalStatus).
const SUCCEEDED: i8 = 4;
const CANCELED: i8 = 5;
const ABORTED: i8 = 6;

fn result_of(seq: u64) -> impl FnMut(&ActionEvent) -> Option<i8> {
    move |e| match e {
        ActionEvent::Result { seq: s, status, .. } if *s == seq => Some(*status),
        _ => None,
    }
}

#[test]
fn the_stand_in_drives_succeeds_cancels_and_aborts_goals_over_dds() {
    if ran_in_own_netns("the_stand_in_drives_succeeds_cancels_and_aborts_goals_over_dds") {
        return;
    }
    let profile = RobotProfile::builtin("turtlebot3_lds").expect("profile");
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let cfg = ServerConfig {
            goal_tolerance: profile.control.goal_tolerance,
            profile: profile.clone(),
            domain_id: DOMAIN,
            node_name: "nav2_stand_in_test".into(),
        };
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || run(&cfg, Some(&stop)).expect("the server runs"))
    };
    let t = &profile.topics;
    let mut node = RosNode::open(DOMAIN, "robot_test").expect("ROS node");
    let n = |name: &str| ros_name("test", name, "robot_test").expect("name");
    let odom = publisher(&mut node.node, &n(&t.odom), &t.qos.odom).expect("odom");
    let scan = publisher(&mut node.node, &n(&t.scan), &t.qos.scan).expect("scan");
    let cmd = subscription(&mut node.node, &n(&t.cmd_vel), &t.qos.cmd_vel).expect("cmd_vel");
    let action = Nav2Action::new(
        &mut node.node,
        ServiceMapping::Enhanced,
        &n(&t.navigate_to_pose),
        aifnav_gateway::ros::Distro::DEFAULT == aifnav_gateway::ros::Distro::Jazzy,
    )
    .expect("action client");
    node.spin().expect("spinner");
    let mut robot = Robot {
        node,
        odom,
        scan,
        cmd,
        action,
        events: Vec::new(),
        forward: 0,
        t_ns: 1_000_000_000,
    };
    // Discovery: the client sees the server's three services.
    robot.until("server", 0.0, 0.0, |e| {
        matches!(e, ActionEvent::ServerReady).then_some(())
    });

    // 1. Where the robot stands: reached.
    robot.send(1, 0.05, 0.0, "odom");
    assert_eq!(robot.until("result 1", 0.0, 0.0, result_of(1)), SUCCEEDED);

    // 2. Ahead: driven forward over DDS, with feedback, until canceled.
    robot.send(2, 2.0, 0.0, "odom");
    let forward_before = robot.forward;
    robot.until("feedback on goal 2", 0.0, 0.0, |e| {
        matches!(e, ActionEvent::Feedback(2, _)).then_some(())
    });
    let deadline = Instant::now() + PHASE;
    while robot.forward == forward_before {
        assert!(Instant::now() < deadline, "no forward command for goal 2");
        robot.tick(0.0, 0.0);
    }
    let mut events = std::mem::take(&mut robot.events);
    robot.action.cancel(2, &mut events);
    robot.events = events;
    let (mut answered, mut status) = (None, None);
    while answered.is_none() || status.is_none() {
        robot.until("the cancel's answer and result 2", 0.0, 0.0, |e| match e {
            ActionEvent::CancelAnswered(2, code) => {
                answered = Some(*code);
                Some(())
            }
            ActionEvent::Result {
                seq: 2, status: s, ..
            } => {
                status = Some(*s);
                Some(())
            }
            _ => None,
        });
    }
    assert_eq!(answered, Some(0), "the cancel is accepted (ERROR_NONE)");
    assert_eq!(status, Some(CANCELED));

    // 3. The robot never gets closer: blocked, ABORTED.
    robot.send(3, 1.0, 0.0, "odom");
    assert_eq!(robot.until("result 3", 0.0, 0.0, result_of(3)), ABORTED);

    // 4. A goal in another frame is refused.
    robot.send(4, 1.0, 0.0, "map");
    robot.until("goal 4 refused", 0.0, 0.0, |e| {
        matches!(e, ActionEvent::Rejected(4)).then_some(())
    });

    stop.store(true, Ordering::SeqCst);
    let c = server.join().expect("the server does not panic");
    println!("server counters: {c:?}");
    assert_eq!(
        (
            c.goals,
            c.accepted,
            c.rejected,
            c.succeeded,
            c.canceled,
            c.aborted
        ),
        (4, 3, 1, 1, 1, 1),
        "{c:?}"
    );
    assert!(
        c.feedbacks >= 1 && c.cmd_vels >= 1 && c.results_sent == 3,
        "{c:?}"
    );
    assert_eq!((c.errors, c.bad_inputs), (0, 0), "{c:?}");
    let node = robot.node;
    drop((robot.odom, robot.scan, robot.cmd, robot.action));
    node.shutdown();
}
