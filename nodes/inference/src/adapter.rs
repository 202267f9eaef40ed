//! The inference **adapter** around the core: message conversion, the goal sequence, and
//! checkpoints (the clock is injected: `now_ns`). This module and [`crate::persist`] (the
//! step journal) touch files; the model itself stays pure. The iceoryx2 loop lives in
//! [`crate::process`] and calls [`InferenceNode`].
//!
//! Every change of the model the node makes (a step, a goal set or cleared) is also an
//! [`Entry`] with a log sequence number (lsn, 1, 2, …): with journaling on
//! ([`InferenceNode::set_journaling`]) the entries wait in
//! [`InferenceNode::take_entries`] for the process to journal them, and
//! [`InferenceNode::apply`] replays one exactly (the model is deterministic given its
//! seed and inputs).
//!
//! Frames: the model reasons in its *believed* frame; control drives on raw odometry.
//! Goals are therefore sent in the odometry frame: the target's offset from the believed
//! pose, added to the odometry pose at capture.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use aifnav_config::RobotProfile;
use aifnav_messages::{
    Belief as BeliefMsg, Goal as GoalMsg, GoalCommand, GoalReply, GoalRequest, MessageError,
    Mode as ModeMsg, MotionOutcome as Outcome, MotionResult, Observation, StampChain,
};

use crate::{
    Action, Decision, Goal, GoalError, Mode, Model, MotionOutcome, SnapshotError, StepError,
    StepInput,
};

/// Checkpoint format 1: magic, goal sequence, odometry at the last capture, model snapshot.
const CHECKPOINT_MAGIC_V1: &[u8; 8] = b"AIFNAVC1";
/// Checkpoint format 2 (written): format 1 plus the lsn of the last journal entry the
/// model holds and a CRC-32 of the fields before the snapshot.
const CHECKPOINT_MAGIC: &[u8; 8] = b"AIFNAVC2";
const CHECKPOINT_HEADER_V2: usize = 8 + 8 + 16 + 8 + 4;

/// The step journal beside a checkpoint: `<checkpoint>.journal`.
pub fn journal_path(checkpoint: &Path) -> PathBuf {
    let mut p = checkpoint.as_os_str().to_owned();
    p.push(".journal");
    PathBuf::from(p)
}

/// Everything one step fed the model, as the node computed it from the messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// The goal sequence number of the step's goal (the node's `goal_seq` after it).
    pub seq: u64,
    /// [`StepInput::observation`].
    pub observation: u32,
    /// [`StepInput::free_distance`].
    pub free_distance: Vec<f64>,
    /// [`StepInput::sensor_range`].
    pub sensor_range: f64,
    /// [`StepInput::odometry_delta`].
    pub odometry_delta: [f64; 2],
    /// [`StepInput::motion`].
    pub motion: MotionOutcome,
    /// The odometry `(x, y)` at the capture (the next step's delta starts there).
    pub odom: [f64; 2],
    /// [`StepInput::heading_offset`].
    pub heading_offset: f64,
    /// [`StepInput::heading_error`].
    pub heading_error: Option<f64>,
}

/// One change of the model, in the order the node made them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// An agent step.
    Step(StepRecord),
    /// [`Model::set_goal`].
    SetGoal(Goal),
    /// [`Model::clear_goal`].
    ClearGoal,
}

/// Why a journal entry could not be replayed (the journal does not belong to this
/// checkpoint, or the model is not deterministic).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The entry's lsn is not the next one.
    #[error("entry lsn {found}: the model holds lsn {held}, so {} was expected", held + 1)]
    Lsn {
        /// The entry's lsn.
        found: u64,
        /// The node's lsn.
        held: u64,
    },
    /// A step whose goal sequence number is not the next one.
    #[error("entry lsn {lsn}: step of goal seq {found}, the node is at goal seq {held}")]
    Seq {
        /// The entry's lsn.
        lsn: u64,
        /// The step's seq.
        found: u64,
        /// The node's goal seq.
        held: u64,
    },
    /// The model refused the step.
    #[error("entry lsn {lsn}: {source}")]
    Step {
        /// The entry's lsn.
        lsn: u64,
        /// Why.
        source: StepError,
    },
    /// The model refused the goal.
    #[error("entry lsn {lsn}: {source}")]
    Goal {
        /// The entry's lsn.
        lsn: u64,
        /// Why.
        source: GoalError,
    },
}

/// Why a message was rejected (the model is untouched) or a checkpoint failed.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A message failed its own validation.
    #[error("rejected message: {0}")]
    Message(#[from] MessageError),
    /// The observation's heading count differs from the model's.
    #[error(
        "Observation.n_headings = {found}: the model uses {expected} headings (an odd multiple of them is expected)"
    )]
    Headings { found: u32, expected: u32 },
    /// The core refused the step.
    #[error("rejected step: {0}")]
    Step(#[from] StepError),
    /// Reading or writing the checkpoint file failed.
    #[error("checkpoint {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The checkpoint file is not a valid checkpoint.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    /// The model inside the checkpoint was refused.
    #[error("checkpoint {path}: {source}")]
    Snapshot {
        path: PathBuf,
        source: SnapshotError,
    },
}

/// Counters of the node.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NodeStats {
    pub steps: u64,
    /// Rejected messages and goal requests.
    pub rejected: u64,
    pub checkpoints: u64,
    /// Goal requests taken (set or cleared).
    pub goal_requests: u64,
}

/// The inference node's state between messages.
pub struct InferenceNode {
    model: Model,
    goal_seq: u64,
    /// Odometry (x, y) at the previous step's capture.
    last_odom: Option<[f64; 2]>,
    latest_motion: Option<MotionResult>,
    stats: NodeStats,
    /// Log sequence number of the last change of the model.
    lsn: u64,
    /// Whether changes are kept for the journal.
    journaling: bool,
    entries: Vec<(u64, Entry)>,
}

fn checkpoint_bytes_of(
    goal_seq: u64,
    last_odom: Option<[f64; 2]>,
    lsn: u64,
    snapshot: &crate::core::snapshot::SnapshotV2,
) -> Vec<u8> {
    let mut bytes = Vec::new();
    bytes.extend_from_slice(CHECKPOINT_MAGIC);
    bytes.extend_from_slice(&goal_seq.to_le_bytes());
    let odom = last_odom.unwrap_or([f64::NAN, f64::NAN]);
    bytes.extend_from_slice(&odom[0].to_le_bytes());
    bytes.extend_from_slice(&odom[1].to_le_bytes());
    bytes.extend_from_slice(&lsn.to_le_bytes());
    let crc = crc32fast::hash(&bytes[8..]);
    bytes.extend_from_slice(&crc.to_le_bytes());
    snapshot.encode_into(&mut bytes);
    bytes
}

impl InferenceNode {
    /// A fresh node for a robot profile.
    pub fn new(profile: &RobotProfile, seed: u64) -> Result<Self, aifnav_config::ConfigError> {
        Ok(Self::with_model(Model::new(profile.model.clone(), seed)?))
    }

    /// A node around an existing model (the sensor range comes with each observation).
    pub fn with_model(model: Model) -> Self {
        Self {
            model,
            goal_seq: 0,
            last_odom: None,
            latest_motion: None,
            stats: NodeStats::default(),
            lsn: 0,
            journaling: false,
            entries: Vec::new(),
        }
    }

    /// The log sequence number of the last change of the model (0: none since it was
    /// created; restored from a checkpoint and advanced by [`Self::apply`]).
    pub fn lsn(&self) -> u64 {
        self.lsn
    }

    /// Keeps every change of the model as an [`Entry`] for [`Self::take_entries`] (off by
    /// default: in process nothing is journaled).
    pub fn set_journaling(&mut self, on: bool) {
        self.journaling = on;
        if !on {
            self.entries.clear();
        }
    }

    /// The changes since the last call, with their lsn, in order (empty unless
    /// journaling).
    pub fn take_entries(&mut self) -> Vec<(u64, Entry)> {
        std::mem::take(&mut self.entries)
    }

    fn log(&mut self, entry: Entry) {
        self.lsn += 1;
        if self.journaling {
            self.entries.push((self.lsn, entry));
        }
    }

    /// Sets the model's goal (a change of the model: journaled).
    pub fn set_goal(&mut self, goal: Goal) -> Result<(), GoalError> {
        self.model.set_goal(goal)?;
        self.log(Entry::SetGoal(goal));
        Ok(())
    }

    /// Clears the model's goal (journaled).
    pub fn clear_goal(&mut self) {
        self.model.clear_goal();
        self.log(Entry::ClearGoal);
    }

    /// Replays a journaled change: the entry of lsn [`Self::lsn`] + 1, applied as the node
    /// applied it (a step's decision is returned, and not published). Nothing is changed
    /// on an error.
    pub fn apply(
        &mut self,
        lsn: u64,
        entry: &Entry,
    ) -> Result<Option<crate::Decision>, ReplayError> {
        if lsn != self.lsn + 1 {
            return Err(ReplayError::Lsn {
                found: lsn,
                held: self.lsn,
            });
        }
        let decision = match entry {
            Entry::Step(r) => {
                if r.seq != self.goal_seq + 1 {
                    return Err(ReplayError::Seq {
                        lsn,
                        found: r.seq,
                        held: self.goal_seq,
                    });
                }
                let d = self
                    .model
                    .update(&StepInput {
                        observation: r.observation,
                        free_distance: &r.free_distance,
                        sensor_range: r.sensor_range,
                        odometry_delta: r.odometry_delta,
                        motion: r.motion,
                        heading_offset: r.heading_offset,
                        heading_error: r.heading_error,
                    })
                    .map_err(|source| ReplayError::Step { lsn, source })?;
                self.goal_seq = r.seq;
                self.last_odom = Some(r.odom);
                self.stats.steps += 1;
                Some(d)
            }
            Entry::SetGoal(g) => {
                self.model
                    .set_goal(*g)
                    .map_err(|source| ReplayError::Goal { lsn, source })?;
                None
            }
            Entry::ClearGoal => {
                self.model.clear_goal();
                None
            }
        };
        self.lsn = lsn;
        Ok(decision)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    pub fn model_mut(&mut self) -> &mut Model {
        &mut self.model
    }
    pub fn stats(&self) -> NodeStats {
        self.stats
    }
    pub fn goal_seq(&self) -> u64 {
        self.goal_seq
    }

    /// Records a motion result (validated; a bad one is rejected and counted).
    pub fn on_motion_result(&mut self, m: &MotionResult) -> Result<(), NodeError> {
        if let Err(e) = m.validate() {
            self.stats.rejected += 1;
            return Err(e.into());
        }
        self.latest_motion = Some(*m);
        Ok(())
    }

    /// Takes a request of the goal service: sets the model's goal (a pose in the believed
    /// frame with its radius, or a preferred view) or clears it. A bad request is
    /// rejected with the reason, counted, and the previous goal stands. A change taken is
    /// journaled ([`Self::take_entries`]).
    pub fn on_goal_request(&mut self, r: &GoalRequest) -> GoalReply {
        let step = self.stats.steps;
        let taken = r.validate().map_err(|e| e.to_string()).and_then(|()| {
            match r.command().map_err(|e| e.to_string())? {
                GoalCommand::Pose => self
                    .set_goal(crate::Goal::pose(r.x, r.y, r.radius))
                    .map_err(|e| e.to_string()),
                GoalCommand::OdometryPose => {
                    let [x, y] = self.odometry_to_agent([r.x, r.y]);
                    self.set_goal(crate::Goal::pose(x, y, r.radius))
                        .map_err(|e| e.to_string())
                }
                GoalCommand::View => self
                    .set_goal(crate::Goal::observation(r.observation))
                    .map_err(|e| e.to_string()),
                GoalCommand::Clear => {
                    self.clear_goal();
                    Ok(())
                }
            }
        });
        match taken {
            Ok(()) => {
                self.stats.goal_requests += 1;
                GoalReply::accepted(step)
            }
            Err(reason) => {
                self.stats.rejected += 1;
                GoalReply::rejected(step, &reason)
            }
        }
    }

    /// A position of the odometry frame in the agent's frame, carried by the latest step
    /// ([`aifnav_messages::odometry_to_agent`], as the published belief carries it).
    /// Before the first step the two frames are one.
    pub fn odometry_to_agent(&self, odom: [f64; 2]) -> [f64; 2] {
        match self.last_odom {
            Some(at) => aifnav_messages::odometry_to_agent(
                odom,
                at,
                self.model.pose(),
                self.model.heading_offset(),
            ),
            None => odom,
        }
    }

    /// Whether the agent has nothing left to do after `last` (the belief of its latest
    /// step): exploration is complete and it has no goal, or its goal is reached and it
    /// stays there. A node that holds then (`--hold`) takes no step until a goal comes.
    pub fn is_idle(&self, last: &BeliefMsg) -> bool {
        let no_goal = self.model.goal().is_none();
        let at_goal = last.goal_reached()
            && self.model.params().on_goal_reached == aifnav_config::OnGoalReached::Stay;
        (last.exploration_complete() && no_goal) || (at_goal && !no_goal)
    }

    /// One agent step from an observation (which carries the odometry pose at its capture
    /// and the sensor range). Returns the goal (odometry frame) and belief to publish,
    /// their decision hop stamped at host time `now_ns`. A bad message is rejected,
    /// counted, and leaves the model untouched.
    pub fn on_observation(
        &mut self,
        obs: &Observation,
        now_ns: u64,
    ) -> Result<(GoalMsg, BeliefMsg), NodeError> {
        let r = self.step(obs, now_ns);
        if r.is_err() {
            self.stats.rejected += 1;
        }
        r
    }

    fn step(&mut self, obs: &Observation, now_ns: u64) -> Result<(GoalMsg, BeliefMsg), NodeError> {
        obs.validate()?;
        let (odom_x, odom_y, odom_yaw) = obs.odom_pose();
        // One free distance per heading, or an odd number of bearings per heading.
        let expected = self.model.params().n_headings;
        let per = obs.n_headings / expected;
        if obs.n_headings != per * expected || per.is_multiple_of(2) {
            return Err(NodeError::Headings {
                found: obs.n_headings,
                expected,
            });
        }
        let motion = self.motion_outcome()?;
        let here = [odom_x, odom_y];
        // The odometry's displacement, turned into the frame perception computed the
        // observation in.
        let offset = obs.heading_offset;
        let delta = match self.last_odom {
            Some(p) => rotate([here[0] - p[0], here[1] - p[1]], -offset),
            None => [0.0, 0.0],
        };
        let heading_error = obs.heading_measurement();
        let free: Vec<f64> = obs.free_distances().iter().map(|&d| f64::from(d)).collect();
        let decision = self.model.update(&StepInput {
            observation: obs.observation_id,
            free_distance: &free,
            sensor_range: obs.sensor_range,
            odometry_delta: delta,
            motion,
            heading_offset: offset,
            heading_error,
        })?;
        self.last_odom = Some(here);
        self.stats.steps += 1;
        self.goal_seq += 1;
        tracing::debug!(
            step = self.stats.steps,
            observation = obs.observation_id,
            motion = ?motion,
            surprise = decision.surprise,
            state = decision.state,
            confidence = decision.confidence,
            action = ?decision.action,
            mode = ?decision.mode,
            states = self.model.n_states(),
            scan_checked = self.model.scan_consistency().checked,
            scan_contradicted = self.model.scan_consistency().contradicted,
            exploration = ?decision.exploration,
            plan = ?self.model.last_plan(),
            "decision"
        );
        if self.journaling {
            self.log(Entry::Step(StepRecord {
                seq: self.goal_seq,
                observation: obs.observation_id,
                free_distance: free,
                sensor_range: obs.sensor_range,
                odometry_delta: delta,
                motion,
                odom: here,
                heading_offset: offset,
                heading_error,
            }));
        } else {
            self.lsn += 1;
        }

        let stamps = obs.stamps.decided(now_ns);
        let goal = self.goal_message(&decision, stamps, here, odom_yaw);
        let belief = self.belief_message(&decision, stamps, here, odom_yaw);
        Ok((goal, belief))
    }

    /// The outcome of the motion towards the last goal, if it has been reported.
    fn motion_outcome(&self) -> Result<MotionOutcome, NodeError> {
        Ok(match self.latest_motion {
            Some(m) if m.seq == self.goal_seq && self.goal_seq > 0 => match m.outcome()? {
                Outcome::Reached => MotionOutcome::Reached,
                Outcome::Blocked | Outcome::Aborted => MotionOutcome::Blocked,
            },
            _ => MotionOutcome::None,
        })
    }

    /// The goal of `decision` in the odometry frame: its target offset (the agent's frame,
    /// turned by the step's heading offset into the odometry frame) added to the odometry
    /// pose `here` at capture, facing the action's heading (STAY: `odom_yaw`).
    fn goal_message(
        &self,
        decision: &Decision,
        stamps: StampChain,
        here: [f64; 2],
        odom_yaw: f64,
    ) -> GoalMsg {
        let expected = self.model.params().n_headings;
        let offset = rotate(
            [
                decision.target_pose[0] - decision.pose[0],
                decision.target_pose[1] - decision.pose[1],
            ],
            decision.heading_offset,
        );
        let (action, yaw) = match decision.action {
            Action::Heading(k) => (
                u32::from(k),
                k as f64 * std::f64::consts::TAU / f64::from(expected) + decision.heading_offset,
            ),
            Action::Stay => (GoalMsg::STAY, odom_yaw),
        };
        GoalMsg {
            stamps,
            seq: self.goal_seq,
            x: here[0] + offset[0],
            y: here[1] + offset[1],
            yaw: aifnav_messages::wrap_angle(yaw),
            tolerance: decision.tolerance,
            target_state: decision.target_state,
            action,
        }
    }

    /// The belief message of `decision` (pose in the believed frame, the model's top
    /// states, mode and verdict flags).
    fn belief_message(
        &self,
        decision: &Decision,
        stamps: StampChain,
        here: [f64; 2],
        odom_yaw: f64,
    ) -> BeliefMsg {
        let mut belief = BeliefMsg {
            stamps,
            step: self.stats.steps,
            x: decision.pose[0],
            y: decision.pose[1],
            yaw: aifnav_messages::wrap_angle(odom_yaw - decision.heading_offset),
            heading_offset: decision.heading_offset,
            odom_x: here[0],
            odom_y: here[1],
            state: decision.state,
            probability: decision.confidence as f32,
            state_count: self.model.n_states() as u32,
            observation_count: self.model.n_observations(),
            entropy: entropy(self.model.belief().entries()) as f32,
            surprise: decision.surprise.min(1e6) as f32,
            ..BeliefMsg::default()
        };
        belief.set_mode(match decision.mode {
            Mode::Explore => ModeMsg::Explore,
            Mode::Goal => ModeMsg::Goal,
            Mode::Lost => ModeMsg::Lost,
        });
        belief.set_goal_reached(decision.goal_reached);
        belief.set_exploration_complete(decision.exploration.complete);
        belief.set_top(
            self.model
                .belief()
                .top(BeliefMsg::TOP_K)
                .into_iter()
                .map(|(s, p)| (s, p as f32)),
        );
        belief
    }

    /// The checkpoint's bytes (format 2): magic, goal sequence, odometry at the last
    /// capture, lsn, CRC-32 of those fields, then the model snapshot.
    pub fn checkpoint_bytes(&self) -> Vec<u8> {
        checkpoint_bytes_of(
            self.goal_seq,
            self.last_odom,
            self.lsn,
            &self.model.snapshot_copy(),
        )
    }

    /// Writes the checkpoint atomically: a temporary file in the same folder, synced,
    /// then renamed over the old one, the folder synced.
    pub fn save_checkpoint(&mut self, path: &Path) -> Result<(), NodeError> {
        let bytes = self.checkpoint_bytes();
        aifnav_runtime::journal::write_atomic(path, &bytes).map_err(|source| NodeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        self.stats.checkpoints += 1;
        Ok(())
    }

    /// Restores a node from a checkpoint written by [`Self::save_checkpoint`] (format 2,
    /// or format 1 of earlier builds: lsn 0).
    pub fn load_checkpoint(path: &Path) -> Result<Self, NodeError> {
        let bytes = std::fs::read(path).map_err(|source| NodeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_checkpoint_bytes(path, &bytes)
    }

    /// [`Self::load_checkpoint`] from the file's bytes (`path` names it in errors).
    pub fn from_checkpoint_bytes(path: &Path, bytes: &[u8]) -> Result<Self, NodeError> {
        let h = CheckpointHeader::parse(path, bytes)?;
        let model = Model::restore(&bytes[h.model_at..]).map_err(|source| NodeError::Snapshot {
            path: path.to_path_buf(),
            source,
        })?;
        let mut node = Self::with_model(model);
        node.goal_seq = h.goal_seq;
        node.lsn = h.lsn;
        // Steps go on counting from the checkpoint (one step per goal).
        node.stats.steps = h.goal_seq;
        node.last_odom = (h.x.is_finite() && h.y.is_finite()).then_some([h.x, h.y]);
        Ok(node)
    }

    /// Whether [`Self::from_checkpoint_bytes`] of `bytes` would give a node: every check
    /// it makes ([`Model::check_snapshot`]), without building the model.
    pub fn check_checkpoint_bytes(path: &Path, bytes: &[u8]) -> Result<(), NodeError> {
        let h = CheckpointHeader::parse(path, bytes)?;
        Model::check_snapshot(&bytes[h.model_at..]).map_err(|source| NodeError::Snapshot {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// The fields of a checkpoint's header, and where its model's snapshot starts.
struct CheckpointHeader {
    goal_seq: u64,
    x: f64,
    y: f64,
    lsn: u64,
    model_at: usize,
}

impl CheckpointHeader {
    /// The header of `bytes` (magic, length and CRC-32 checked; `path` names the file
    /// in errors).
    fn parse(path: &Path, bytes: &[u8]) -> Result<Self, NodeError> {
        let bad = |reason: String| NodeError::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let u64_at = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[i..i + 8]);
            b
        };
        let (lsn, model_at) = match bytes.get(..8) {
            Some(m) if m == CHECKPOINT_MAGIC && bytes.len() >= CHECKPOINT_HEADER_V2 => {
                let mut c = [0u8; 4];
                c.copy_from_slice(&bytes[40..44]);
                let (stored, computed) = (u32::from_le_bytes(c), crc32fast::hash(&bytes[8..40]));
                if stored != computed {
                    return Err(bad(format!(
                        "header CRC-32 {computed:#010x}, stored {stored:#010x}"
                    )));
                }
                (u64::from_le_bytes(u64_at(32)), CHECKPOINT_HEADER_V2)
            }
            Some(m) if m == CHECKPOINT_MAGIC_V1 && bytes.len() >= 32 => (0, 32),
            Some(m) if m == CHECKPOINT_MAGIC || m == CHECKPOINT_MAGIC_V1 => {
                return Err(bad(format!("truncated header ({} bytes)", bytes.len())));
            }
            _ => return Err(bad("not an aifnav inference checkpoint".into())),
        };
        Ok(Self {
            goal_seq: u64::from_le_bytes(u64_at(8)),
            x: f64::from_le_bytes(u64_at(16)),
            y: f64::from_le_bytes(u64_at(24)),
            lsn,
            model_at,
        })
    }
}

fn entropy(q: &[(u32, f64)]) -> f64 {
    -q.iter()
        .filter(|e| e.1 > 0.0)
        .map(|e| e.1 * e.1.ln())
        .sum::<f64>()
}

/// `v` turned by `angle` radians (counter-clockwise).
fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let r = nalgebra::Rotation2::new(angle) * nalgebra::Vector2::new(v[0], v[1]);
    [r.x, r.y]
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_messages::{MotionOutcome as Out, StampChain};

    fn profile() -> RobotProfile {
        RobotProfile::builtin("turtlebot3_waffle").unwrap()
    }

    /// An observation captured at odometry pose `(x, y, 0)` with a 12 m sensor.
    fn obs(id: u32, free: f32, n: usize, (x, y): (f64, f64)) -> Observation {
        let stamps = StampChain::ingest(1, 1_000);
        Observation::new(stamps, id, false, 0.9, &vec![free; n], (x, y, 0.0), 12.0).unwrap()
    }

    #[test]
    fn steps_publish_odometry_frame_goals_and_checkpoints_round_trip() {
        let p = profile();
        let n = p.model.n_headings as usize;
        let mut node = InferenceNode::new(&p, 3).unwrap();
        let (goal, belief) = node
            .on_observation(&obs(0, 8.0, n, (10.0, -2.0)), 3_000)
            .unwrap();
        assert_eq!(goal.seq, 1);
        assert!(belief.state_count > 1);
        // The goal is expressed around the odometry pose, a spacing away.
        let d = ((goal.x - 10.0).powi(2) + (goal.y + 2.0).powi(2)).sqrt();
        assert!(
            (d - p.model.spacing()).abs() < 1e-6 || goal.is_stay(),
            "{d}"
        );
        node.on_motion_result(&MotionResult::for_goal(
            &goal,
            Out::Reached,
            (goal.x, goal.y, 0.0),
            d,
            4_000,
        ))
        .unwrap();
        let (goal2, _) = node
            .on_observation(&obs(1, 8.0, n, (goal.x, goal.y)), 3_000)
            .unwrap();
        assert_eq!(goal2.seq, 2);

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.ckpt");
        node.save_checkpoint(&path).unwrap();
        let restored = InferenceNode::load_checkpoint(&path).unwrap();
        assert_eq!(restored.goal_seq(), 2);
        assert_eq!(restored.model().snapshot(), node.model().snapshot());
        assert!(!path.with_extension("tmp").exists());
    }

    /// The agent's heading offset reaches the goal and the belief: a measured heading
    /// error turns the model's frame, and the goal (in the odometry frame) is the model's
    /// target turned by the offset, facing its heading plus the offset.
    #[test]
    fn goals_are_turned_by_the_heading_offset() {
        let mut p = profile();
        p.model.heading_gain = 0.5;
        let n = p.model.n_headings as usize;
        let mut node = InferenceNode::new(&p, 3).unwrap();
        // Open floor to the lidar's range all round: a wall 8 m away all round at both
        // poses would be a round room that moved with the robot, a kidnapping.
        let (first, _) = node
            .on_observation(&obs(0, 12.0, n, (0.0, 0.0)), 3_000)
            .unwrap();
        let at = (first.x, first.y);
        node.on_motion_result(&MotionResult::for_goal(
            &first,
            Out::Reached,
            (at.0, at.1, 0.0),
            1.0,
            4_000,
        ))
        .unwrap();
        // Arrived; the view's match measured 0.2 rad of heading error.
        let measured = obs(1, 12.0, n, at).with_heading(0.0, Some(0.2)).unwrap();
        let (goal, belief) = node.on_observation(&measured, 5_000).unwrap();
        assert!(belief.probability >= p.model.conf_threshold as f32);
        let offset = 0.2 * p.model.heading_gain;
        // (The error travels as f32.)
        assert!(
            (belief.heading_offset - offset).abs() < 1e-6,
            "{}",
            belief.heading_offset
        );
        let offset = belief.heading_offset;
        assert!(
            (belief.yaw + offset).abs() < 1e-12,
            "odometry yaw 0 minus the offset"
        );
        assert_eq!((belief.odom_x, belief.odom_y), at);
        assert!(!goal.is_stay(), "the map ahead is free: the agent moves");
        let k = goal.action as f64;
        let heading = k * std::f64::consts::TAU / n as f64 + offset;
        assert!(
            aifnav_messages::wrap_angle(goal.yaw - heading).abs() < 1e-9,
            "goal yaw {} for heading {k}",
            goal.yaw
        );
        let direction = (goal.y - at.1).atan2(goal.x - at.0);
        assert!(
            aifnav_messages::wrap_angle(direction - heading).abs() < 1e-6,
            "the goal lies at {direction} rad from the robot, its heading is {heading}"
        );
        let d = (goal.x - at.0).hypot(goal.y - at.1);
        assert!((d - p.model.spacing()).abs() < 1e-6, "{d}");

        // A goal given in the odometry frame is carried into the agent's by this step:
        // 1 m ahead along the odometry's x axis is 1 m along −offset from the believed
        // position, where the published belief puts it too.
        let ahead = [at.0 + 1.0, at.1];
        let r = node.on_goal_request(&GoalRequest::odometry_pose(ahead[0], ahead[1], 0.4));
        assert_eq!(r.status().unwrap(), aifnav_messages::GoalStatus::Accepted);
        let [gx, gy, radius] = node.model().goal().unwrap().pose.unwrap();
        let want = [belief.x + offset.cos(), belief.y - offset.sin()];
        assert!(
            (gx - want[0]).abs() < 1e-12 && (gy - want[1]).abs() < 1e-12,
            "({gx}, {gy}) against {want:?}"
        );
        let published = belief.agent_position(ahead);
        assert!((gx - published[0]).abs() < 1e-12 && (gy - published[1]).abs() < 1e-12);
        assert_eq!(radius, 0.4);
        // Before any step the two frames are one.
        let fresh = InferenceNode::new(&p, 3).unwrap();
        assert_eq!(fresh.odometry_to_agent([2.0, -1.0]), [2.0, -1.0]);
    }

    #[test]
    fn bad_messages_are_rejected_and_counted() {
        let p = profile();
        let mut node = InferenceNode::new(&p, 3).unwrap();
        let wrong = obs(0, 1.0, 4, (0.0, 0.0));
        let e = node.on_observation(&wrong, 3_000).unwrap_err();
        assert!(e.to_string().contains("n_headings"), "{e}");
        let mut nan = obs(0, 1.0, p.model.n_headings as usize, (0.0, 0.0));
        nan.free_distance[2] = f32::NAN;
        let e = node.on_observation(&nan, 3_000).unwrap_err();
        assert!(e.to_string().contains("free_distance"), "{e}");
        let mut no_range = obs(0, 1.0, p.model.n_headings as usize, (0.0, 0.0));
        no_range.sensor_range = 0.0;
        let e = node.on_observation(&no_range, 3_000).unwrap_err();
        assert!(e.to_string().contains("sensor_range"), "{e}");
        assert_eq!(node.stats().rejected, 3);
        assert_eq!(node.model().n_states(), 0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("junk.ckpt");
        std::fs::write(&path, b"definitely not a checkpoint, just text").unwrap();
        let e = InferenceNode::load_checkpoint(&path).err().unwrap();
        assert!(e.to_string().contains("junk.ckpt"), "{e}");
    }

    #[test]
    fn goal_requests_set_and_clear_the_goal_and_bad_ones_change_nothing() {
        let mut node = InferenceNode::new(&profile(), 1).unwrap();
        let n = node.model().params().n_headings as usize;
        let (_, belief) = node
            .on_observation(&obs(0, 8.0, n, (0.0, 0.0)), 1_000)
            .unwrap();
        assert!(node.model().goal().is_none());

        let ok = node.on_goal_request(&GoalRequest::pose(2.0, -1.0, 0.5));
        assert_eq!(ok.status().unwrap(), aifnav_messages::GoalStatus::Accepted);
        assert_eq!(ok.step, 1);
        assert_eq!(node.model().goal().unwrap().pose, Some([2.0, -1.0, 0.5]));

        // A bad radius is refused with the field named; the goal stands.
        let bad = node.on_goal_request(&GoalRequest::pose(5.0, 5.0, 0.0));
        assert_eq!(bad.status().unwrap(), aifnav_messages::GoalStatus::Rejected);
        assert!(
            bad.reason().contains("GoalRequest.radius"),
            "{}",
            bad.reason()
        );
        // So is a view id the model cannot hold.
        let bad = node.on_goal_request(&GoalRequest::view(u32::MAX));
        assert_eq!(bad.status().unwrap(), aifnav_messages::GoalStatus::Rejected);
        assert!(bad.reason().contains("out of range"), "{}", bad.reason());
        assert_eq!(node.model().goal().unwrap().pose, Some([2.0, -1.0, 0.5]));
        assert_eq!(node.stats().rejected, 2);
        assert_eq!(node.stats().goal_requests, 1);

        // Idle: complete with no goal, or at a goal it stays at; not while a goal is open.
        let mut complete = belief;
        complete.set_exploration_complete(true);
        assert!(!node.is_idle(&complete), "a goal is open");
        let mut at_goal = complete;
        at_goal.set_goal_reached(true);
        assert!(node.is_idle(&at_goal));

        let cleared = node.on_goal_request(&GoalRequest::clear());
        assert_eq!(
            cleared.status().unwrap(),
            aifnav_messages::GoalStatus::Accepted
        );
        assert!(node.model().goal().is_none());
        assert!(node.is_idle(&complete));
        assert!(!node.is_idle(&belief), "exploring, not complete");
    }
}
