//! Per-heading free distances from a laser scan (SPEC §4, §9).
//!
//! Heading `k` (of `n_headings`) points at `k·2π/n` in the odometry frame (CCW, 0 = +x)
//! and owns the half-open sector `[k·2π/n − π/n, k·2π/n + π/n)`. Beam `i` of a scan points
//! at `robot_yaw + mount_yaw + angle_min + i·angle_increment` in the odometry frame.
//! A sector's free distance is the `percentile` (default 0.1, the 10th percentile) of its
//! valid ranges, with numpy's default (`linear`) interpolation between order statistics.
//!
//! Range rules:
//! - `+inf` (no return) counts as `range_max`;
//! - NaN is dropped, values below `range_min` (including `-inf` and the gateway's `0.0`
//!   for "too close") are dropped, finite values above `range_max` are dropped (not a
//!   valid measurement, REP 117 and `aifnav_messages`' `Scan`);
//! - a sector without any valid beam counts as blocked: free distance 0.
//!
//! **Corridor clearance** (what the perception node uses, [`SectorConfig::from_model`]):
//! with `corridor_half_width > 0` the free distance along a bearing is instead how far a
//! disc of that radius (the robot) can move straight along it before it touches a return:
//! for a beam at angle `δ` off the bearing with range `r`, lateral offset `ℓ = r·sin δ`
//! and along-track `a = r·cos δ`, the disc touches it after `a − √(h² − ℓ²)` when
//! `|ℓ| < h` and `a > 0`; the free distance is `h` plus the minimum of that over all
//! valid beams (so it is measured from the robot centre, like a range)
//! (`+inf` counts as a return at `range_max`), capped at `range_max`, and 0 when no valid
//! beam lies within ±90° of the bearing. A 30° sector's low percentile shrinks a doorway
//! or a corridor narrower than the sector at that distance to the distance of its walls;
//! the corridor does not. With `bearings_per_heading = m` (odd) the output holds `n·m`
//! bearings, bearing `i` at `i·2π/(n·m)`: heading `k`'s own direction is bearing `k·m`
//! and its sector holds bearings `k·m − m/2 ..= k·m + m/2`.

use std::f64::consts::TAU;

use aifnav_config::ModelParams;

use crate::core::error::{PerceptionError, Result};

/// A LaserScan-like input (the fields of `sensor_msgs/LaserScan` that matter here), in
/// the sensor frame: radians, metres.
#[derive(Debug, Clone, Copy)]
pub struct LaserScanRef<'a> {
    pub ranges: &'a [f32],
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
}

/// Sector parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectorConfig {
    /// Headings (sectors) around the robot, default 12.
    pub n_headings: usize,
    /// Which low percentile of a sector's ranges is its free distance, as a fraction in
    /// [0, 1] (default 0.1 = 10th percentile; 0 = minimum).
    pub percentile: f64,
    /// Yaw of the sensor relative to the robot's heading, radians (default 0).
    pub mount_yaw: f64,
    /// Bearings per heading (odd, default 1): the output holds `n_headings ·
    /// bearings_per_heading` values.
    pub bearings_per_heading: usize,
    /// Half-width of the corridor, metres: 0 (default) for the sector percentile, > 0 for
    /// the corridor clearance of a disc of this radius.
    pub corridor_half_width: f64,
}

impl Default for SectorConfig {
    fn default() -> Self {
        Self {
            n_headings: 12,
            percentile: 0.1,
            mount_yaw: 0.0,
            bearings_per_heading: 1,
            corridor_half_width: 0.0,
        }
    }
}

impl SectorConfig {
    /// `n_headings`, `percentile` (`sector_percentile`) and `bearings_per_heading` from the
    /// model parameters; the corridor is the disc the local planner needs to drive
    /// (`base_radius` plus its safety distance, `stop_radius`) or the model's
    /// `robot_radius`, whichever is wider. A passage measured for a thinner disc than the
    /// one control drives passes a door frame that stops the robot: growth then links a
    /// place beyond the door that every move towards fails to reach.
    pub fn from_model(model: &ModelParams, mount_yaw: f64, stop_radius: f64) -> Self {
        Self {
            n_headings: model.n_headings as usize,
            percentile: model.sector_percentile,
            mount_yaw,
            bearings_per_heading: model.bearings_per_heading as usize,
            corridor_half_width: model.robot_radius.max(stop_radius),
        }
    }

    /// Number of output values: `n_headings · bearings_per_heading`.
    pub fn n_bearings(&self) -> usize {
        self.n_headings * self.bearings_per_heading
    }

    fn validate(&self) -> Result<()> {
        if self.n_headings == 0 {
            return Err(PerceptionError::param(
                "n_headings",
                self.n_headings,
                "must be >= 1",
            ));
        }
        if !(0.0..=1.0).contains(&self.percentile) {
            return Err(PerceptionError::param(
                "percentile",
                self.percentile,
                "must be a fraction in [0, 1]",
            ));
        }
        if self.bearings_per_heading == 0 || self.bearings_per_heading.is_multiple_of(2) {
            return Err(PerceptionError::param(
                "bearings_per_heading",
                self.bearings_per_heading,
                "must be odd",
            ));
        }
        if !(self.corridor_half_width.is_finite() && self.corridor_half_width >= 0.0) {
            return Err(PerceptionError::param(
                "corridor_half_width",
                self.corridor_half_width,
                "must be finite and >= 0",
            ));
        }
        if !self.mount_yaw.is_finite() {
            return Err(PerceptionError::param(
                "mount_yaw",
                self.mount_yaw,
                "must be finite",
            ));
        }
        Ok(())
    }
}

/// The heading whose sector contains odometry-frame angle `theta` (radians).
pub fn heading_of_angle(theta: f64, n_headings: usize) -> usize {
    let step = TAU / n_headings as f64;
    ((theta / step + 0.5).floor() as i64).rem_euclid(n_headings as i64) as usize
}

/// The `p`-quantile (fraction in [0, 1]) of `values`, numpy `linear` interpolation:
/// position `p·(n−1)` in the sorted values. Reorders `values`; `None` when empty.
/// Values must not be NaN.
pub fn percentile(values: &mut [f32], p: f64) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let pos = p.clamp(0.0, 1.0) * (n - 1) as f64;
    let lo = pos.floor() as usize;
    let frac = pos - lo as f64;
    let (_, &mut v_lo, rest) = values.select_nth_unstable_by(lo, f32::total_cmp);
    let v_lo = f64::from(v_lo);
    if frac == 0.0 || rest.is_empty() {
        return Some(v_lo);
    }
    let v_hi = f64::from(rest.iter().copied().fold(f32::INFINITY, f32::min));
    Some(v_lo + frac * (v_hi - v_lo))
}

/// Computes free distances, reusing its buffers between scans.
#[derive(Debug, Clone)]
pub struct SectorComputer {
    cfg: SectorConfig,
    buckets: Vec<Vec<f32>>,
    out: Vec<f64>,
    /// `(sin, cos)` of every bearing's direction `b · 2π / n` (the corridor test turns
    /// each beam into every bearing's frame by the angle-difference identities, so a scan
    /// costs one `sin_cos` per beam, not one per beam and bearing).
    bearings: Vec<(f64, f64)>,
}

impl SectorComputer {
    pub fn new(cfg: SectorConfig) -> Result<Self> {
        cfg.validate()?;
        let n = cfg.n_bearings();
        Ok(Self {
            cfg,
            buckets: vec![Vec::new(); n],
            out: vec![0.0; n],
            bearings: (0..n)
                .map(|b| (b as f64 * TAU / n as f64).sin_cos())
                .collect(),
        })
    }

    pub fn config(&self) -> &SectorConfig {
        &self.cfg
    }

    /// Free distance (metres) per bearing `i = 0..n_bearings()` (per heading when
    /// `bearings_per_heading = 1`) for a scan taken at robot yaw `robot_yaw` (radians,
    /// odometry frame).
    pub fn compute(&mut self, scan: &LaserScanRef<'_>, robot_yaw: f64) -> Result<&[f64]> {
        validate_scan(scan)?;
        if !robot_yaw.is_finite() {
            return Err(PerceptionError::param(
                "robot_yaw",
                robot_yaw,
                "must be finite",
            ));
        }
        let n = self.cfg.n_bearings();
        let base = robot_yaw + self.cfg.mount_yaw + f64::from(scan.angle_min);
        let inc = f64::from(scan.angle_increment);
        if self.cfg.corridor_half_width > 0.0 {
            self.corridor(scan, base, inc);
            return Ok(&self.out);
        }
        for b in &mut self.buckets {
            b.clear();
        }
        for (i, &r) in scan.ranges.iter().enumerate() {
            let r = if r == f32::INFINITY {
                scan.range_max // no return: free up to at least range_max
            } else if r >= scan.range_min && r <= scan.range_max {
                r
            } else {
                continue; // NaN, too short (incl. −inf), or finite beyond range_max
            };
            let k = heading_of_angle(base + i as f64 * inc, n);
            self.buckets[k].push(r);
        }
        for (o, b) in self.out.iter_mut().zip(&mut self.buckets) {
            *o = percentile(b, self.cfg.percentile).unwrap_or(0.0);
        }
        Ok(&self.out)
    }
}

impl SectorComputer {
    /// Corridor clearance along every bearing (see the module doc).
    fn corridor(&mut self, scan: &LaserScanRef<'_>, base: f64, inc: f64) {
        let h = self.cfg.corridor_half_width;
        let range_max = f64::from(scan.range_max);
        let n = self.out.len();
        let mut any = vec![false; n];
        self.out.fill(range_max);
        for (i, &r) in scan.ranges.iter().enumerate() {
            let r = if r == f32::INFINITY {
                range_max
            } else if r >= scan.range_min && r <= scan.range_max {
                f64::from(r)
            } else {
                continue;
            };
            let (sa, ca) = (base + i as f64 * inc).sin_cos();
            for (b, (out, &(sb, cb))) in self.out.iter_mut().zip(&self.bearings).enumerate() {
                // sin and cos of (beam angle − bearing).
                let sd = sa * cb - ca * sb;
                let cd = ca * cb + sa * sb;
                if cd > 0.0 {
                    any[b] = true;
                }
                let lateral = r * sd;
                let along = r * cd;
                if along > 0.0 && lateral.abs() < h {
                    // Reported from the robot centre to the obstacle, like a beam's range:
                    // the disc's travel plus its radius.
                    let touch = (along - (h * h - lateral * lateral).sqrt()).max(0.0) + h;
                    if touch < *out {
                        *out = touch;
                    }
                }
            }
        }
        for (o, a) in self.out.iter_mut().zip(any) {
            if !a {
                *o = 0.0;
            }
        }
    }
}

/// One-shot [`SectorComputer::compute`].
pub fn free_distances(
    scan: &LaserScanRef<'_>,
    robot_yaw: f64,
    cfg: SectorConfig,
) -> Result<Vec<f64>> {
    Ok(SectorComputer::new(cfg)?.compute(scan, robot_yaw)?.to_vec())
}

fn validate_scan(scan: &LaserScanRef<'_>) -> Result<()> {
    if !scan.angle_min.is_finite() {
        return Err(PerceptionError::param(
            "angle_min",
            scan.angle_min,
            "must be finite",
        ));
    }
    if !scan.angle_increment.is_finite() {
        return Err(PerceptionError::param(
            "angle_increment",
            scan.angle_increment,
            "must be finite",
        ));
    }
    if !(scan.range_max.is_finite() && scan.range_max > 0.0) {
        return Err(PerceptionError::param(
            "range_max",
            scan.range_max,
            "must be finite and > 0",
        ));
    }
    if !(scan.range_min.is_finite() && scan.range_min >= 0.0 && scan.range_min <= scan.range_max) {
        return Err(PerceptionError::param(
            "range_min",
            scan.range_min,
            "must be finite, >= 0 and <= range_max",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::PI;

    /// One beam per degree: beam `d` at `d + ½` degrees (no beam on a sector border).
    fn scan(ranges: &[f32]) -> LaserScanRef<'_> {
        LaserScanRef {
            ranges,
            angle_min: PI / 360.0,
            angle_increment: PI / 180.0,
            range_min: 0.1,
            range_max: 10.0,
        }
    }

    fn cfg() -> SectorConfig {
        SectorConfig::default()
    }

    #[test]
    fn percentile_matches_numpy_linear() {
        // numpy.percentile([1..=10], 10) = 1.9; 0 → min; 100 → max.
        let mut v: Vec<f32> = (1..=10).map(|x| x as f32).collect();
        v.reverse();
        assert!((percentile(&mut v, 0.1).unwrap() - 1.9).abs() < 1e-12);
        assert_eq!(percentile(&mut v, 0.0), Some(1.0));
        assert_eq!(percentile(&mut v, 1.0), Some(10.0));
        assert_eq!(percentile(&mut [3.0], 0.1), Some(3.0));
        assert_eq!(percentile(&mut [], 0.1), None);
    }

    #[test]
    fn sector_membership_and_headings() {
        assert_eq!(heading_of_angle(0.0, 12), 0);
        assert_eq!(heading_of_angle(14.9f64.to_radians(), 12), 0);
        assert_eq!(heading_of_angle(15.0f64.to_radians() + 1e-9, 12), 1);
        assert_eq!(heading_of_angle(-14.9f64.to_radians(), 12), 0);
        assert_eq!(heading_of_angle(-15.1f64.to_radians(), 12), 11);
        assert_eq!(heading_of_angle(90f64.to_radians(), 12), 3);
        assert_eq!(heading_of_angle(TAU * 5.0 + 0.01, 12), 0);
    }

    #[test]
    fn low_percentile_sees_thin_obstacles() {
        // Sector 3 (90° ± 15°): 26 beams at 5 m and 4 beams (a thin pole) at 1 m.
        let mut r = vec![8.0f32; 360];
        r[75..105].fill(5.0);
        r[88..92].fill(1.0);
        let f = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert_eq!(f[3], 1.0); // the mean would be 4.47
        // 3 beams of 30 are exactly the 10th percentile: numpy interpolates 1 + 0.9·4.
        r[88] = 5.0;
        let f = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert!((f[3] - 4.6).abs() < 1e-9, "{}", f[3]);
        assert_eq!(f[0], 8.0);
        // With the 50th percentile the pole is ignored.
        let median = free_distances(
            &scan(&r),
            0.0,
            SectorConfig {
                percentile: 0.5,
                ..cfg()
            },
        )
        .unwrap();
        assert_eq!(median[3], 5.0);
    }

    #[test]
    fn inf_counts_as_range_max_and_beyond_range_is_dropped() {
        let mut r = vec![f32::INFINITY; 360];
        // Sector 1 (30° ± 15°): half its beams are invalid readings beyond range_max,
        // the rest see nothing.
        r[15..30].fill(25.0);
        let f = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert!(f.iter().all(|&d| d == 10.0), "{f:?}");
        // Only invalid readings: blocked, not free.
        r[15..45].fill(25.0);
        let f = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert_eq!((f[0], f[1], f[2]), (10.0, 0.0, 10.0));
    }

    #[test]
    fn nan_and_below_min_are_dropped_and_empty_sector_is_blocked() {
        let mut r = vec![4.0f32; 360];
        // Sector 0 = beams 345..360 and 0..15: all NaN or too short → blocked.
        for d in (345..360).chain(0..15) {
            r[d] = if d % 2 == 0 { f32::NAN } else { 0.05 };
        }
        r[0] = f32::NEG_INFINITY;
        // Sector 6 (180°): NaN everywhere except two beams at 2 m: NaN is not a zero.
        r[165..195].fill(f32::NAN);
        r[170] = 2.0;
        r[190] = 2.0;
        let f = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert_eq!(f[0], 0.0);
        assert_eq!(f[6], 2.0);
        assert_eq!(f[1], 4.0);
        // A scan without any beam blocks everything.
        let f = free_distances(&scan(&[]), 0.0, cfg()).unwrap();
        assert_eq!(f, vec![0.0; 12]);
    }

    #[test]
    fn robot_and_mount_yaw_rotate_into_the_odometry_frame() {
        // Obstacle at 1 m straight ahead of the sensor (beam angle 0).
        let mut r = vec![6.0f32; 360];
        for d in (355..360).chain(0..6) {
            r[d] = 1.0;
        }
        let at = |yaw: f64, mount: f64| {
            free_distances(
                &scan(&r),
                yaw,
                SectorConfig {
                    mount_yaw: mount,
                    ..cfg()
                },
            )
            .unwrap()
        };
        assert_eq!(at(0.0, 0.0)[0], 1.0);
        // Robot facing +y: the obstacle is at heading 3 (90°).
        let f = at(std::f64::consts::FRAC_PI_2, 0.0);
        assert_eq!((f[3], f[0]), (1.0, 6.0));
        // Sensor mounted backwards on a robot facing +x: obstacle behind, heading 6.
        let f = at(0.0, std::f64::consts::PI);
        assert_eq!((f[6], f[0]), (1.0, 6.0));
        // Both: 90° + 180° = 270° → heading 9.
        assert_eq!(
            at(std::f64::consts::FRAC_PI_2, std::f64::consts::PI)[9],
            1.0
        );
    }

    #[test]
    fn negative_increment_and_partial_fov() {
        // A 180° scan sweeping clockwise from +90° to −90° (sensor frame).
        let n = 181;
        let mut r = vec![3.0f32; n];
        r[0] = 0.5; // beam at +90°
        let s = LaserScanRef {
            ranges: &r,
            angle_min: PI / 2.0,
            angle_increment: -PI / 180.0,
            range_min: 0.1,
            range_max: 10.0,
        };
        let f = free_distances(
            &s,
            0.0,
            SectorConfig {
                percentile: 0.0,
                ..cfg()
            },
        )
        .unwrap();
        assert_eq!(f[3], 0.5);
        assert_eq!(f[0], 3.0);
        // Headings behind the sensor got no beam: blocked.
        assert_eq!(f[6], 0.0);
    }

    /// Ranges (one beam per degree, as [`scan`]) from the origin in a room: a wall along
    /// y = 1 with a doorway at x in [0.8, 1.5], a far wall at y = 5, a circle of 4 m behind.
    fn doorway() -> Vec<f32> {
        (0..360)
            .map(|d| {
                let a = (d as f64 + 0.5).to_radians();
                let (s, c) = a.sin_cos();
                if s <= 0.0 {
                    return 4.0;
                }
                let x = c / s;
                let r = if (0.8..=1.5).contains(&x) {
                    5.0 / s
                } else {
                    1.0 / s
                };
                r.min(10.0) as f32
            })
            .collect()
    }

    #[test]
    fn corridor_passes_a_doorway_at_an_odd_angle_the_sector_percentile_misses() {
        let r = doorway();
        // The 30° sector around heading 1 sees mostly the wall: its percentile is short.
        let sectors = free_distances(&scan(&r), 0.0, cfg()).unwrap();
        assert!(sectors[1] < 2.0, "{sectors:?}");
        let corridor = SectorConfig {
            bearings_per_heading: 5,
            corridor_half_width: 0.2,
            ..cfg()
        };
        let f = free_distances(&scan(&r), 0.0, corridor).unwrap();
        assert_eq!(f.len(), 60);
        // Bearing 7 (42°, in heading 1's sector) goes through the doorway to the far wall
        // (5 / sin 42° = 7.5 m, less where the corridor grazes the frame).
        assert!(f[7] > 5.0, "{f:?}");
        // Heading 1's own direction (30°) and 90° hit the wall at y = 1.
        assert!(f[5] < 2.1 && f[15] < 1.01, "{f:?}");
        // A disc of radius 0.2 cannot pass a doorway narrower than 0.4 m.
        let narrow: Vec<f32> = (0..360)
            .map(|d| {
                let a = (d as f64 + 0.5).to_radians();
                let (s, c) = a.sin_cos();
                if s <= 0.0 {
                    return 4.0;
                }
                let x = c / s;
                (if (1.0..=1.3).contains(&x) {
                    5.0 / s
                } else {
                    1.0 / s
                })
                .min(10.0) as f32
            })
            .collect();
        let f = free_distances(&scan(&narrow), 0.0, corridor).unwrap();
        // Every bearing from 30° to 150° stops at the wall.
        assert!(f[5..=25].iter().all(|&d| d < 2.0), "{f:?}");
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let r = [1.0f32; 4];
        let mut s = scan(&r);
        s.range_max = f32::NAN;
        assert!(free_distances(&s, 0.0, cfg()).is_err());
        let mut s = scan(&r);
        s.range_min = 20.0;
        assert!(free_distances(&s, 0.0, cfg()).is_err());
        assert!(free_distances(&scan(&r), f64::INFINITY, cfg()).is_err());
        assert!(
            SectorComputer::new(SectorConfig {
                n_headings: 0,
                ..cfg()
            })
            .is_err()
        );
        assert!(
            SectorComputer::new(SectorConfig {
                percentile: 10.0,
                ..cfg()
            })
            .is_err()
        );
        let m = ModelParams::default();
        let c = SectorConfig::from_model(&m, 0.0, 0.0);
        assert_eq!((c.n_headings, c.percentile), (12, 0.1));
        assert_eq!(c.corridor_half_width, m.robot_radius);
        // The corridor is the wider of the model's margin and the disc control drives.
        let wide = SectorConfig::from_model(&m, 0.0, m.robot_radius + 0.12);
        assert_eq!(wide.corridor_half_width, m.robot_radius + 0.12);
    }
}
