//! The control **adapter** around the planner: message validation, the goal sequence and
//! the lock-step protocol.
//!
//! [`ControlCore`] is the state machine (no IPC, the clock injected: messages and `now_ns`
//! in, [`Output`]s out), so tests can drive it directly; [`crate::process::ControlNode`]
//! owns the iceoryx2 ports and routes messages through it, blocking in a WaitSet on scan
//! and goal wake-ups.
//!
//! # Protocol (see `aifnav_transport`, "The step protocol")
//!
//! - Every scan is answered with exactly one [`CmdVel`] carrying that scan's stamps (with
//!   the control hop stamped), computed from the latest odometry.
//! - **Lock-step** ([`Mode::LockStep`]): while there is no goal to drive (at start, or
//!   after a motion result) the answer is *held* until a goal with a new sequence number
//!   arrives; then the held scans are answered in order, with the new goal.
//! - **Real time** ([`Mode::RealTime`]): every scan is answered at once, zero velocity when
//!   idle.
//! - On reached / blocked / aborted: one [`MotionResult`] per goal seq (published before
//!   the stop command that answers the same scan). A goal replaced by a newer one is
//!   dropped without a result (the newer decision supersedes it); the active goal at
//!   shutdown is reported `Aborted`.
//! - A goal is driven only if its seq is greater than every seq seen so far, on `goal` and
//!   on `motion_result` (which this node also subscribes to): after a restart, a goal that
//!   already has a result is not driven again.
//! - Invalid goals, scans, odometry and motion results are rejected (logged, counted). A
//!   rejected scan is still answered (the simulator waits for it) but the planner sees it
//!   as no scan: the robot stops, and the motion ends blocked if that persists. Without
//!   odometry for [`MAX_ODOM_AGE_SCANS`] scans the planner gets a non-finite pose and
//!   aborts the motion.

use std::collections::VecDeque;

use aifnav_config::RobotProfile;
use aifnav_messages::{CmdVel, Goal, MotionOutcome, MotionResult, Odom, Scan, StampChain};

use crate::core::planner::{LocalPlanner, Pose};

/// Scans answered from the same odometry before the pose counts as lost.
pub const MAX_ODOM_AGE_SCANS: u32 = 10;
/// Held (unanswered) scans kept in lock-step; beyond that the oldest is answered with a
/// stop so every scan still gets exactly one answer.
pub const MAX_HELD_SCANS: usize = 16;

/// How control answers scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Lock-step simulated time: hold the answer while there is no goal.
    #[default]
    LockStep,
    /// Real time: answer at once, zero velocity when idle.
    RealTime,
}

/// Something to publish, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    Cmd(CmdVel),
    Result(MotionResult),
}

/// Counters of the node.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    pub scans: u64,
    pub commands: u64,
    pub goals_accepted: u64,
    /// Goals whose seq was not new (duplicates, already reported).
    pub goals_stale: u64,
    pub results: u64,
    pub rejected_goals: u64,
    pub rejected_scans: u64,
    pub rejected_odom: u64,
    pub rejected_results: u64,
    /// Failed sends or receives.
    pub ipc_errors: u64,
}

/// The control state machine: the planner, the goal sequence and the held scans.
pub struct ControlCore {
    planner: LocalPlanner,
    mode: Mode,
    max_linear: f64,
    max_angular: f64,
    /// Highest goal seq seen on `goal` (accepted) or on `motion_result`.
    last_seq: u64,
    /// Highest seq with a motion result.
    reported_seq: u64,
    odom: Option<Odom>,
    scans_since_odom: u32,
    /// Held scans and whether each passed validation.
    held: VecDeque<(Scan, bool)>,
    /// What the planner sees instead of a rejected scan.
    no_scan: Box<Scan>,
    pub(crate) stats: NodeStats,
}

fn log_every(n: u64) -> bool {
    n <= 3 || n.is_power_of_two() || n.is_multiple_of(1000)
}

impl ControlCore {
    pub fn new(profile: &RobotProfile, mode: Mode) -> Self {
        Self {
            planner: LocalPlanner::new(&profile.control, &profile.base, &profile.lidar),
            mode,
            max_linear: profile.base.max_linear,
            max_angular: profile.base.max_angular,
            last_seq: 0,
            reported_seq: 0,
            odom: None,
            scans_since_odom: 0,
            held: VecDeque::new(),
            no_scan: Box::default(),
            stats: NodeStats::default(),
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }
    pub fn stats(&self) -> NodeStats {
        self.stats
    }
    pub fn planner(&self) -> &LocalPlanner {
        &self.planner
    }
    /// The goal being driven to.
    pub fn goal(&self) -> Option<&Goal> {
        self.planner.goal()
    }
    /// Scans whose answer is held (lock-step, no goal).
    pub fn held(&self) -> usize {
        self.held.len()
    }
    /// Highest seq that has a motion result.
    pub fn reported_seq(&self) -> u64 {
        self.reported_seq
    }

    /// A motion result seen on the bus (history after a restart, another controller, or
    /// our own): goals up to its seq are never driven (again).
    pub fn on_motion_result(&mut self, r: &MotionResult) {
        if let Err(e) = r.validate() {
            self.stats.rejected_results += 1;
            if log_every(self.stats.rejected_results) {
                tracing::warn!(
                    count = self.stats.rejected_results,
                    "rejected motion result: {e}"
                );
            }
            return;
        }
        self.reported_seq = self.reported_seq.max(r.seq);
        self.last_seq = self.last_seq.max(r.seq);
        if self.planner.goal().is_some_and(|g| g.seq <= r.seq) {
            let g = self.planner.cancel();
            tracing::info!(seq = r.seq, goal = ?g.map(|g| g.seq), "goal already has a motion result: dropped");
        }
    }

    pub fn on_odom(&mut self, o: &Odom) {
        if let Err(e) = o.validate() {
            self.stats.rejected_odom += 1;
            if log_every(self.stats.rejected_odom) {
                tracing::warn!(count = self.stats.rejected_odom, "rejected odometry: {e}");
            }
            return;
        }
        self.odom = Some(*o);
        self.scans_since_odom = 0;
    }

    /// A goal: driven if valid and new (seq greater than any seen); a goal it replaces is
    /// dropped without a result. In lock-step the held scans are then answered.
    pub fn on_goal(&mut self, g: &Goal, out: &mut Vec<Output>, now_ns: u64) {
        if let Err(e) = g.validate() {
            self.stats.rejected_goals += 1;
            tracing::warn!(count = self.stats.rejected_goals, "rejected goal: {e}");
            return;
        }
        if g.seq <= self.last_seq {
            self.stats.goals_stale += 1;
            tracing::debug!(
                seq = g.seq,
                last = self.last_seq,
                "goal is not new: ignored"
            );
            return;
        }
        if let Some(old) = self.planner.goal().copied() {
            // Replaced by a newer decision: the decider has already moved on, so no
            // result is reported (a result triggers the next capture and step; reporting
            // a superseded goal would keep a second step in flight for ever).
            self.planner.cancel();
            self.reported_seq = self.reported_seq.max(old.seq);
            tracing::info!(seq = old.seq, by = g.seq, "goal replaced by a newer one");
        }
        if let Err(e) = self.planner.set_goal(*g) {
            // Validated above; kept for completeness.
            self.stats.rejected_goals += 1;
            tracing::warn!("rejected goal: {e}");
            return;
        }
        self.last_seq = g.seq;
        self.stats.goals_accepted += 1;
        tracing::info!(
            seq = g.seq,
            x = g.x,
            y = g.y,
            tolerance = g.tolerance,
            stay = g.is_stay(),
            "new goal"
        );
        while self.planner.goal().is_some() {
            let Some((scan, valid)) = self.held.pop_front() else {
                break;
            };
            self.answer(&scan, valid, out, now_ns);
        }
    }

    /// A scan: validated (a rejected one is counted and still answered), then answered
    /// now, or held (lock-step without a goal).
    pub fn on_scan(&mut self, scan: &Scan, out: &mut Vec<Output>, now_ns: u64) {
        self.stats.scans += 1;
        self.scans_since_odom = self.scans_since_odom.saturating_add(1);
        let valid = match scan.validate() {
            Ok(()) => true,
            Err(e) => {
                self.stats.rejected_scans += 1;
                if log_every(self.stats.rejected_scans) {
                    tracing::warn!(count = self.stats.rejected_scans, "rejected scan: {e}");
                }
                false
            }
        };
        if self.mode == Mode::LockStep && self.planner.goal().is_none() {
            self.held.push_back((*scan, valid));
            while self.held.len() > MAX_HELD_SCANS {
                if let Some((old, _)) = self.held.pop_front() {
                    self.stop(&old, out, now_ns);
                }
            }
            return;
        }
        self.answer(scan, valid, out, now_ns);
    }

    /// Drops the active goal without a motion result (its requester canceled it, e.g. a
    /// `navigate_to_pose` cancel); the next scan is answered with a stop. Returns the goal.
    pub fn cancel(&mut self) -> Option<Goal> {
        let g = self.planner.cancel()?;
        self.reported_seq = self.reported_seq.max(g.seq);
        tracing::info!(seq = g.seq, "goal canceled");
        Some(g)
    }

    /// Ends the run: the active goal is reported aborted; in real time a last stop.
    pub fn shutdown(&mut self, out: &mut Vec<Output>, now_ns: u64) {
        if let Some(g) = self.planner.goal().copied() {
            let pose = self.pose_for_report();
            let distance = self.planner.distance_driven();
            self.planner.cancel();
            self.report(&g, MotionOutcome::Aborted, pose, distance, out, now_ns);
        }
        if self.mode == Mode::RealTime {
            out.push(Output::Cmd(CmdVel::stop(
                StampChain::default().controlled(now_ns),
            )));
            self.stats.commands += 1;
        }
    }

    fn answer(&mut self, scan: &Scan, valid: bool, out: &mut Vec<Output>, now_ns: u64) {
        let Some(goal) = self.planner.goal().copied() else {
            self.stop(scan, out, now_ns);
            return;
        };
        let pose: Pose = match self.odom {
            Some(o) if self.scans_since_odom <= MAX_ODOM_AGE_SCANS => (o.x, o.y, o.yaw),
            _ if self.scans_since_odom <= MAX_ODOM_AGE_SCANS => {
                // No odometry yet: wait (stopped) for a few scans.
                self.stop(scan, out, now_ns);
                return;
            }
            _ => (f64::NAN, f64::NAN, f64::NAN),
        };
        let t = scan.stamps.sensor_ns as f64 * 1e-9;
        let o = if valid {
            self.planner.update(pose, scan, t)
        } else {
            self.planner.update(pose, &self.no_scan, t)
        };
        if let Some(outcome) = o.status.outcome() {
            self.report(&goal, outcome, o.pose, o.distance, out, now_ns);
            tracing::info!(seq = goal.seq, status = ?o.status, x = o.pose.0, y = o.pose.1, distance = o.distance, "motion ended");
        }
        let cmd = CmdVel::new(scan.stamps.controlled(now_ns), o.cmd.0, o.cmd.1)
            .clamped(self.max_linear, self.max_angular);
        out.push(Output::Cmd(cmd));
        self.stats.commands += 1;
    }

    fn stop(&mut self, scan: &Scan, out: &mut Vec<Output>, now_ns: u64) {
        out.push(Output::Cmd(CmdVel::stop(scan.stamps.controlled(now_ns))));
        self.stats.commands += 1;
    }

    fn pose_for_report(&self) -> Pose {
        self.planner
            .last_pose()
            .or(self.odom.map(|o| (o.x, o.y, o.yaw)))
            .unwrap_or((0.0, 0.0, 0.0))
    }

    fn report(
        &mut self,
        goal: &Goal,
        outcome: MotionOutcome,
        pose: Pose,
        distance: f64,
        out: &mut Vec<Output>,
        now_ns: u64,
    ) {
        if goal.seq <= self.reported_seq {
            return;
        }
        let r = MotionResult::for_goal(goal, outcome, pose, distance.max(0.0), now_ns);
        self.reported_seq = goal.seq;
        self.last_seq = self.last_seq.max(goal.seq);
        out.push(Output::Result(r));
        self.stats.results += 1;
    }
}
