//! The `aifnav-frontier` binary over real iceoryx2 services (a prefix of its own): odometry,
//! a scan and an observation in; a goal and a belief out; a clean exit on SIGTERM.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use aifnav_messages::{Belief, Goal, Mode, Observation, Odom, Scan, StampChain};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_sim::{CellState, OccupancyGrid, Pose2};
use aifnav_transport::Bus;

struct Proc {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Proc {
    fn spawn(names: &ServiceNames) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_aifnav-frontier"))
            .args(["--prefix", names.prefix(), "--robot", "turtlebot3_lds"])
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    fn wait_for(&mut self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    self.seen.push(l.clone());
                    if l.contains(needle) {
                        return l;
                    }
                }
                Err(_) => panic!("no {needle:?} on stderr; saw {:#?}", self.seen),
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // Only if a test failed half-way: end our own child, by its id.
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[test]
fn binary_answers_an_observation_with_a_goal_and_exits_on_sigterm() {
    let names =
        ServiceNames::new(&format!("aifnav_test_frontier_{}/", std::process::id())).unwrap();
    let bus = Bus::new(names.clone(), "fake_stack").unwrap();
    let odom_pub = bus.publisher::<Odom>(Topic::Odom).unwrap();
    let scan_pub = bus.publisher::<Scan>(Topic::Scan).unwrap();
    let obs_pub = bus.publisher::<Observation>(Topic::Observation).unwrap();
    let goal_sub = bus.subscriber::<Goal>(Topic::Goal).unwrap();
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief).unwrap();
    let mut proc = Proc::spawn(&names);
    let ready = proc.wait_for("frontier node ready", Duration::from_secs(30));
    assert!(
        ready.contains(&format!("pid={}", proc.child.id())),
        "{ready}"
    );

    // A 6 x 4 m room with an opening to the east; the robot in its west half.
    let res = 0.05;
    let mut g = OccupancyGrid::new(200, 100, res, Pose2::default(), CellState::Occupied).unwrap();
    for iy in 0..100 {
        for ix in 0..200 {
            let (x, y) = g.cell_center(ix, iy);
            if (x > 0.5 && x < 6.5 && y > 0.5 && y < 4.5) || (x >= 6.5 && y > 2.0 && y < 3.0) {
                g.set(ix, iy, CellState::Free);
            }
        }
    }
    let mut profile = aifnav_config::RobotProfile::builtin("turtlebot3_lds").unwrap();
    profile.lidar.noise_std = 0.0;
    let lidar = common::lidar(&profile);
    let mut s = aifnav_sim::Scan::default();
    let truth = Pose2::new(1.5, 2.5, 0.0);
    lidar.scan_into::<rand_chacha::ChaCha8Rng, _>(&g, &[], &truth, None, |_| {}, &mut s);
    let stamps = StampChain {
        sensor_ns: 1_000,
        ingest_ns: 1,
        ..StampChain::default()
    };
    odom_pub
        .send(Odom::new(stamps, 0.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    let scan = Scan::from_ranges(
        stamps,
        0.0,
        s.angle_increment,
        s.range_min,
        s.range_max,
        &s.ranges,
    )
    .unwrap();
    scan_pub.send(scan).unwrap();
    obs_pub
        .send(Observation::new(stamps, 0, true, -1.0, &[1.0; 12], (0.0, 0.0, 0.0), 12.0).unwrap())
        .unwrap();

    let goal = goal_sub
        .recv_timeout(Duration::from_secs(20))
        .unwrap()
        .expect("a goal");
    let belief = belief_sub
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("a belief");
    goal.validate().unwrap();
    belief.validate().unwrap();
    assert_eq!(goal.seq, 1);
    assert!(!goal.is_stay(), "{goal:?}");
    assert!(goal.x.hypot(goal.y) <= 1.5 + 1e-9, "{goal:?}");
    assert_eq!(belief.mode().unwrap(), Mode::Explore);
    proc.wait_for("frontier step", Duration::from_secs(5));

    let pid = proc.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(st) = proc.child.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "no exit on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
}
