//! `nav_msgs/Odometry` → the stack's planar [`Odom`].
//!
//! The pose's yaw comes from its quaternion (roll and pitch are dropped); the velocities
//! are the twist's `linear.x` and `angular.z` in the child (base) frame.

use aifnav_messages::{FieldName, Odom, StampChain};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::nav_msgs::Odometry;

/// How odometry is checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdomConfig {
    /// The `header.frame_id` odometry must have; `None` accepts any.
    pub frame_id: Option<String>,
    /// The `child_frame_id` odometry must have; `None` accepts any.
    pub child_frame_id: Option<String>,
    /// Largest accepted `| |q| - 1 |` of the orientation.
    pub quaternion_tolerance: f64,
}

impl Default for OdomConfig {
    fn default() -> Self {
        Self {
            frame_id: None,
            child_frame_id: None,
            quaternion_tolerance: 1e-3,
        }
    }
}

/// Translates odometry; `now_ns` is the ingest stamp.
pub fn translate_odom(ros: &Odometry, cfg: &OdomConfig, now_ns: u64) -> Result<Odom, Rejection> {
    let f = FieldName::new;
    check::frame(
        f("Odometry.header.frame_id"),
        &ros.header.frame_id,
        cfg.frame_id.as_deref(),
    )?;
    check::frame(
        f("Odometry.child_frame_id"),
        &ros.child_frame_id,
        cfg.child_frame_id.as_deref(),
    )?;
    let sensor_ns = check::stamp(f("Odometry.header.stamp"), ros.header.stamp)?;
    let p = &ros.pose.pose.position;
    let x = check::finite(f("Odometry.pose.pose.position.x"), p.x)?;
    let y = check::finite(f("Odometry.pose.pose.position.y"), p.y)?;
    let yaw = check::unit_quaternion(
        f("Odometry.pose.pose.orientation"),
        &ros.pose.pose.orientation,
        cfg.quaternion_tolerance,
    )?;
    let linear = check::finite(f("Odometry.twist.twist.linear.x"), ros.twist.twist.linear.x)?;
    let angular = check::finite(
        f("Odometry.twist.twist.angular.z"),
        ros.twist.twist.angular.z,
    )?;
    let stamps = StampChain {
        sensor_ns,
        ingest_ns: now_ns,
        ..StampChain::default()
    };
    let odom = Odom::new(stamps, x, y, yaw, linear, angular);
    odom.validate()?;
    Ok(odom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::RejectKind;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::geometry_msgs::Quaternion;
    use crate::ros::msg::std_msgs::Header;

    pub(crate) fn odometry(x: f64, y: f64, yaw: f64) -> Odometry {
        let mut o = Odometry {
            header: Header {
                stamp: Time { sec: 3, nanosec: 7 },
                frame_id: "odom".into(),
            },
            child_frame_id: "base_footprint".into(),
            ..Odometry::default()
        };
        o.pose.pose.position.x = x;
        o.pose.pose.position.y = y;
        o.pose.pose.orientation = Quaternion::from_yaw(yaw);
        o.twist.twist.linear.x = 0.2;
        o.twist.twist.angular.z = -0.3;
        o
    }

    #[test]
    fn translates() {
        let o = translate_odom(&odometry(1.5, -2.0, 2.5), &OdomConfig::default(), 5).unwrap();
        assert_eq!((o.x, o.y), (1.5, -2.0));
        assert!((o.yaw - 2.5).abs() < 1e-12);
        assert_eq!((o.linear, o.angular), (0.2, -0.3));
        assert_eq!(o.stamps.sensor_ns, 3_000_000_007);
        assert_eq!(o.stamps.ingest_ns, 5);
    }

    #[test]
    fn rejects() {
        let cfg = OdomConfig {
            frame_id: Some("odom".into()),
            child_frame_id: Some("base_link".into()),
            ..OdomConfig::default()
        };
        let e = translate_odom(&odometry(0.0, 0.0, 0.0), &cfg, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::FrameMismatch);
        assert_eq!(e.field(), FieldName::new("Odometry.child_frame_id"));

        let cfg = OdomConfig::default();
        let mut o = odometry(0.0, 0.0, 1.0);
        o.pose.pose.orientation.w *= 2.0;
        let e = translate_odom(&o, &cfg, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::NonUnitQuaternion);
        assert!(
            e.to_string()
                .contains("Odometry.pose.pose.orientation has norm"),
            "{e}"
        );

        let mut o = odometry(0.0, 0.0, 1.0);
        o.pose.pose.position.y = f64::NAN;
        let e = translate_odom(&o, &cfg, 1).unwrap_err();
        assert!(
            e.to_string()
                .contains("Odometry.pose.pose.position.y = NaN"),
            "{e}"
        );

        let mut o = odometry(0.0, 0.0, 1.0);
        o.twist.twist.angular.z = f64::NEG_INFINITY;
        let e = translate_odom(&o, &cfg, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::NotFinite);

        let mut o = odometry(0.0, 0.0, 1.0);
        o.pose.pose.orientation.z = f64::NAN;
        assert_eq!(
            translate_odom(&o, &cfg, 1).unwrap_err().kind(),
            RejectKind::NotFinite
        );
    }
}
