//! The stack's [`CmdVel`] → `geometry_msgs/Twist`, or `TwistStamped` (as Jazzy's Nav2
//! uses).

use aifnav_messages::{CmdVel, FieldName};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::builtin_interfaces::Time;
use crate::ros::msg::geometry_msgs::{Twist, TwistStamped, Vector3};
use crate::ros::msg::std_msgs::Header;

/// How velocity commands are published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CmdVelConfig {
    /// Publish `TwistStamped` instead of `Twist`.
    pub stamped: bool,
    /// Frame of a `TwistStamped` (the robot base).
    pub frame_id: String,
}

impl Default for CmdVelConfig {
    fn default() -> Self {
        Self {
            stamped: false,
            frame_id: "base_link".into(),
        }
    }
}

/// A velocity command as ROS carries it.
#[derive(Debug, Clone, PartialEq)]
pub enum RosCmdVel {
    /// `geometry_msgs/Twist`.
    Twist(Twist),
    /// `geometry_msgs/TwistStamped`.
    Stamped(TwistStamped),
}

/// Translates a command (rejecting non-finite velocities: nothing but numbers reaches a
/// motor); a stamped one is stamped `now_ns`.
pub fn translate_cmd_vel(
    cmd: &CmdVel,
    cfg: &CmdVelConfig,
    now_ns: u64,
) -> Result<RosCmdVel, Rejection> {
    let linear = check::finite(FieldName::new("CmdVel.linear"), cmd.linear)?;
    let angular = check::finite(FieldName::new("CmdVel.angular"), cmd.angular)?;
    let twist = Twist {
        linear: Vector3 {
            x: linear,
            ..Vector3::default()
        },
        angular: Vector3 {
            z: angular,
            ..Vector3::default()
        },
    };
    Ok(if cfg.stamped {
        RosCmdVel::Stamped(TwistStamped {
            header: Header {
                stamp: Time::from_nanos(now_ns),
                frame_id: cfg.frame_id.clone(),
            },
            twist,
        })
    } else {
        RosCmdVel::Twist(twist)
    })
}

#[cfg(test)]
mod tests {
    use aifnav_messages::StampChain;

    use super::*;
    use crate::core::RejectKind;

    #[test]
    fn twist_and_stamped() {
        let cmd = CmdVel::new(StampChain::default(), 0.2, -0.5);
        let RosCmdVel::Twist(t) = translate_cmd_vel(&cmd, &CmdVelConfig::default(), 1).unwrap()
        else {
            panic!("expected a Twist");
        };
        assert_eq!(
            (t.linear.x, t.angular.z, t.linear.y, t.angular.x),
            (0.2, -0.5, 0.0, 0.0)
        );
        let cfg = CmdVelConfig {
            stamped: true,
            ..CmdVelConfig::default()
        };
        let RosCmdVel::Stamped(s) = translate_cmd_vel(&cmd, &cfg, 3_000_000_001).unwrap() else {
            panic!("expected a TwistStamped");
        };
        assert_eq!(s.twist, t);
        assert_eq!(s.header.frame_id, "base_link");
        assert_eq!(s.header.stamp, Time { sec: 3, nanosec: 1 });
        let bad = CmdVel::new(StampChain::default(), f64::NAN, 0.0);
        let e = translate_cmd_vel(&bad, &cfg, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::NotFinite);
        assert!(e.to_string().contains("CmdVel.linear = NaN"), "{e}");
    }
}
