//! The goal service (any client -> inference): a [`GoalRequest`] sets or clears the
//! agent's goal, a [`GoalReply`] says whether inference took it.
//!
//! Unlike the topics, this is an iceoryx2 request-response service
//! ([`crate::ServiceNames::goal_service`]): the CLI (`aifnav goal`) and the ROS 2 gateway
//! (`/aifnav/goal_pose`) are its clients, inference its server. Whether the goal was
//! then *reached* is reported by the [`crate::Belief`] flag `FLAG_GOAL_REACHED`.

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};

code_enum! {
    /// What a goal request asks for.
    pub enum GoalCommand in "GoalRequest.command" {
        /// Go to `(x, y)`, reached within `radius` (the agent's frame: the odometry frame
        /// corrected onto its map, the frame of [`crate::Belief`]'s pose).
        Pose = 1,
        /// Go where the view `observation` (a perception view id) is seen.
        View = 2,
        /// Drop the goal and go back to exploring.
        Clear = 3,
        /// Go to `(x, y)` of the odometry frame (the robot's odometry as its driver or the
        /// simulator reports it), reached within `radius`. Inference carries it into the
        /// agent's frame with its latest step: from the odometry position of that step to
        /// the believed position, turned by the agent's heading offset (before its first
        /// step the two frames are one). The odometry drifts from the agent's map, so a
        /// goal known on the robot's own odometry (or on a fixed map, through the
        /// odometry's origin) is sent this way, not as a [`GoalCommand::Pose`].
        OdometryPose = 4,
    }
}

/// A request to the goal service.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::GoalRequest")]
pub struct GoalRequest {
    /// Target position, metres (with [`GoalCommand::Pose`]).
    pub x: f64,
    /// Target position, metres.
    pub y: f64,
    /// Distance from the target within which the goal counts as reached, metres, `> 0`
    /// (with [`GoalCommand::Pose`]).
    pub radius: f64,
    /// [`GoalCommand`] code.
    pub command: u32,
    /// The preferred view id (with [`GoalCommand::View`]).
    pub observation: u32,
}

const _: () = assert!(size_of::<GoalRequest>() == 32);
const _: () = assert!(align_of::<GoalRequest>() == 8);

impl GoalRequest {
    /// Largest accepted radius, metres: a goal wider than a campus is no goal.
    pub const MAX_RADIUS: f64 = 1_000.0;
    /// Largest accepted coordinate, metres.
    pub const MAX_COORDINATE: f64 = 1.0e6;

    /// Go to `(x, y)`, reached within `radius`.
    pub fn pose(x: f64, y: f64, radius: f64) -> Self {
        Self {
            x,
            y,
            radius,
            command: GoalCommand::Pose.code(),
            observation: 0,
        }
    }

    /// Go to `(x, y)` of the odometry frame, reached within `radius`
    /// ([`GoalCommand::OdometryPose`]).
    pub fn odometry_pose(x: f64, y: f64, radius: f64) -> Self {
        Self {
            command: GoalCommand::OdometryPose.code(),
            ..Self::pose(x, y, radius)
        }
    }

    /// Go where view `observation` is seen.
    pub fn view(observation: u32) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            radius: 0.0,
            command: GoalCommand::View.code(),
            observation,
        }
    }

    /// Drop the goal.
    pub fn clear() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            radius: 0.0,
            command: GoalCommand::Clear.code(),
            observation: 0,
        }
    }

    /// The command, if its code is known.
    pub fn command(&self) -> Result<GoalCommand, MessageError> {
        GoalCommand::try_from(self.command)
    }

    /// Checks the command and, for a pose, the position and radius.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        if matches!(
            self.command()?,
            GoalCommand::Pose | GoalCommand::OdometryPose
        ) {
            for (name, v) in [("GoalRequest.x", self.x), ("GoalRequest.y", self.y)] {
                check::finite(f(name), v)?;
                if v.abs() > Self::MAX_COORDINATE {
                    return Err(check::out_of_range(f(name), v, "within ±1e6 m"));
                }
            }
            check::positive(f("GoalRequest.radius"), self.radius)?;
            if self.radius > Self::MAX_RADIUS {
                return Err(check::out_of_range(
                    f("GoalRequest.radius"),
                    self.radius,
                    "at most 1000 m",
                ));
            }
        }
        Ok(())
    }
}

code_enum! {
    /// Whether inference took a goal request.
    pub enum GoalStatus in "GoalReply.status" {
        /// The goal is set (or cleared): the agent pursues it from its next step.
        Accepted = 1,
        /// The request was refused; `reason` says why. The previous goal stands.
        Rejected = 2,
    }
}

impl Default for GoalRequest {
    /// [`GoalRequest::clear`].
    fn default() -> Self {
        Self::clear()
    }
}

/// Inference's answer to a [`GoalRequest`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::GoalReply")]
pub struct GoalReply {
    /// The agent's step counter when it took the request.
    pub step: u64,
    /// [`GoalStatus`] code.
    pub status: u32,
    /// Valid bytes of `reason` (UTF-8), `0..=REASON_CAPACITY`.
    pub reason_len: u32,
    /// Why a request was rejected (empty when accepted).
    pub reason: [u8; GoalReply::REASON_CAPACITY],
}

const _: () = assert!(size_of::<GoalReply>() == 16 + GoalReply::REASON_CAPACITY);
const _: () = assert!(align_of::<GoalReply>() == 8);

impl GoalReply {
    /// Capacity of `reason`, bytes.
    pub const REASON_CAPACITY: usize = 240;

    /// The request was taken at `step`.
    pub fn accepted(step: u64) -> Self {
        Self {
            step,
            status: GoalStatus::Accepted.code(),
            reason_len: 0,
            reason: [0; Self::REASON_CAPACITY],
        }
    }

    /// The request was refused at `step` because of `reason` (cut at a character
    /// boundary to fit [`Self::REASON_CAPACITY`]).
    pub fn rejected(step: u64, reason: &str) -> Self {
        let mut end = reason.len().min(Self::REASON_CAPACITY);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; Self::REASON_CAPACITY];
        bytes[..end].copy_from_slice(&reason.as_bytes()[..end]);
        Self {
            step,
            status: GoalStatus::Rejected.code(),
            reason_len: end as u32,
            reason: bytes,
        }
    }

    /// The status, if its code is known.
    pub fn status(&self) -> Result<GoalStatus, MessageError> {
        GoalStatus::try_from(self.status)
    }

    /// The reason, or `""` if it is not valid UTF-8 or overruns the buffer.
    pub fn reason(&self) -> &str {
        self.reason
            .get(..self.reason_len as usize)
            .and_then(|b| std::str::from_utf8(b).ok())
            .unwrap_or("")
    }

    /// Checks the status, the reason's length and its encoding.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.status()?;
        if self.reason_len as usize > Self::REASON_CAPACITY {
            return Err(MessageError::OverCapacity {
                field: FieldName::new("GoalReply.reason_len"),
                value: self.reason_len as usize,
                capacity: Self::REASON_CAPACITY,
            });
        }
        if std::str::from_utf8(&self.reason[..self.reason_len as usize]).is_err() {
            return Err(MessageError::Inconsistent {
                field: FieldName::new("GoalReply.reason"),
                value: f64::from(self.reason_len),
                reason: "the reason is not valid UTF-8".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_requests_are_validated_by_field() {
        assert!(GoalRequest::pose(1.0, -2.0, 0.5).validate().is_ok());
        assert!(GoalRequest::clear().validate().is_ok());
        assert!(GoalRequest::view(7).validate().is_ok());
        let field = |r: GoalRequest| match r.validate() {
            Err(MessageError::NotFinite { field, .. } | MessageError::OutOfRange { field, .. }) => {
                field.path
            }
            other => panic!("expected a field error, got {other:?}"),
        };
        assert_eq!(
            field(GoalRequest::pose(f64::NAN, 0.0, 1.0)),
            "GoalRequest.x"
        );
        assert_eq!(
            field(GoalRequest::pose(0.0, f64::INFINITY, 1.0)),
            "GoalRequest.y"
        );
        assert_eq!(field(GoalRequest::pose(2e6, 0.0, 1.0)), "GoalRequest.x");
        assert_eq!(
            field(GoalRequest::pose(0.0, 0.0, 0.0)),
            "GoalRequest.radius"
        );
        assert_eq!(
            field(GoalRequest::pose(0.0, 0.0, -1.0)),
            "GoalRequest.radius"
        );
        assert_eq!(
            field(GoalRequest::pose(0.0, 0.0, 5e3)),
            "GoalRequest.radius"
        );
        // An odometry-frame pose is checked the same way.
        let odom = GoalRequest::odometry_pose(1.0, -2.0, 0.5);
        assert_eq!(odom.command().unwrap(), GoalCommand::OdometryPose);
        assert_eq!((odom.x, odom.y, odom.radius), (1.0, -2.0, 0.5));
        assert!(odom.validate().is_ok());
        assert_eq!(
            field(GoalRequest::odometry_pose(0.0, f64::NAN, 1.0)),
            "GoalRequest.y"
        );
        assert_eq!(
            field(GoalRequest::odometry_pose(0.0, 0.0, 0.0)),
            "GoalRequest.radius"
        );
        let mut unknown = GoalRequest::clear();
        unknown.command = 9;
        assert!(matches!(
            unknown.validate(),
            Err(MessageError::UnknownCode { code: 9, .. })
        ));
    }

    #[test]
    fn replies_carry_a_reason_cut_at_a_character_boundary() {
        let ok = GoalReply::accepted(12);
        assert_eq!(ok.status().unwrap(), GoalStatus::Accepted);
        assert_eq!(ok.reason(), "");
        assert!(ok.validate().is_ok());
        let no = GoalReply::rejected(3, "goal pose.radius = 0: must be > 0");
        assert_eq!(no.status().unwrap(), GoalStatus::Rejected);
        assert_eq!(no.reason(), "goal pose.radius = 0: must be > 0");
        assert_eq!(no.step, 3);
        // 'é' is two bytes: 121 of them do not fit in 240 bytes and the cut falls between.
        let long = "é".repeat(121);
        let cut = GoalReply::rejected(0, &long);
        assert_eq!(cut.reason(), "é".repeat(120));
        assert!(cut.validate().is_ok());
        let mut bad = GoalReply::rejected(0, "x");
        bad.reason_len = 300;
        assert!(matches!(
            bad.validate(),
            Err(MessageError::OverCapacity { .. })
        ));
        bad.reason_len = 1;
        bad.reason[0] = 0xff;
        assert!(matches!(
            bad.validate(),
            Err(MessageError::Inconsistent { .. })
        ));
    }
}
