//! The stack's [`Belief`] → `geometry_msgs/PoseWithCovarianceStamped` (`/aifnav/pose`).
//!
//! The stack has no pose covariance; the published one is a stand-in that RViz can draw:
//! a configured standard deviation, widened as the belief's probability falls
//! (`std / sqrt(max(p, 0.01))`) on x, y and yaw, zero elsewhere.

use aifnav_messages::{Belief, FieldName};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::builtin_interfaces::Time;
use crate::ros::msg::geometry_msgs::{
    Point, Pose, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion,
};
use crate::ros::msg::std_msgs::Header;

/// How the believed pose is published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// Frame of the pose.
    pub frame_id: String,
    /// Position standard deviation at probability 1, metres.
    pub position_std: f64,
    /// Yaw standard deviation at probability 1, radians.
    pub yaw_std: f64,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            frame_id: "odom".into(),
            position_std: 0.1,
            yaw_std: 0.1,
        }
    }
}

/// Translates a belief; the header stamp is the belief's sensor stamp.
pub fn translate_belief(
    belief: &Belief,
    cfg: &PoseConfig,
) -> Result<PoseWithCovarianceStamped, Rejection> {
    belief.validate()?;
    let p = check::finite(
        FieldName::new("Belief.probability"),
        belief.probability.into(),
    )?;
    let widen = 1.0 / p.max(0.01);
    let var_xy = cfg.position_std * cfg.position_std * widen;
    let var_yaw = cfg.yaw_std * cfg.yaw_std * widen;
    let mut covariance = [0.0; 36];
    covariance[0] = var_xy;
    covariance[7] = var_xy;
    covariance[35] = var_yaw;
    Ok(PoseWithCovarianceStamped {
        header: Header {
            stamp: Time::from_nanos(belief.stamps.sensor_ns),
            frame_id: cfg.frame_id.clone(),
        },
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: belief.x,
                    y: belief.y,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(belief.yaw),
            },
            covariance,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_and_covariance() {
        let mut b = Belief {
            x: 1.0,
            y: -1.0,
            yaw: 0.7,
            state_count: 5,
            ..Belief::default()
        };
        b.stamps.sensor_ns = 4_000_000_002;
        b.set_top([(2, 0.25)]);
        let cfg = PoseConfig::default();
        let m = translate_belief(&b, &cfg).unwrap();
        assert_eq!(m.header.stamp, Time { sec: 4, nanosec: 2 });
        assert_eq!(
            m.pose.pose.position,
            Point {
                x: 1.0,
                y: -1.0,
                z: 0.0
            }
        );
        assert!((m.pose.pose.orientation.yaw() - 0.7).abs() < 1e-12);
        assert!((m.pose.covariance[0] - 0.04).abs() < 1e-12);
        assert_eq!(m.pose.covariance[0], m.pose.covariance[7]);
        assert_eq!(m.pose.covariance[14], 0.0);
        b.x = f64::INFINITY;
        let e = translate_belief(&b, &cfg).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Belief.x"));
    }
}
