//! The simulator **process** (`aifnav-sim`): the [`Simulator`](crate::Simulator) behind
//! iceoryx2, following the step protocol of [`aifnav_transport`]. `main.rs` only parses
//! the command line ([`Args`]) and calls [`main_with_args`]; tests drive [`run`] in a
//! thread, or [`SimCore`] without any IPC.
//!
//! # Topics
//! - publishes, every control tick (`control.rate_hz` of simulated time, each tick a whole
//!   number of physics steps): `odom` (drifting odometry, odometry frame), then `scan`
//!   (360°, the profile's beams, sensor frame), then `sim_status` (ground truth, distance,
//!   coverage, collisions, captures). The three share one [`StampChain`]
//!   (`sensor_ns` = simulated time, `ingest_ns` = host time).
//! - publishes `panorama` (RGB8, rendered in place in shared memory, `heading` = odometry
//!   yaw + camera mount yaw, stamped with the current tick) once at start and whenever a
//!   `motion_result` with a new sequence number arrives: the agent's next step.
//! - subscribes `cmd_vel` and `motion_result`.
//!
//! # The loop
//! Both modes run the one node loop, [`aifnav_transport::run_loop`], as a state machine:
//! the first publications come before the first wait, then every wake-up of the WaitSet
//! (a `cmd_vel` or `motion_result` arriving, the mode's interval, the watchdog's) is one
//! turn that looks at everything pending, so which attachment woke it does not matter.
//!
//! # Lock-step (default)
//! Awaiting subscribers (with `--await-subscribers`) → tick 0 published, waiting for its
//! answer → tick 1 → … Publish tick n; wait until the `CmdVel` whose `stamps.sensor_ns`
//! equals tick n's arrives (others are stale and dropped), capturing panoramas on motion
//! results meanwhile; integrate one tick with it; repeat. Simulated time never advances
//! without the answer; after `wait_timeout` of wall clock without one it logs and keeps
//! waiting. An interval on the WaitSet wakes a quiet wait for that check and the stop
//! flag: every 50 ms at most when a [`StopHandle`] is given or with the handshake, else
//! every quarter `wait_timeout` (so the log comes at most that late).
//! With `--await-subscribers` nothing is published before the expected subscribers are
//! connected, and a tick is re-sent (re-captured) only when a new subscriber connects, so
//! no wall-clock timeout decides anything; `--max-steps`, `--max-distance` and
//! `--stop-coverage` end the run at a tick fixed by the protocol ([`StopRules`]).
//!
//! # Real time (`--realtime`)
//! A WaitSet interval ticks on the wall clock; each tick integrates the latest valid
//! command, or a stop if none arrived in the last 0.5 s. With `--camera-stream` it also
//! captures a panorama every `camera.rate_hz` of simulated time, as a robot's camera
//! streams (the simulator as a ROS 2 robot: a gateway takes its captures from that
//! stream).
//!
//! # Bad input
//! A `CmdVel` failing `validate()` (NaN, ±inf) is rejected, counted, logged at most every
//! few seconds and treated as a stop (in lock-step it still answers its tick). A bad
//! `MotionResult` is dropped and counted. Nothing an input carries makes the node panic.
//!
//! # Service manager
//! Started by systemd (`NOTIFY_SOCKET`, `Type=notify`), the node says `READY=1` when its
//! loop starts: its ports are open and the first tick is out, or, with
//! `--await-subscribers`, the handshake has begun. Ready means "the others can connect",
//! not "the others are here": the units the handshake waits for may be ordered after
//! this one, so a readiness that waited for them would never come. A real-time node
//! (the shipped unit) is ready without any subscriber. It feeds `WATCHDOG=1` from the
//! loop (which then wakes at least every half watchdog period, while it waits for an
//! answer too) and says `STOPPING=1` on the way out, however the run ends.
//!
//! # Resume point (`--resume FILE`)
//!
//! Every integrated tick is journaled ([`SimCore::persist_tick`]) before it is published,
//! and the journal made durable before every capture ([`crate::resume`]). A process
//! started on an existing resume point continues the world there: it publishes that tick
//! again (re-sensed with the same random numbers) and captures, as after any start; a
//! motion result that arrived while no simulator ran and reaches `--max-steps` ends the
//! run, as it would have. A damaged or foreign resume point fails the start.
//!
//! # Shutdown
//! SIGINT / SIGTERM end the loop (a termination request); the node flushes its output
//! files, writes `sim_summary.json` and returns `Ok` (exit code 0). Another signal that
//! interrupts the wait (SIGSTOP / SIGCONT, a debugger) does not end the run.
//!
//! [`StampChain`]: aifnav_messages::StampChain
//! [`StopRules`]: crate::config::StopRules

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use aifnav_messages::Topic;
use aifnav_messages::{Belief, CmdVel as CmdVelMsg, MotionResult, Odom, Scan, SimStatus};
use aifnav_runtime::readiness::ServiceManager;
use aifnav_transport::{
    Bus, Flow, LoopExit, PanoramaPub, Pub, Service, Sub, run_loop, termination_requested, waitset,
};
use anyhow::Context;
use iceoryx2::prelude::WaitSet;

use crate::adapter::{SimCore, Throttle};
use crate::config::{Args, AwaitSubscribers, Mode, NodeConfig};
use crate::core::robot::CmdVel;

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT / SIGTERM (a termination request).
    Signal,
    /// `--max-sim-time` reached.
    MaxSimTime,
    /// The caller's stop flag was set (tests, embedding).
    Requested,
    /// A lock-step stop rule ([`crate::config::StopRules`]): `max_steps`, `max_distance` or
    /// `coverage`.
    Rule(&'static str),
}

impl StopReason {
    /// The name written into `sim_summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::Signal => "signal",
            StopReason::MaxSimTime => "max_sim_time",
            StopReason::Requested => "requested",
            StopReason::Rule(r) => r,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub stop: StopReason,
    /// Control ticks integrated.
    pub ticks: u64,
    pub sim_time_s: f64,
    pub captures: u64,
    /// Commands that failed validation (each treated as stop).
    pub rejected_cmd_vel: u64,
    /// Commands for another tick than the one waited for (lock-step), dropped.
    pub stale_cmd_vel: u64,
    /// Motion results that failed validation, dropped.
    pub rejected_motion_results: u64,
}

/// A flag that stops [`run`] at its next wake-up (within `wait_timeout`, at most 50 ms in
/// lock-step when the flag is given).
#[derive(Debug, Clone, Default)]
pub struct StopHandle(Arc<AtomicBool>);

impl StopHandle {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Longest real-time backlog caught up at once, ticks; a longer stall is skipped.
const MAX_CATCH_UP: u64 = 10;

struct Ports {
    odom: Pub<Odom>,
    scan: Pub<Scan>,
    status: Pub<SimStatus>,
    panorama: PanoramaPub,
    cmd: Sub<CmdVelMsg>,
    motion: Sub<MotionResult>,
    /// The agent's beliefs: their verdict "exploration complete" is a stop rule.
    belief: Sub<Belief>,
}

/// Loop state shared by both modes.
struct Node<'a> {
    cfg: &'a NodeConfig,
    core: SimCore,
    /// Shared: the WaitSet guards borrow the listeners too.
    ports: &'a Ports,
    last_motion_seq: Option<u64>,
    rejected_motion: Throttle,
    stale_cmd: Throttle,
    pano_errors: Throttle,
}

impl Node<'_> {
    /// Publishes odom, scan and sim_status of the current tick.
    fn publish_tick(&mut self) -> anyhow::Result<()> {
        let m = self
            .core
            .sense(aifnav_runtime::now_ns())
            .context("building the tick's scan")?;
        self.ports.odom.send(m.odom)?;
        self.ports.scan.send(m.scan)?;
        self.ports.status.send(m.status)?;
        Ok(())
    }

    /// Captures a panorama at the current pose, rendered in place in shared memory.
    fn capture(&mut self) -> anyhow::Result<()> {
        // The world the agent will learn from is durable first (a resume point's).
        self.core.make_durable()?;
        let header = self.core.panorama_header(aifnav_runtime::now_ns())?;
        let len = self.core.panorama_len();
        let mut failed = None;
        let core = &self.core;
        self.ports.panorama.send_with(header, len, |buf| {
            if let Err(e) = core.render_panorama(buf) {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed {
            if self.pano_errors.hit(aifnav_runtime::now_ns()) {
                tracing::error!("panorama not rendered: {e}");
            }
        } else {
            self.core.count_capture();
            tracing::debug!(
                t = self.core.sim_time(),
                captures = self.core.captures(),
                "panorama captured"
            );
        }
        Ok(())
    }

    /// Drains motion results; captures once if any carries a new sequence number, unless
    /// that step ends the run (`max_steps`), which is returned.
    fn handle_motion_results(&mut self) -> anyhow::Result<Option<StopReason>> {
        // Beliefs first: the belief of a step is published before its goal, so it is here
        // before that goal's motion result.
        let core = &mut self.core;
        self.ports.belief.drain(|b| core.note_belief(&b))?;
        let mut new = false;
        let last = &mut self.last_motion_seq;
        let rejected = &mut self.rejected_motion;
        self.ports.motion.drain(|m| match m.validate() {
            Ok(()) => {
                if *last != Some(m.seq) {
                    *last = Some(m.seq);
                    new = true;
                }
            }
            Err(e) => {
                if rejected.hit(aifnav_runtime::now_ns()) {
                    tracing::warn!(rejected = rejected.count(), "rejected motion_result: {e}");
                }
            }
        })?;
        if new {
            if let Some(r) = self
                .last_motion_seq
                .and_then(|seq| self.core.stop_at_step(&self.cfg.stop_rules, seq))
            {
                return Ok(Some(StopReason::Rule(r)));
            }
            self.capture()?;
            self.core.set_last_motion_seq(self.last_motion_seq);
        }
        Ok(None)
    }

    /// Who is connected to each published topic: `None` while fewer than
    /// `cfg.await_subscribers` are; otherwise the subscriber ids of the awaited topics (to
    /// notice a new one).
    fn connected(&self, want: &AwaitSubscribers) -> Option<Vec<u128>> {
        let p = self.ports;
        let all = [
            (p.odom.connections(), want.odom),
            (p.scan.connections(), want.scan),
            (p.status.connections(), want.sim_status),
            (p.panorama.connections(), want.panorama),
        ];
        all.iter().all(|(c, n)| c.at_least(*n)).then(|| {
            all.into_iter()
                .filter(|(_, n)| *n > 0)
                .flat_map(|(c, _)| c.subscribers)
                .collect()
        })
    }

    fn summary(&self, stop: StopReason) -> RunSummary {
        RunSummary {
            stop,
            ticks: self.core.ticks(),
            sim_time_s: self.core.sim_time(),
            captures: self.core.captures(),
            rejected_cmd_vel: self.core.rejected_commands(),
            stale_cmd_vel: self.stale_cmd.count(),
            rejected_motion_results: self.rejected_motion.count(),
        }
    }
}

/// Runs the simulator process until SIGINT/SIGTERM, `max_sim_time`, or `stop`. The output
/// files are flushed and the summary written however the loop ends. A service manager
/// (`NOTIFY_SOCKET`) is told `READY=1`, fed `WATCHDOG=1` and told `STOPPING=1` (see the
/// module docs).
pub fn run(cfg: &NodeConfig, stop: Option<&StopHandle>) -> anyhow::Result<RunSummary> {
    let mut manager = ServiceManager::from_env("sim");
    let bus = Bus::new(cfg.names.clone(), &cfg.node_name)?;
    // iceoryx2 installs its SIGINT/SIGTERM handlers on the first check: do it before the
    // slow part of the start, so a signal from now on ends the run cleanly.
    let early_signal = bus.node().wait(Duration::ZERO).is_err();
    let core = SimCore::new(cfg)?;
    let ports = Ports {
        odom: bus.publisher::<Odom>(Topic::Odom)?,
        scan: bus.publisher::<Scan>(Topic::Scan)?,
        status: bus.publisher::<SimStatus>(Topic::SimStatus)?,
        panorama: bus.panorama_publisher(core.panorama_len())?,
        cmd: bus.subscriber::<CmdVelMsg>(Topic::CmdVel)?,
        motion: bus.subscriber::<MotionResult>(Topic::MotionResult)?,
        belief: bus.subscriber::<Belief>(Topic::Belief)?,
    };
    let mut node = Node {
        cfg,
        core,
        ports: &ports,
        last_motion_seq: None,
        rejected_motion: Throttle::default(),
        stale_cmd: Throttle::default(),
        pano_errors: Throttle::default(),
    };
    // Samples kept from before this run (a previous run's last command and motion
    // result) answer nothing here; the start capture stands for the last motion result.
    node.ports.cmd.drain(|_| {})?;
    let last = &mut node.last_motion_seq;
    node.ports.motion.drain(|m| {
        if m.validate().is_ok() {
            *last = Some(m.seq);
        }
    })?;
    // Resumed: a motion result that came while no simulator ran may end the run (the
    // step limit), as it would have; otherwise the start capture stands for it.
    let mut resumed_stop = None;
    if let Some(seen) = node.core.resumed().map(|s| s.last_motion_seq) {
        let core = &mut node.core;
        node.ports.belief.drain(|b| core.note_belief(&b))?;
        if node.last_motion_seq != seen {
            resumed_stop = node
                .last_motion_seq
                .and_then(|seq| node.core.stop_at_step(&cfg.stop_rules, seq))
                .map(StopReason::Rule);
        }
    }

    let (w, h) = cfg.panorama_size();
    let start = cfg.world.start;
    tracing::info!(
        pid = std::process::id(),
        prefix = cfg.names.prefix(),
        world = %cfg.world.name,
        robot = %cfg.profile.name,
        mode = cfg.mode.as_str(),
        start = %format!("{:.3},{:.3},{:.3}", start.x, start.y, start.yaw),
        control_hz = cfg.control_rate_hz(),
        physics_hz = cfg.params.rate_hz,
        beams = cfg.params.lidar.beams,
        panorama = %format!("{w}x{h}"),
        seed = cfg.seed,
        "simulator node ready"
    );

    let result = match cfg.mode {
        _ if early_signal => {
            manager.stopping();
            Ok(StopReason::Signal)
        }
        Mode::LockStep if resumed_stop.is_some() => {
            manager.stopping();
            resumed_stop.context("a stop rule")
        }
        Mode::LockStep => lock_step(&mut node, stop, &mut manager),
        Mode::RealTime => real_time(&mut node, stop, &mut manager),
    };
    if let Ok(r) = &result {
        node.core.set_stop_reason(r.as_str());
    }
    // Whatever happened, keep what was recorded.
    let finished = node.core.finish(cfg.seed);
    let stop = result?;
    finished.context("writing the output files")?;
    let s = node.summary(stop);
    tracing::info!(
        reason = ?s.stop,
        ticks = s.ticks,
        sim_time = s.sim_time_s,
        captures = s.captures,
        rejected_cmd_vel = s.rejected_cmd_vel,
        stale_cmd_vel = s.stale_cmd_vel,
        "simulator node stopped"
    );
    Ok(s)
}

/// What one turn of a loop's state machine decided: go on (`None`) or end the run.
type Turn = anyhow::Result<Option<StopReason>>;

/// The loop state machine of a mode.
trait Machine {
    /// Before the first wait: the first publications.
    fn start(&mut self) -> Turn;
    /// After a wake-up of the WaitSet (an arrival, an interval, the watchdog). Whichever
    /// woke it, a turn looks at everything, so an extra wake-up changes nothing.
    fn on_wake(&mut self) -> Turn;
}

/// The loop of both modes: a signal during the start ends the run before anything is
/// published; otherwise `machine.start()` and then [`run_loop`] with `machine.on_wake()`
/// on every wake-up, until a turn ends the run or a signal arrives. `READY=1` comes when
/// the loop starts, `STOPPING=1` on the way out.
fn supervise(
    ws: &WaitSet<Service>,
    manager: &mut ServiceManager,
    status: &str,
    machine: &mut impl Machine,
) -> anyhow::Result<StopReason> {
    let early = if termination_requested() {
        Some(StopReason::Signal)
    } else {
        machine.start()?
    };
    if let Some(r) = early {
        manager.stopping();
        return Ok(r);
    }
    let mut reason = None;
    let exit = run_loop(ws, manager, status, |_| -> anyhow::Result<Flow> {
        reason = machine.on_wake()?;
        Ok(if reason.is_some() {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    match exit {
        LoopExit::TerminationRequest => Ok(StopReason::Signal),
        LoopExit::Stopped => reason.context("the loop stopped without a reason"),
    }
}

/// Where a lock-step run is.
#[derive(Debug, Clone, Copy)]
enum Phase {
    /// The readiness handshake (since `since`): nothing published yet.
    Awaiting {
        want: AwaitSubscribers,
        since: Instant,
    },
    /// Tick `stamp` is out (since `since`); waiting for the `CmdVel` that answers it.
    Waiting { stamp: u64, since: Instant },
}

/// The lock-step state machine: awaiting subscribers → waiting for the answer of tick 0 →
/// of tick 1 → …
struct LockStep<'n, 'a> {
    node: &'n mut Node<'a>,
    stop: Option<&'n StopHandle>,
    /// The handshake's subscribers (also after it: a new one gets the tick again).
    want: Option<AwaitSubscribers>,
    /// The subscriber ids of the awaited topics the current tick was sent to.
    seen: Vec<u128>,
    phase: Phase,
    /// Start of the current `wait_timeout` (the wait, or its last log).
    last_log: Instant,
}

impl Machine for LockStep<'_, '_> {
    /// The handshake's first check, or the first tick.
    fn start(&mut self) -> Turn {
        match self.phase {
            Phase::Awaiting { want, since } => self.awaiting(want, since),
            Phase::Waiting { .. } => self.first_tick(),
        }
    }

    fn on_wake(&mut self) -> Turn {
        match self.phase {
            Phase::Awaiting { want, since } => {
                if self.last_log.elapsed() >= self.node.cfg.wait_timeout {
                    self.restart_timeout();
                    tracing::warn!(
                        waited_s = since.elapsed().as_secs_f64(),
                        "waiting for the stack's subscribers before the first tick"
                    );
                }
                self.awaiting(want, since)
            }
            Phase::Waiting { stamp, since } => self.waiting(stamp, since),
        }
    }
}

impl LockStep<'_, '_> {
    fn restart_timeout(&mut self) {
        self.last_log = Instant::now();
    }

    fn stop_requested(&self) -> Option<StopReason> {
        self.stop
            .is_some_and(StopHandle::is_stopped)
            .then_some(StopReason::Requested)
    }

    /// The readiness handshake: nothing is published before every expected subscriber can
    /// receive it (iceoryx2 delivers history to a late subscriber only on the next send).
    fn awaiting(&mut self, want: AwaitSubscribers, since: Instant) -> Turn {
        if let Some(ids) = self.node.connected(&want) {
            self.seen = ids;
            tracing::info!(
                waited_s = since.elapsed().as_secs_f64(),
                "every expected subscriber is connected"
            );
            return self.first_tick();
        }
        Ok(self.stop_requested())
    }

    fn first_tick(&mut self) -> Turn {
        self.node.publish_tick()?;
        // Resumed at a tick whose sensing may have ended the run.
        if self.node.core.resumed().is_some()
            && let Some(r) = self.node.core.stop_after_tick(&self.node.cfg.stop_rules)
        {
            return Ok(Some(StopReason::Rule(r)));
        }
        self.node.capture()?;
        self.begin_tick()
    }

    /// Tick `n` is out: wait for its answer (unless simulated time is up).
    fn begin_tick(&mut self) -> Turn {
        if self.node.core.reached(self.node.cfg.max_sim_time) {
            return Ok(Some(StopReason::MaxSimTime));
        }
        let stamp = self.node.core.stamp_ns();
        self.restart_timeout();
        self.phase = Phase::Waiting {
            stamp,
            since: self.last_log,
        };
        Ok(self.stop_requested())
    }

    /// Waiting for the answer of tick `stamp`: captures on motion results meanwhile,
    /// integrates the tick with the answer, re-sends on a new subscriber or a timeout.
    fn waiting(&mut self, stamp: u64, since: Instant) -> Turn {
        let node = &mut *self.node;
        if let Some(r) = node.handle_motion_results()? {
            return Ok(Some(r));
        }
        // A tool that joined while the stack waits (a held agent) gets the status.
        node.ports.status.deliver_history()?;
        let mut answer = None;
        let stale = &mut node.stale_cmd;
        node.ports.cmd.drain(|c| {
            if answer.is_none() && c.stamps.sensor_ns == stamp {
                answer = Some(c);
            } else if stale.hit(aifnav_runtime::now_ns()) {
                tracing::debug!(
                    got = c.stamps.sensor_ns,
                    waiting_for = stamp,
                    stale = stale.count(),
                    "cmd_vel for another tick ignored"
                );
            }
        })?;
        if let Some(a) = answer {
            // A result sent just before the answer is captured at this tick's pose.
            if let Some(r) = node.handle_motion_results()? {
                return Ok(Some(r));
            }
            let cmd = node.core.accept_command(&a);
            node.core.integrate(cmd);
            node.core.persist_tick()?;
            node.publish_tick()?;
            if let Some(r) = node.core.stop_after_tick(&node.cfg.stop_rules) {
                return Ok(Some(StopReason::Rule(r)));
            }
            return self.begin_tick();
        }
        let mut resend = match &self.want {
            // A subscriber that was not there before (a restarted node) has seen
            // nothing of this tick: send it again once everyone is connected.
            Some(want) => match node.connected(want) {
                Some(ids) if ids.iter().any(|id| !self.seen.contains(id)) => {
                    tracing::warn!(
                        tick = node.core.ticks(),
                        "a new subscriber connected: re-sending the tick and re-capturing"
                    );
                    self.seen = ids;
                    true
                }
                _ => false,
            },
            None => false,
        };
        if self.last_log.elapsed() >= self.node.cfg.wait_timeout {
            self.restart_timeout();
            tracing::warn!(
                tick = self.node.core.ticks(),
                stamp_ns = stamp,
                waited_s = since.elapsed().as_secs_f64(),
                resend = self.want.is_none(),
                "no cmd_vel answers this tick's scan yet"
            );
            // Without the handshake (a simulator on its own, tests) the timeout
            // re-sends, as a node that started late sees nothing before the next send.
            resend |= self.want.is_none();
        }
        if resend {
            // Simulated time does not move: the same tick, sensed again.
            self.node.publish_tick()?;
            self.node.capture()?;
        }
        Ok(self.stop_requested())
    }
}

/// Lock-step: (optionally) wait for the expected subscribers, publish tick n, wait for
/// its answer (capturing on motion results meanwhile), integrate, repeat.
fn lock_step(
    node: &mut Node<'_>,
    stop: Option<&StopHandle>,
    manager: &mut ServiceManager,
) -> anyhow::Result<StopReason> {
    let ws = waitset()?;
    let _cmd_guard = ws.attach_notification(node.ports.cmd.listener())?;
    let _motion_guard = ws.attach_notification(node.ports.motion.listener())?;
    // The wake-ups of a quiet wait: for the stop flag, and for the `wait_timeout` logs
    // (and re-sends), which come at most one interval late. One interval for the whole
    // run: an attachment must not change while the WaitSet runs its callbacks.
    let slice = if stop.is_some() || node.cfg.await_subscribers.is_some() {
        node.cfg.wait_timeout.min(Duration::from_millis(50))
    } else {
        node.cfg.wait_timeout / 4
    };
    let _slice_guard = ws.attach_interval(slice)?;
    let want = node.cfg.await_subscribers;
    let now = Instant::now();
    let (phase, status) = match want {
        Some(want) => (
            Phase::Awaiting { want, since: now },
            "lock-step: the first tick waits for the stack's subscribers",
        ),
        // `start` publishes tick 0 and waits for its answer from then on.
        None => (
            Phase::Waiting {
                stamp: node.core.stamp_ns(),
                since: now,
            },
            "lock-step: publishing ticks",
        ),
    };
    let mut machine = LockStep {
        node,
        stop,
        want,
        seen: Vec::new(),
        phase,
        last_log: now,
    };
    supervise(&ws, manager, status, &mut machine)
}

/// The real-time state machine: one tick per period of wall clock with the latest fresh
/// command.
struct RealTime<'n, 'a> {
    node: &'n mut Node<'a>,
    stop: Option<&'n StopHandle>,
    tick: Duration,
    /// When tick 0 was published: ticks are due at `t0 + n · tick`.
    t0: Instant,
    /// Ticks integrated since `t0`.
    done: u64,
    latest: Option<(CmdVel, Instant)>,
    skipped: Throttle,
}

impl RealTime<'_, '_> {
    fn ended(&self) -> Option<StopReason> {
        if self.node.core.reached(self.node.cfg.max_sim_time) {
            Some(StopReason::MaxSimTime)
        } else if self.stop.is_some_and(StopHandle::is_stopped) {
            Some(StopReason::Requested)
        } else {
            None
        }
    }
}

impl Machine for RealTime<'_, '_> {
    /// Tick 0 and the start capture; the wall clock starts.
    fn start(&mut self) -> Turn {
        self.node.publish_tick()?;
        self.node.capture()?;
        self.t0 = Instant::now();
        Ok(self.ended())
    }

    /// Captures on motion results, takes the newest command, integrates the ticks the
    /// wall clock has made due.
    fn on_wake(&mut self) -> Turn {
        let node = &mut *self.node;
        // A stop rule at a step does not end a real-time run.
        node.handle_motion_results()?;
        let mut newest = None;
        node.ports.cmd.drain(|c| newest = Some(c))?;
        if let Some(c) = newest {
            self.latest = Some((node.core.accept_command(&c), Instant::now()));
        }
        let tick = self.tick;
        let due = (self.t0.elapsed().as_secs_f64() / tick.as_secs_f64()).floor() as u64;
        let mut todo = due.saturating_sub(self.done);
        if todo > MAX_CATCH_UP {
            if self.skipped.hit(aifnav_runtime::now_ns()) {
                tracing::warn!(
                    behind = todo,
                    "real time: {todo} ticks behind the wall clock; skipping ahead"
                );
            }
            // Re-anchor the clock so simulated time stays continuous.
            self.t0 += tick.mul_f64((todo - 1) as f64);
            todo = 1;
        }
        for _ in 0..todo {
            let cmd = match self.latest {
                Some((c, at)) if at.elapsed() <= node.cfg.command_timeout => c,
                _ => CmdVel::STOP,
            };
            node.core.integrate(cmd);
            node.core.persist_tick()?;
            node.publish_tick()?;
            self.done += 1;
            if node
                .cfg
                .camera_every_ticks
                .is_some_and(|k| node.core.ticks().is_multiple_of(k))
            {
                node.capture()?;
            }
            if node.core.reached(node.cfg.max_sim_time) {
                return Ok(Some(StopReason::MaxSimTime));
            }
        }
        Ok(self.ended())
    }
}

/// Real time: one tick per period of wall clock with the latest fresh command.
fn real_time(
    node: &mut Node<'_>,
    stop: Option<&StopHandle>,
    manager: &mut ServiceManager,
) -> anyhow::Result<StopReason> {
    let tick = Duration::from_secs_f64(node.core_tick_seconds());
    let ws = waitset()?;
    let _tick_guard = ws.attach_interval(tick)?;
    let _cmd_guard = ws.attach_notification(node.ports.cmd.listener())?;
    let _motion_guard = ws.attach_notification(node.ports.motion.listener())?;
    let mut machine = RealTime {
        node,
        stop,
        tick,
        t0: Instant::now(),
        done: 0,
        latest: None,
        skipped: Throttle::default(),
    };
    supervise(
        &ws,
        manager,
        "real time: ticking on the wall clock",
        &mut machine,
    )
}

impl Node<'_> {
    fn core_tick_seconds(&self) -> f64 {
        self.cfg.tick_seconds()
    }
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM or
/// `--max-sim-time`.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    use clap::Parser;
    let args = Args::parse_from(argv);
    let cfg = NodeConfig::from_args(&args)?;
    run(&cfg, None)?;
    Ok(())
}
