//! The control process over real iceoryx2 services, each test under its own prefix: a fake
//! simulator (unicycle, ray-cast lidar in an empty or cluttered world) publishes odom and
//! scan, integrates the CmdVel that answers each scan, and checks the lock-step protocol
//! and the motion results.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_control::{ControlNode, Mode};
use aifnav_messages::{CmdVel, Goal, MotionOutcome, MotionResult, Odom, Scan, StampChain};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_transport::{Bus, Pub, Sub};
use common::{World, integrate};

const TICK_NS: u64 = 50_000_000;

fn unique(test: &str) -> ServiceNames {
    ServiceNames::new(&format!(
        "aifnav_test_control_{test}_{}/",
        std::process::id()
    ))
    .unwrap()
}

fn profile() -> RobotProfile {
    RobotProfile::builtin("turtlebot3_waffle").unwrap()
}

fn goal(seq: u64, x: f64, y: f64) -> Goal {
    Goal {
        stamps: StampChain::ingest(0, aifnav_runtime::now_ns())
            .observed(aifnav_runtime::now_ns())
            .decided(aifnav_runtime::now_ns()),
        seq,
        x,
        y,
        tolerance: 0.3,
        action: 0,
        ..Goal::default()
    }
}

/// The simulator side of the protocol.
struct FakeSim {
    odom: Pub<Odom>,
    scan: Pub<Scan>,
    goal: Pub<Goal>,
    cmd: Sub<CmdVel>,
    result: Sub<MotionResult>,
    world: World,
    pose: (f64, f64, f64),
    vel: (f64, f64),
    tick: u64,
    profile: RobotProfile,
    _bus: Bus,
}

impl FakeSim {
    fn new(names: &ServiceNames, world: World) -> Self {
        let bus = Bus::new(names.clone(), "fake_sim").unwrap();
        Self {
            odom: bus.publisher(Topic::Odom).unwrap(),
            scan: bus.publisher(Topic::Scan).unwrap(),
            goal: bus.publisher(Topic::Goal).unwrap(),
            cmd: bus.subscriber(Topic::CmdVel).unwrap(),
            result: bus.subscriber(Topic::MotionResult).unwrap(),
            world,
            pose: (0.0, 0.0, 0.0),
            vel: (0.0, 0.0),
            tick: 0,
            profile: profile(),
            _bus: bus,
        }
    }

    fn stamp(&self) -> u64 {
        self.tick * TICK_NS
    }

    /// Publishes this tick's odometry, then its scan; returns the scan.
    fn publish_tick(&self) -> Scan {
        let (x, y, yaw) = self.pose;
        let t = self.stamp();
        self.odom
            .send(Odom::new(
                StampChain::ingest(t, aifnav_runtime::now_ns()),
                x,
                y,
                yaw,
                self.vel.0,
                self.vel.1,
            ))
            .unwrap();
        let scan = self.world.scan(self.pose, &self.profile.lidar, 360, t);
        self.scan.send(scan).unwrap();
        scan
    }

    /// Integrates the tick with the command that answered it and moves on.
    fn integrate(&mut self, cmd: &CmdVel) {
        assert_eq!(cmd.stamps.sensor_ns, self.stamp(), "answer to another tick");
        self.vel = (cmd.linear, cmd.angular);
        self.pose = integrate(self.pose, self.vel, TICK_NS as f64 * 1e-9);
        self.tick += 1;
    }

    fn cmds(&self) -> Vec<CmdVel> {
        let mut v = Vec::new();
        self.cmd.drain(|c| v.push(c)).unwrap();
        v
    }

    fn results(&self) -> Vec<MotionResult> {
        let mut v = Vec::new();
        self.result.drain(|r| v.push(r)).unwrap();
        v
    }
}

/// The one answer to `scan`: same stamps, control hop set.
fn assert_answers(cmd: &CmdVel, scan: &Scan) {
    assert_eq!(cmd.stamps.sensor_ns, scan.stamps.sensor_ns);
    assert_eq!(cmd.stamps.ingest_ns, scan.stamps.ingest_ns);
    assert!(cmd.stamps.control_ns >= scan.stamps.ingest_ns && cmd.stamps.control_ns > 0);
    cmd.validate().unwrap();
}

/// Drives ticks (in-process node) until a motion result appears; returns it and the
/// number of ticks. Every scan gets exactly one answer.
fn drive_until_result(
    sim: &mut FakeSim,
    node: &mut ControlNode,
    max_ticks: usize,
) -> (MotionResult, usize) {
    for k in 0..max_ticks {
        let scan = sim.publish_tick();
        node.process_pending();
        let cmds = sim.cmds();
        assert_eq!(cmds.len(), 1, "tick {}: {} answers", sim.tick, cmds.len());
        assert_answers(&cmds[0], &scan);
        let results = sim.results();
        sim.integrate(&cmds[0]);
        if let Some(r) = results.first() {
            assert_eq!(results.len(), 1);
            assert_eq!(
                (cmds[0].linear, cmds[0].angular),
                (0.0, 0.0),
                "stops with the result"
            );
            return (*r, k + 1);
        }
    }
    panic!("no motion result within {max_ticks} ticks");
}

#[test]
fn lockstep_answers_every_scan_once_holds_while_idle_and_reports_once() {
    let names = unique("lockstep_answers_every_scan_once");
    let mut sim = FakeSim::new(&names, World::empty());
    let p = profile();
    let mut node = ControlNode::new(names, "control_under_test", &p, Mode::LockStep).unwrap();

    // No goal yet: the first scan is held.
    let first = sim.publish_tick();
    node.process_pending();
    node.process_pending();
    assert!(sim.cmds().is_empty(), "answered while idle");
    assert_eq!(node.core().held(), 1);

    // The goal releases the held answer, computed for that very scan.
    sim.goal.send(goal(1, 1.0, 0.5)).unwrap();
    node.process_pending();
    let cmds = sim.cmds();
    assert_eq!(cmds.len(), 1);
    assert_answers(&cmds[0], &first);
    assert_eq!(node.core().held(), 0);
    sim.integrate(&cmds[0]);

    let (r, ticks) = drive_until_result(&mut sim, &mut node, 400);
    r.validate().unwrap();
    assert_eq!(r.seq, 1);
    assert_eq!(r.outcome().unwrap(), MotionOutcome::Reached);
    assert!((r.x - 1.0).hypot(r.y - 0.5) <= 0.15 + 1e-9, "{r:?}");
    assert!(r.distance > 0.9 && r.distance < 1.5, "{}", r.distance);
    assert!(r.stamps.decision_ns > 0 && r.stamps.control_ns >= r.stamps.decision_ns);
    assert!(ticks > 20, "{ticks}");

    // Idle again: held, and a repeated goal (same seq) is not driven again.
    let held = sim.publish_tick();
    node.process_pending();
    assert!(sim.cmds().is_empty());
    sim.goal.send(goal(1, 1.0, 0.5)).unwrap();
    node.process_pending();
    assert!(sim.cmds().is_empty() && sim.results().is_empty());
    assert_eq!(node.core().stats().goals_stale, 1);
    // An invalid goal is rejected and counted.
    sim.goal
        .send(Goal {
            tolerance: 0.0,
            ..goal(5, 0.0, 0.0)
        })
        .unwrap();
    node.process_pending();
    assert!(sim.cmds().is_empty());
    assert_eq!(node.core().stats().rejected_goals, 1);

    // A STAY goal: zero velocity while simulated time advances, then reached.
    let stay = Goal {
        action: Goal::STAY,
        ..goal(2, 0.0, 0.0)
    };
    sim.goal.send(stay).unwrap();
    node.process_pending();
    let cmds = sim.cmds();
    assert_eq!(cmds.len(), 1);
    assert_answers(&cmds[0], &held);
    assert_eq!((cmds[0].linear, cmds[0].angular), (0.0, 0.0));
    sim.integrate(&cmds[0]);
    let (r, ticks) = drive_until_result(&mut sim, &mut node, 100);
    assert_eq!((r.seq, r.outcome().unwrap()), (2, MotionOutcome::Reached));
    // 0.5 s of simulated time at 20 Hz.
    assert_eq!(ticks, 10, "dwell ticks");

    let s = node.core().stats();
    assert_eq!(s.results, 2);
    assert_eq!(s.scans, s.commands + node.core().held() as u64);
}

#[test]
fn lockstep_drives_around_an_obstacle_and_reports_blocked_at_a_wall() {
    let names = unique("lockstep_obstacle_and_wall");
    let world = World::empty()
        .disc(1.0, 0.0, 0.15)
        .wall(2.6, -5.0, 2.6, 5.0);
    let mut sim = FakeSim::new(&names, world);
    let p = profile();
    let mut node = ControlNode::new(names, "control_under_test", &p, Mode::LockStep).unwrap();
    sim.goal.send(goal(1, 2.0, 0.0)).unwrap();
    node.process_pending();
    let (r, _) = drive_until_result(&mut sim, &mut node, 600);
    assert_eq!(r.outcome().unwrap(), MotionOutcome::Reached);
    // The next goal lies behind the wall: blocked, reported with the pose it stopped at.
    let scan = sim.publish_tick();
    node.process_pending();
    assert!(sim.cmds().is_empty());
    sim.goal.send(goal(2, 3.5, 0.0)).unwrap();
    node.process_pending();
    let cmds = sim.cmds();
    assert_eq!(cmds.len(), 1);
    assert_answers(&cmds[0], &scan);
    sim.integrate(&cmds[0]);
    let (r, _) = drive_until_result(&mut sim, &mut node, 600);
    assert_eq!((r.seq, r.outcome().unwrap()), (2, MotionOutcome::Blocked));
    assert!(r.x < 2.6 - p.base.radius && r.x > 2.0, "{r:?}");
    assert_eq!((r.x, r.y), (sim.pose.0, sim.pose.1));
}

#[test]
fn a_goal_that_already_has_a_motion_result_is_not_driven_again() {
    // As after a restart: the result for goal 7 reaches the new instance (history of the
    // motion_result service, or any other publisher of it) before the goal.
    let names = unique("goal_already_reported");
    let mut sim = FakeSim::new(&names, World::empty());
    let bus = Bus::new(names.clone(), "previous_control").unwrap();
    let results = bus.publisher::<MotionResult>(Topic::MotionResult).unwrap();
    let mut node =
        ControlNode::new(names, "control_under_test", &profile(), Mode::LockStep).unwrap();
    let g7 = goal(7, 1.0, 0.0);
    results
        .send(MotionResult::for_goal(
            &g7,
            MotionOutcome::Reached,
            (1.0, 0.0, 0.0),
            1.0,
            aifnav_runtime::now_ns(),
        ))
        .unwrap();
    sim.publish_tick();
    sim.goal.send(g7).unwrap();
    node.process_pending();
    assert!(sim.cmds().is_empty(), "goal 7 driven again");
    assert_eq!(node.core().reported_seq(), 7);
    assert!(node.core().goal().is_none());
    let _ = sim.results();
    // The next goal is driven.
    sim.goal.send(goal(8, 0.5, 0.0)).unwrap();
    node.process_pending();
    let cmds = sim.cmds();
    assert_eq!(cmds.len(), 1);
    assert!(cmds[0].linear > 0.0);
    sim.integrate(&cmds[0]);
    let (r, _) = drive_until_result(&mut sim, &mut node, 400);
    assert_eq!((r.seq, r.outcome().unwrap()), (8, MotionOutcome::Reached));
}

#[test]
fn a_newer_goal_aborts_the_current_one_and_bad_input_is_survived() {
    let names = unique("newer_goal_and_bad_input");
    let mut sim = FakeSim::new(&names, World::empty());
    let mut node =
        ControlNode::new(names, "control_under_test", &profile(), Mode::LockStep).unwrap();
    sim.goal.send(goal(1, 3.0, 0.0)).unwrap();
    for _ in 0..10 {
        sim.publish_tick();
        node.process_pending();
        let c = sim.cmds();
        assert_eq!(c.len(), 1);
        sim.integrate(&c[0]);
    }
    // A scan with a NaN range: rejected, counted, still answered (with a stop).
    let mut bad = sim
        .world
        .scan(sim.pose, &sim.profile.lidar, 360, sim.stamp());
    bad.ranges[3] = f32::NAN;
    sim.scan.send(bad).unwrap();
    // Odometry with NaN: rejected; the last good pose is used.
    let mut odom = Odom::new(
        StampChain::ingest(sim.stamp(), aifnav_runtime::now_ns()),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    );
    odom.x = f64::NAN;
    sim.odom.send(odom).unwrap();
    node.process_pending();
    let c = sim.cmds();
    assert_eq!(c.len(), 1);
    assert_answers(&c[0], &bad);
    assert_eq!((c[0].linear, c[0].angular), (0.0, 0.0));
    sim.integrate(&c[0]);
    let s = node.core().stats();
    assert_eq!((s.rejected_scans, s.rejected_odom), (1, 1));

    // Goal 2 replaces goal 1: goal 1 is dropped without a result (a result would
    // trigger a second capture and keep two steps in flight), goal 2 is driven.
    sim.goal.send(goal(2, 0.0, 0.0)).unwrap();
    node.process_pending();
    assert!(sim.results().is_empty(), "a superseded goal gets no result");
    let (r, _) = drive_until_result(&mut sim, &mut node, 600);
    assert_eq!((r.seq, r.outcome().unwrap()), (2, MotionOutcome::Reached));
    // Shutdown with no goal: nothing to report.
    node.shutdown();
    assert!(sim.results().is_empty());
}

#[test]
fn realtime_answers_at_once_with_zero_velocity_when_idle() {
    let names = unique("realtime_answers_at_once");
    let mut sim = FakeSim::new(&names, World::empty());
    let mut node =
        ControlNode::new(names, "control_under_test", &profile(), Mode::RealTime).unwrap();
    let scan = sim.publish_tick();
    node.process_pending();
    let c = sim.cmds();
    assert_eq!(c.len(), 1);
    assert_answers(&c[0], &scan);
    assert_eq!((c[0].linear, c[0].angular), (0.0, 0.0));
    sim.integrate(&c[0]);
    sim.goal.send(goal(1, 0.6, 0.0)).unwrap();
    let (r, _) = drive_until_result(&mut sim, &mut node, 400);
    assert_eq!(r.outcome().unwrap(), MotionOutcome::Reached);
    let scan = sim.publish_tick();
    node.process_pending();
    let c = sim.cmds();
    assert_eq!(c.len(), 1, "idle scans are answered in real time");
    assert_answers(&c[0], &scan);
    assert_eq!((c[0].linear, c[0].angular), (0.0, 0.0));
    // Shutdown during a motion reports it aborted and sends a last stop.
    sim.integrate(&c[0]);
    sim.goal.send(goal(2, 5.0, 0.0)).unwrap();
    sim.publish_tick();
    node.process_pending();
    assert_eq!(sim.cmds().len(), 1);
    node.shutdown();
    let r = sim.results();
    assert_eq!(r.len(), 1);
    assert_eq!(
        (r[0].seq, r[0].outcome().unwrap()),
        (2, MotionOutcome::Aborted)
    );
    let c = sim.cmds();
    assert_eq!(c.len(), 1);
    assert_eq!((c[0].linear, c[0].angular), (0.0, 0.0));
}

#[test]
fn with_the_nav2_backend_goals_are_not_driven_but_scans_are_answered() {
    let names = unique("nav2_backend");
    let mut sim = FakeSim::new(&names, World::empty());
    let mut nav2 = profile();
    nav2.control.backend = aifnav_config::ControlBackend::Nav2;
    let mut node = ControlNode::new(names, "control_under_test", &nav2, Mode::RealTime).unwrap();
    sim.goal.send(goal(1, 0.6, 0.0)).unwrap();
    for _ in 0..20 {
        let scan = sim.publish_tick();
        node.process_pending();
        let c = sim.cmds();
        assert_eq!(c.len(), 1, "every scan is answered");
        assert_answers(&c[0], &scan);
        assert_eq!(
            (c[0].linear, c[0].angular),
            (0.0, 0.0),
            "the goal is Nav2's"
        );
        sim.integrate(&c[0]);
    }
    assert!(node.core().goal().is_none());
    node.shutdown();
    assert!(
        sim.results().is_empty(),
        "the gateway reports Nav2's results, not control"
    );
}

// ----- the real binary --------------------------------------------------------------------

/// The `aifnav-control` binary, its stderr lines on a channel.
struct Proc {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Proc {
    fn spawn(names: &ServiceNames, extra: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_aifnav-control"))
            .args(["--prefix", names.prefix(), "--robot", "turtlebot3_waffle"])
            .args(extra)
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

    /// Sends `signal` (if any) and waits for the exit; returns whether it succeeded.
    fn stop(&mut self, signal: Option<&str>) -> bool {
        if let Some(signal) = signal {
            let pid = self.child.id().to_string();
            assert!(
                Command::new("kill")
                    .args([signal, &pid])
                    .status()
                    .unwrap()
                    .success()
            );
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status.success();
            }
            assert!(Instant::now() < deadline, "did not exit on {signal:?}");
            std::thread::sleep(Duration::from_millis(20));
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
fn binary_runs_lockstep_in_its_waitset_and_exits_cleanly_on_sigterm() {
    let names = unique("binary_lockstep_sigterm");
    let mut sim = FakeSim::new(&names, World::empty().disc(0.9, 0.05, 0.1));
    let mut proc = Proc::spawn(&names, &[]);
    let ready = proc.wait_for("control node ready", Duration::from_secs(30));
    assert!(
        ready.contains(&format!("pid={}", proc.child.id())),
        "{ready}"
    );

    let wait = Duration::from_secs(5);
    let first = sim.publish_tick();
    assert!(
        sim.cmd
            .recv_timeout(Duration::from_millis(300))
            .unwrap()
            .is_none(),
        "answered while idle"
    );
    sim.goal.send(goal(1, 1.6, 0.0)).unwrap();
    let c = sim
        .cmd
        .recv_timeout(wait)
        .unwrap()
        .expect("held answer released by the goal");
    assert_answers(&c, &first);
    sim.integrate(&c);
    let mut answers = 1;
    let result = loop {
        let scan = sim.publish_tick();
        let c = sim
            .cmd
            .recv_timeout(wait)
            .unwrap()
            .expect("an answer to every scan");
        assert_answers(&c, &scan);
        answers += 1;
        sim.integrate(&c);
        if let Some(r) = sim.result.next().unwrap() {
            break r;
        }
        assert!(answers < 600, "no motion result");
    };
    assert_eq!(
        (result.seq, result.outcome().unwrap()),
        (1, MotionOutcome::Reached)
    );
    // Exactly one answer per scan, none left over.
    assert!(sim.cmd.next().unwrap().is_none());
    assert_eq!(answers as u64, sim.tick);
    // Idle: held again.
    sim.publish_tick();
    assert!(
        sim.cmd
            .recv_timeout(Duration::from_millis(300))
            .unwrap()
            .is_none()
    );

    assert!(proc.stop(Some("-TERM")), "exit status on SIGTERM");
    let stopped = proc.wait_for("control node stopped", Duration::from_secs(5));
    assert!(
        stopped.contains("exit=Interrupt") || stopped.contains("exit=TerminationRequest"),
        "{stopped}"
    );
    // Nothing was active: no motion result at shutdown.
    assert!(sim.result.next().unwrap().is_none());
}

#[test]
fn binary_in_realtime_answers_idle_scans_and_stops_on_sigint() {
    let names = unique("binary_realtime_sigint");
    let sim = FakeSim::new(&names, World::empty());
    let mut proc = Proc::spawn(&names, &["--realtime"]);
    proc.wait_for("control node ready", Duration::from_secs(30));
    let scan = sim.publish_tick();
    let c = sim
        .cmd
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("answered at once");
    assert_answers(&c, &scan);
    assert_eq!((c.linear, c.angular), (0.0, 0.0));
    // A goal is being driven when the signal comes: reported aborted, last stop sent.
    sim.goal.send(goal(1, 5.0, 0.0)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    sim.publish_tick();
    let c = sim
        .cmd
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .unwrap();
    assert!(c.linear > 0.0 || c.angular != 0.0);
    let pid = proc.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    // Read while the node lingers after its last publications.
    let r = sim
        .result
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("aborted at shutdown");
    assert_eq!((r.seq, r.outcome().unwrap()), (1, MotionOutcome::Aborted));
    let c = sim
        .cmd
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("last stop");
    assert!(proc.stop(None), "exit status on SIGINT");
    let stopped = proc.wait_for("control node stopped", Duration::from_secs(5));
    assert!(stopped.contains("results: 1"), "{stopped}");
    assert_eq!((c.linear, c.angular), (0.0, 0.0));
}
