//! `cmd_vel`: a velocity command for a differential-drive base (like `geometry_msgs/Twist`,
//! planar).

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// Forward and yaw-rate command in the robot frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("aifnav::CmdVel")]
pub struct CmdVel {
    /// Stamps: the chain of the scan/odometry control reacted to, with `control_ns` set.
    pub stamps: StampChain,
    /// Forward velocity, m/s.
    pub linear: f64,
    /// Yaw rate, rad/s, counter-clockwise.
    pub angular: f64,
}

const _: () = assert!(size_of::<CmdVel>() == 56);
const _: () = assert!(align_of::<CmdVel>() == 8);

impl CmdVel {
    /// A command (stamps as given).
    pub fn new(stamps: StampChain, linear: f64, angular: f64) -> Self {
        Self {
            stamps,
            linear,
            angular,
        }
    }

    /// Zero velocity.
    pub fn stop(stamps: StampChain) -> Self {
        Self::new(stamps, 0.0, 0.0)
    }

    /// This command with both velocities clamped to `±max_linear` / `±max_angular`
    /// (NaN becomes 0).
    #[must_use]
    pub fn clamped(self, max_linear: f64, max_angular: f64) -> Self {
        let clamp = |v: f64, m: f64| if v.is_nan() { 0.0 } else { v.clamp(-m, m) };
        Self {
            linear: clamp(self.linear, max_linear.abs()),
            angular: clamp(self.angular, max_angular.abs()),
            ..self
        }
    }

    /// Both velocities finite.
    pub fn validate(&self) -> Result<(), MessageError> {
        check::finite(FieldName::new("CmdVel.linear"), self.linear)?;
        check::finite(FieldName::new("CmdVel.angular"), self.angular)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_and_validate() {
        let c = CmdVel::new(StampChain::default(), 1.0, f64::NAN);
        assert_eq!(
            c.validate().unwrap_err().field(),
            FieldName::new("CmdVel.angular")
        );
        let c = c.clamped(0.26, 1.82);
        assert_eq!((c.linear, c.angular), (0.26, 0.0));
        c.validate().unwrap();
        let c = CmdVel::new(StampChain::default(), -5.0, -5.0).clamped(0.26, 1.82);
        assert_eq!((c.linear, c.angular), (-0.26, -1.82));
        assert_eq!(CmdVel::stop(StampChain::default()).linear, 0.0);
    }
}
