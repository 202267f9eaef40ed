//! `observation`: what perception made of one panorama + scan, with what it used (the
//! odometry pose at capture and the sensor range), so inference never pairs it with a
//! later odometry message or reads the range from elsewhere.

use std::f64::consts::TAU;

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// A discrete visual observation and the free distance in each action heading.
///
/// Heading `k` of `n_headings` points at `k * 2π / n_headings` in the agent's frame (0 =
/// +x, counter-clockwise) and owns the sector `±π / n_headings` around it. The agent's frame
/// is the odometry frame turned by `heading_offset`: a direction `φ` of the agent's frame
/// is `φ + heading_offset` in the odometry frame (the offset inference estimates from the
/// view matches and sends back in its belief; 0 until it has one).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::Observation")]
pub struct Observation {
    /// Stamps: the panorama's chain, with `observation_ns` set.
    pub stamps: StampChain,
    /// Visual id (0, 1, 2, … in order of first appearance).
    pub observation_id: u32,
    /// Bit set of `Observation::FLAG_*`.
    pub flags: u32,
    /// SSIM of the best stored view, in `[-1, 1]`; `-1` when there was nothing to compare.
    pub best_similarity: f32,
    /// Number of valid entries of `free_distance`: even, `4..=MAX_HEADINGS`.
    pub n_headings: u32,
    /// Free distance from the robot centre in heading `k`, metres, finite, `>= 0`
    /// (0 = blocked, or no valid beam in the sector); entries from `n_headings` on unused.
    pub free_distance: [f32; Observation::MAX_HEADINGS],
    /// Odometry pose at capture (odometry frame): x, metres.
    pub odom_x: f64,
    /// Odometry pose at capture: y, metres.
    pub odom_y: f64,
    /// Odometry pose at capture: yaw, radians.
    pub odom_yaw: f64,
    /// Longest valid range of the scan the free distances come from, metres (finite, > 0).
    pub sensor_range: f64,
    /// The heading offset the free distances and the view were computed with: odometry
    /// yaw minus the agent's yaw, radians, finite.
    pub heading_offset: f64,
    /// With [`Observation::FLAG_HEADING_MEASURED`]: the heading error of the agent's frame
    /// measured by the view match (the agent's yaw at capture minus its yaw when the
    /// matched view was stored, radians, finite); 0 otherwise.
    pub heading_error: f32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
}

const _: () = assert!(size_of::<Observation>() == 40 + 16 + 4 * Observation::MAX_HEADINGS + 6 * 8);
const _: () = assert!(size_of::<Observation>() == 360);
const _: () = assert!(align_of::<Observation>() == 8);

impl Observation {
    /// Capacity of `free_distance`.
    pub const MAX_HEADINGS: usize = 64;
    /// `observation_id` is a view seen for the first time (just stored).
    pub const FLAG_NEW_VIEW: u32 = 1;
    /// `heading_error` holds a measurement (the view matched a stored one).
    pub const FLAG_HEADING_MEASURED: u32 = 2;
    /// Every flag this version knows.
    pub const KNOWN_FLAGS: u32 = Self::FLAG_NEW_VIEW | Self::FLAG_HEADING_MEASURED;

    /// A validated observation; `free_distance.len()` is the number of headings,
    /// `(x, y, yaw)` the odometry pose at capture, `sensor_range` the scan's range.
    pub fn new(
        stamps: StampChain,
        observation_id: u32,
        is_new: bool,
        best_similarity: f32,
        free_distance: &[f32],
        (odom_x, odom_y, odom_yaw): (f64, f64, f64),
        sensor_range: f64,
    ) -> Result<Self, MessageError> {
        check::capacity(
            FieldName::new("Observation.n_headings"),
            free_distance.len(),
            Self::MAX_HEADINGS,
        )?;
        let mut o = Self {
            stamps,
            observation_id,
            flags: 0,
            best_similarity,
            n_headings: free_distance.len() as u32,
            free_distance: [0.0; Self::MAX_HEADINGS],
            odom_x,
            odom_y,
            odom_yaw,
            sensor_range,
            heading_offset: 0.0,
            heading_error: 0.0,
            _reserved: 0,
        };
        o.set_new(is_new);
        o.free_distance[..free_distance.len()].copy_from_slice(free_distance);
        o.validate()?;
        Ok(o)
    }

    /// Whether the view was seen for the first time.
    pub fn is_new(&self) -> bool {
        self.flags & Self::FLAG_NEW_VIEW != 0
    }

    /// Sets or clears [`Observation::FLAG_NEW_VIEW`].
    pub fn set_new(&mut self, is_new: bool) {
        if is_new {
            self.flags |= Self::FLAG_NEW_VIEW;
        } else {
            self.flags &= !Self::FLAG_NEW_VIEW;
        }
    }

    /// The valid free distances (`n_headings` of them, clamped to the capacity).
    pub fn free_distances(&self) -> &[f32] {
        &self.free_distance[..(self.n_headings as usize).min(Self::MAX_HEADINGS)]
    }

    /// Direction of heading `k` in the agent's frame, radians.
    pub fn heading_angle(&self, k: usize) -> f64 {
        k as f64 * TAU / f64::from(self.n_headings.max(1))
    }

    /// The odometry pose at capture, `(x, y, yaw)`.
    pub fn odom_pose(&self) -> (f64, f64, f64) {
        (self.odom_x, self.odom_y, self.odom_yaw)
    }

    /// Sets the heading offset the observation was computed with and the heading error
    /// its view match measured (`None`: no measurement), then validates.
    pub fn with_heading(mut self, offset: f64, error: Option<f64>) -> Result<Self, MessageError> {
        self.heading_offset = offset;
        self.heading_error = error.unwrap_or(0.0) as f32;
        if error.is_some() {
            self.flags |= Self::FLAG_HEADING_MEASURED;
        } else {
            self.flags &= !Self::FLAG_HEADING_MEASURED;
        }
        self.validate()?;
        Ok(self)
    }

    /// The heading error measured by the view match, if any (see `heading_error`).
    pub fn heading_measurement(&self) -> Option<f64> {
        (self.flags & Self::FLAG_HEADING_MEASURED != 0).then_some(f64::from(self.heading_error))
    }

    /// Checks headings, distances, similarity, flags, the pose and the sensor range.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        let n = self.n_headings as usize;
        check::capacity(f("Observation.n_headings"), n, Self::MAX_HEADINGS)?;
        if n < 4 || !n.is_multiple_of(2) {
            return Err(check::out_of_range(
                f("Observation.n_headings"),
                n as f64,
                "even and at least 4",
            ));
        }
        check::flags(f("Observation.flags"), self.flags, Self::KNOWN_FLAGS)?;
        // SSIM is within [-1, 1] up to rounding.
        check::within(
            f("Observation.best_similarity"),
            self.best_similarity.into(),
            -1.0 - 1e-4,
            1.0 + 1e-4,
        )?;
        for (k, &d) in self.free_distances().iter().enumerate() {
            check::non_negative(FieldName::at("Observation.free_distance", k), d.into())?;
        }
        check::finite(f("Observation.odom_x"), self.odom_x)?;
        check::finite(f("Observation.odom_y"), self.odom_y)?;
        check::finite(f("Observation.odom_yaw"), self.odom_yaw)?;
        check::positive(f("Observation.sensor_range"), self.sensor_range)?;
        check::finite(f("Observation.heading_offset"), self.heading_offset)?;
        check::within(
            f("Observation.heading_error"),
            self.heading_error.into(),
            -std::f64::consts::PI,
            std::f64::consts::PI,
        )?;
        Ok(())
    }
}

impl Default for Observation {
    /// Observation 0 with no headings and no sensor range (does not validate until they
    /// are set).
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            observation_id: 0,
            flags: 0,
            best_similarity: -1.0,
            n_headings: 0,
            free_distance: [0.0; Self::MAX_HEADINGS],
            odom_x: 0.0,
            odom_y: 0.0,
            odom_yaw: 0.0,
            sensor_range: 0.0,
            heading_offset: 0.0,
            heading_error: 0.0,
            _reserved: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const POSE: (f64, f64, f64) = (1.0, -2.0, 0.5);

    #[test]
    fn valid_observation() {
        let o =
            Observation::new(StampChain::default(), 3, true, 0.42, &[1.0; 12], POSE, 3.5).unwrap();
        assert!(o.is_new());
        assert_eq!(o.free_distances().len(), 12);
        assert!((o.heading_angle(3) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let mut o2 = o;
        o2.set_new(false);
        assert!(!o2.is_new());
        o2.validate().unwrap();
        assert_eq!(o2.odom_pose(), POSE);
        assert_eq!(o2.sensor_range, 3.5);
    }

    #[test]
    fn invalid_observations_name_the_field() {
        let st = StampChain::default();
        let mut d = [1.0f32; 12];
        d[5] = f32::NAN;
        let e = Observation::new(st, 0, false, 0.5, &d, POSE, 3.5).unwrap_err();
        assert!(
            e.to_string().contains("Observation.free_distance[5] = NaN"),
            "{e}"
        );
        d[5] = f32::INFINITY;
        let e = Observation::new(st, 0, false, 0.5, &d, POSE, 3.5).unwrap_err();
        assert_eq!(e.field(), FieldName::at("Observation.free_distance", 5));
        let e = Observation::new(st, 0, false, 0.5, &[1.0; 7], POSE, 3.5).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Observation.n_headings"));
        let e = Observation::new(st, 0, false, 0.5, &[1.0; 66], POSE, 3.5).unwrap_err();
        assert!(matches!(e, MessageError::OverCapacity { .. }), "{e}");
        let e = Observation::new(st, 0, false, 1.5, &[1.0; 12], POSE, 3.5).unwrap_err();
        assert!(
            e.to_string().contains("Observation.best_similarity = 1.5"),
            "{e}"
        );
        let e = Observation::new(st, 0, false, 0.5, &[1.0; 12], POSE, 0.0).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Observation.sensor_range"));
        let e =
            Observation::new(st, 0, false, 0.5, &[1.0; 12], (f64::NAN, 0.0, 0.0), 3.5).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Observation.odom_x"));
        let mut o = Observation::new(st, 0, false, 0.5, &[1.0; 12], POSE, 3.5).unwrap();
        o.flags = 0x10;
        let e = o.validate().unwrap_err();
        assert!(
            matches!(e, MessageError::UnknownFlags { unknown: 0x10, .. }),
            "{e}"
        );
    }
}
