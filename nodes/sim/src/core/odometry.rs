//! Wheel odometry with drift.
//!
//! The odometry frame's origin is the robot's start pose: the first reading is (0, 0, 0)
//! whatever the start pose in the map is, so the agent never sees map coordinates. Each
//! physics step the true relative motion of the robot (in its own frame) is measured with
//! noise and composed onto the odometry pose. The noise is a random walk: its variance
//! grows linearly with the distance travelled / angle turned, so the standard deviations
//! below are "per √metre" / "per √radian" and do not depend on the step size.
//! After driving 1 m straight the position error along track has std `trans_noise`, and the
//! heading error has std `rot_noise_per_m`.

use crate::core::error::{SimError, non_negative};
use crate::core::geom::Pose2;
use aifnav_config::SimParams as ProfileSim;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Odometry drift parameters (standard deviations; 0 = perfect odometry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryParams {
    /// Translation error, metres per √metre travelled.
    pub trans_noise: f64,
    /// Heading error, radians per √radian turned.
    pub rot_noise: f64,
    /// Heading error, radians per √metre travelled.
    pub rot_noise_per_m: f64,
}

impl Default for OdometryParams {
    /// The default profile's drift (see [`OdometryParams::from_profile`]).
    fn default() -> Self {
        Self::from_profile(&ProfileSim::default())
    }
}

impl OdometryParams {
    /// The drift of a profile's `[sim]`.
    pub fn from_profile(sim: &ProfileSim) -> Self {
        OdometryParams {
            trans_noise: sim.odom_noise_per_m,
            rot_noise: sim.odom_noise_per_rad,
            rot_noise_per_m: sim.odom_rot_noise_per_m,
        }
    }
}

impl OdometryParams {
    /// No drift at all.
    pub fn perfect() -> Self {
        OdometryParams {
            trans_noise: 0.0,
            rot_noise: 0.0,
            rot_noise_per_m: 0.0,
        }
    }

    pub fn validate(&self) -> Result<(), SimError> {
        non_negative("odometry.trans_noise", self.trans_noise)?;
        non_negative("odometry.rot_noise", self.rot_noise)?;
        non_negative("odometry.rot_noise_per_m", self.rot_noise_per_m)?;
        Ok(())
    }
}

/// An odometry reading (`nav_msgs/Odometry` essentials), in the odometry frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdomReading {
    /// Simulated time, nanoseconds.
    pub stamp_ns: u64,
    /// Pose in the odometry frame (origin = the start pose).
    pub pose: Pose2,
    /// Measured forward speed over the last step, m/s.
    pub linear: f64,
    /// Measured turn rate over the last step, rad/s.
    pub angular: f64,
}

/// A systematic odometry error (a scenario's `odometry_fault`): wheel-radius and
/// wheel-base errors. Each step's measured motion is, before the random noise,
/// `x, y · scale`, `yaw · turn_scale + heading_bias_per_m · distance`: a scale error makes
/// the odometry over- or under-count distance, a heading bias bends a straight drive into
/// an arc (unequal wheel radii), a turn scale over- or under-counts turns (wrong wheel
/// base).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryFault {
    pub scale: f64,
    pub turn_scale: f64,
    pub heading_bias_per_m: f64,
}

impl OdometryFault {
    /// Largest accepted `scale` / `turn_scale`.
    pub const MAX_SCALE: f64 = 10.0;
    /// Largest accepted `|heading_bias_per_m|`, radians per metre.
    pub const MAX_HEADING_BIAS: f64 = 1.0;

    pub fn validate(&self) -> Result<(), SimError> {
        for (field, v) in [
            ("odometry_fault.scale", self.scale),
            ("odometry_fault.turn_scale", self.turn_scale),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= Self::MAX_SCALE) {
                return Err(SimError::param(
                    field,
                    v,
                    "must be a finite number in (0, 10]",
                ));
            }
        }
        let b = self.heading_bias_per_m;
        if !(b.is_finite() && b.abs() <= Self::MAX_HEADING_BIAS) {
            return Err(SimError::param(
                "odometry_fault.heading_bias_per_m",
                b,
                "must be a finite number of radians per metre in [-1, 1]",
            ));
        }
        Ok(())
    }
}

/// What an [`Odometry`] has accumulated (a resume point's part): its pose, last
/// velocities, distance and angle, the fault in force and the position of its random
/// stream (ChaCha8 words drawn), so the drift goes on exactly as it would have.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometryState {
    pub pose: Pose2,
    pub linear: f64,
    pub angular: f64,
    pub distance: f64,
    pub turned: f64,
    /// `[scale, turn_scale, heading_bias_per_m]` of the fault in force.
    pub fault: Option<[f64; 3]>,
    pub rng_word_pos: u128,
}

/// The odometry integrator.
#[derive(Debug, Clone)]
pub struct Odometry {
    params: OdometryParams,
    fault: Option<OdometryFault>,
    rng: ChaCha8Rng,
    pose: Pose2,
    linear: f64,
    angular: f64,
    distance: f64,
    turned: f64,
}

impl Odometry {
    /// Starts at (0, 0, 0) with its own random stream.
    pub fn new(params: OdometryParams, rng: ChaCha8Rng) -> Self {
        Odometry {
            params,
            fault: None,
            rng,
            pose: Pose2::default(),
            linear: 0.0,
            angular: 0.0,
            distance: 0.0,
            turned: 0.0,
        }
    }

    /// Measures a true motion `delta` (the new pose seen from the old one) over `dt`.
    pub fn update(&mut self, delta: &Pose2, dt: f64) {
        let ds = delta.x.hypot(delta.y);
        let dth = delta.yaw;
        let mut m = *delta;
        if let Some(f) = &self.fault {
            m.x *= f.scale;
            m.y *= f.scale;
            m.yaw = m.yaw * f.turn_scale + f.heading_bias_per_m * ds;
        }
        if ds > 0.0 || dth != 0.0 {
            let p = &self.params;
            if p.trans_noise > 0.0 && ds > 0.0 {
                let z: f64 = self.rng.sample(StandardNormal);
                let scale = 1.0 + p.trans_noise * ds.sqrt() * z / ds;
                m.x *= scale;
                m.y *= scale;
            }
            let var =
                p.rot_noise * p.rot_noise * dth.abs() + p.rot_noise_per_m * p.rot_noise_per_m * ds;
            if var > 0.0 {
                let z: f64 = self.rng.sample(StandardNormal);
                m.yaw += var.sqrt() * z;
            }
        }
        self.pose = self.pose.compose(&m);
        self.distance += ds;
        self.turned += dth.abs();
        if dt > 0.0 {
            let sign = if m.x < 0.0 { -1.0 } else { 1.0 };
            self.linear = sign * m.x.hypot(m.y) / dt;
            self.angular = m.yaw / dt;
        }
    }

    /// What it has accumulated (see [`OdometryState`]).
    pub fn state(&self) -> OdometryState {
        OdometryState {
            pose: self.pose,
            linear: self.linear,
            angular: self.angular,
            distance: self.distance,
            turned: self.turned,
            fault: self
                .fault
                .map(|f| [f.scale, f.turn_scale, f.heading_bias_per_m]),
            rng_word_pos: self.rng.get_word_pos(),
        }
    }

    /// Takes up `s` (of an odometry with the same parameters and random stream).
    pub fn restore(&mut self, s: &OdometryState) -> Result<(), SimError> {
        let fault = s
            .fault
            .map(|[scale, turn_scale, heading_bias_per_m]| OdometryFault {
                scale,
                turn_scale,
                heading_bias_per_m,
            });
        if let Some(f) = &fault {
            f.validate()?;
        }
        for (field, v) in [
            ("odometry.pose.x", s.pose.x),
            ("odometry.pose.y", s.pose.y),
            ("odometry.pose.yaw", s.pose.yaw),
            ("odometry.linear", s.linear),
            ("odometry.angular", s.angular),
            ("odometry.distance", s.distance),
            ("odometry.turned", s.turned),
        ] {
            if !v.is_finite() {
                return Err(SimError::param(field, v, "must be finite"));
            }
        }
        self.pose = s.pose;
        self.linear = s.linear;
        self.angular = s.angular;
        self.distance = s.distance;
        self.turned = s.turned;
        self.fault = fault;
        self.rng.set_word_pos(s.rng_word_pos);
        Ok(())
    }

    /// Starts (`Some`) or ends (`None`) a systematic error; see [`OdometryFault`].
    pub fn set_fault(&mut self, fault: Option<OdometryFault>) {
        self.fault = fault;
    }
    /// The systematic error in force, if any.
    pub fn fault(&self) -> Option<&OdometryFault> {
        self.fault.as_ref()
    }

    /// Pose in the odometry frame.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
    /// Measured velocities of the last step (m/s, rad/s).
    pub fn velocity(&self) -> (f64, f64) {
        (self.linear, self.angular)
    }
    /// True distance travelled so far, metres.
    pub fn distance(&self) -> f64 {
        self.distance
    }
    /// True angle turned so far (sum of |Δyaw|), radians.
    pub fn turned(&self) -> f64 {
        self.turned
    }
    pub fn params(&self) -> &OdometryParams {
        &self.params
    }
}
