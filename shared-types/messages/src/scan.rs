//! `scan`: one sweep of a planar lidar (like `sensor_msgs/LaserScan`, fixed capacity).

use std::f64::consts::TAU;
use std::fmt;

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

/// One lidar sweep in the sensor frame. Beam `i` points at
/// `angle_min + i * angle_increment` (radians, counter-clockwise, 0 = sensor forward).
///
/// Range semantics (as in ROS REP 117):
/// - `range_min <= r <= range_max`: a return at `r` metres;
/// - `r == +inf`: no return (free up to at least `range_max`);
/// - `0 <= r < range_min` or `range_max < r < inf`: not a valid measurement, ignore the beam;
/// - NaN, negative values and `-inf` are **rejected** by [`Scan::validate`]. A driver that
///   emits them (REP 117 allows NaN and `-inf`) must be mapped at the boundary: the
///   gateway turns `-inf` ("too close") into `0.0` and drops a beam it cannot classify.
///
/// Only the first `beam_count` entries of `ranges` are meaningful ([`Scan::ranges`]).
#[repr(C)]
#[derive(Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::Scan")]
pub struct Scan {
    /// Stamps: `sensor_ns` is the sweep's stamp, `ingest_ns` when it was published.
    pub stamps: StampChain,
    /// Angle of beam 0, radians, in `[-2π, 2π]`.
    pub angle_min: f32,
    /// Angle between consecutive beams, radians, `> 0`.
    pub angle_increment: f32,
    /// Shortest valid range, metres, `>= 0`.
    pub range_min: f32,
    /// Longest valid range, metres, finite, `> range_min`.
    pub range_max: f32,
    /// Number of valid entries of `ranges`, `1..=MAX_BEAMS`.
    pub beam_count: u32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
    /// Ranges, metres; entries from `beam_count` on are unused.
    pub ranges: [f32; Scan::MAX_BEAMS],
}

const _: () = assert!(size_of::<Scan>() == 40 + 6 * 4 + 4 * Scan::MAX_BEAMS);
const _: () = assert!(size_of::<Scan>() == 8256);
const _: () = assert!(align_of::<Scan>() == 8);

impl Scan {
    /// Capacity of `ranges`.
    pub const MAX_BEAMS: usize = 2048;

    /// A validated scan from its geometry and ranges (copied; `ranges.len()` beams).
    pub fn from_ranges(
        stamps: StampChain,
        angle_min: f32,
        angle_increment: f32,
        range_min: f32,
        range_max: f32,
        ranges: &[f32],
    ) -> Result<Self, MessageError> {
        let mut scan = Self {
            stamps,
            angle_min,
            angle_increment,
            range_min,
            range_max,
            ..Self::default()
        };
        scan.set_ranges(ranges)?;
        scan.validate()?;
        Ok(scan)
    }

    /// A validated full-circle scan: `ranges.len()` beams evenly spread over 360°,
    /// beam 0 straight ahead (`angle_min = 0`).
    pub fn full_circle(
        stamps: StampChain,
        range_min: f32,
        range_max: f32,
        ranges: &[f32],
    ) -> Result<Self, MessageError> {
        let increment = (TAU / ranges.len().max(1) as f64) as f32;
        Self::from_ranges(stamps, 0.0, increment, range_min, range_max, ranges)
    }

    /// Copies `ranges` in and sets `beam_count` (the rest of the array is zeroed). Fails,
    /// leaving `self` unchanged, when there are more than [`Scan::MAX_BEAMS`].
    /// Does not validate the values; call [`Scan::validate`].
    pub fn set_ranges(&mut self, ranges: &[f32]) -> Result<(), MessageError> {
        check::capacity(
            FieldName::new("Scan.beam_count"),
            ranges.len(),
            Self::MAX_BEAMS,
        )?;
        self.ranges[..ranges.len()].copy_from_slice(ranges);
        self.ranges[ranges.len()..].fill(0.0);
        self.beam_count = ranges.len() as u32;
        Ok(())
    }

    /// The valid ranges (`beam_count` of them, clamped to the capacity).
    pub fn ranges(&self) -> &[f32] {
        &self.ranges[..(self.beam_count as usize).min(Self::MAX_BEAMS)]
    }

    /// Angle of beam `i` in the sensor frame, radians.
    pub fn angle(&self, i: usize) -> f64 {
        f64::from(self.angle_min) + i as f64 * f64::from(self.angle_increment)
    }

    /// `(angle, range)` of every valid beam.
    pub fn beams(&self) -> impl ExactSizeIterator<Item = (f64, f32)> + '_ {
        self.ranges()
            .iter()
            .enumerate()
            .map(|(i, &r)| (self.angle(i), r))
    }

    /// Whether `r` is a return (`range_min <= r <= range_max`).
    pub fn is_return(&self, r: f32) -> bool {
        (self.range_min..=self.range_max).contains(&r)
    }

    /// Checks geometry and every valid range (see the type's docs for the semantics).
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        let n = self.beam_count as usize;
        check::capacity(f("Scan.beam_count"), n, Self::MAX_BEAMS)?;
        if n == 0 {
            return Err(check::out_of_range(f("Scan.beam_count"), 0.0, ">= 1"));
        }
        check::within(f("Scan.angle_min"), self.angle_min.into(), -TAU, TAU)?;
        check::positive(f("Scan.angle_increment"), self.angle_increment.into())?;
        let span = f64::from(self.angle_increment) * (n - 1) as f64;
        if span > TAU * (1.0 + 1e-4) {
            return Err(MessageError::Inconsistent {
                field: f("Scan.angle_increment"),
                value: self.angle_increment.into(),
                reason: format!("{n} beams span {span} rad, more than a full turn"),
            });
        }
        check::non_negative(f("Scan.range_min"), self.range_min.into())?;
        check::finite(f("Scan.range_max"), self.range_max.into())?;
        if self.range_max <= self.range_min {
            return Err(MessageError::Inconsistent {
                field: f("Scan.range_max"),
                value: self.range_max.into(),
                reason: format!("must be greater than Scan.range_min = {}", self.range_min),
            });
        }
        for (i, &r) in self.ranges().iter().enumerate() {
            if r.is_nan() || r == f32::NEG_INFINITY {
                return Err(MessageError::NotFinite {
                    field: FieldName::at("Scan.ranges", i),
                    value: r.into(),
                });
            }
            if r < 0.0 {
                return Err(check::out_of_range(
                    FieldName::at("Scan.ranges", i),
                    r.into(),
                    ">= 0 or +inf",
                ));
            }
        }
        Ok(())
    }
}

impl Default for Scan {
    /// An empty scan (`beam_count` 0, which does not validate until ranges are set).
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            angle_min: 0.0,
            angle_increment: 0.0,
            range_min: 0.0,
            range_max: 0.0,
            beam_count: 0,
            _reserved: 0,
            ranges: [0.0; Self::MAX_BEAMS],
        }
    }
}

impl fmt::Debug for Scan {
    /// Shows only the valid ranges.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Scan")
            .field("stamps", &self.stamps)
            .field("angle_min", &self.angle_min)
            .field("angle_increment", &self.angle_increment)
            .field("range_min", &self.range_min)
            .field("range_max", &self.range_max)
            .field("beam_count", &self.beam_count)
            .field("ranges", &self.ranges())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(ranges: &[f32]) -> Result<Scan, MessageError> {
        Scan::full_circle(StampChain::default(), 0.12, 3.5, ranges)
    }

    #[test]
    fn full_circle_is_valid() {
        let s = scan(&[1.0; 360]).unwrap();
        assert_eq!(s.ranges().len(), 360);
        assert!((s.angle(90) - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(s.beams().len(), 360);
        // SAFETY: reading the name has no precondition.
        let name = unsafe { <Scan as ZeroCopySend>::type_name() };
        assert_eq!(name, "aifnav::Scan");
    }

    #[test]
    fn inf_and_out_of_range_values_are_allowed() {
        let s = scan(&[f32::INFINITY, 0.0, 0.05, 99.0, 2.0]).unwrap();
        assert!(!s.is_return(f32::INFINITY));
        assert!(!s.is_return(0.05));
        assert!(s.is_return(2.0));
    }

    #[test]
    fn nan_range_names_the_beam() {
        let mut r = [1.0f32; 10];
        r[7] = f32::NAN;
        let e = scan(&r).unwrap_err();
        assert_eq!(e.field(), FieldName::at("Scan.ranges", 7));
        let msg = e.to_string();
        assert!(
            msg.contains("Scan.ranges[7]") && msg.contains("NaN"),
            "{msg}"
        );
    }

    #[test]
    fn negative_ranges_are_rejected() {
        let e = scan(&[1.0, -0.5]).unwrap_err();
        assert!(e.to_string().contains("Scan.ranges[1] = -0.5"), "{e}");
        let e = scan(&[f32::NEG_INFINITY]).unwrap_err();
        assert!(matches!(e, MessageError::NotFinite { .. }), "{e}");
    }

    #[test]
    fn too_many_beams() {
        let e = scan(&vec![1.0; Scan::MAX_BEAMS + 1]).unwrap_err();
        assert!(
            matches!(
                e,
                MessageError::OverCapacity {
                    value: 2049,
                    capacity: 2048,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("Scan.beam_count"));
        // A beam count corrupted past the capacity is caught by validate, not a panic.
        let mut s = scan(&[1.0; 4]).unwrap();
        s.beam_count = 5000;
        assert_eq!(s.ranges().len(), Scan::MAX_BEAMS);
        assert!(matches!(
            s.validate(),
            Err(MessageError::OverCapacity { .. })
        ));
        s.beam_count = 0;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("Scan.beam_count = 0")
        );
    }

    #[test]
    fn inconsistent_geometry() {
        let st = StampChain::default();
        let e = Scan::from_ranges(st, 0.0, 0.0, 0.1, 3.5, &[1.0]).unwrap_err();
        assert!(e.to_string().contains("Scan.angle_increment = 0"), "{e}");
        let e = Scan::from_ranges(st, 0.0, -0.01, 0.1, 3.5, &[1.0]).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Scan.angle_increment"));
        let e = Scan::from_ranges(st, 0.0, 0.1, 3.5, 3.5, &[1.0]).unwrap_err();
        assert!(e.to_string().contains("Scan.range_max = 3.5"), "{e}");
        let e = Scan::from_ranges(st, 0.0, 0.1, 0.1, f32::INFINITY, &[1.0]).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Scan.range_max"));
        let e = Scan::from_ranges(st, f32::NAN, 0.1, 0.1, 3.5, &[1.0]).unwrap_err();
        assert_eq!(e.field(), FieldName::new("Scan.angle_min"));
        // 100 beams at 0.1 rad span 9.9 rad: more than a turn.
        let e = Scan::from_ranges(st, 0.0, 0.1, 0.1, 3.5, &[1.0; 100]).unwrap_err();
        assert!(matches!(e, MessageError::Inconsistent { .. }), "{e}");
    }

    #[test]
    fn set_ranges_zeroes_the_tail() {
        let mut s = scan(&[2.0; 100]).unwrap();
        s.set_ranges(&[1.0; 10]).unwrap();
        assert_eq!(s.beam_count, 10);
        assert!(s.ranges[10..].iter().all(|&r| r == 0.0));
        assert!(format!("{s:?}").contains("beam_count: 10"));
    }
}
