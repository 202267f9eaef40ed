//! A tiny 2D world for the tests: segments and discs, a ray-cast lidar that honours the
//! mount, and a unicycle integrator.

#![allow(dead_code)]

use std::f64::consts::TAU;

use aifnav_config::LidarParams;
use aifnav_messages::{Scan, StampChain};

#[derive(Debug, Clone, Default)]
pub struct World {
    /// `[x0, y0, x1, y1]`.
    pub segments: Vec<[f64; 4]>,
    /// `[cx, cy, r]`.
    pub discs: Vec<[f64; 3]>,
}

impl World {
    pub fn empty() -> Self {
        Self::default()
    }

    pub fn wall(mut self, x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        self.segments.push([x0, y0, x1, y1]);
        self
    }

    pub fn disc(mut self, cx: f64, cy: f64, r: f64) -> Self {
        self.discs.push([cx, cy, r]);
        self
    }

    /// Distance along the ray from `(ox, oy)` at angle `a` to the first hit, if any.
    pub fn raycast(&self, ox: f64, oy: f64, a: f64) -> Option<f64> {
        let (dx, dy) = (a.cos(), a.sin());
        let mut best: Option<f64> = None;
        let mut take = |t: f64| {
            if t > 1e-9 && best.is_none_or(|b| t < b) {
                best = Some(t);
            }
        };
        for &[x0, y0, x1, y1] in &self.segments {
            let (ex, ey) = (x1 - x0, y1 - y0);
            let den = dx * ey - dy * ex;
            if den.abs() < 1e-12 {
                continue;
            }
            let (wx, wy) = (x0 - ox, y0 - oy);
            let t = (wx * ey - wy * ex) / den;
            let u = (wx * dy - wy * dx) / den;
            if (0.0..=1.0).contains(&u) {
                take(t);
            }
        }
        for &[cx, cy, r] in &self.discs {
            let (fx, fy) = (ox - cx, oy - cy);
            let b = fx * dx + fy * dy;
            let c = fx * fx + fy * fy - r * r;
            let disc = b * b - c;
            if disc >= 0.0 {
                let s = disc.sqrt();
                take(-b - s);
                take(-b + s);
            }
        }
        best
    }

    /// Smallest distance from `(x, y)` to any obstacle surface.
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        let mut best = f64::INFINITY;
        for &[x0, y0, x1, y1] in &self.segments {
            let (ex, ey) = (x1 - x0, y1 - y0);
            let len2 = ex * ex + ey * ey;
            let u = if len2 > 0.0 {
                (((x - x0) * ex + (y - y0) * ey) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((x - (x0 + u * ex)).hypot(y - (y0 + u * ey)));
        }
        for &[cx, cy, r] in &self.discs {
            best = best.min((x - cx).hypot(y - cy) - r);
        }
        best
    }

    /// The scan a lidar with `lidar`'s mount and `beams` beams sees from `pose`.
    pub fn scan(
        &self,
        pose: (f64, f64, f64),
        lidar: &LidarParams,
        beams: usize,
        sensor_ns: u64,
    ) -> Scan {
        let (x, y, yaw) = pose;
        let sx = x + lidar.mount_x * yaw.cos();
        let sy = y + lidar.mount_x * yaw.sin();
        let inc = TAU / beams as f64;
        let ranges: Vec<f32> = (0..beams)
            .map(|i| {
                let a = yaw + lidar.mount_yaw + i as f64 * inc;
                match self.raycast(sx, sy, a) {
                    Some(r) if r <= lidar.range_max => r as f32,
                    _ => f32::INFINITY,
                }
            })
            .collect();
        Scan::full_circle(
            StampChain::ingest(sensor_ns, aifnav_runtime::now_ns()),
            lidar.range_min as f32,
            lidar.range_max as f32,
            &ranges,
        )
        .expect("test scan is valid")
    }
}

/// Unicycle integration of `(linear, angular)` over `dt` (exact arc).
pub fn integrate(pose: (f64, f64, f64), cmd: (f64, f64), dt: f64) -> (f64, f64, f64) {
    let (x, y, yaw) = pose;
    let (v, w) = cmd;
    if w.abs() < 1e-9 {
        (x + v * dt * yaw.cos(), y + v * dt * yaw.sin(), yaw)
    } else {
        let yaw2 = yaw + w * dt;
        (
            x + v / w * (yaw2.sin() - yaw.sin()),
            y - v / w * (yaw2.cos() - yaw.cos()),
            yaw2,
        )
    }
}
