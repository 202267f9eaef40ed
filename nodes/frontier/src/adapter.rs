//! [`FrontierNode`]: the explorer core behind the stack's messages, with the step protocol
//! of `aifnav_inference::InferenceNode`. No IPC; the clock is injected (`now_ns`).
//!
//! - `odom` messages are kept (a short history); each `scan` is integrated into the grid at
//!   the odometry pose of its stamp (interpolated between the two odometry messages around
//!   it, or the nearest one within [`MAX_POSE_SKEW_NS`]).
//! - A **step** is triggered by each observation (the stack's step clock: perception
//!   publishes one per arrival, after each motion result), or, with
//!   [`StepTrigger::MotionResult`], by the motion result of the current goal (and the
//!   first scan, to start). The motion result of the current goal, when it came, is the
//!   step's [`MotionReport`].
//! - A step returns a `Goal` in the odometry frame (the next waypoint; STAY at the current
//!   pose while waiting for a map or once exploration is complete) and a `Belief` whose
//!   mode is `Explore` or `Complete`, with the odometry pose as the believed pose.

use std::collections::VecDeque;
use std::f64::consts::TAU;

use aifnav_config::RobotProfile;
use aifnav_messages::{
    Belief, Goal, MessageError, Mode, MotionOutcome, MotionResult, Observation, Odom, OdomFrame,
    Scan, StampChain, wrap_angle,
};

use crate::core::{
    Decision, Explorer, FrontierParams, MotionReport, NewExplorerError, Pose, RobotGeometry,
    ScanError, ScanView, StepError, StepReport,
};

/// Odometry kept to find the pose of a scan.
pub const ODOM_HISTORY: usize = 64;
/// Largest gap between a scan's stamp and the odometry used for it, nanoseconds.
pub const MAX_POSE_SKEW_NS: u64 = 200_000_000;

/// What triggers a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum StepTrigger {
    /// Each observation (the stack with perception running).
    #[default]
    Observation,
    /// The motion result of the current goal (and the first scan, to start).
    MotionResult,
}

/// Why a message was refused (the explorer is untouched).
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A message failed its own validation.
    #[error("rejected message: {0}")]
    Message(#[from] MessageError),
    /// Odometry in the ground-truth frame: the explorer navigates on sensor odometry only.
    #[error(
        "Odom.frame = {0}: the frontier explorer takes sensor odometry (Odom), not ground truth"
    )]
    GroundTruth(u32),
    /// The grid refused the scan.
    #[error("rejected scan: {0}")]
    Scan(#[from] ScanError),
    /// The explorer refused the step.
    #[error("rejected step: {0}")]
    Step(#[from] StepError),
}

/// What became of a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanUse {
    /// Integrated with this many beams.
    Integrated(usize),
    /// No odometry within [`MAX_POSE_SKEW_NS`] of its stamp: dropped.
    NoPose,
}

/// Counters of the node.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    pub steps: u64,
    pub scans: u64,
    pub scans_without_pose: u64,
    pub rejected: u64,
}

/// The frontier node's state between messages.
pub struct FrontierNode {
    explorer: Explorer,
    trigger: StepTrigger,
    odoms: VecDeque<Odom>,
    goal_seq: u64,
    latest_motion: Option<MotionResult>,
    last_report: Option<StepReport>,
    stats: NodeStats,
}

impl FrontierNode {
    /// A fresh node for a robot profile.
    pub fn new(
        profile: &RobotProfile,
        params: FrontierParams,
        trigger: StepTrigger,
    ) -> Result<Self, NewExplorerError> {
        Ok(Self::with_explorer(
            Explorer::new(params, RobotGeometry::from_profile(profile))?,
            trigger,
        ))
    }

    /// A node around an explorer.
    pub fn with_explorer(explorer: Explorer, trigger: StepTrigger) -> Self {
        Self {
            explorer,
            trigger,
            odoms: VecDeque::with_capacity(ODOM_HISTORY),
            goal_seq: 0,
            latest_motion: None,
            last_report: None,
            stats: NodeStats::default(),
        }
    }

    pub fn explorer(&self) -> &Explorer {
        &self.explorer
    }
    pub fn stats(&self) -> NodeStats {
        self.stats
    }
    pub fn goal_seq(&self) -> u64 {
        self.goal_seq
    }
    /// The report of the last step.
    pub fn last_report(&self) -> Option<&StepReport> {
        self.last_report.as_ref()
    }

    fn reject<T>(&mut self, e: impl Into<NodeError>) -> Result<T, NodeError> {
        self.stats.rejected += 1;
        Err(e.into())
    }

    /// Records an odometry message.
    pub fn on_odom(&mut self, odom: &Odom) -> Result<(), NodeError> {
        if let Err(e) = odom.validate() {
            return self.reject(e);
        }
        if odom.frame() != Ok(OdomFrame::Odom) {
            return self.reject(NodeError::GroundTruth(odom.frame));
        }
        // Out-of-order odometry (a restarted source) starts the history afresh.
        if self
            .odoms
            .back()
            .is_some_and(|b| b.stamps.sensor_ns > odom.stamps.sensor_ns)
        {
            self.odoms.clear();
        }
        if self.odoms.len() == ODOM_HISTORY {
            self.odoms.pop_front();
        }
        self.odoms.push_back(*odom);
        Ok(())
    }

    /// The odometry pose at sensor time `t`.
    fn pose_at(&self, t: u64) -> Option<Pose> {
        let after = self.odoms.iter().position(|o| o.stamps.sensor_ns >= t);
        let pose = |o: &Odom| Pose::new(o.x, o.y, o.yaw);
        match after {
            Some(0) => {
                let o = &self.odoms[0];
                (o.stamps.sensor_ns - t <= MAX_POSE_SKEW_NS).then(|| pose(o))
            }
            Some(k) => {
                let (a, b) = (&self.odoms[k - 1], &self.odoms[k]);
                let span = (b.stamps.sensor_ns - a.stamps.sensor_ns) as f64;
                if span > 2.0 * MAX_POSE_SKEW_NS as f64 {
                    let near = if t - a.stamps.sensor_ns <= b.stamps.sensor_ns - t {
                        a
                    } else {
                        b
                    };
                    let gap = near.stamps.sensor_ns.abs_diff(t);
                    return (gap <= MAX_POSE_SKEW_NS).then(|| pose(near));
                }
                let s = if span > 0.0 {
                    (t - a.stamps.sensor_ns) as f64 / span
                } else {
                    0.0
                };
                Some(Pose::new(
                    a.x + s * (b.x - a.x),
                    a.y + s * (b.y - a.y),
                    a.yaw + s * wrap_angle(b.yaw - a.yaw),
                ))
            }
            None => {
                let o = self.odoms.back()?;
                (t - o.stamps.sensor_ns <= MAX_POSE_SKEW_NS).then(|| pose(o))
            }
        }
    }

    /// Integrates a scan at the odometry pose of its stamp. With
    /// [`StepTrigger::MotionResult`], the first scan also makes the first step.
    pub fn on_scan(
        &mut self,
        scan: &Scan,
        now_ns: u64,
    ) -> Result<(ScanUse, Option<(Goal, Belief)>), NodeError> {
        if let Err(e) = scan.validate() {
            return self.reject(e);
        }
        let Some(pose) = self.pose_at(scan.stamps.sensor_ns) else {
            self.stats.scans_without_pose += 1;
            return Ok((ScanUse::NoPose, None));
        };
        let view = ScanView {
            ranges: scan.ranges(),
            angle_min: f64::from(scan.angle_min),
            angle_increment: f64::from(scan.angle_increment),
            range_min: f64::from(scan.range_min),
            range_max: f64::from(scan.range_max),
        };
        let used = match self.explorer.integrate_scan(&view, pose) {
            Ok(n) => n,
            Err(e) => return self.reject(e),
        };
        self.stats.scans += 1;
        let step = if self.trigger == StepTrigger::MotionResult && self.goal_seq == 0 {
            Some(self.step(scan.stamps, now_ns)?)
        } else {
            None
        };
        Ok((ScanUse::Integrated(used), step))
    }

    /// Records a motion result; with [`StepTrigger::MotionResult`], the result of the
    /// current goal makes a step.
    pub fn on_motion_result(
        &mut self,
        m: &MotionResult,
        now_ns: u64,
    ) -> Result<Option<(Goal, Belief)>, NodeError> {
        if let Err(e) = m.validate() {
            return self.reject(e);
        }
        self.latest_motion = Some(*m);
        if self.trigger == StepTrigger::MotionResult && m.seq == self.goal_seq && self.goal_seq > 0
        {
            return self.step(m.stamps, now_ns).map(Some);
        }
        Ok(None)
    }

    /// With [`StepTrigger::Observation`], one step (else the observation is only
    /// validated). Scans and odometry up to the capture must have been given first.
    pub fn on_observation(
        &mut self,
        obs: &Observation,
        now_ns: u64,
    ) -> Result<Option<(Goal, Belief)>, NodeError> {
        if let Err(e) = obs.validate() {
            return self.reject(e);
        }
        if self.trigger != StepTrigger::Observation {
            return Ok(None);
        }
        self.step(obs.stamps, now_ns).map(Some)
    }

    fn step(&mut self, stamps: StampChain, now_ns: u64) -> Result<(Goal, Belief), NodeError> {
        let Some(odom) = self.odoms.back().copied() else {
            // No odometry yet: hold still at the origin of the odometry frame.
            return Ok(self.stay(stamps, now_ns, Pose::default(), Mode::Explore));
        };
        let motion = match self.latest_motion {
            Some(m) if m.seq == self.goal_seq && self.goal_seq > 0 => match m.outcome()? {
                MotionOutcome::Reached => Some(MotionReport::Reached),
                MotionOutcome::Blocked => Some(MotionReport::Blocked),
                MotionOutcome::Aborted => Some(MotionReport::Aborted),
            },
            _ => None,
        };
        let pose = Pose::new(odom.x, odom.y, odom.yaw);
        let report = match self.explorer.step(pose, motion) {
            Ok(r) => r,
            Err(e) => return self.reject(e),
        };
        self.latest_motion = None;
        self.last_report = Some(report);
        self.stats.steps += 1;
        Ok(match report.decision {
            Decision::Move(mv) => {
                self.goal_seq += 1;
                let stamps = StampChain {
                    decision_ns: now_ns,
                    ..stamps
                };
                let n = self.explorer.robot().n_headings;
                let heading = ((mv.yaw.rem_euclid(TAU) / (TAU / f64::from(n))).round() as u32) % n;
                let goal = Goal {
                    stamps,
                    seq: self.goal_seq,
                    x: mv.waypoint.0,
                    y: mv.waypoint.1,
                    yaw: wrap_angle(mv.yaw),
                    tolerance: leg_tolerance(
                        self.explorer.params().goal_tolerance,
                        (mv.waypoint.0 - pose.x).hypot(mv.waypoint.1 - pose.y),
                    ),
                    target_state: mv.target_id,
                    action: heading,
                };
                (goal, self.belief(stamps, pose, Mode::Explore))
            }
            Decision::Wait(_) => self.stay(stamps, now_ns, pose, Mode::Explore),
            Decision::Complete => self.stay(stamps, now_ns, pose, Mode::Complete),
        })
    }

    fn stay(&mut self, stamps: StampChain, now_ns: u64, pose: Pose, mode: Mode) -> (Goal, Belief) {
        self.goal_seq += 1;
        let stamps = StampChain {
            decision_ns: now_ns,
            ..stamps
        };
        let goal = Goal {
            stamps,
            seq: self.goal_seq,
            x: pose.x,
            y: pose.y,
            yaw: wrap_angle(pose.yaw),
            tolerance: self.explorer.params().goal_tolerance,
            target_state: 0,
            action: Goal::STAY,
        };
        (goal, self.belief(stamps, pose, mode))
    }

    fn belief(&self, stamps: StampChain, pose: Pose, mode: Mode) -> Belief {
        let mut b = Belief {
            stamps,
            step: self.stats.steps,
            x: pose.x,
            y: pose.y,
            yaw: wrap_angle(pose.yaw),
            // Its frame is the odometry's: no heading offset, and the believed position is
            // the odometry position it answers.
            odom_x: pose.x,
            odom_y: pose.y,
            ..Belief::default()
        };
        b.set_mode(mode);
        b
    }
}

/// Logs a step's decision (at info: one line per step) with the goal it sent.
pub fn log_step(r: &StepReport, goal: &Goal) {
    let c = r.counts;
    match r.decision {
        Decision::Move(mv) => tracing::info!(
            step = r.step,
            seq = goal.seq,
            waypoint = ?(goal.x, goal.y),
            target = ?mv.target,
            target_id = mv.target_id,
            path_m = mv.path_length,
            switch = ?r.switch,
            reachable = c.reachable,
            too_small = c.too_small,
            unreachable = c.unreachable,
            set_aside = c.set_aside,
            free_m2 = r.free_area,
            "frontier step"
        ),
        Decision::Wait(why) => tracing::info!(step = r.step, ?why, "frontier step: waiting"),
        Decision::Complete => tracing::info!(
            step = r.step,
            frontiers = c.total,
            too_small = c.too_small,
            unreachable = c.unreachable,
            set_aside = c.set_aside,
            free_m2 = r.free_area,
            "exploration complete: no reachable frontier of the minimum size is left"
        ),
    }
}

/// The tolerance of a waypoint `leg` metres away: the configured one, but never so wide
/// that control reports the waypoint reached where the robot stands (a waypoint close by,
/// e.g. when line of sight is short next to a wall, would be sent again and again and the
/// robot would never move).
fn leg_tolerance(configured: f64, leg: f64) -> f64 {
    configured.min(0.5 * leg).max(0.02)
}

#[cfg(test)]
mod leg_tests {
    use super::leg_tolerance;

    #[test]
    fn a_short_leg_gets_a_tolerance_that_makes_the_robot_move() {
        assert_eq!(leg_tolerance(0.3, 2.0), 0.3);
        assert!(leg_tolerance(0.3, 0.08) < 0.08);
        assert_eq!(leg_tolerance(0.3, 0.0), 0.02);
    }
}
