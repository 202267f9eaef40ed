//! `odom`: the robot's odometry (like `nav_msgs/Odometry`, planar).

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

code_enum! {
    /// The frame an [`Odom`] pose is expressed in.
    pub enum OdomFrame in "Odom.frame" {
        /// Sensor odometry (wheels, IMU, or the simulator's drifting odometry): smooth,
        /// drifts. What the stack navigates on.
        Odom = 1,
        /// Ground truth (simulator only): for evaluation, never for navigation.
        GroundTruth = 2,
    }
}

/// A planar pose and velocity. Pose in the odometry frame (0 = +x, counter-clockwise),
/// velocities in the robot frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::Odom")]
pub struct Odom {
    /// Stamps: `sensor_ns` is the odometry's stamp.
    pub stamps: StampChain,
    /// Position, metres.
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Heading, radians (any finite value; see [`Odom::yaw_normalised`]).
    pub yaw: f64,
    /// Forward velocity, m/s.
    pub linear: f64,
    /// Yaw rate, rad/s, counter-clockwise.
    pub angular: f64,
    /// [`OdomFrame`] code.
    pub frame: u32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
}

const _: () = assert!(size_of::<Odom>() == 88);
const _: () = assert!(align_of::<Odom>() == 8);

impl Odom {
    /// Sensor odometry at a pose, with velocities.
    pub fn new(stamps: StampChain, x: f64, y: f64, yaw: f64, linear: f64, angular: f64) -> Self {
        Self {
            stamps,
            x,
            y,
            yaw,
            linear,
            angular,
            frame: OdomFrame::Odom.code(),
            _reserved: 0,
        }
    }

    /// The frame, if its code is known.
    pub fn frame(&self) -> Result<OdomFrame, MessageError> {
        OdomFrame::try_from(self.frame)
    }

    /// `yaw` wrapped to `(-π, π]`.
    pub fn yaw_normalised(&self) -> f64 {
        crate::wrap_angle(self.yaw)
    }

    /// Every float finite, frame code known.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        check::finite(f("Odom.x"), self.x)?;
        check::finite(f("Odom.y"), self.y)?;
        check::finite(f("Odom.yaw"), self.yaw)?;
        check::finite(f("Odom.linear"), self.linear)?;
        check::finite(f("Odom.angular"), self.angular)?;
        self.frame()?;
        Ok(())
    }
}

impl Default for Odom {
    /// Sensor odometry at the origin, at rest.
    fn default() -> Self {
        Self::new(StampChain::default(), 0.0, 0.0, 0.0, 0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valid_and_invalid() {
        let mut o = Odom::new(StampChain::default(), 1.0, 2.0, 7.0, 0.2, -0.1);
        o.validate().unwrap();
        assert!((o.yaw_normalised() - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
        o.y = f64::NAN;
        let e = o.validate().unwrap_err();
        assert_eq!(e.field(), FieldName::new("Odom.y"));
        assert!(e.to_string().contains("Odom.y = NaN"), "{e}");
        o.y = 0.0;
        o.angular = f64::INFINITY;
        assert!(
            o.validate()
                .unwrap_err()
                .to_string()
                .contains("Odom.angular = inf")
        );
        o.angular = 0.0;
        o.frame = 9;
        let e = o.validate().unwrap_err();
        assert!(
            matches!(
                e,
                MessageError::UnknownCode {
                    code: 9,
                    kind: "OdomFrame",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("Odom.frame = 9"));
    }

    #[test]
    fn frame_codes_round_trip() {
        for &fr in OdomFrame::ALL {
            assert_eq!(OdomFrame::try_from(u32::from(fr)).unwrap(), fr);
        }
        assert!(OdomFrame::try_from(0).is_err());
    }
}
