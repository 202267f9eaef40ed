//! The inference **process** around the core: message conversion, the goal sequence, and
//! checkpoints. This module (and only this one) touches files; the model itself stays
//! pure. The iceoryx2 loop lives in `main.rs` and calls [`InferenceNode`].
//!
//! Frames: the model reasons in its *believed* frame; control drives on raw odometry.
//! Goals are therefore sent in the odometry frame: the target's offset from the believed
//! pose, added to the odometry pose at capture.

use std::io::Write;
use std::path::{Path, PathBuf};

use aifnav_config::RobotProfile;
use aifnav_messages::{
    Belief as BeliefMsg, Goal as GoalMsg, GoalCommand, GoalReply, GoalRequest, MessageError,
    Mode as ModeMsg, MotionOutcome as Outcome, MotionResult, Observation,
};

use crate::{Action, Mode, Model, MotionOutcome, SnapshotError, StepError, StepInput};

const CHECKPOINT_MAGIC: &[u8; 8] = b"AIFNAVC1";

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
        }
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
    /// rejected with the reason, counted, and the previous goal stands.
    pub fn on_goal_request(&mut self, r: &GoalRequest) -> GoalReply {
        let step = self.stats.steps;
        let taken = r.validate().map_err(|e| e.to_string()).and_then(|()| {
            match r.command().map_err(|e| e.to_string())? {
                GoalCommand::Pose => self
                    .model
                    .set_goal(crate::Goal::pose(r.x, r.y, r.radius))
                    .map_err(|e| e.to_string()),
                GoalCommand::View => self
                    .model
                    .set_goal(crate::Goal::observation(r.observation))
                    .map_err(|e| e.to_string()),
                GoalCommand::Clear => {
                    self.model.clear_goal();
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
        // The outcome of the motion towards the last goal, if it has been reported.
        let motion = match self.latest_motion {
            Some(m) if m.seq == self.goal_seq && self.goal_seq > 0 => match m.outcome()? {
                Outcome::Reached => MotionOutcome::Reached,
                Outcome::Blocked | Outcome::Aborted => MotionOutcome::Blocked,
            },
            _ => MotionOutcome::None,
        };
        let here = [odom_x, odom_y];
        let delta = match self.last_odom {
            Some(p) => [here[0] - p[0], here[1] - p[1]],
            None => [0.0, 0.0],
        };
        let free: Vec<f64> = obs.free_distances().iter().map(|&d| f64::from(d)).collect();
        let decision = self.model.update(&StepInput {
            observation: obs.observation_id,
            free_distance: &free,
            sensor_range: obs.sensor_range,
            odometry_delta: delta,
            motion,
        })?;
        self.last_odom = Some(here);
        self.stats.steps += 1;
        self.goal_seq += 1;

        let stamps = obs.stamps.decided(now_ns);
        let offset = [
            decision.target_pose[0] - decision.pose[0],
            decision.target_pose[1] - decision.pose[1],
        ];
        let (action, yaw) = match decision.action {
            Action::Heading(k) => (
                u32::from(k),
                k as f64 * std::f64::consts::TAU / f64::from(expected),
            ),
            Action::Stay => (GoalMsg::STAY, odom_yaw),
        };
        let goal = GoalMsg {
            stamps,
            seq: self.goal_seq,
            x: here[0] + offset[0],
            y: here[1] + offset[1],
            yaw: aifnav_messages::wrap_angle(yaw),
            tolerance: decision.tolerance,
            target_state: decision.target_state,
            action,
        };
        let mut belief = BeliefMsg {
            stamps,
            step: self.stats.steps,
            x: decision.pose[0],
            y: decision.pose[1],
            yaw: odom_yaw,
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
        Ok((goal, belief))
    }

    /// Writes the checkpoint atomically: a temporary file in the same folder, synced,
    /// then renamed over the old one.
    pub fn save_checkpoint(&mut self, path: &Path) -> Result<(), NodeError> {
        let io = |source| NodeError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut bytes = Vec::new();
        bytes.extend_from_slice(CHECKPOINT_MAGIC);
        bytes.extend_from_slice(&self.goal_seq.to_le_bytes());
        let odom = self.last_odom.unwrap_or([f64::NAN, f64::NAN]);
        bytes.extend_from_slice(&odom[0].to_le_bytes());
        bytes.extend_from_slice(&odom[1].to_le_bytes());
        bytes.extend_from_slice(&self.model.snapshot());
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = path.with_extension("tmp");
        {
            let mut f = std::fs::File::create(&tmp).map_err(io)?;
            f.write_all(&bytes).map_err(io)?;
            f.sync_all().map_err(io)?;
        }
        std::fs::rename(&tmp, path).map_err(io)?;
        self.stats.checkpoints += 1;
        Ok(())
    }

    /// Restores a node from a checkpoint written by [`Self::save_checkpoint`].
    pub fn load_checkpoint(path: &Path) -> Result<Self, NodeError> {
        let bytes = std::fs::read(path).map_err(|source| NodeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |reason: &str| NodeError::Checkpoint {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        if bytes.len() < 32 || &bytes[..8] != CHECKPOINT_MAGIC {
            return Err(bad("not an aifnav inference checkpoint"));
        }
        let goal_seq = u64::from_le_bytes(bytes[8..16].try_into().unwrap());
        let x = f64::from_le_bytes(bytes[16..24].try_into().unwrap());
        let y = f64::from_le_bytes(bytes[24..32].try_into().unwrap());
        let model = Model::restore(&bytes[32..]).map_err(|source| NodeError::Snapshot {
            path: path.to_path_buf(),
            source,
        })?;
        let mut node = Self::with_model(model);
        node.goal_seq = goal_seq;
        node.last_odom = (x.is_finite() && y.is_finite()).then_some([x, y]);
        Ok(node)
    }
}

fn entropy(q: &[(u32, f64)]) -> f64 {
    -q.iter()
        .filter(|e| e.1 > 0.0)
        .map(|e| e.1 * e.1.ln())
        .sum::<f64>()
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
