//! The inference process loop: the core behind iceoryx2. Subscribes observation (which
//! carries the odometry at its capture) and motion_result; publishes goal and belief, and
//! after them the cognitive map when it changed (`[map]`, see [`crate::map_message`]);
//! serves the goal service (set / clear the agent's goal; with `--hold` an idle agent
//! takes no step until a goal comes); journals every step and goal change before its goal is published, compacts (checkpoint + a new
//! journal) every N entries and on shutdown, and resumes from checkpoint + journal at
//! start ([`crate::persist`]).

use std::path::PathBuf;

use aifnav_messages::Topic;
use aifnav_messages::{Belief, Goal, GoalStatus, MotionResult, Observation};
use aifnav_transport::{Bus, Flow, GoalServer, MapPub, Pub, Sub, run_loop, waitset};
use anyhow::Context;
use clap::Parser;

use crate::adapter::InferenceNode;
use crate::map_message::MapOutput;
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
    /// Journal entries between compactions (a full checkpoint, written by a child
    /// process beside the node, then the journal restarted after it).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub snapshot_every: u64,
    /// Journal size (bytes) that triggers a compaction.
    #[arg(long, default_value_t = 16 << 20)]
    pub snapshot_bytes: u64,
    /// Seed of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Once the agent has nothing left to do (exploration complete and no goal, or its
    /// goal reached), take no further step until the goal service brings a goal: the
    /// robot holds still and, in lock-step, simulated time stops.
    #[arg(long)]
    pub hold: bool,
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
    let (mut node, mut persist) = open_node(&args, &profile)?;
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
    let map_pub = bus.map_publisher()?;
    let goal_server = bus.goal_server()?;
    let ws = waitset()?;
    let obs_guard = ws.attach_notification(obs_sub.listener())?;
    let motion_guard = ws.attach_notification(motion_sub.listener())?;
    let goal_guard = ws.attach_notification(goal_server.listener())?;
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("inference");
    tracing::info!(pid = std::process::id(), prefix = %args.stack.prefix, robot = %profile.name, "inference node ready");

    let mut out = Outputs {
        goal_pub: &goal_pub,
        belief_pub: &belief_pub,
        map_pub: &map_pub,
        map: MapOutput::new(profile.map.clone()),
        last_belief: None,
    };
    // With --hold: the observation the agent has not acted on while it had nothing to do.
    let mut held: Option<Observation> = None;
    let result = run_loop(
        &ws,
        &mut manager,
        "inferring and planning",
        |wake| -> anyhow::Result<Flow> {
            if wake.from(&goal_guard) {
                let taken = serve_goal_requests(&goal_server, &mut node)?;
                // The goal change is journaled like a step (recovery replays it).
                if let Some(p) = &mut persist {
                    p.record(&mut node)?;
                }
                // A held step goes on towards the new goal.
                if taken && let Some(obs) = held.take() {
                    out.step(&mut node, persist.as_mut(), &obs)?;
                }
            }
            if wake.from(&motion_guard) {
                drain_motion(&motion_sub, &mut node)?;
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
            drain_motion(&motion_sub, &mut node)?;
            if args.hold && out.last_belief.is_some_and(|b| node.is_idle(&b)) {
                hold(&mut held, obs, &node);
                return Ok(Flow::Continue);
            }
            out.step(&mut node, persist.as_mut(), &obs)?;
            Ok(Flow::Continue)
        },
    );
    final_checkpoint(&args, persist.as_mut(), &mut node)?;
    let exit = result?;
    let maps = out.map.stats();
    tracing::info!(
        ?exit,
        steps = node.stats().steps,
        maps_sent = maps.sent,
        maps_truncated = maps.truncated,
        "inference node stopped"
    );
    Ok(())
}

/// With `--hold`, the agent idle: keeps `obs` (the newest) unacted on until a goal
/// comes, saying so when the holding starts.
fn hold(held: &mut Option<Observation>, obs: Observation, node: &InferenceNode) {
    if held.is_none() {
        tracing::info!(
            step = node.stats().steps,
            "nothing left to do: holding until a goal arrives (aifnav goal)"
        );
    }
    *held = Some(obs);
}

/// On shutdown with `--checkpoint`: compacts (a full checkpoint, then an empty journal).
fn final_checkpoint(
    args: &Args,
    persist: Option<&mut Persistence>,
    node: &mut InferenceNode,
) -> anyhow::Result<()> {
    if let (Some(p), Some(persist)) = (&args.checkpoint, persist) {
        persist
            .compact(node)
            .with_context(|| "final checkpoint on shutdown")?;
        tracing::info!(path = %p.display(), states = node.model().n_states(), "checkpoint written");
    }
    Ok(())
}

/// The node, restored from checkpoint and journal when `--checkpoint` names one (with
/// its persistence), else fresh.
fn open_node(
    args: &Args,
    profile: &aifnav_config::RobotProfile,
) -> anyhow::Result<(InferenceNode, Option<Persistence>)> {
    Ok(match &args.checkpoint {
        Some(p) => {
            let fresh = InferenceNode::new(profile, args.seed)?;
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
        None => (InferenceNode::new(profile, args.seed)?, None),
    })
}

/// Answers the pending goal requests; true when one was accepted.
fn serve_goal_requests(goal_server: &GoalServer, node: &mut InferenceNode) -> anyhow::Result<bool> {
    let mut taken = false;
    goal_server.serve(|r| {
        let reply = node.on_goal_request(r);
        match reply.status() {
            Ok(GoalStatus::Accepted) => {
                tracing::info!(request = ?r, step = reply.step, "goal request taken");
                taken = true;
            }
            _ => tracing::warn!(request = ?r, reason = reply.reason(), "goal request rejected"),
        }
        reply
    })?;
    Ok(taken)
}

/// Hands every pending motion result to the node (a rejected one is logged).
fn drain_motion(motion_sub: &Sub<MotionResult>, node: &mut InferenceNode) -> anyhow::Result<()> {
    motion_sub.drain(|m| {
        if let Err(e) = node.on_motion_result(&m) {
            tracing::warn!("{e}");
        }
    })?;
    Ok(())
}

/// Where a step's decision goes: journal, then belief, then goal, then (when due) the map.
struct Outputs<'a> {
    goal_pub: &'a Pub<Goal>,
    belief_pub: &'a Pub<Belief>,
    map_pub: &'a MapPub,
    map: MapOutput,
    /// The belief of the latest step.
    last_belief: Option<Belief>,
}

impl Outputs<'_> {
    fn step(
        &mut self,
        node: &mut InferenceNode,
        mut persist: Option<&mut Persistence>,
        obs: &Observation,
    ) -> anyhow::Result<()> {
        match node.on_observation(obs, aifnav_runtime::now_ns()) {
            Ok((mut goal, mut belief)) => {
                // Persist before anyone sees the decision: a crash after this point
                // loses nothing that was published.
                if let Some(p) = persist.as_deref_mut() {
                    p.record(node)?;
                }
                // The decision hop is stamped when it is published, after the model's
                // compute and the journal (the adapter stamps the observation's arrival).
                let decided = aifnav_runtime::now_ns();
                goal.stamps = goal.stamps.decided(decided);
                belief.stamps = belief.stamps.decided(decided);
                // The belief before its goal: whoever acts on the goal's outcome (the
                // simulator's stop on the verdict) has the belief by then.
                self.belief_pub.send(belief)?;
                self.goal_pub.send(goal)?;
                self.last_belief = Some(belief);
                // The map for the gateway, after the goal (not in the decision's latency).
                let idle = node.is_idle(&belief);
                if let Some(map) =
                    self.map
                        .after_step(node.model(), &belief, aifnav_runtime::now_ns(), idle)
                {
                    self.map_pub.send_map(&map)?;
                    if map.states.len() < map.total_states as usize {
                        tracing::debug!(
                            sent = map.states.len(),
                            total = map.total_states,
                            "map cut to the message's capacity"
                        );
                    }
                }
                // The whole model now and then, while control drives (not in the
                // decision's latency).
                if let Some(p) = persist
                    && p.compact_if_due(node)?
                {
                    tracing::debug!(lsn = node.lsn(), "checkpoint written, journal restarted");
                }
            }
            Err(e) => tracing::warn!("{e}"),
        }
        Ok(())
    }
}
