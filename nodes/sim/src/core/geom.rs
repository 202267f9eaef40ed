//! Planar geometry: poses, angle wrapping, and box obstacles (oriented rectangles) with the
//! ray and circle tests the simulator needs.
//!
//! Conventions (ROS REP 103): metres and radians, x forward / right on the map, y left / up,
//! yaw counter-clockwise from +x.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Wraps an angle to (-π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if (-PI..=PI).contains(&a) && a != -PI {
        return a;
    }
    let mut r = a.rem_euclid(2.0 * PI); // [0, 2π)
    if r > PI {
        r -= 2.0 * PI;
    }
    r
}

/// A planar pose (x, y in metres, yaw in radians, CCW from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 { x, y, yaw }
    }

    /// All three components finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// `self ⊕ other`: `other` expressed in the frame of `self`, returned in the parent frame.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.yaw.sin_cos();
        Pose2 {
            x: self.x + c * other.x - s * other.y,
            y: self.y + s * other.x + c * other.y,
            yaw: wrap_angle(self.yaw + other.yaw),
        }
    }

    /// The inverse transform, so that `p.compose(&p.inverse())` is the identity.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.yaw.sin_cos();
        Pose2 {
            x: -(c * self.x + s * self.y),
            y: -(-s * self.x + c * self.y),
            yaw: wrap_angle(-self.yaw),
        }
    }

    /// `self⁻¹ ⊕ other`: the pose of `other` seen from `self`.
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Maps a point from this pose's frame into the parent frame.
    pub fn transform_point(&self, px: f64, py: f64) -> (f64, f64) {
        let (s, c) = self.yaw.sin_cos();
        (self.x + c * px - s * py, self.y + s * px + c * py)
    }

    /// Maps a point from the parent frame into this pose's frame.
    pub fn inverse_transform_point(&self, px: f64, py: f64) -> (f64, f64) {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (px - self.x, py - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// Euclidean distance between the positions.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

fn default_box_height() -> f64 {
    1.0
}

/// A box obstacle: a rectangle of `size_x` × `size_y` metres centred on `pose` (its sides
/// along the pose's axes), `height` metres tall (used by the panorama only; the lidar plane
/// is always below the top). Boxes block the robot and the lidar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxObstacle {
    pub pose: Pose2,
    pub size_x: f64,
    pub size_y: f64,
    #[serde(default = "default_box_height")]
    pub height: f64,
}

/// Where a ray hits a box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxHit {
    /// Distance along the (unit) ray, metres.
    pub t: f64,
    /// Face hit: 0 = +x, 1 = -x, 2 = +y, 3 = -y (in the box frame).
    pub face: u8,
    /// Position of the hit along the face, metres from the face's start corner.
    pub along: f64,
}

impl BoxObstacle {
    /// An oriented box centred at (x, y), rotated by `yaw`, 1 m tall.
    pub fn new(x: f64, y: f64, yaw: f64, size_x: f64, size_y: f64) -> Self {
        BoxObstacle {
            pose: Pose2::new(x, y, yaw),
            size_x,
            size_y,
            height: 1.0,
        }
    }

    /// An axis-aligned box from its corners (any order), 1 m tall.
    pub fn axis_aligned(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        BoxObstacle::new(
            0.5 * (x0 + x1),
            0.5 * (y0 + y1),
            0.0,
            (x1 - x0).abs(),
            (y1 - y0).abs(),
        )
    }

    /// The same box with another height.
    pub fn with_height(mut self, height: f64) -> Self {
        self.height = height;
        self
    }

    /// Checks the box is finite with positive sizes; returns the offending field.
    pub fn validate(&self) -> Result<(), (&'static str, f64)> {
        for (name, v) in [
            ("pose.x", self.pose.x),
            ("pose.y", self.pose.y),
            ("pose.yaw", self.pose.yaw),
        ] {
            if !v.is_finite() {
                return Err((name, v));
            }
        }
        for (name, v) in [
            ("size_x", self.size_x),
            ("size_y", self.size_y),
            ("height", self.height),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((name, v));
            }
        }
        Ok(())
    }

    /// Half extents.
    #[inline]
    fn half(&self) -> (f64, f64) {
        (0.5 * self.size_x, 0.5 * self.size_y)
    }

    /// The four corners in world coordinates (CCW).
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (hx, hy) = self.half();
        [
            self.pose.transform_point(-hx, -hy),
            self.pose.transform_point(hx, -hy),
            self.pose.transform_point(hx, hy),
            self.pose.transform_point(-hx, hy),
        ]
    }

    /// Whether the point lies inside (or on) the box.
    pub fn contains(&self, px: f64, py: f64) -> bool {
        let (lx, ly) = self.pose.inverse_transform_point(px, py);
        let (hx, hy) = self.half();
        lx.abs() <= hx && ly.abs() <= hy
    }

    /// Whether a disc of radius `r` at (cx, cy) overlaps the box's interior (touching is
    /// not overlapping).
    #[inline]
    pub fn overlaps_circle(&self, cx: f64, cy: f64, r: f64) -> bool {
        let (lx, ly) = self.pose.inverse_transform_point(cx, cy);
        let (hx, hy) = self.half();
        let dx = (lx.abs() - hx).max(0.0);
        let dy = (ly.abs() - hy).max(0.0);
        dx * dx + dy * dy < r * r
    }

    /// The first hit of the ray `origin + t·dir` (`dir` a unit vector) with the box surface
    /// for `t >= 0`. A ray starting inside the box does not hit it.
    pub fn ray_hit(&self, ox: f64, oy: f64, dx: f64, dy: f64) -> Option<BoxHit> {
        let (lx, ly) = self.pose.inverse_transform_point(ox, oy);
        let (s, c) = self.pose.yaw.sin_cos();
        let ldx = c * dx + s * dy;
        let ldy = -s * dx + c * dy;
        let (hx, hy) = self.half();
        if lx.abs() < hx && ly.abs() < hy {
            return None;
        }
        let mut t_enter = f64::NEG_INFINITY;
        let mut t_exit = f64::INFINITY;
        let mut face = 0u8;
        // slab x
        if ldx.abs() < 1e-15 {
            if lx.abs() > hx {
                return None;
            }
        } else {
            let inv = 1.0 / ldx;
            let (t0, t1) = ((-hx - lx) * inv, (hx - lx) * inv);
            let (tn, tf, f) = if t0 < t1 {
                (t0, t1, 1u8)
            } else {
                (t1, t0, 0u8)
            };
            if tn > t_enter {
                t_enter = tn;
                face = f;
            }
            t_exit = t_exit.min(tf);
        }
        // slab y
        if ldy.abs() < 1e-15 {
            if ly.abs() > hy {
                return None;
            }
        } else {
            let inv = 1.0 / ldy;
            let (t0, t1) = ((-hy - ly) * inv, (hy - ly) * inv);
            let (tn, tf, f) = if t0 < t1 {
                (t0, t1, 3u8)
            } else {
                (t1, t0, 2u8)
            };
            if tn > t_enter {
                t_enter = tn;
                face = f;
            }
            t_exit = t_exit.min(tf);
        }
        if t_enter > t_exit || t_enter < 0.0 {
            return None;
        }
        let hx_ = lx + t_enter * ldx;
        let hy_ = ly + t_enter * ldy;
        let along = match face {
            0 | 1 => hy_ + hy,
            _ => hx_ + hx,
        };
        Some(BoxHit {
            t: t_enter,
            face,
            along,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn compose_inverse() {
        let a = Pose2::new(1.0, 2.0, 0.7);
        let b = Pose2::new(-0.3, 0.5, -2.0);
        let ab = a.compose(&b);
        let back = a.between(&ab);
        assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
        assert!((wrap_angle(back.yaw - b.yaw)).abs() < 1e-12);
        let id = a.compose(&a.inverse());
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.yaw.abs() < 1e-12);
    }

    #[test]
    fn box_ray_and_circle() {
        let b = BoxObstacle::axis_aligned(2.0, -1.0, 3.0, 1.0);
        let h = b.ray_hit(0.0, 0.0, 1.0, 0.0).unwrap();
        assert!((h.t - 2.0).abs() < 1e-12);
        assert_eq!(h.face, 1);
        assert!((h.along - 1.0).abs() < 1e-12);
        assert!(b.ray_hit(0.0, 0.0, -1.0, 0.0).is_none());
        assert!(b.ray_hit(2.5, 0.0, 1.0, 0.0).is_none(), "inside");
        assert!(b.overlaps_circle(1.85, 0.0, 0.2));
        assert!(!b.overlaps_circle(1.75, 0.0, 0.2));
        // rotated 45°: the corner points at the origin
        let r = BoxObstacle::new(3.0, 0.0, PI / 4.0, 1.0, 1.0);
        let h = r.ray_hit(0.0, 0.0, 1.0, 0.0).unwrap();
        assert!((h.t - (3.0 - 0.5 * 2f64.sqrt())).abs() < 1e-9);
    }
}
