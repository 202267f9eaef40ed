//! The frontier process loop: [`FrontierNode`] behind iceoryx2. Subscribes scan, odom,
//! observation and motion_result; publishes goal and belief (the topics of the inference
//! node, so it runs in its place).

use std::path::PathBuf;

use aifnav_messages::{Belief, Goal, MotionResult, Observation, Odom, Scan, Topic};
use aifnav_runtime::now_ns;
use aifnav_transport::{Bus, Flow, run_loop, waitset};
use anyhow::Context;
use clap::Parser;

use crate::adapter::{FrontierNode, StepTrigger, log_step};
use crate::core::FrontierParams;

/// What triggers a step (`--step-on`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StepOn {
    /// Each observation from perception (the stack's step clock).
    Observation,
    /// The motion result of the current goal (a stack without perception).
    MotionResult,
}

#[derive(Debug, Parser)]
#[command(
    name = "aifnav-frontier",
    version,
    about = "aifnav frontier explorer node (Yamauchi 1997)"
)]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// TOML file with a `[frontier]` table overriding the explorer's defaults.
    #[arg(long)]
    pub frontier_config: Option<PathBuf>,
    /// What triggers a step.
    #[arg(long, value_enum, default_value_t = StepOn::Observation)]
    pub step_on: StepOn,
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
    let params = load_params(&args)?;
    let trigger = step_trigger(&args.step_on);
    let mut node = FrontierNode::new(&profile, params, trigger)?;
    let bus = Bus::new(names, "frontier")?;
    let obs_sub = bus.subscriber::<Observation>(Topic::Observation)?;
    let motion_sub = bus.subscriber::<MotionResult>(Topic::MotionResult)?;
    let goal_pub = bus.publisher::<Goal>(Topic::Goal)?;
    let belief_pub = bus.publisher::<Belief>(Topic::Belief)?;
    // Scan and odometry last: their subscriptions are how the simulator's lock-step
    // handshake sees this node, and it captures at once. Opened first, they let the first
    // observation be published before its subscription exists, and the run waits forever
    // for a goal (seen by `aifnav bench explore`: 1 run in 60 hung at tick 0).
    let scan_sub = bus.subscriber::<Scan>(Topic::Scan)?;
    let odom_sub = bus.subscriber::<Odom>(Topic::Odom)?;
    let ws = waitset()?;
    let _scan_guard = ws.attach_notification(scan_sub.listener())?;
    let _obs_guard = ws.attach_notification(obs_sub.listener())?;
    let _motion_guard = ws.attach_notification(motion_sub.listener())?;
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("frontier");
    tracing::info!(
        pid = std::process::id(),
        prefix = %args.stack.prefix,
        robot = %profile.name,
        step_on = ?args.step_on,
        "frontier node ready"
    );
    // Whatever woke the loop, everything pending is handled in causal order: odometry,
    // then the scans it locates, then motion results, then observations (a step sees
    // every scan and result published before its trigger).
    let exit = run_loop(
        &ws,
        &mut manager,
        "exploring frontiers",
        |_wake| -> anyhow::Result<Flow> {
            odom_sub.drain(|o| {
                if let Err(e) = node.on_odom(&o) {
                    tracing::warn!("{e}");
                }
            })?;
            let mut out = Vec::new();
            scan_sub.drain(|s| match node.on_scan(&s, now_ns()) {
                Ok((_, Some(step))) => out.push((step, node.last_report().copied())),
                Ok(_) => {}
                Err(e) => tracing::warn!("{e}"),
            })?;
            motion_sub.drain(|m| match node.on_motion_result(&m, now_ns()) {
                Ok(Some(step)) => out.push((step, node.last_report().copied())),
                Ok(None) => {}
                Err(e) => tracing::warn!("{e}"),
            })?;
            // Several observations at once are captures of the same moment: only the
            // newest is a step.
            if let Some(obs) = obs_sub.latest()? {
                match node.on_observation(&obs, now_ns()) {
                    Ok(Some(step)) => out.push((step, node.last_report().copied())),
                    Ok(None) => {}
                    Err(e) => tracing::warn!("{e}"),
                }
            }
            for ((mut goal, mut belief), report) in out {
                if let Some(r) = report {
                    log_step(&r, &goal);
                }
                // The decision hop is stamped when it is published, after the compute.
                let decided = now_ns();
                goal.stamps = goal.stamps.decided(decided);
                belief.stamps = belief.stamps.decided(decided);
                goal_pub.send(goal)?;
                belief_pub.send(belief)?;
            }
            Ok(Flow::Continue)
        },
    )?;
    tracing::info!(
        ?exit,
        steps = node.stats().steps,
        scans = node.stats().scans,
        "frontier node stopped"
    );
    Ok(())
}

/// The explorer's parameters: `--frontier-config`'s file, else the defaults.
fn load_params(args: &Args) -> anyhow::Result<FrontierParams> {
    Ok(match &args.frontier_config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("--frontier-config {}", p.display()))?;
            FrontierParams::from_toml(&text)
                .with_context(|| format!("--frontier-config {}", p.display()))?
        }
        None => FrontierParams::default(),
    })
}

/// The message that triggers a step, as `--step-on` names it.
fn step_trigger(step_on: &StepOn) -> StepTrigger {
    match step_on {
        StepOn::Observation => StepTrigger::Observation,
        StepOn::MotionResult => StepTrigger::MotionResult,
    }
}
