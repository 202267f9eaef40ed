//! The four node adapters of a run (the simulator, perception, a planner and control),
//! each behind the glue its process loop puts around it (`nodes/*/src/adapter.rs` and
//! `process.rs`), without IPC: one delivered [`Message`] in, the messages that process
//! would publish out, in order.
//!
//! - **sim** ([`SimCore`]): `start` publishes tick 0 (odom, scan, sim_status) and captures;
//!   a `motion_result` with a new seq captures (or ends the run: `max_steps`); the
//!   `cmd_vel` stamped with the current tick integrates it and publishes the next tick
//!   (others are stale and dropped); then `max_distance` / `coverage` / `max_sim_time`.
//! - **perception** ([`PerceptionNode`]): keeps valid scans and odometry
//!   ([`CaptureInputs`]), follows the belief's mode, turns a panorama into an observation
//!   with the scan and odometry of its capture tick.
//! - **inference** ([`InferenceNode`]): records motion results, turns an observation
//!   (which carries the odometry of its capture) into a goal and a belief.
//! - **frontier** ([`FrontierNode`], the other planner): integrates each scan at the
//!   odometry pose of its stamp, turns an observation into a goal and a belief (published
//!   in that order, as its process does).
//! - **control** ([`ControlCore`], lock-step): motion results, odometry, goals and scans,
//!   its outputs (motion results and commands) in the order it made them.
//!
//! Hop stamps come from the caller's `now_ns` (simulated time), never the wall clock.

use aifnav_config::RobotProfile;
use aifnav_control::{ControlCore, Mode as ControlMode, Output};
use aifnav_frontier::{FrontierNode, FrontierParams, StepTrigger};
use aifnav_inference::adapter::InferenceNode;
use aifnav_perception::adapter::{CaptureInputs, PerceptionNode};
use aifnav_sim::{NodeConfig, SimCore, StopRules};

use super::message::{Message, Target};
use crate::planner::Planner;

/// Why the adapters could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The simulator refused its configuration or could not create its output files.
    #[error("simulator: {0:#}")]
    Sim(#[source] anyhow::Error),
    /// Perception refused the robot profile.
    #[error("perception: {0}")]
    Perception(#[source] aifnav_perception::PerceptionError),
    /// Inference refused the robot profile.
    #[error("inference: {0}")]
    Inference(#[source] aifnav_config::ConfigError),
    /// The frontier explorer refused the robot profile.
    #[error("frontier explorer: {0}")]
    Frontier(#[source] aifnav_frontier::core::NewExplorerError),
}

/// A run's simulator behind the lock-step loop of its process.
pub struct SimHost {
    core: SimCore,
    rules: StopRules,
    max_sim_time: Option<f64>,
    last_motion_seq: Option<u64>,
    stopped: Option<&'static str>,
}

impl SimHost {
    fn new(cfg: &NodeConfig) -> Result<Self, BuildError> {
        Ok(Self {
            core: SimCore::new(cfg).map_err(BuildError::Sim)?,
            rules: cfg.stop_rules,
            max_sim_time: cfg.max_sim_time,
            last_motion_seq: None,
            stopped: None,
        })
    }

    pub fn core(&self) -> &SimCore {
        &self.core
    }

    pub fn core_mut(&mut self) -> &mut SimCore {
        &mut self.core
    }

    /// Why the run ended, once it has.
    pub fn stopped(&self) -> Option<&'static str> {
        self.stopped
    }

    fn publish_tick(&mut self, now_ns: u64, out: &mut Vec<Message>) {
        match self.core.sense(now_ns) {
            Ok(m) => {
                out.push(Message::Odom(m.odom));
                out.push(Message::Scan(Box::new(m.scan)));
                out.push(Message::SimStatus(m.status));
            }
            // The process fails the run here too (`building the tick's scan`).
            Err(e) => {
                tracing::error!("building the tick's scan: {e}");
                self.stopped = Some("error");
            }
        }
    }

    fn capture(&mut self, now_ns: u64, out: &mut Vec<Message>) {
        let header = match self.core.panorama_header(now_ns) {
            Ok(h) => h,
            Err(e) => {
                tracing::error!("panorama header: {e}");
                self.stopped = Some("error");
                return;
            }
        };
        let mut px = vec![0; self.core.panorama_len()];
        match self.core.render_panorama(&mut px) {
            Ok(()) => self.core.count_capture(),
            Err(e) => tracing::error!("panorama not rendered: {e}"),
        }
        out.push(Message::Panorama(header, px));
    }

    fn handle(&mut self, m: &Message, now_ns: u64, out: &mut Vec<Message>) {
        if self.stopped.is_some() {
            return;
        }
        match m {
            Message::Start => {
                self.publish_tick(now_ns, out);
                self.capture(now_ns, out);
            }
            Message::Belief(b) => self.core.note_belief(b),
            Message::MotionResult(r) => match r.validate() {
                Ok(()) if self.last_motion_seq != Some(r.seq) => {
                    self.last_motion_seq = Some(r.seq);
                    match self.core.stop_at_step(&self.rules, r.seq) {
                        Some(why) => self.stopped = Some(why),
                        None => self.capture(now_ns, out),
                    }
                }
                Ok(()) => {}
                Err(e) => tracing::warn!("rejected motion_result: {e}"),
            },
            Message::CmdVel(c) if c.stamps.sensor_ns == self.core.stamp_ns() => {
                let cmd = self.core.accept_command(c);
                self.core.integrate(cmd);
                self.publish_tick(now_ns_after(&self.core), out);
                if let Some(why) = self.core.stop_after_tick(&self.rules) {
                    self.stopped = Some(why);
                } else if self.core.reached(self.max_sim_time) {
                    self.stopped = Some("max_sim_time");
                }
            }
            Message::CmdVel(c) => tracing::debug!(
                got = c.stamps.sensor_ns,
                waiting_for = self.core.stamp_ns(),
                "cmd_vel for another tick ignored"
            ),
            other => tracing::warn!(kind = other.kind(), "the simulator does not read this"),
        }
    }
}

/// The simulated host clock at the current tick, ns (see [`HOP_CLOCK_OFFSET_NS`]).
pub fn now_ns_after(core: &SimCore) -> u64 {
    core.stamp_ns() + HOP_CLOCK_OFFSET_NS
}

/// In-process hop stamps are simulated time plus this, so that the hops of time 0 are set
/// (a hop stamp of 0 means "not happened").
pub const HOP_CLOCK_OFFSET_NS: u64 = 1;

/// Perception behind its process loop.
pub struct PerceptionHost {
    node: PerceptionNode,
    inputs: CaptureInputs,
}

impl PerceptionHost {
    pub fn node(&self) -> &PerceptionNode {
        &self.node
    }

    fn handle(&mut self, m: &Message, now_ns: u64, out: &mut Vec<Message>) {
        match m {
            Message::Belief(b) => self.node.on_belief(b),
            Message::Scan(s) => match s.validate() {
                Ok(()) => self.inputs.push_scan(**s),
                Err(e) => self.node.reject(&format!("scan: {e}")),
            },
            Message::Odom(o) => match o.validate() {
                Ok(()) => self.inputs.push_odom(*o),
                Err(e) => self.node.reject(&format!("odom: {e}")),
            },
            Message::Panorama(h, px) => {
                let Some((s, o)) = self.inputs.at(h.stamps.sensor_ns) else {
                    tracing::warn!("panorama before any scan and odometry: skipped");
                    return;
                };
                match self.node.on_panorama(h, px, s, o, now_ns) {
                    Ok(obs) => out.push(Message::Observation(obs)),
                    Err(e) => tracing::warn!("{e}"),
                }
                // In process nothing is journaled (the run's memory is its recording).
                self.node.take_view_changes();
            }
            other => tracing::warn!(kind = other.kind(), "perception does not read this"),
        }
    }
}

/// Inference behind its process loop. The cognitive map the process also sends (for the
/// gateway, [`aifnav_inference::map_message`]) is not published here: no gateway runs in
/// process, and drawing it only reads the model, so runs are the same with or without it.
pub struct InferenceHost {
    node: InferenceNode,
}

impl InferenceHost {
    pub fn node(&self) -> &InferenceNode {
        &self.node
    }

    pub fn node_mut(&mut self) -> &mut InferenceNode {
        &mut self.node
    }

    fn handle(&mut self, m: &Message, now_ns: u64, out: &mut Vec<Message>) {
        match m {
            Message::MotionResult(r) => {
                if let Err(e) = self.node.on_motion_result(r) {
                    tracing::warn!("{e}");
                }
            }
            Message::Observation(obs) => {
                // The observation carries the odometry of its capture.
                match self.node.on_observation(obs, now_ns) {
                    Ok((goal, belief)) => {
                        // As the process publishes them: the belief before its goal.
                        out.push(Message::Belief(belief));
                        out.push(Message::Goal(goal));
                    }
                    Err(e) => tracing::warn!("{e}"),
                }
            }
            other => tracing::warn!(kind = other.kind(), "inference does not read this"),
        }
    }
}

/// The frontier explorer behind its process loop (stepping on observations).
pub struct FrontierHost {
    node: FrontierNode,
}

impl FrontierHost {
    pub fn node(&self) -> &FrontierNode {
        &self.node
    }

    /// Publishes a step's goal and belief, in the order the process sends them.
    fn publish(
        &self,
        step: Option<(aifnav_messages::Goal, aifnav_messages::Belief)>,
        out: &mut Vec<Message>,
    ) {
        if let Some((goal, belief)) = step {
            if let Some(r) = self.node.last_report() {
                aifnav_frontier::adapter::log_step(r, &goal);
            }
            out.push(Message::Goal(goal));
            out.push(Message::Belief(belief));
        }
    }

    fn handle(&mut self, m: &Message, now_ns: u64, out: &mut Vec<Message>) {
        let step = match m {
            Message::Odom(o) => self.node.on_odom(o).map(|()| None),
            Message::Scan(s) => self.node.on_scan(s, now_ns).map(|(_, step)| step),
            Message::MotionResult(r) => self.node.on_motion_result(r, now_ns),
            Message::Observation(obs) => self.node.on_observation(obs, now_ns),
            other => {
                tracing::warn!(
                    kind = other.kind(),
                    "the frontier explorer does not read this"
                );
                Ok(None)
            }
        };
        match step {
            Ok(step) => self.publish(step, out),
            Err(e) => tracing::warn!("{e}"),
        }
    }
}

/// The planner of a run.
pub enum PlannerHost {
    /// Both boxed: each node is hundreds of bytes, and they differ by more than clippy's
    /// bound for an enum's variants.
    Inference(Box<InferenceHost>),
    Frontier(Box<FrontierHost>),
}

impl PlannerHost {
    /// The planner's adapter name.
    pub fn target(&self) -> Target {
        match self {
            PlannerHost::Inference(_) => Target::Inference,
            PlannerHost::Frontier(_) => Target::Frontier,
        }
    }

    /// The inference node, if it is the planner.
    pub fn inference_mut(&mut self) -> Option<&mut InferenceNode> {
        match self {
            PlannerHost::Inference(h) => Some(h.node_mut()),
            PlannerHost::Frontier(_) => None,
        }
    }
}

/// Control (lock-step) behind its process loop.
pub struct ControlHost {
    core: ControlCore,
    outputs: Vec<Output>,
}

impl ControlHost {
    pub fn core(&self) -> &ControlCore {
        &self.core
    }

    fn handle(&mut self, m: &Message, now_ns: u64, out: &mut Vec<Message>) {
        self.outputs.clear();
        match m {
            Message::MotionResult(r) => self.core.on_motion_result(r),
            Message::Odom(o) => self.core.on_odom(o),
            Message::Goal(g) => self.core.on_goal(g, &mut self.outputs, now_ns),
            Message::Scan(s) => self.core.on_scan(s, &mut self.outputs, now_ns),
            other => tracing::warn!(kind = other.kind(), "control does not read this"),
        }
        out.extend(self.outputs.drain(..).map(|o| match o {
            Output::Cmd(c) => Message::CmdVel(c),
            Output::Result(r) => Message::MotionResult(r),
        }));
    }
}

/// The four adapters of one run.
pub struct Hosts {
    pub sim: SimHost,
    pub perception: PerceptionHost,
    pub planner: PlannerHost,
    pub control: ControlHost,
}

impl Hosts {
    /// Fresh adapters: the simulator from `sim` (its output files, if any, are created),
    /// the others from its robot profile; inference seeded with `sim.seed`, the frontier
    /// explorer on its default parameters (as `aifnav explore` starts its process).
    pub fn new(sim: &NodeConfig, planner: Planner) -> Result<Self, BuildError> {
        let profile: &RobotProfile = &sim.profile;
        let planner = match planner {
            Planner::Aif => PlannerHost::Inference(Box::new(InferenceHost {
                node: InferenceNode::new(profile, sim.seed).map_err(BuildError::Inference)?,
            })),
            Planner::Frontier => PlannerHost::Frontier(Box::new(FrontierHost {
                node: FrontierNode::new(
                    profile,
                    FrontierParams::default(),
                    StepTrigger::Observation,
                )
                .map_err(BuildError::Frontier)?,
            })),
        };
        Ok(Self {
            sim: SimHost::new(sim)?,
            perception: PerceptionHost {
                node: PerceptionNode::new(profile).map_err(BuildError::Perception)?,
                inputs: CaptureInputs::default(),
            },
            planner,
            control: ControlHost {
                core: ControlCore::new(profile, ControlMode::LockStep),
                outputs: Vec::new(),
            },
        })
    }

    /// Delivers `m` to `target` at simulated host time `now_ns`; returns what it publishes,
    /// in order.
    pub fn deliver(&mut self, target: Target, m: &Message, now_ns: u64) -> Vec<Message> {
        let mut out = Vec::new();
        match target {
            Target::Sim => self.sim.handle(m, now_ns, &mut out),
            Target::Perception => self.perception.handle(m, now_ns, &mut out),
            Target::Inference | Target::Frontier => match &mut self.planner {
                PlannerHost::Inference(h) if target == Target::Inference => {
                    h.handle(m, now_ns, &mut out)
                }
                PlannerHost::Frontier(h) if target == Target::Frontier => {
                    h.handle(m, now_ns, &mut out)
                }
                _ => tracing::warn!(
                    target = target.as_str(),
                    kind = m.kind(),
                    "no such adapter in this run"
                ),
            },
            Target::Control => self.control.handle(m, now_ns, &mut out),
        }
        out
    }

    /// Who reads a published message in this run (see [`subscribers`]).
    pub fn subscribers(&self, m: &Message) -> &'static [Target] {
        subscribers(self.planner.target(), m)
    }

    /// The simulated host clock now (see [`HOP_CLOCK_OFFSET_NS`]).
    pub fn now_ns(&self) -> u64 {
        now_ns_after(&self.sim.core)
    }
}

/// Who reads a published message when `planner` plans ([`Target::Inference`] or
/// [`Target::Frontier`]), in a fixed order (the processes' subscriptions): odom →
/// perception, control; scan → perception, control; panorama → perception; observation →
/// inference; goal → control; belief → sim, perception; motion_result → sim, inference,
/// control; cmd_vel → sim. The frontier explorer reads odom and scan (after perception,
/// before control) and observation and motion_result where inference does. `sim_status`
/// and `start` go to no adapter.
pub fn subscribers(planner: Target, m: &Message) -> &'static [Target] {
    use Target::*;
    if planner == Frontier {
        match m {
            Message::Odom(_) | Message::Scan(_) => return &[Perception, Frontier, Control],
            Message::Observation(_) => return &[Frontier],
            Message::MotionResult(_) => return &[Sim, Frontier, Control],
            _ => {}
        }
    }
    match m {
        Message::Odom(_) => &[Perception, Control],
        Message::Scan(_) => &[Perception, Control],
        Message::Panorama(..) => &[Perception],
        Message::Observation(_) => &[Inference],
        Message::Goal(_) => &[Control],
        Message::Belief(_) => &[Sim, Perception],
        Message::MotionResult(_) => &[Sim, Inference, Control],
        Message::CmdVel(_) => &[Sim],
        Message::SimStatus(_) | Message::Start => &[],
    }
}
