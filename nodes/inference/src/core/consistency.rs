//! Scan-to-scan consistency (SPEC §6, "the transition surprising"): whether this step's
//! lidar can have been measured where the odometry says the robot went since the
//! previous step's.
//!
//! Each scan is the step's free distances ([`crate::core::model::StepInput::free_distance`]):
//! per bearing, how far a disc of the robot's radius can move before it touches a return.
//! A free distance short of the range is a **return**: something stands about there, on
//! the bearing's line. Two scans a motion `d` apart (the odometry's displacement) agree
//! when no return of either lies well inside the free floor of the other: a return `P`
//! of the previous scan, seen from the current pose at `Q = P − d`, must not be passed by
//! the current bearing towards it by more than a tolerance, and the same the other way
//! round. A moved box, a person walking by or a lidar fault contradicts a few bearings; a
//! robot carried elsewhere without its odometry knowing (kidnapped) contradicts most of
//! the ones that overlap. No map is involved, so the check is as good in a place seen
//! once as in one seen a hundred times, and the odometry's slow drift does not enter it.

use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The contradicted share of the checked returns at which the agent concludes it was
/// moved without its odometry knowing. Measured (25 December, in process: seeds 1 and 2
/// on the shipped worlds with both lidars, and the moved-box and odometry-drift
/// scenarios, 3,543 steps): at most 0.11 in a step with 24 or more returns checked; 0.24
/// in the hallucinating-lidar scenario (a 63° sector reading maximum range through
/// walls); 0.38 and 0.42 at the two kidnappings.
pub(crate) const LOST_SHARE: f64 = 0.3;
/// Returns checked at least, for the share to decide anything (a scan pair in open floor,
/// or a step that hardly moved past a few returns, says little).
pub(crate) const LOST_MIN_CHECKED: u32 = 24;
/// How far past a return, beyond the robot's radius, the other scan may see free floor
/// before it counts as a contradiction, metres (the bearings are 6° apart, and the
/// odometry errs over one step).
pub(crate) const TOLERANCE_PAST_RADIUS: f64 = 0.25;

/// The previous step's scan, kept by the model (and in its snapshot) for the next
/// step's check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct LastScan {
    pub free: Vec<f64>,
    pub offset: f64,
    pub range: f64,
}

impl LastScan {
    pub fn frame(&self) -> ScanFrame<'_> {
        ScanFrame {
            free: &self.free,
            offset: self.offset,
            range: self.range,
        }
    }
}

/// One step's scan, and how its bearings lie in the odometry frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScanFrame<'a> {
    /// Free distance per bearing, bearing `i` at `i·2π/n` in the agent's frame (`+inf`
    /// for no return; never NaN).
    pub free: &'a [f64],
    /// The heading offset the bearings were computed with (odometry yaw minus the
    /// agent's yaw): bearing `i` points at `i·2π/n + offset` in the odometry frame.
    pub offset: f64,
    /// The lidar's range: a free distance this close to it is no return.
    pub range: f64,
}

/// How a scan pair compares: the returns checked and those contradicted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Consistency {
    /// Returns of either scan that lie in the other's view (beyond the robot's own disc,
    /// short of its range).
    pub checked: u32,
    /// Of those, the ones the other scan sees free floor well past.
    pub contradicted: u32,
}

impl Consistency {
    /// The contradicted share of the checked returns (0 when none was checked).
    pub fn share(&self) -> f64 {
        if self.checked == 0 {
            0.0
        } else {
            f64::from(self.contradicted) / f64::from(self.checked)
        }
    }

    /// Whether the two scans cannot have been measured a step apart as the odometry
    /// says ([`LOST_SHARE`] of at least [`LOST_MIN_CHECKED`] returns contradicted).
    pub fn says_moved_elsewhere(&self) -> bool {
        self.checked >= LOST_MIN_CHECKED && self.share() >= LOST_SHARE
    }
}

/// A free distance this far short of the range counts as a return, metres.
const RETURN_MARGIN: f64 = 0.3;

/// Compares two scans whose poses are `delta` apart (the odometry's displacement from
/// `prev` to `cur`, in the odometry frame). `radius` is the robot's; `tolerance` how far
/// past a return the other scan may see free floor before it counts as a contradiction
/// (the return's place is known to about the robot's radius across its bearing, and the
/// odometry's error over one step adds to it).
pub(crate) fn compare(
    prev: &ScanFrame<'_>,
    cur: &ScanFrame<'_>,
    delta: Vector2<f64>,
    radius: f64,
    tolerance: f64,
) -> Consistency {
    let mut c = Consistency::default();
    one_way(prev, cur, -delta, radius, tolerance, &mut c);
    one_way(cur, prev, delta, radius, tolerance, &mut c);
    c
}

/// The returns of `from` looked at from `to`: a point `P` of `from` (from its pose) is at
/// `P + shift` from `to`'s pose.
fn one_way(
    from: &ScanFrame<'_>,
    to: &ScanFrame<'_>,
    shift: Vector2<f64>,
    radius: f64,
    tolerance: f64,
    c: &mut Consistency,
) {
    let (nf, nt) = (from.free.len(), to.free.len());
    if nf == 0 || nt == 0 {
        return;
    }
    let rot = Rotation2::new(from.offset);
    for (i, &f) in from.free.iter().enumerate() {
        if !(f.is_finite() && f > radius && f < from.range - RETURN_MARGIN) {
            continue;
        }
        let a = i as f64 * TAU / nf as f64;
        let p = rot * Vector2::new(a.cos(), a.sin()) * f + shift;
        let d = p.norm();
        if d <= radius + tolerance || d >= to.range - RETURN_MARGIN {
            continue;
        }
        // The bearing of `to` nearest the point, in `to`'s agent frame.
        let b = (p.y.atan2(p.x) - to.offset).rem_euclid(TAU);
        let j = (b / TAU * nt as f64).round() as usize % nt;
        // `+inf` (no return) is free floor to the range; the model refuses NaN.
        let seen = to.free[j];
        c.checked += 1;
        if seen > d + tolerance {
            c.contradicted += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The free distances a disc-less robot measures at `at` in a square room of half
    /// widths `hx` × `hy` centred on the origin (the distance to the walls along each
    /// bearing).
    fn room(at: Vector2<f64>, (hx, hy): (f64, f64), n: usize, range: f64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let a = i as f64 * TAU / n as f64;
                let (dx, dy) = (a.cos(), a.sin());
                let tx = if dx > 1e-12 {
                    (hx - at.x) / dx
                } else if dx < -1e-12 {
                    (-hx - at.x) / dx
                } else {
                    f64::INFINITY
                };
                let ty = if dy > 1e-12 {
                    (hy - at.y) / dy
                } else if dy < -1e-12 {
                    (-hy - at.y) / dy
                } else {
                    f64::INFINITY
                };
                tx.min(ty).min(range)
            })
            .collect()
    }

    fn frame(free: &[f64], range: f64) -> ScanFrame<'_> {
        ScanFrame {
            free,
            offset: 0.0,
            range,
        }
    }

    #[test]
    fn two_scans_of_one_room_agree_and_a_scan_of_another_place_does_not() {
        let (n, range) = (60, 3.5);
        let a = Vector2::new(-0.5, 0.0);
        let b = Vector2::new(0.5, 0.3);
        let sa = room(a, (1.5, 1.5), n, range);
        let sb = room(b, (1.5, 1.5), n, range);
        let same = compare(&frame(&sa, range), &frame(&sb, range), b - a, 0.0, 0.3);
        assert!(same.checked >= 40, "{same:?}");
        assert_eq!(same.contradicted, 0, "{same:?}");
        // The same second scan, but the odometry says the robot went 1.2 m elsewhere.
        let wrong = compare(
            &frame(&sa, range),
            &frame(&sb, range),
            Vector2::new(-0.2, -1.0),
            0.0,
            0.3,
        );
        assert!(wrong.share() > 0.3, "{wrong:?}");
    }

    #[test]
    fn a_rotated_frame_is_the_same_scan() {
        // An oblong room measured with the agent's frame turned by a quarter turn: the
        // bearings are shifted by 15 of 60, and with that offset the scans agree.
        let (n, range) = (60, 3.5);
        let a = Vector2::new(0.2, -0.1);
        let s = room(a, (1.4, 0.8), n, range);
        let turned: Vec<f64> = (0..n).map(|i| s[(i + 15) % n]).collect();
        let prev = frame(&s, range);
        let cur = ScanFrame {
            free: &turned,
            offset: TAU / 4.0,
            range,
        };
        let c = compare(&prev, &cur, Vector2::zeros(), 0.0, 0.3);
        assert!(c.checked >= 40 && c.contradicted == 0, "{c:?}");
        // Read with the wrong offset, they disagree.
        let wrong = compare(&prev, &frame(&turned, range), Vector2::zeros(), 0.0, 0.3);
        assert!(wrong.share() > 0.3, "{wrong:?}");
    }

    #[test]
    fn open_floor_checks_nothing() {
        let free = vec![3.5; 60];
        let c = compare(
            &frame(&free, 3.5),
            &frame(&free, 3.5),
            Vector2::new(1.0, 0.0),
            0.2,
            0.3,
        );
        assert_eq!(c, Consistency::default());
        assert_eq!(c.share(), 0.0);
    }
}
