//! Nav2 mode: the stack's [`Goal`]s → `NavigateToPose` goals, and the action's outcome →
//! [`MotionResult`].
//!
//! [`Nav2Tracker`] is the bookkeeping between the two, without the action client itself:
//! a new goal cancels the one it replaces (whose later CANCELED result is then dropped:
//! canceled by us, not evidence); SUCCEEDED becomes `Reached`, ABORTED `Blocked`, any other
//! end (canceled by someone else, unknown, or a success carrying a Nav2 error code)
//! `Aborted`; the caller logs the error code and message of a Jazzy result. A STAY goal cancels the active goal
//! and is reported `Reached` after holding still for the dwell time, as the built-in
//! controller does. The tracker sums the distance driven from odometry.

use std::collections::VecDeque;

use aifnav_messages::{FieldName, Goal, MotionOutcome, MotionResult, Odom};
use serde::{Deserialize, Serialize};

use super::reject::Rejection;
use crate::ros::NavigateToPoseResult;
use crate::ros::msg::action_msgs::GoalStatus;
use crate::ros::msg::builtin_interfaces::Time;
use crate::ros::msg::geometry_msgs::{Point, Pose, PoseStamped, Quaternion};
use crate::ros::msg::nav2_msgs::NavigateToPoseGoal;
use crate::ros::msg::std_msgs::Header;

/// How goals go to Nav2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Nav2Config {
    /// Frame of the goal poses (the stack's goals are in the odometry frame).
    pub frame_id: String,
    /// Behaviour tree for Nav2 (empty: Nav2's default).
    pub behavior_tree: String,
    /// How long a STAY goal holds before it is reported reached, seconds.
    pub stay_dwell_s: f64,
    /// A goal Nav2 has not ended after this long is canceled and reported aborted
    /// (`control.motion_timeout_s`: Nav2 gone, or stuck without giving up), seconds.
    pub motion_timeout_s: f64,
}

impl Default for Nav2Config {
    fn default() -> Self {
        Self {
            frame_id: "odom".into(),
            behavior_tree: String::new(),
            stay_dwell_s: 0.5,
            motion_timeout_s: 60.0,
        }
    }
}

/// The `NavigateToPose` goal for a (non-STAY) stack goal: its position, and its heading
/// as a unit quaternion about +z. Stamped `now_ns`.
pub fn navigate_goal(
    goal: &Goal,
    cfg: &Nav2Config,
    now_ns: u64,
) -> Result<NavigateToPoseGoal, Rejection> {
    goal.validate()?;
    if goal.is_stay() {
        return Err(Rejection::OutOfRange {
            field: FieldName::new("Goal.action"),
            value: goal.action.into(),
            expected: "a move (a STAY goal is not sent to Nav2)",
        });
    }
    Ok(NavigateToPoseGoal {
        pose: PoseStamped {
            header: Header {
                stamp: Time::from_nanos(now_ns),
                frame_id: cfg.frame_id.clone(),
            },
            pose: Pose {
                position: Point {
                    x: goal.x,
                    y: goal.y,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(goal.yaw),
            },
        },
        behavior_tree: cfg.behavior_tree.clone(),
    })
}

/// What the process must do with the action client.
#[derive(Debug, Clone, PartialEq)]
pub enum Nav2Command {
    /// Cancel the goal sent for stack goal `seq`.
    Cancel {
        /// The stack goal's `seq`.
        seq: u64,
    },
    /// Send this goal (after the action server is available).
    Send {
        /// The stack goal's `seq`.
        seq: u64,
        /// The goal.
        goal: NavigateToPoseGoal,
    },
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Navigating,
    Staying { since_ns: u64 },
}

#[derive(Debug, Clone, PartialEq)]
struct Active {
    goal: Goal,
    phase: Phase,
    distance: f64,
    started_ns: u64,
}

/// Follows the goals sent to Nav2 and turns their ends into motion results.
#[derive(Debug, Clone, PartialEq)]
pub struct Nav2Tracker {
    cfg: Nav2Config,
    active: Option<Active>,
    /// Recent goals we canceled (their CANCELED results are ours, not evidence).
    canceled: VecDeque<u64>,
    pose: Option<(f64, f64, f64)>,
}

const CANCELED_MEMORY: usize = 32;

impl Nav2Tracker {
    /// A tracker with no goal.
    pub fn new(cfg: Nav2Config) -> Self {
        Self {
            cfg,
            active: None,
            canceled: VecDeque::new(),
            pose: None,
        }
    }

    /// The `seq` of the goal being pursued.
    pub fn active_seq(&self) -> Option<u64> {
        self.active.as_ref().map(|a| a.goal.seq)
    }

    /// A new stack goal: cancels the active one if it differs, then sends the new one (a
    /// STAY starts the dwell). The same `seq` again changes nothing.
    pub fn on_goal(&mut self, goal: &Goal, now_ns: u64) -> Result<Vec<Nav2Command>, Rejection> {
        goal.validate()?;
        if self.active_seq() == Some(goal.seq) {
            return Ok(Vec::new());
        }
        let mut commands = Vec::with_capacity(2);
        if let Some(old) = self.active.take()
            && old.phase == Phase::Navigating
        {
            self.remember_canceled(old.goal.seq);
            commands.push(Nav2Command::Cancel { seq: old.goal.seq });
        }
        let phase = if goal.is_stay() {
            Phase::Staying { since_ns: now_ns }
        } else {
            commands.push(Nav2Command::Send {
                seq: goal.seq,
                goal: navigate_goal(goal, &self.cfg, now_ns)?,
            });
            Phase::Navigating
        };
        self.active = Some(Active {
            goal: *goal,
            phase,
            distance: 0.0,
            started_ns: now_ns,
        });
        Ok(commands)
    }

    /// Odometry: the pose a result reports, and the distance driven.
    pub fn on_odom(&mut self, odom: &Odom) {
        let now = (odom.x, odom.y, odom.yaw);
        if let (Some((x, y, _)), Some(a)) = (self.pose, self.active.as_mut()) {
            let d = (now.0 - x).hypot(now.1 - y);
            if d.is_finite() {
                a.distance += d;
            }
        }
        self.pose = Some(now);
    }

    /// The action ended for stack goal `seq` with `status` (an `action_msgs/GoalStatus`
    /// code) and `result`: the motion result to publish, or `None` for a goal we canceled
    /// or do not know.
    pub fn on_result(
        &mut self,
        seq: u64,
        status: i8,
        result: &NavigateToPoseResult,
        now_ns: u64,
    ) -> Option<MotionResult> {
        if let Some(i) = self.canceled.iter().position(|&s| s == seq) {
            self.canceled.remove(i);
            return None;
        }
        if self.active_seq() != Some(seq) {
            return None;
        }
        let outcome = match status {
            // A success that carries a Nav2 error code (Jazzy) contradicts itself: not
            // evidence either way.
            GoalStatus::STATUS_SUCCEEDED if result.error().is_some() => MotionOutcome::Aborted,
            GoalStatus::STATUS_SUCCEEDED => MotionOutcome::Reached,
            GoalStatus::STATUS_ABORTED => MotionOutcome::Blocked,
            _ => MotionOutcome::Aborted,
        };
        self.finish(outcome, now_ns)
    }

    /// Nav2 refused the goal sent for `seq`: the motion is `Aborted`.
    pub fn on_rejected(&mut self, seq: u64, now_ns: u64) -> Option<MotionResult> {
        if self.active_seq() != Some(seq) {
            return None;
        }
        self.finish(MotionOutcome::Aborted, now_ns)
    }

    /// The gateway stops: the active goal (if any) is `Aborted`, and a goal Nav2 still
    /// pursues is to be canceled.
    pub fn abort(&mut self, now_ns: u64) -> (Vec<Nav2Command>, Option<MotionResult>) {
        let mut commands = Vec::new();
        if let Some(a) = &self.active
            && a.phase == Phase::Navigating
        {
            let seq = a.goal.seq;
            self.remember_canceled(seq);
            commands.push(Nav2Command::Cancel { seq });
        }
        (commands, self.finish(MotionOutcome::Aborted, now_ns))
    }

    /// Time passes: a goal Nav2 has pursued for longer than the motion timeout is to be
    /// canceled and is `Aborted`.
    pub fn timed_out(&mut self, now_ns: u64) -> Option<(Nav2Command, MotionResult)> {
        let a = self.active.as_ref()?;
        let pursued = now_ns.saturating_sub(a.started_ns) as f64 * 1e-9;
        if a.phase != Phase::Navigating || pursued < self.cfg.motion_timeout_s {
            return None;
        }
        let seq = a.goal.seq;
        self.remember_canceled(seq);
        let r = self.finish(MotionOutcome::Aborted, now_ns)?;
        Some((Nav2Command::Cancel { seq }, r))
    }

    /// Time passes: a STAY that has held for the dwell time is `Reached`.
    pub fn poll(&mut self, now_ns: u64) -> Option<MotionResult> {
        let a = self.active.as_ref()?;
        let Phase::Staying { since_ns } = a.phase else {
            return None;
        };
        let held = now_ns.saturating_sub(since_ns) as f64 * 1e-9;
        (held >= self.cfg.stay_dwell_s).then(|| self.finish(MotionOutcome::Reached, now_ns))?
    }

    fn finish(&mut self, outcome: MotionOutcome, now_ns: u64) -> Option<MotionResult> {
        let a = self.active.take()?;
        let (x, y, yaw) = self.pose.unwrap_or((a.goal.x, a.goal.y, a.goal.yaw));
        let mut stamps = a.goal.stamps;
        stamps.control_ns = now_ns;
        Some(MotionResult {
            stamps,
            seq: a.goal.seq,
            x,
            y,
            yaw,
            distance: a.distance,
            outcome: outcome.code(),
            _reserved: 0,
        })
    }

    fn remember_canceled(&mut self, seq: u64) {
        if self.canceled.len() == CANCELED_MEMORY {
            self.canceled.pop_front();
        }
        self.canceled.push_back(seq);
    }
}

#[cfg(test)]
mod tests {
    use aifnav_messages::StampChain;

    use super::*;
    use crate::ros::{humble, jazzy};

    fn goal(seq: u64, yaw: f64) -> Goal {
        Goal {
            seq,
            x: 1.0,
            y: 2.0,
            yaw,
            tolerance: 0.2,
            action: 3,
            ..Goal::default()
        }
    }

    fn jazzy_ok() -> NavigateToPoseResult {
        NavigateToPoseResult::Jazzy(jazzy::NavigateToPoseResult::default())
    }

    #[test]
    fn goal_has_a_unit_quaternion_for_its_heading() {
        for yaw in [0.0, 1.0, -2.5, 3.1, 7.0] {
            let g = navigate_goal(&goal(1, yaw), &Nav2Config::default(), 2_500_000_000).unwrap();
            let q = g.pose.pose.orientation;
            assert!((q.norm_squared() - 1.0).abs() < 1e-12);
            let back = q.yaw();
            assert!(
                aifnav_messages::wrap_angle(back - yaw).abs() < 1e-9,
                "{yaw} {back}"
            );
            assert_eq!(g.pose.header.frame_id, "odom");
            assert_eq!(
                g.pose.header.stamp,
                Time {
                    sec: 2,
                    nanosec: 500_000_000
                }
            );
            assert_eq!((g.pose.pose.position.x, g.pose.pose.position.y), (1.0, 2.0));
        }
        let e = navigate_goal(&goal(0, 0.0), &Nav2Config::default(), 1).unwrap_err();
        assert!(e.to_string().contains("Goal.seq"), "{e}");
        let stay = Goal {
            action: Goal::STAY,
            ..goal(1, 0.0)
        };
        assert!(navigate_goal(&stay, &Nav2Config::default(), 1).is_err());
    }

    #[test]
    fn outcomes() {
        let mut t = Nav2Tracker::new(Nav2Config::default());
        let g = Goal {
            stamps: StampChain {
                decision_ns: 10,
                ..StampChain::default()
            },
            ..goal(1, 0.0)
        };
        let cmds = t.on_goal(&g, 100).unwrap();
        assert!(matches!(
            cmds.as_slice(),
            [Nav2Command::Send { seq: 1, .. }]
        ));
        assert!(t.on_goal(&g, 101).unwrap().is_empty());
        t.on_odom(&Odom::new(StampChain::default(), 0.0, 0.0, 0.0, 0.0, 0.0));
        t.on_odom(&Odom::new(StampChain::default(), 3.0, 4.0, 0.5, 0.0, 0.0));
        let r = t
            .on_result(1, GoalStatus::STATUS_SUCCEEDED, &jazzy_ok(), 200)
            .unwrap();
        r.validate().unwrap();
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Reached);
        assert_eq!((r.x, r.y, r.yaw, r.distance), (3.0, 4.0, 0.5, 5.0));
        assert_eq!((r.stamps.decision_ns, r.stamps.control_ns), (10, 200));
        assert_eq!(t.active_seq(), None);

        t.on_goal(&goal(2, 0.0), 300).unwrap();
        let humble_result = NavigateToPoseResult::Humble(humble::NavigateToPoseResult::default());
        let r = t
            .on_result(2, GoalStatus::STATUS_ABORTED, &humble_result, 400)
            .unwrap();
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Blocked);

        t.on_goal(&goal(3, 0.0), 500).unwrap();
        let r = t
            .on_result(3, GoalStatus::STATUS_CANCELED, &jazzy_ok(), 600)
            .unwrap();
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Aborted);

        t.on_goal(&goal(5, 0.0), 650).unwrap();
        let contradictory = NavigateToPoseResult::Jazzy(jazzy::NavigateToPoseResult {
            error_code: 102,
            error_msg: "no path".into(),
        });
        let r = t
            .on_result(5, GoalStatus::STATUS_SUCCEEDED, &contradictory, 660)
            .unwrap();
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Aborted);
        t.on_goal(&goal(6, 0.0), 670).unwrap();
        let r = t
            .on_result(6, GoalStatus::STATUS_ABORTED, &contradictory, 680)
            .unwrap();
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Blocked);

        t.on_goal(&goal(4, 0.0), 700).unwrap();
        assert_eq!(
            t.on_rejected(4, 800).unwrap().outcome().unwrap(),
            MotionOutcome::Aborted
        );
        assert_eq!(
            t.on_result(99, GoalStatus::STATUS_SUCCEEDED, &jazzy_ok(), 900),
            None
        );
    }

    #[test]
    fn replaced_goals_are_canceled_and_their_results_dropped() {
        let mut t = Nav2Tracker::new(Nav2Config::default());
        t.on_goal(&goal(1, 0.0), 0).unwrap();
        let cmds = t.on_goal(&goal(2, 1.0), 10).unwrap();
        assert_eq!(cmds[0], Nav2Command::Cancel { seq: 1 });
        assert!(matches!(cmds[1], Nav2Command::Send { seq: 2, .. }));
        assert_eq!(
            t.on_result(1, GoalStatus::STATUS_CANCELED, &jazzy_ok(), 20),
            None
        );
        // The new goal is still followed.
        let r = t
            .on_result(2, GoalStatus::STATUS_SUCCEEDED, &jazzy_ok(), 30)
            .unwrap();
        assert_eq!(r.seq, 2);
    }

    #[test]
    fn a_goal_nav2_does_not_end_in_time_is_canceled_and_aborted() {
        let mut t = Nav2Tracker::new(Nav2Config {
            motion_timeout_s: 2.0,
            ..Nav2Config::default()
        });
        t.on_goal(&goal(3, 0.0), 1_000_000_000).unwrap();
        assert_eq!(t.timed_out(2_900_000_000), None);
        let (cmd, r) = t.timed_out(3_000_000_000).unwrap();
        assert_eq!(cmd, Nav2Command::Cancel { seq: 3 });
        assert_eq!((r.seq, r.outcome().unwrap()), (3, MotionOutcome::Aborted));
        assert_eq!(t.timed_out(9_000_000_000), None);
        assert_eq!(
            t.on_result(3, GoalStatus::STATUS_CANCELED, &jazzy_ok(), 9),
            None
        );
        // A STAY is not timed out (it ends by its dwell).
        let stay = Goal {
            action: Goal::STAY,
            ..goal(4, 0.0)
        };
        t.on_goal(&stay, 0).unwrap();
        assert_eq!(t.timed_out(10_000_000_000), None);
    }

    #[test]
    fn abort_cancels_what_nav2_pursues() {
        let mut t = Nav2Tracker::new(Nav2Config::default());
        assert_eq!(t.abort(0), (Vec::new(), None));
        t.on_goal(&goal(7, 0.0), 0).unwrap();
        let (cmds, r) = t.abort(10);
        assert_eq!(cmds, vec![Nav2Command::Cancel { seq: 7 }]);
        let r = r.unwrap();
        assert_eq!((r.seq, r.outcome().unwrap()), (7, MotionOutcome::Aborted));
        // Its CANCELED result is ours.
        assert_eq!(
            t.on_result(7, GoalStatus::STATUS_CANCELED, &jazzy_ok(), 20),
            None
        );
    }

    #[test]
    fn stay_cancels_and_is_reached_after_the_dwell() {
        let mut t = Nav2Tracker::new(Nav2Config::default());
        t.on_goal(&goal(1, 0.0), 0).unwrap();
        let stay = Goal {
            action: Goal::STAY,
            ..goal(2, 0.0)
        };
        assert_eq!(
            t.on_goal(&stay, 1_000).unwrap(),
            vec![Nav2Command::Cancel { seq: 1 }]
        );
        assert_eq!(t.poll(400_000_000), None);
        let r = t.poll(600_000_000).unwrap();
        assert_eq!((r.seq, r.outcome().unwrap()), (2, MotionOutcome::Reached));
        assert_eq!(t.poll(700_000_000), None);
        // A STAY replaced by a move sends no cancel.
        t.on_goal(&Goal { seq: 3, ..stay }, 0).unwrap();
        let cmds = t.on_goal(&goal(4, 0.0), 1).unwrap();
        assert!(matches!(
            cmds.as_slice(),
            [Nav2Command::Send { seq: 4, .. }]
        ));
    }
}
