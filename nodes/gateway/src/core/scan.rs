//! `sensor_msgs/LaserScan` → the stack's [`Scan`].
//!
//! Ranges follow REP 117: `+inf` is "no return" and passes through; NaN (an invalid
//! measurement) and `-inf` (too close to measure) become `0.0`, which the stack reads as
//! "not a measurement, ignore the beam" (below `range_min`). A negative finite range is
//! malformed and rejects the scan. A scan that sweeps clockwise (negative increment with
//! `angle_max < angle_min`) is reversed into the stack's counter-clockwise order.

use aifnav_messages::{FieldName, Scan, StampChain};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::sensor_msgs::LaserScan;

/// How scans are checked.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanConfig {
    /// The `header.frame_id` scans must have; `None` accepts any.
    pub frame_id: Option<String>,
}

/// Counts of beams mapped on the way (not errors).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// NaN or `-inf` ranges turned into `0.0`.
    pub invalid_beams: usize,
    /// Whether the scan was reversed from clockwise order.
    pub reversed: bool,
}

/// Translates `ros` into `out` (every field of `out` is written on success; on error `out`
/// is unspecified). `now_ns` is the ingest stamp.
pub fn scan_into(
    ros: &LaserScan,
    cfg: &ScanConfig,
    now_ns: u64,
    out: &mut Scan,
) -> Result<ScanStats, Rejection> {
    let f = FieldName::new;
    check::frame(
        f("LaserScan.header.frame_id"),
        &ros.header.frame_id,
        cfg.frame_id.as_deref(),
    )?;
    let sensor_ns = check::stamp(f("LaserScan.header.stamp"), ros.header.stamp)?;
    let angle_min = check::finite(f("LaserScan.angle_min"), ros.angle_min.into())?;
    let angle_max = check::finite(f("LaserScan.angle_max"), ros.angle_max.into())?;
    let inc = check::finite(f("LaserScan.angle_increment"), ros.angle_increment.into())?;
    let range_min = check::finite(f("LaserScan.range_min"), ros.range_min.into())?;
    let range_max = check::finite(f("LaserScan.range_max"), ros.range_max.into())?;
    check_range_limits(range_min, range_max)?;
    let n = ros.ranges.len();
    check_beam_count(n)?;
    let last = check_angles(angle_min, angle_max, inc, n)?;
    let reversed = inc < 0.0;
    let (start, step) = if reversed {
        (last, -inc)
    } else {
        (angle_min, inc)
    };

    let mut stats = ScanStats {
        invalid_beams: 0,
        reversed,
    };
    let mut write = |i: usize, r: f32| -> Result<f32, Rejection> {
        if r.is_nan() || r == f32::NEG_INFINITY {
            stats.invalid_beams += 1;
            Ok(0.0)
        } else if r < 0.0 {
            Err(Rejection::OutOfRange {
                field: FieldName::at("LaserScan.ranges", i),
                value: r.into(),
                expected: ">= 0, +inf, -inf or NaN",
            })
        } else {
            Ok(r)
        }
    };
    for (j, slot) in out.ranges[..n].iter_mut().enumerate() {
        let i = if reversed { n - 1 - j } else { j };
        *slot = write(i, ros.ranges[i])?;
    }
    out.ranges[n..].fill(0.0);
    out.beam_count = n as u32;
    out.stamps = StampChain {
        sensor_ns,
        ingest_ns: now_ns,
        ..StampChain::default()
    };
    out.angle_min = start as f32;
    out.angle_increment = step as f32;
    out.range_min = ros.range_min;
    out.range_max = ros.range_max;
    out._reserved = 0;
    out.validate()?;
    Ok(stats)
}

/// `range_min` is at least 0 and below `range_max`.
fn check_range_limits(range_min: f64, range_max: f64) -> Result<(), Rejection> {
    if range_min < 0.0 {
        return Err(Rejection::OutOfRange {
            field: FieldName::new("LaserScan.range_min"),
            value: range_min,
            expected: ">= 0",
        });
    }
    if range_min >= range_max {
        return Err(Rejection::RangeOrder {
            field: FieldName::new("LaserScan.range_min"),
            range_min,
            range_max,
        });
    }
    Ok(())
}

/// At least one range, and no more than a [`Scan`] holds.
fn check_beam_count(n: usize) -> Result<(), Rejection> {
    if n == 0 {
        return Err(Rejection::OutOfRange {
            field: FieldName::new("LaserScan.ranges"),
            value: 0.0,
            expected: "at least one range",
        });
    }
    if n > Scan::MAX_BEAMS {
        return Err(Rejection::OverCapacity {
            field: FieldName::new("LaserScan.ranges"),
            value: n,
            capacity: Scan::MAX_BEAMS,
        });
    }
    Ok(())
}

/// The angle increment is not 0, agrees in sign with the sweep, and `n` beams from
/// `angle_min` end near `angle_max`; returns the last beam's angle.
fn check_angles(angle_min: f64, angle_max: f64, inc: f64, n: usize) -> Result<f64, Rejection> {
    let increment_field = FieldName::new("LaserScan.angle_increment");
    if inc == 0.0 {
        return Err(Rejection::AngleIncrement {
            field: increment_field,
            value: inc,
            reason: "must not be 0".into(),
        });
    }
    let sweep = angle_max - angle_min;
    if n > 1 && sweep != 0.0 && sweep.signum() != inc.signum() {
        return Err(Rejection::AngleIncrement {
            field: increment_field,
            value: inc,
            reason: format!("its sign disagrees with angle_max - angle_min = {sweep}"),
        });
    }
    // The last beam should lie near angle_max; drivers differ by about one increment.
    let last = angle_min + (n - 1) as f64 * inc;
    if n > 1 && (last - angle_max).abs() > 1.5 * inc.abs() + 1e-3 {
        return Err(Rejection::Inconsistent {
            field: increment_field,
            value: inc,
            reason: format!(
                "{n} beams from angle_min = {angle_min} end at {last}, not near angle_max = {angle_max}"
            ),
        });
    }
    Ok(last)
}

/// [`scan_into`] a fresh [`Scan`].
pub fn translate_scan(
    ros: &LaserScan,
    cfg: &ScanConfig,
    now_ns: u64,
) -> Result<(Box<Scan>, ScanStats), Rejection> {
    let mut out = Box::new(Scan::default());
    let stats = scan_into(ros, cfg, now_ns, &mut out)?;
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use std::f32::consts::PI;

    use super::*;
    use crate::core::RejectKind;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::std_msgs::Header;

    pub(crate) fn laser(n: usize) -> LaserScan {
        let inc = 2.0 * PI / n as f32;
        LaserScan {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 500,
                },
                frame_id: "base_scan".into(),
            },
            angle_min: 0.0,
            angle_max: inc * (n - 1) as f32,
            angle_increment: inc,
            time_increment: 0.0,
            scan_time: 0.2,
            range_min: 0.12,
            range_max: 3.5,
            ranges: (0..n).map(|i| 0.5 + i as f32 * 0.01).collect(),
            intensities: vec![],
        }
    }

    #[test]
    fn translates_a_full_scan() {
        let ros = laser(360);
        let (s, stats) = translate_scan(&ros, &ScanConfig::default(), 99).unwrap();
        assert_eq!(s.beam_count, 360);
        assert_eq!(s.ranges(), &ros.ranges[..]);
        assert_eq!(s.stamps.sensor_ns, 12_000_000_500);
        assert_eq!(s.stamps.ingest_ns, 99);
        assert_eq!(s.range_min, 0.12);
        assert_eq!(stats, ScanStats::default());
    }

    #[test]
    fn rep117_specials() {
        let mut ros = laser(4);
        ros.ranges = vec![f32::NAN, f32::NEG_INFINITY, f32::INFINITY, 1.0];
        let (s, stats) = translate_scan(&ros, &ScanConfig::default(), 1).unwrap();
        assert_eq!(s.ranges(), &[0.0, 0.0, f32::INFINITY, 1.0]);
        assert_eq!(stats.invalid_beams, 2);
        ros.ranges[3] = -0.5;
        let e = translate_scan(&ros, &ScanConfig::default(), 1).unwrap_err();
        assert_eq!(e.field(), FieldName::at("LaserScan.ranges", 3));
        assert!(e.to_string().contains("LaserScan.ranges[3] = -0.5"), "{e}");
    }

    #[test]
    fn clockwise_scans_are_reversed() {
        let mut ros = laser(4);
        ros.angle_min = 1.0;
        ros.angle_increment = -0.1;
        ros.angle_max = 0.7;
        ros.ranges = vec![1.0, 2.0, 3.0, 4.0];
        let (s, stats) = translate_scan(&ros, &ScanConfig::default(), 1).unwrap();
        assert!(stats.reversed);
        assert_eq!(s.ranges(), &[4.0, 3.0, 2.0, 1.0]);
        assert!((s.angle_min - 0.7).abs() < 1e-6);
        assert!((s.angle_increment - 0.1).abs() < 1e-6);
        // Beam 0 of the original (at 1.0 rad) is the last one now, still at 1.0 rad.
        assert!((s.angle(3) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn malformed_scans_are_rejected_by_kind() {
        let cfg = ScanConfig::default();
        type Mutation = Box<dyn Fn(&mut LaserScan)>;
        let cases: Vec<(Mutation, RejectKind, &str)> = vec![
            (
                Box::new(|s| s.range_min = 5.0),
                RejectKind::RangeOrder,
                "LaserScan.range_min = 5",
            ),
            (
                Box::new(|s| s.angle_increment = 0.0),
                RejectKind::AngleIncrement,
                "LaserScan.angle_increment = 0",
            ),
            (
                Box::new(|s| s.angle_increment = -s.angle_increment),
                RejectKind::AngleIncrement,
                "sign disagrees",
            ),
            (
                Box::new(|s| s.angle_max = f32::NAN),
                RejectKind::NotFinite,
                "LaserScan.angle_max = NaN",
            ),
            (
                Box::new(|s| s.range_max = f32::INFINITY),
                RejectKind::NotFinite,
                "LaserScan.range_max = inf",
            ),
            (
                Box::new(|s| s.ranges = vec![1.0; Scan::MAX_BEAMS + 1]),
                RejectKind::OverCapacity,
                "LaserScan.ranges = 2049",
            ),
            (
                Box::new(|s| s.header.stamp.nanosec = 1_000_000_000),
                RejectKind::BadStamp,
                "LaserScan.header.stamp",
            ),
            (
                Box::new(|s| s.angle_max = 0.5),
                RejectKind::Inconsistent,
                "not near angle_max",
            ),
        ];
        for (mutate, kind, text) in cases {
            let mut ros = laser(360);
            mutate(&mut ros);
            let e = translate_scan(&ros, &cfg, 1).unwrap_err();
            assert_eq!(e.kind(), kind, "{e}");
            assert!(e.to_string().contains(text), "{e} lacks {text}");
        }
    }

    #[test]
    fn frame_is_checked_when_configured() {
        let cfg = ScanConfig {
            frame_id: Some("laser".into()),
        };
        let e = translate_scan(&laser(10), &cfg, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::FrameMismatch);
        assert!(e.to_string().contains("\"base_scan\""), "{e}");
        let mut ros = laser(10);
        ros.header.frame_id = "laser".into();
        translate_scan(&ros, &cfg, 1).unwrap();
    }
}
