//! `goal` (inference -> control) and `motion_result` (control -> inference).

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// Where inference wants the robot to go next: the pose of the chosen next state.
///
/// Poses are in the **odometry frame** (the frame of [`crate::Odom`]): inference
/// converts from its believed frame, so control can drive on raw odometry.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::Goal")]
pub struct Goal {
    /// Stamps: the observation's chain, with `decision_ns` set.
    pub stamps: StampChain,
    /// Increases with every new goal; the motion result echoes it. Never 0.
    pub seq: u64,
    /// Target position, metres.
    pub x: f64,
    /// Target position, metres.
    pub y: f64,
    /// Heading of travel (the action's heading), radians; control may ignore it.
    pub yaw: f64,
    /// Standard deviation of the target position (the Gaussian tolerance), metres, `> 0`:
    /// control reports `Reached` within this distance.
    pub tolerance: f64,
    /// The state the action leads to with highest probability.
    pub target_state: u32,
    /// The action: heading index `0..n_headings`, or [`Goal::STAY`].
    pub action: u32,
}

const _: () = assert!(size_of::<Goal>() == 88);
const _: () = assert!(align_of::<Goal>() == 8);

impl Goal {
    /// `action` of a STAY decision (hold the current position).
    pub const STAY: u32 = u32::MAX;
    /// Largest heading index + 1 an action may have (`Observation::MAX_HEADINGS`).
    pub const MAX_HEADINGS: u32 = super::Observation::MAX_HEADINGS as u32;

    /// Whether the decision is STAY.
    pub fn is_stay(&self) -> bool {
        self.action == Self::STAY
    }

    /// The heading index of a move, `None` for STAY.
    pub fn heading(&self) -> Option<u32> {
        (!self.is_stay()).then_some(self.action)
    }

    /// Checks sequence number, pose, tolerance and action.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        if self.seq == 0 {
            return Err(check::out_of_range(f("Goal.seq"), 0.0, ">= 1"));
        }
        check::finite(f("Goal.x"), self.x)?;
        check::finite(f("Goal.y"), self.y)?;
        check::finite(f("Goal.yaw"), self.yaw)?;
        check::positive(f("Goal.tolerance"), self.tolerance)?;
        if !self.is_stay() && self.action >= Self::MAX_HEADINGS {
            return Err(check::out_of_range(
                f("Goal.action"),
                self.action.into(),
                "a heading index below 64, or Goal::STAY",
            ));
        }
        Ok(())
    }
}

impl Default for Goal {
    /// STAY at the origin, `seq` 0 (does not validate until `seq` is set).
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            seq: 0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            tolerance: 0.1,
            target_state: 0,
            action: Self::STAY,
        }
    }
}

code_enum! {
    /// How a motion ended.
    pub enum MotionOutcome in "MotionResult.outcome" {
        /// The robot got within the goal's tolerance.
        Reached = 1,
        /// The robot was physically stopped (obstacle, no progress before the timeout).
        Blocked = 2,
        /// The motion was cancelled or failed for a reason unrelated to the way (a new
        /// goal, a shutdown, a Nav2 error); not evidence about the edge.
        Aborted = 3,
    }
}

/// The end of the motion towards a [`Goal`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::MotionResult")]
pub struct MotionResult {
    /// Stamps: the goal's chain, with `control_ns` set when the motion ended.
    pub stamps: StampChain,
    /// The goal's `seq`.
    pub seq: u64,
    /// Pose where the robot stopped (odometry frame), metres.
    pub x: f64,
    /// Pose where the robot stopped, metres.
    pub y: f64,
    /// Heading where the robot stopped, radians.
    pub yaw: f64,
    /// Path length driven during the motion, metres, `>= 0`.
    pub distance: f64,
    /// [`MotionOutcome`] code.
    pub outcome: u32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
}

const _: () = assert!(size_of::<MotionResult>() == 88);
const _: () = assert!(align_of::<MotionResult>() == 8);

impl MotionResult {
    /// The result of the motion towards `goal`, ending at a pose; stamps the control hop
    /// at host time `now_ns`.
    pub fn for_goal(
        goal: &Goal,
        outcome: MotionOutcome,
        (x, y, yaw): (f64, f64, f64),
        distance: f64,
        now_ns: u64,
    ) -> Self {
        Self {
            stamps: goal.stamps.controlled(now_ns),
            seq: goal.seq,
            x,
            y,
            yaw,
            distance,
            outcome: outcome.code(),
            _reserved: 0,
        }
    }

    /// The outcome, if its code is known.
    pub fn outcome(&self) -> Result<MotionOutcome, MessageError> {
        MotionOutcome::try_from(self.outcome)
    }

    /// Checks sequence number, pose, distance and outcome.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        if self.seq == 0 {
            return Err(check::out_of_range(f("MotionResult.seq"), 0.0, ">= 1"));
        }
        check::finite(f("MotionResult.x"), self.x)?;
        check::finite(f("MotionResult.y"), self.y)?;
        check::finite(f("MotionResult.yaw"), self.yaw)?;
        check::non_negative(f("MotionResult.distance"), self.distance)?;
        self.outcome()?;
        Ok(())
    }
}

impl Default for MotionResult {
    /// Aborted at the origin, `seq` 0 (does not validate until `seq` is set).
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            seq: 0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            distance: 0.0,
            outcome: MotionOutcome::Aborted.code(),
            _reserved: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn goal() -> Goal {
        Goal {
            seq: 3,
            x: 2.0,
            y: 1.0,
            tolerance: 0.2,
            target_state: 5,
            action: 4,
            ..Goal::default()
        }
    }

    #[test]
    fn goal_validation() {
        let g = goal();
        g.validate().unwrap();
        assert_eq!(g.heading(), Some(4));
        let stay = Goal {
            action: Goal::STAY,
            ..g
        };
        assert!(stay.is_stay() && stay.heading().is_none());
        stay.validate().unwrap();
        let e = Goal { action: 64, ..g }.validate().unwrap_err();
        assert!(e.to_string().contains("Goal.action = 64"), "{e}");
        let e = Goal {
            tolerance: 0.0,
            ..g
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field(), FieldName::new("Goal.tolerance"));
        let e = Goal { x: f64::NAN, ..g }.validate().unwrap_err();
        assert!(e.to_string().contains("Goal.x = NaN"), "{e}");
        assert!(Goal::default().validate().is_err());
    }

    #[test]
    fn motion_result() {
        let g = goal();
        let r = MotionResult::for_goal(&g, MotionOutcome::Blocked, (1.0, 0.5, 0.1), 1.2, 7);
        r.validate().unwrap();
        assert_eq!(r.seq, 3);
        assert_eq!(r.outcome().unwrap(), MotionOutcome::Blocked);
        assert_eq!(r.stamps.control_ns, 7);
        let e = MotionResult { outcome: 0, ..r }.validate().unwrap_err();
        assert!(
            matches!(
                e,
                MessageError::UnknownCode {
                    kind: "MotionOutcome",
                    code: 0,
                    ..
                }
            ),
            "{e}"
        );
        let e = MotionResult {
            distance: -1.0,
            ..r
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field(), FieldName::new("MotionResult.distance"));
        for &o in MotionOutcome::ALL {
            assert_eq!(MotionOutcome::try_from(o.code()).unwrap(), o);
        }
    }
}
