//! `sim_status`: the simulator's ground truth and run statistics, for the `aifnav`
//! supervisor and experiments. The agent never reads it.

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// Ground truth and counters of a simulated run, published every control tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("aifnav::SimStatus")]
pub struct SimStatus {
    /// `sensor_ns` is the simulated time of this status.
    pub stamps: StampChain,
    /// Ground-truth pose in the map frame (metres, radians).
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Distance driven so far, metres.
    pub distance: f64,
    /// Free floor seen by the lidar so far, m².
    pub covered_m2: f64,
    /// Free floor reachable from the start, m².
    pub reachable_m2: f64,
    /// Simulated time, seconds.
    pub sim_time: f64,
    /// Collision episodes so far.
    pub collisions: u32,
    /// Panoramas captured so far (one per agent step).
    pub captures: u32,
    /// The odometry frame's origin (the start pose) in the map frame: the agent's frame
    /// as far as the simulator knows it (metres, radians).
    pub origin_x: f64,
    pub origin_y: f64,
    pub origin_yaw: f64,
}

const _: () = assert!(size_of::<SimStatus>() == 128);
const _: () = assert!(align_of::<SimStatus>() == 8);

impl SimStatus {
    /// Covered share of the reachable floor, in [0, 1].
    pub fn coverage(&self) -> f64 {
        if self.reachable_m2 > 0.0 {
            (self.covered_m2 / self.reachable_m2).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// A point of the map frame in the odometry frame (the agent's frame), through
    /// [`Self::origin_x`] and its siblings.
    pub fn map_to_odometry(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.origin_x, y - self.origin_y);
        let (s, c) = self.origin_yaw.sin_cos();
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// A point of the odometry frame in the map frame (the inverse of
    /// [`Self::map_to_odometry`]).
    pub fn odometry_to_map(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.origin_yaw.sin_cos();
        (self.origin_x + c * x - s * y, self.origin_y + s * x + c * y)
    }

    /// Every value finite; areas and distance non-negative.
    pub fn validate(&self) -> Result<(), MessageError> {
        for (name, v) in [
            ("SimStatus.x", self.x),
            ("SimStatus.y", self.y),
            ("SimStatus.yaw", self.yaw),
            ("SimStatus.sim_time", self.sim_time),
            ("SimStatus.origin_x", self.origin_x),
            ("SimStatus.origin_y", self.origin_y),
            ("SimStatus.origin_yaw", self.origin_yaw),
        ] {
            check::finite(FieldName::new(name), v)?;
        }
        for (name, v) in [
            ("SimStatus.distance", self.distance),
            ("SimStatus.covered_m2", self.covered_m2),
            ("SimStatus.reachable_m2", self.reachable_m2),
        ] {
            check::non_negative(FieldName::new(name), v)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_and_odometry_frames_convert_both_ways() {
        let s = SimStatus {
            origin_x: 2.0,
            origin_y: -1.0,
            origin_yaw: std::f64::consts::FRAC_PI_2,
            ..SimStatus::default()
        };
        // One metre ahead of a robot started facing +y is (2, 0) in the map.
        let (x, y) = s.odometry_to_map(1.0, 0.0);
        assert!((x - 2.0).abs() < 1e-12 && y.abs() < 1e-12, "({x}, {y})");
        let (u, v) = s.map_to_odometry(2.0, 0.0);
        assert!((u - 1.0).abs() < 1e-12 && v.abs() < 1e-12, "({u}, {v})");
        let (u, v) = s.map_to_odometry(-3.5, 4.25);
        let (x, y) = s.odometry_to_map(u, v);
        assert!((x + 3.5).abs() < 1e-12 && (y - 4.25).abs() < 1e-12);
        let mut bad = s;
        bad.origin_yaw = f64::NAN;
        assert!(bad.validate().is_err());
    }
}
