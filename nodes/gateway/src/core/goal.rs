//! `geometry_msgs/PoseStamped` on `/aifnav/goal_pose` → an odometry-frame pose
//! [`GoalRequest`] for the stack's goal service.
//!
//! The goal service takes poses in the odometry frame
//! ([`aifnav_messages::GoalCommand::OdometryPose`], what `aifnav goal --frame odometry`
//! sends) and carries them into the agent's frame itself, with the agent's latest step.
//! `aifnav goal --frame map` can carry a map pose into the odometry frame only because the
//! simulator publishes its odometry origin; on a robot that transform is TF's `map → odom`,
//! which the gateway does not follow. So a goal must be stamped with the profile's
//! `topics.odom_frame` (RViz: fixed frame = that frame); any other `frame_id` is refused
//! rather than guessed. The orientation is checked (a unit quaternion) but not sent: the
//! goal service's pose goals are positions reached within `topics.goal_radius`.

use aifnav_messages::{FieldName, GoalRequest};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::geometry_msgs::PoseStamped;

/// How goal poses are checked and turned into requests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalPoseConfig {
    /// The only `header.frame_id` accepted: the agent's (odometry) frame.
    pub frame_id: String,
    /// Radius of the requested goal, metres.
    pub radius: f64,
    /// Largest accepted `| |q| - 1 |` of the orientation.
    pub quaternion_tolerance: f64,
}

impl Default for GoalPoseConfig {
    fn default() -> Self {
        Self {
            frame_id: "odom".into(),
            radius: 0.75,
            quaternion_tolerance: 1e-3,
        }
    }
}

/// The goal request a `PoseStamped` asks for, checked as inference would check it.
pub fn translate_goal_pose(
    ros: &PoseStamped,
    cfg: &GoalPoseConfig,
) -> Result<GoalRequest, Rejection> {
    let f = FieldName::new;
    check::frame(
        f("PoseStamped.header.frame_id"),
        &ros.header.frame_id,
        Some(&cfg.frame_id),
    )?;
    check::stamp(f("PoseStamped.header.stamp"), ros.header.stamp)?;
    let p = &ros.pose.position;
    let x = check::finite(f("PoseStamped.pose.position.x"), p.x)?;
    let y = check::finite(f("PoseStamped.pose.position.y"), p.y)?;
    check::finite(f("PoseStamped.pose.position.z"), p.z)?;
    check::unit_quaternion(
        f("PoseStamped.pose.orientation"),
        &ros.pose.orientation,
        cfg.quaternion_tolerance,
    )?;
    let request = GoalRequest::odometry_pose(x, y, cfg.radius);
    request.validate()?;
    Ok(request)
}

#[cfg(test)]
mod tests {
    use aifnav_messages::GoalCommand;

    use super::*;
    use crate::core::RejectKind;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::geometry_msgs::{Point, Pose, Quaternion};
    use crate::ros::msg::std_msgs::Header;

    fn goal(frame: &str, x: f64, y: f64, q: Quaternion) -> PoseStamped {
        PoseStamped {
            header: Header {
                stamp: Time { sec: 5, nanosec: 0 },
                frame_id: frame.into(),
            },
            pose: Pose {
                position: Point { x, y, z: 0.0 },
                orientation: q,
            },
        }
    }

    #[test]
    fn a_goal_in_the_odometry_frame_becomes_a_pose_request() {
        let cfg = GoalPoseConfig {
            radius: 0.4,
            ..GoalPoseConfig::default()
        };
        let r =
            translate_goal_pose(&goal("odom", 2.5, -1.0, Quaternion::from_yaw(1.0)), &cfg).unwrap();
        assert_eq!(r.command().unwrap(), GoalCommand::OdometryPose);
        assert_eq!((r.x, r.y, r.radius), (2.5, -1.0, 0.4));
        assert_eq!(r, GoalRequest::odometry_pose(2.5, -1.0, 0.4));
    }

    #[test]
    fn malformed_goals_are_rejected_by_field() {
        let cfg = GoalPoseConfig::default();
        let ok = Quaternion::from_yaw(0.3);
        let kind_field = |g: PoseStamped| {
            let e = translate_goal_pose(&g, &cfg).unwrap_err();
            (e.kind(), e.field().path)
        };
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        let nan_q = Quaternion { w: f64::NAN, ..ok };
        let frame = (RejectKind::FrameMismatch, "PoseStamped.header.frame_id");
        let nan = |axis| (RejectKind::NotFinite, axis);
        for (g, want) in [
            (goal("map", 1.0, 1.0, ok), frame),
            (goal("", 1.0, 1.0, ok), frame),
            (
                goal("odom", f64::NAN, 1.0, ok),
                nan("PoseStamped.pose.position.x"),
            ),
            (
                goal("odom", 1.0, f64::INFINITY, ok),
                nan("PoseStamped.pose.position.y"),
            ),
            (
                goal("odom", 1.0, 1.0, zero),
                (
                    RejectKind::NonUnitQuaternion,
                    "PoseStamped.pose.orientation",
                ),
            ),
            (
                goal("odom", 1.0, 1.0, nan_q),
                nan("PoseStamped.pose.orientation"),
            ),
            // Beyond what the goal service takes.
            (
                goal("odom", 5e6, 1.0, ok),
                (RejectKind::Message, "GoalRequest.x"),
            ),
        ] {
            assert_eq!(kind_field(g), want);
        }
        let mut bad_stamp = goal("odom", 1.0, 1.0, ok);
        bad_stamp.header.stamp.nanosec = 2_000_000_000;
        assert_eq!(
            kind_field(bad_stamp),
            (RejectKind::BadStamp, "PoseStamped.header.stamp")
        );
        let e = translate_goal_pose(&goal("map", 1.0, 1.0, ok), &cfg).unwrap_err();
        assert_eq!(
            e.to_string(),
            "PoseStamped.header.frame_id = \"map\": expected \"odom\""
        );
    }
}
