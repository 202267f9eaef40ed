//! The inference process loop: the core behind iceoryx2. Subscribes observation (which
//! carries the odometry at its capture) and motion_result; publishes goal and belief;
//! journals every step before its goal is published, compacts (checkpoint + a new
//! journal) every N entries and on shutdown, and resumes from checkpoint + journal at
//! start ([`crate::persist`]).

use std::path::PathBuf;

use aifnav_messages::Topic;
use aifnav_messages::{Belief, Goal, MotionResult, Observation};
use aifnav_transport::{Bus, Flow, run_loop, waitset};
use anyhow::Context;
use clap::Parser;

use crate::node::InferenceNode;
use crate::persist::{CompactPolicy, Persistence};

#[derive(Debug, Parser)]
#[command(name = "aifnav-inference", version, about = "aifnav inference node")]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// Checkpoint file: restored at start if it exists (with its step journal
    /// `<checkpoint>.journal` replayed), rewritten on compaction and on exit. Every step
    /// is journaled and synced before its goal is published, so a crash loses nothing
    /// that was published.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Journal entries between compactions (a full checkpoint, then an empty journal).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub snapshot_every: u64,
    /// Journal size (bytes) that triggers a compaction.
    #[arg(long, default_value_t = 16 << 20)]
    pub snapshot_bytes: u64,
    /// Seed of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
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
    let (mut node, mut persist) = match &args.checkpoint {
        Some(p) => {
            let fresh = InferenceNode::new(&profile, args.seed)?;
            let policy = CompactPolicy {
                every: args.snapshot_every,
                bytes: args.snapshot_bytes,
            };
            let (persist, n, rec) = Persistence::open(p, policy, move || fresh)?;
            if let Some(d) = &rec.dropped {
                tracing::warn!("step journal: torn or corrupt tail not loaded: {d}");
            }
            if rec.checkpoint {
                tracing::info!(
                    path = %p.display(),
                    states = n.model().n_states(),
                    goal_seq = n.goal_seq(),
                    checkpoint_lsn = rec.checkpoint_lsn,
                    replayed = rec.replayed,
                    skipped = rec.skipped,
                    "resumed from checkpoint and journal"
                );
            }
            (n, Some(persist))
        }
        None => (InferenceNode::new(&profile, args.seed)?, None),
    };
    let bus = Bus::new(names, "inference")?;
    let obs_sub = bus.subscriber::<Observation>(Topic::Observation)?;
    let motion_sub = bus.subscriber::<MotionResult>(Topic::MotionResult)?;
    // Never read: inference takes the odometry from the observation. The subscription is
    // how the simulator's lock-step handshake sees this node (it waits for it before the
    // first capture, and re-captures when a restarted inference connects again, since the
    // observation of the step it died in is lost with it).
    let _presence = bus.subscriber::<aifnav_messages::Odom>(Topic::Odom)?;
    let goal_pub = bus.publisher::<Goal>(Topic::Goal)?;
    let belief_pub = bus.publisher::<Belief>(Topic::Belief)?;
    let ws = waitset()?;
    let obs_guard = ws.attach_notification(obs_sub.listener())?;
    let motion_guard = ws.attach_notification(motion_sub.listener())?;
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("inference");
    tracing::info!(pid = std::process::id(), prefix = %args.stack.prefix, robot = %profile.name, "inference node ready");

    let result = run_loop(
        &ws,
        &mut manager,
        "inferring and planning",
        |wake| -> anyhow::Result<Flow> {
            if wake.from(&motion_guard) {
                motion_sub.drain(|m| {
                    if let Err(e) = node.on_motion_result(&m) {
                        tracing::warn!("{e}");
                    }
                })?;
            }
            if !wake.from(&obs_guard) {
                return Ok(Flow::Continue);
            }
            // Several observations at once are captures of the same moment (a re-capture,
            // or history delivered late): only the newest is a step.
            let mut newest = None;
            obs_sub.drain(|o| newest = Some(o))?;
            let Some(obs) = newest else {
                return Ok(Flow::Continue);
            };
            // Motion results up to the capture come first.
            motion_sub.drain(|m| {
                if let Err(e) = node.on_motion_result(&m) {
                    tracing::warn!("{e}");
                }
            })?;
            match node.on_observation(&obs, aifnav_runtime::now_ns()) {
                Ok((goal, belief)) => {
                    // Persist before anyone sees the decision: a crash after this point
                    // loses nothing that was published.
                    if let Some(p) = &mut persist {
                        p.record(&mut node)?;
                    }
                    // The belief before its goal: whoever acts on the goal's outcome (the
                    // simulator's stop on the verdict) has the belief by then.
                    belief_pub.send(belief)?;
                    goal_pub.send(goal)?;
                    // The whole model now and then, while control drives (not in the
                    // decision's latency).
                    if let Some(p) = &mut persist
                        && p.compact_if_due(&mut node)?
                    {
                        tracing::debug!(lsn = node.lsn(), "checkpoint written, journal restarted");
                    }
                }
                Err(e) => tracing::warn!("{e}"),
            }
            Ok(Flow::Continue)
        },
    );
    if let (Some(p), Some(persist)) = (&args.checkpoint, &mut persist) {
        persist
            .compact(&mut node)
            .with_context(|| "final checkpoint on shutdown")?;
        tracing::info!(path = %p.display(), states = node.model().n_states(), "checkpoint written");
    }
    let exit = result?;
    tracing::info!(?exit, steps = node.stats().steps, "inference node stopped");
    Ok(())
}
