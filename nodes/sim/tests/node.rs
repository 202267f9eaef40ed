//! The simulator process over real iceoryx2 services: the node runs in a thread (or as the
//! built binary) under a prefix unique to the test, against a fake controller that answers
//! scans with `CmdVel`s.

use std::path::Path;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_messages::{
    CmdVel, MotionOutcome, MotionResult, Odom, PanoramaHeader, Scan, SimStatus, StampChain,
};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_sim::{
    COVERAGE_HEADER, Mode, NodeConfig, RunSummary, SimCore, StopHandle, StopReason,
    TRAJECTORY_HEADER, run,
};
use aifnav_sim::{Panorama, World};
use aifnav_transport::{Bus, PanoramaSub, Pub, Sub};

const TICK_NS: u64 = 50_000_000; // turtlebot3_waffle: control at 20 Hz
const RECV: Duration = Duration::from_secs(5);
const QUIET: Duration = Duration::from_millis(300);

fn names(tag: &str) -> ServiceNames {
    ServiceNames::new(&format!("aifnav_simtest_{tag}_{}/", std::process::id())).unwrap()
}

fn config(tag: &str, world: &str, mode: Mode) -> NodeConfig {
    let profile = RobotProfile::builtin("turtlebot3_waffle").unwrap();
    let world = World::builtin(world).unwrap();
    let mut cfg = NodeConfig::new(names(tag), world, profile, true, 7, mode).unwrap();
    cfg.node_name = format!("sim_{tag}");
    cfg.wait_timeout = Duration::from_secs(1);
    cfg
}

struct Running {
    stop: StopHandle,
    handle: JoinHandle<anyhow::Result<RunSummary>>,
}

impl Running {
    fn start(cfg: NodeConfig) -> Self {
        let stop = StopHandle::new();
        let s = stop.clone();
        let handle = std::thread::spawn(move || run(&cfg, Some(&s)));
        Self { stop, handle }
    }

    fn finish(self) -> RunSummary {
        self.stop.stop();
        self.handle.join().expect("node thread panicked").unwrap()
    }
}

/// Subscribes what the simulator publishes and answers like control does.
struct FakeController {
    _bus: Bus,
    scan: Sub<Scan>,
    odom: Sub<Odom>,
    status: Sub<SimStatus>,
    panorama: PanoramaSub,
    cmd: Pub<CmdVel>,
    motion: Pub<MotionResult>,
}

/// One tick as the controller sees it.
#[derive(Debug, Clone, Copy)]
struct Tick {
    scan: Scan,
    odom: Odom,
    status: SimStatus,
}

impl FakeController {
    fn new(tag: &str) -> Self {
        let bus = Bus::new(names(tag), &format!("fake_control_{tag}")).unwrap();
        Self {
            scan: bus.subscriber(Topic::Scan).unwrap(),
            odom: bus.subscriber(Topic::Odom).unwrap(),
            status: bus.subscriber(Topic::SimStatus).unwrap(),
            panorama: bus.panorama_subscriber().unwrap(),
            cmd: bus.publisher(Topic::CmdVel).unwrap(),
            motion: bus.publisher(Topic::MotionResult).unwrap(),
            _bus: bus,
        }
    }

    /// The next tick's odom, scan and status (published in that order).
    fn tick(&self) -> Tick {
        let scan = self.scan.recv_timeout(RECV).unwrap().expect("no scan");
        let odom = self.odom.recv_timeout(RECV).unwrap().expect("no odom");
        let status = self
            .status
            .recv_timeout(RECV)
            .unwrap()
            .expect("no sim_status");
        Tick { scan, odom, status }
    }

    fn no_scan_within(&self, d: Duration) -> bool {
        self.scan.recv_timeout(d).unwrap().is_none()
    }

    fn answer(&self, scan: &Scan, linear: f64, angular: f64) {
        self.cmd
            .send(CmdVel::new(
                scan.stamps.controlled(aifnav_runtime::now_ns()),
                linear,
                angular,
            ))
            .unwrap();
    }

    /// Waits up to `timeout` for panoramas; returns their headers and payload lengths.
    fn panoramas(&self, timeout: Duration) -> Vec<(PanoramaHeader, usize, u64)> {
        let deadline = Instant::now() + timeout;
        let mut got = Vec::new();
        loop {
            self.panorama
                .drain(|h, px| {
                    let sum = px.iter().map(|&b| u64::from(b)).sum();
                    got.push((*h, px.len(), sum));
                })
                .unwrap();
            if !got.is_empty() || Instant::now() >= deadline {
                return got;
            }
            let _ = self
                .panorama
                .listener()
                .timed_wait(|_| {}, Duration::from_millis(20));
        }
    }

    fn motion_result(&self, seq: u64) {
        let r = MotionResult {
            stamps: StampChain::default().controlled(aifnav_runtime::now_ns()),
            seq,
            outcome: MotionOutcome::Reached.code(),
            ..MotionResult::default()
        };
        self.motion.send(r).unwrap();
    }
}

fn assert_consistent(t: &Tick, expected_ns: u64) {
    assert_eq!(t.scan.stamps.sensor_ns, expected_ns, "scan stamp");
    assert_eq!(
        t.odom.stamps, t.scan.stamps,
        "odom and scan share the tick's chain"
    );
    assert_eq!(
        t.status.stamps, t.scan.stamps,
        "sim_status shares the tick's chain"
    );
    assert!(t.scan.stamps.ingest_ns > 0);
    assert!((t.status.sim_time - expected_ns as f64 * 1e-9).abs() < 1e-9);
    t.scan.validate().unwrap();
    t.odom.validate().unwrap();
    t.status.validate().unwrap();
    assert_eq!(t.scan.beam_count, 360);
    assert_eq!(t.scan.angle_min, 0.0);
}

#[test]
fn lock_step_advances_exactly_one_tick_per_answer() {
    let tag = "lockstep";
    let ctrl = FakeController::new(tag);
    let node = Running::start(config(tag, "mini_warehouse", Mode::LockStep));

    let t0 = ctrl.tick();
    assert_consistent(&t0, 0);
    assert_eq!((t0.odom.x, t0.odom.y, t0.odom.yaw), (0.0, 0.0, 0.0));
    // Nothing happens until the scan is answered.
    assert!(ctrl.no_scan_within(QUIET), "ticked without an answer");

    let mut last = t0;
    for k in 1..=40u64 {
        ctrl.answer(&last.scan, 0.2, 0.0);
        let t = ctrl.tick();
        assert_consistent(&t, k * TICK_NS);
        last = t;
    }
    assert!(last.odom.x > 0.2, "drove forward: {:?}", last.odom);
    assert!(last.status.distance > 0.2);

    // A stale answer (the previous tick's stamp) does not advance time, nor does waiting.
    let mut stale = last.scan;
    stale.stamps.sensor_ns -= TICK_NS;
    ctrl.answer(&stale, 0.2, 0.0);
    assert!(ctrl.no_scan_within(QUIET), "a stale answer advanced time");
    ctrl.answer(&last.scan, 0.2, 0.0);
    let t = ctrl.tick();
    assert_consistent(&t, 41 * TICK_NS);
    // A second answer for a tick already integrated is stale too.
    ctrl.answer(&last.scan, 0.2, 0.0);
    assert!(ctrl.no_scan_within(QUIET));

    let s = node.finish();
    assert_eq!(s.stop, StopReason::Requested);
    assert_eq!(s.ticks, 41);
    assert!((s.sim_time_s - 41.0 * 0.05).abs() < 1e-9);
    assert_eq!(s.stale_cmd_vel, 2);
    assert_eq!(s.rejected_cmd_vel, 0);
}

#[test]
fn panorama_at_start_and_after_each_new_motion_result() {
    let tag = "capture";
    let ctrl = FakeController::new(tag);
    let cfg = config(tag, "mini_warehouse", Mode::LockStep);
    let (w, h) = cfg.panorama_size();
    let node = Running::start(cfg);

    let t0 = ctrl.tick();
    let start = ctrl.panoramas(RECV);
    assert_eq!(start.len(), 1, "one panorama at start");
    let (hdr, len, sum) = start[0];
    assert_eq!((hdr.width, hdr.height), (w, h));
    hdr.validate_payload(len).unwrap();
    assert_eq!(hdr.stamps.sensor_ns, 0);
    assert_eq!(hdr.heading, t0.odom.yaw);
    assert!(sum > 0, "the image is not blank");

    let mut last = t0;
    for _ in 0..10 {
        ctrl.answer(&last.scan, 0.2, 0.3);
        last = ctrl.tick();
    }
    assert!(ctrl.panoramas(QUIET).is_empty(), "no capture while driving");

    // The motion result arrives while the simulator waits for the answer to tick 10:
    // captured at once, at that tick's pose and stamp.
    ctrl.motion_result(1);
    let p = ctrl.panoramas(RECV);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].0.stamps.sensor_ns, last.scan.stamps.sensor_ns);
    assert!((p[0].0.heading - last.odom.yaw).abs() < 1e-12);
    assert!(
        ctrl.no_scan_within(Duration::from_millis(50)),
        "capturing is no tick"
    );

    // The same sequence number again, and an invalid result: no capture.
    ctrl.motion_result(1);
    ctrl.motion_result(0);
    assert!(ctrl.panoramas(QUIET).is_empty());
    ctrl.motion_result(2);
    assert_eq!(ctrl.panoramas(RECV).len(), 1);

    ctrl.answer(&last.scan, 0.0, 0.0);
    let t = ctrl.tick();
    assert_eq!(t.status.captures, 3);
    let s = node.finish();
    assert_eq!(s.captures, 3);
    assert_eq!(s.rejected_motion_results, 1);
}

#[test]
fn nan_cmd_vel_is_rejected_as_stop_without_crashing() {
    let tag = "nan";
    let ctrl = FakeController::new(tag);
    let node = Running::start(config(tag, "mini_warehouse", Mode::LockStep));
    let mut last = ctrl.tick();
    for (k, (lin, ang)) in [(f64::NAN, 0.0), (0.1, f64::INFINITY), (f64::NAN, f64::NAN)]
        .into_iter()
        .enumerate()
    {
        ctrl.answer(&last.scan, lin, ang);
        let t = ctrl.tick();
        // The bad answer still answers its tick, as a stop: the robot stays put.
        assert_consistent(&t, (k as u64 + 1) * TICK_NS);
        assert_eq!((t.status.x, t.status.y), (last.status.x, last.status.y));
        last = t;
    }
    // The node goes on.
    for _ in 0..5 {
        ctrl.answer(&last.scan, 0.2, 0.0);
        last = ctrl.tick();
    }
    assert!(last.odom.x > 0.0);
    let s = node.finish();
    assert_eq!(s.rejected_cmd_vel, 3);
    assert_eq!(s.ticks, 8);
}

fn csv_rows(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().to_owned();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

fn check_outputs(dir: &Path, min_sim_time: f64) -> serde_json::Value {
    let (header, traj) = csv_rows(&dir.join("trajectory.csv"));
    assert_eq!(header, TRAJECTORY_HEADER);
    assert!(traj.iter().all(|r| r.len() == 4));
    let t_end = traj.last().unwrap()[0];
    assert!(t_end >= min_sim_time - 1e-9, "trajectory ends at {t_end}");
    assert_eq!(traj[0][0], 0.0);
    assert!(traj.windows(2).all(|w| w[1][0] > w[0][0]), "time increases");
    // At least 10 samples per simulated second, and no gap longer than 0.1 s.
    assert!(
        traj.len() as f64 >= 10.0 * t_end,
        "{} rows over {t_end} s",
        traj.len()
    );
    assert!(traj.windows(2).all(|w| w[1][0] - w[0][0] <= 0.1 + 1e-9));

    let (header, cov) = csv_rows(&dir.join("coverage.csv"));
    assert_eq!(header, COVERAGE_HEADER);
    assert!(!cov.is_empty());
    assert!(cov.iter().all(|r| r.len() == 2));
    assert!(
        cov.windows(2)
            .all(|w| w[1][0] >= w[0][0] && w[1][1] >= w[0][1])
    );
    assert!(cov.windows(2).all(|w| w[1] != w[0]), "rows only on change");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sim_summary.json")).unwrap())
            .unwrap();
    for key in [
        "sim_time_s",
        "distance_m",
        "covered_m2",
        "reachable_m2",
        "coverage",
        "collisions",
        "captures",
        "world",
        "robot",
        "start",
        "odom_origin",
    ] {
        assert!(summary.get(key).is_some(), "sim_summary.json lacks {key}");
    }
    let sim_time = summary["sim_time_s"].as_f64().unwrap();
    assert!(
        (sim_time - t_end).abs() < 1e-6,
        "summary and trajectory agree"
    );
    let last_cov = cov.last().unwrap();
    assert!((summary["covered_m2"].as_f64().unwrap() - last_cov[1]).abs() < 1e-4);
    assert!(summary["coverage"].as_f64().unwrap() > 0.0);
    summary
}

#[test]
fn out_files_and_max_sim_time() {
    let tag = "out";
    let dir = tempfile::tempdir().unwrap();
    let ctrl = FakeController::new(tag);
    let mut cfg = config(tag, "mini_warehouse", Mode::LockStep);
    cfg.out_dir = Some(dir.path().join("run1"));
    cfg.max_sim_time = Some(3.0);
    let start = cfg.world.start;
    let node = Running::start(cfg);
    let mut answered = 0;
    let mut last = ctrl.tick();
    while !node.handle.is_finished() && answered < 100 {
        ctrl.answer(&last.scan, 0.15, 0.4);
        answered += 1;
        match ctrl.scan.recv_timeout(Duration::from_secs(2)).unwrap() {
            Some(s) => last.scan = s,
            None => break,
        }
    }
    let s = node.finish();
    assert_eq!(s.stop, StopReason::MaxSimTime);
    assert_eq!(s.ticks, 60, "3 s of 20 Hz ticks");
    let summary = check_outputs(&dir.path().join("run1"), 3.0);
    assert_eq!(summary["world"], "mini_warehouse");
    assert_eq!(summary["robot"], "turtlebot3_waffle");
    assert_eq!(summary["captures"], 1);
    let origin: Vec<f64> = serde_json::from_value(summary["odom_origin"].clone()).unwrap();
    assert_eq!(origin, vec![start.x, start.y, start.yaw]);
    assert!(summary["distance_m"].as_f64().unwrap() > 0.2);
}

#[test]
fn real_time_ticks_on_the_wall_clock_and_stops_on_stale_commands() {
    let tag = "realtime";
    let ctrl = FakeController::new(tag);
    let node = Running::start(config(tag, "mini_warehouse", Mode::RealTime));
    let first = ctrl.tick();
    assert_consistent(&first, 0);
    ctrl.answer(&first.scan, 0.2, 0.0); // one command, never renewed
    let t = Instant::now();
    let mut ticks = Vec::new();
    while t.elapsed() < Duration::from_millis(1500) {
        ticks.push(ctrl.tick());
    }
    let n = ticks.len();
    assert!((18..=40).contains(&n), "{n} ticks in 1.5 s at 20 Hz");
    for w in ticks.windows(2) {
        assert_eq!(
            w[1].scan.stamps.sensor_ns,
            w[0].scan.stamps.sensor_ns + TICK_NS
        );
    }
    // It moved while the command was fresh, then stopped (0.5 s command timeout).
    let last = ticks.last().unwrap();
    assert!(last.status.distance > 0.02, "{}", last.status.distance);
    let before = ticks[n - 6].status.distance;
    assert!(
        (last.status.distance - before).abs() < 1e-9,
        "still moving after the timeout"
    );
    node.finish();
}

#[test]
fn core_without_ipc() {
    let cfg = config("core", "mini_warehouse", Mode::LockStep);
    let mut core = SimCore::new(&cfg).unwrap();
    let m = core.sense(100).unwrap();
    assert_eq!(m.scan.stamps.sensor_ns, 0);
    assert_eq!(m.odom.stamps, m.scan.stamps);
    assert!(m.status.reachable_m2 > 10.0 && m.status.covered_m2 > 0.0);
    core.integrate(aifnav_sim::CmdVel::new(0.2, 0.0));
    assert_eq!(core.stamp_ns(), TICK_NS);
    assert_eq!(core.simulator().steps(), 3);
    // In-place rendering equals the library's owned panorama (mount yaw 0).
    let mut buf = vec![0u8; core.panorama_len()];
    core.render_panorama(&mut buf).unwrap();
    let mut p = Panorama::default();
    core.simulator().panorama_into(&mut p);
    assert_eq!(buf, p.data);
    let hdr = core.panorama_header(100).unwrap();
    hdr.validate_payload(buf.len()).unwrap();
    assert_eq!(hdr.stamps.sensor_ns, TICK_NS);
    assert!(
        core.render_panorama(&mut buf[1..]).is_err(),
        "wrong length refused"
    );
    // A bad command is a stop.
    let bad = core.accept_command(&CmdVel::new(StampChain::default(), f64::NAN, 0.0));
    assert_eq!((bad.linear, bad.angular), (0.0, 0.0));
    assert_eq!(core.rejected_commands(), 1);
}

#[test]
fn lock_step_tick_rate_with_a_trivial_controller() {
    let tag = "rate";
    let ctrl = FakeController::new(tag);
    let node = Running::start(config(tag, "warehouse", Mode::LockStep));
    let mut last = ctrl.tick();
    let n = 1000u64;
    let t = Instant::now();
    for k in 1..=n {
        ctrl.answer(&last.scan, 0.2, if (k / 100) % 2 == 0 { 0.3 } else { -0.3 });
        last = ctrl.tick();
    }
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(last.scan.stamps.sensor_ns, n * TICK_NS);
    let rate = n as f64 / secs;
    eprintln!(
        "lock-step (warehouse, 360 beams, 12 m, 3 physics steps/tick): {n} ticks in {secs:.3} s \
         = {rate:.0} ticks per wall-clock second ({:.0}x real time)",
        rate * 0.05
    );
    assert!(rate > 50.0, "{rate} ticks/s");
    node.finish();
}

/// Spawns the built binary, drives it, sends SIGTERM: exit code 0 and flushed files.
#[test]
fn binary_exits_0_on_sigterm_with_files_flushed() {
    let tag = "binary";
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let scenario = dir.path().join("scenario.yaml");
    std::fs::write(
        &scenario,
        "- at: {time: 0.5}\n  event: {type: add_box, id: crate, obstacle: {pose: {x: 4.5, y: 1.0, yaw: 0}, size_x: 0.4, size_y: 0.4}}\n",
    )
    .unwrap();
    let ctrl = FakeController::new(tag);
    let start = World::builtin("mini_warehouse").unwrap().start;
    let start_arg = format!("{},{},{}", start.x, start.y, 0.25);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_aifnav-sim"))
        .args(["--prefix", names(tag).prefix(), "--world", "mini_warehouse"])
        .args(["--seed", "3", "--start", &start_arg])
        .arg("--scenario")
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let mut last = ctrl.tick();
    assert_eq!(ctrl.panoramas(RECV).len(), 1);
    for _ in 0..30 {
        ctrl.answer(&last.scan, 0.2, 0.1);
        last = ctrl.tick();
    }
    assert_eq!(last.scan.stamps.sensor_ns, 30 * TICK_NS);
    let st = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "no exit after SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "exit status {status:?}");
    let summary = check_outputs(&out, 1.5);
    assert_eq!(summary["sim_time_s"].as_f64().unwrap(), 1.5);
    assert_eq!(summary["ticks"], 30);
    let s: Vec<f64> = serde_json::from_value(summary["start"].clone()).unwrap();
    assert_eq!(s, vec![start.x, start.y, 0.25]);
}

#[test]
fn bad_cli_input_is_a_clear_error() {
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_aifnav-sim"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (ok, err) = run(&["--start", "1,nope,0"]);
    assert!(!ok && err.contains("start.y"), "{err}");
    let (ok, err) = run(&["--world", "atlantis", "--prefix", "aifnav_simtest_cli/"]);
    assert!(!ok && err.contains("atlantis"), "{err}");
    let (ok, err) = run(&["--robot", "/nonexistent/robot.toml"]);
    assert!(!ok && err.contains("robot.toml"), "{err}");
    // A start pose inside a wall.
    let (ok, err) = run(&["--world", "mini_warehouse", "--start", "-5,-5,0"]);
    assert!(!ok && err.contains("not free"), "{err}");
}

/// Timing probe across processes: `cargo test -p aifnav-sim --release --test node --
/// --ignored --nocapture`.
#[test]
#[ignore = "timing probe; run with --ignored --nocapture"]
fn binary_lock_step_tick_rate() {
    let tag = "binary_rate";
    let ctrl = FakeController::new(tag);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_aifnav-sim"))
        .args(["--prefix", names(tag).prefix()])
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let mut last = ctrl.tick();
    let n = 5000u64;
    let t = Instant::now();
    for k in 1..=n {
        ctrl.answer(&last.scan, 0.2, if (k / 100) % 2 == 0 { 0.3 } else { -0.3 });
        last = ctrl.tick();
    }
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "aifnav-sim binary, warehouse, lock-step: {n} ticks in {secs:.3} s = {:.0} ticks/s",
        n as f64 / secs
    );
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    assert!(child.wait().unwrap().success());
}
