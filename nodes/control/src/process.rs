//! The control process loop: [`ControlCore`] behind iceoryx2 ([`ControlNode`]), and the
//! entry point `main.rs` and `aifnav node control` run.

use aifnav_config::{ControlBackend, RobotProfile};
use aifnav_messages::{CmdVel, Goal, MotionResult, Odom, Scan};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_runtime::now_ns;
use aifnav_transport::{
    Bus, Flow, IpcError, LoopExit, Pub, Sub, WaitSetFailure, run_loop, waitset,
};
use clap::Parser;

use crate::adapter::{ControlCore, Mode, Output};

/// How long the node keeps its ports after its last publications at shutdown.
pub const SHUTDOWN_LINGER: std::time::Duration = std::time::Duration::from_millis(200);

#[derive(Debug, Parser)]
#[command(
    name = "aifnav-control",
    version,
    about = "aifnav control node (built-in local planner)"
)]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// Answer every scan at once (zero velocity when idle) instead of lock-step.
    #[arg(long)]
    pub realtime: bool,
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run(Args::parse_from(argv))
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (names, profile) = args.stack.resolve()?;
    let mode = if args.realtime {
        Mode::RealTime
    } else {
        Mode::LockStep
    };
    if profile.control.backend == ControlBackend::Nav2 {
        tracing::warn!(
            robot = %profile.name,
            "control.backend is nav2: the gateway hands the goals to Nav2; this node drives none and still answers scans"
        );
    }
    let mut node = ControlNode::new(names, "control", &profile, mode)?;
    tracing::info!(
        pid = std::process::id(),
        prefix = %args.stack.prefix,
        robot = %profile.name,
        ?mode,
        "control node ready"
    );
    let exit = node.run()?;
    let stats = node.core().stats();
    tracing::info!(?exit, ?stats, "control node stopped");
    Ok(())
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// SIGINT or SIGTERM: a clean exit.
    TerminationRequest,
    /// The loop was asked to stop (should not happen: control runs until a signal).
    Finished,
}

/// The control process: the iceoryx2 ports around a [`ControlCore`].
pub struct ControlNode {
    core: ControlCore,
    io: Io,
    out: Vec<Output>,
}

struct Io {
    _bus: Bus,
    /// Inference's goals; `None` with `control.backend = "nav2"` (the gateway hands them to
    /// Nav2 and reports their results: driving them here too would answer each twice).
    goal: Option<Sub<Goal>>,
    scan: Sub<Scan>,
    odom: Sub<Odom>,
    results_in: Sub<MotionResult>,
    cmd: Pub<CmdVel>,
    result: Pub<MotionResult>,
}

impl ControlNode {
    /// Connects to the stack under `names` (iceoryx2 node `node_name`).
    pub fn new(
        names: ServiceNames,
        node_name: &str,
        profile: &RobotProfile,
        mode: Mode,
    ) -> Result<Self, IpcError> {
        let bus = Bus::new(names, node_name)?;
        let io = Io {
            goal: if profile.control.backend == aifnav_config::ControlBackend::Nav2 {
                None
            } else {
                Some(bus.subscriber(Topic::Goal)?)
            },
            scan: bus.subscriber(Topic::Scan)?,
            odom: bus.subscriber(Topic::Odom)?,
            results_in: bus.subscriber(Topic::MotionResult)?,
            cmd: bus.publisher(Topic::CmdVel)?,
            result: bus.publisher(Topic::MotionResult)?,
            _bus: bus,
        };
        Ok(Self {
            core: ControlCore::new(profile, mode),
            io,
            out: Vec::new(),
        })
    }

    pub fn core(&self) -> &ControlCore {
        &self.core
    }

    /// Handles everything pending (motion results, odometry, goals, then scans) and
    /// publishes the answers. Never blocks; [`Self::run`] calls it on every wake-up.
    pub fn process_pending(&mut self) {
        self.io.process(&mut self.core, &mut self.out);
    }

    /// Blocks in a WaitSet on scan, goal and motion-result wake-ups until SIGINT /
    /// SIGTERM; then reports the active goal aborted.
    pub fn run(&mut self) -> Result<Exit, IpcError> {
        let ws = waitset()?;
        let wait_err = |e| IpcError::WaitSet(WaitSetFailure::Attach(e));
        let (io, core, out) = (&self.io, &mut self.core, &mut self.out);
        let result = {
            let _scan = ws
                .attach_notification(io.scan.listener())
                .map_err(wait_err)?;
            let _goal = io
                .goal
                .as_ref()
                .map(|g| ws.attach_notification(g.listener()))
                .transpose()
                .map_err(wait_err)?;
            let _results = ws
                .attach_notification(io.results_in.listener())
                .map_err(wait_err)?;
            // A service manager (systemd) is told the node is up and is fed its watchdog
            // on every turn of the loop.
            let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("control");
            // Whatever arrived before the attachments.
            io.process(core, out);
            run_loop(
                &ws,
                &mut manager,
                "driving to goals",
                |_| -> Result<Flow, IpcError> {
                    io.process(core, out);
                    Ok(Flow::Continue)
                },
            )
        };
        self.shutdown();
        match result? {
            LoopExit::TerminationRequest => Ok(Exit::TerminationRequest),
            LoopExit::Stopped => Ok(Exit::Finished),
        }
    }

    /// Reports the active goal aborted (and, in real time, sends a last stop). When it
    /// published anything it lingers [`SHUTDOWN_LINGER`] before returning: samples of a
    /// publisher whose process has gone are lost to subscribers that had not read them.
    pub fn shutdown(&mut self) {
        self.out.clear();
        self.core.shutdown(&mut self.out, now_ns());
        let published = !self.out.is_empty();
        self.core.stats.ipc_errors += self.io.publish(&mut self.out);
        if published {
            std::thread::sleep(SHUTDOWN_LINGER);
        }
    }
}

impl Io {
    fn process(&self, core: &mut ControlCore, out: &mut Vec<Output>) {
        out.clear();
        let mut errors = 0;
        let mut log = |e: IpcError| {
            errors += 1;
            tracing::warn!("{e}");
        };
        if let Err(e) = self.results_in.drain(|r| core.on_motion_result(&r)) {
            log(e);
        }
        if let Err(e) = self.odom.drain(|o| core.on_odom(&o)) {
            log(e);
        }
        if let Some(goal) = &self.goal
            && let Err(e) = goal.drain(|g| core.on_goal(&g, out, now_ns()))
        {
            log(e);
        }
        if let Err(e) = self.scan.drain(|s| core.on_scan(&s, out, now_ns())) {
            log(e);
        }
        core.stats.ipc_errors += errors + self.publish(out);
    }

    /// Sends the outputs in order; returns the number of failures.
    fn publish(&self, out: &mut Vec<Output>) -> u64 {
        let mut errors = 0;
        for o in out.drain(..) {
            let r = match o {
                Output::Cmd(c) => self.cmd.send(c),
                Output::Result(r) => self.result.send(r),
            };
            if let Err(e) = r {
                errors += 1;
                tracing::warn!("{e}");
            }
        }
        errors
    }
}
