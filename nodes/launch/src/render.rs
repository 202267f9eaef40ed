//! Pictures of a run: the cognitive map over the occupancy map (the paper's map figure),
//! and coverage against distance.

use aifnav_inference::{Model, StateStatus};
use aifnav_sim::map::{CellState, OccupancyGrid};
use image::{Rgb, RgbImage};

/// Pixels per map cell in `map.png`.
const SCALE: u32 = 2;

/// A rigid transform from the agent's (odometry) frame into the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOrigin {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl FrameOrigin {
    pub fn apply(&self, p: [f64; 2]) -> (f64, f64) {
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        (self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1])
    }
}

/// A fixed, distinct colour per observation id (same id, same colour).
pub fn observation_colour(o: u32) -> Rgb<u8> {
    let h = o.wrapping_mul(2_654_435_761).rotate_left(13) ^ 0x9E37_79B9;
    let hue = (h % 360) as f64;
    let (r, g, b) = hsv(hue, 0.75, 0.85);
    Rgb([r, g, b])
}

fn hsv(h: f64, s: f64, v: f64) -> (u8, u8, u8) {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let q = |u: f64| ((u + m) * 255.0).round() as u8;
    (q(r), q(g), q(b))
}

struct Canvas {
    img: RgbImage,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb<u8>) {
        let ri = r.ceil() as i64 + 1;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.round() as i64 + dx, cy.round() as i64 + dy);
                let (fx, fy) = (x as f64 - cx, y as f64 - cy);
                if fx * fx + fy * fy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    fn ring(&mut self, cx: f64, cy: f64, r: f64, width: f64, c: Rgb<u8>) {
        let ri = (r + width).ceil() as i64 + 1;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.round() as i64 + dx, cy.round() as i64 + dy);
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                if (d - r).abs() <= width / 2.0 {
                    self.put(x, y, c);
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb<u8>) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if width <= 1.0 {
                self.put(x.round() as i64, y.round() as i64, c);
            } else {
                self.disc(x, y, width / 2.0, c);
            }
        }
    }
}

/// Pixel of a map-frame point.
fn to_px(grid: &OccupancyGrid, x: f64, y: f64) -> (f64, f64) {
    let (gx, gy) = grid.world_to_grid(x, y);
    (
        gx * f64::from(SCALE),
        (grid.height() as f64 - gy) * f64::from(SCALE),
    )
}

fn base_map(grid: &OccupancyGrid) -> Canvas {
    let (w, h) = (grid.width() as u32, grid.height() as u32);
    let mut img = RgbImage::new(w * SCALE, h * SCALE);
    for iy in 0..h {
        for ix in 0..w {
            let c = match grid.state(i64::from(ix), i64::from(iy)) {
                CellState::Free => Rgb([250, 250, 250]),
                CellState::Occupied => Rgb([60, 60, 60]),
                CellState::Unknown => Rgb([200, 200, 205]),
            };
            for sy in 0..SCALE {
                for sx in 0..SCALE {
                    img.put_pixel(ix * SCALE + sx, (h - 1 - iy) * SCALE + sy, c);
                }
            }
        }
    }
    Canvas { img }
}

/// The cognitive map over the occupancy map: edges as lines whose width grows with the
/// transition probability, visited states as discs coloured by their observation,
/// imagined states as grey rings, the trajectory (map frame) as a thin blue line.
pub fn map_image(
    grid: &OccupancyGrid,
    model: &Model,
    origin: FrameOrigin,
    trajectory: &[(f64, f64)],
) -> RgbImage {
    let mut cv = base_map(grid);
    for w in trajectory.windows(2) {
        let a = to_px(grid, w[0].0, w[0].1);
        let b = to_px(grid, w[1].0, w[1].1);
        cv.line(a, b, 1.0, Rgb([120, 170, 235]));
    }
    let px = |s: u32| {
        let (x, y) = origin.apply(model.state_pose(s));
        to_px(grid, x, y)
    };
    let n = model.n_states() as u32;
    for s in 0..n {
        let a = px(s);
        model.for_each_edge(s, |_, to, p| {
            if to != s && p >= 0.1 {
                let b = px(to);
                let shade = (200.0 - 170.0 * p).clamp(0.0, 255.0) as u8;
                cv.line(a, b, 1.0 + 3.0 * p, Rgb([shade, shade, shade]));
            }
        });
    }
    for s in 0..n {
        let (x, y) = px(s);
        match model.state_status(s) {
            StateStatus::Visited => {
                let c = model
                    .state_observation(s)
                    .map_or(Rgb([0, 0, 0]), observation_colour);
                cv.disc(x, y, 5.0, Rgb([20, 20, 20]));
                cv.disc(x, y, 4.0, c);
            }
            StateStatus::Imagined => cv.ring(x, y, 4.0, 1.5, Rgb([140, 140, 140])),
        }
    }
    cv.img
}

/// Coverage (m²) against distance driven (m), with the reachable floor as a dashed line.
pub fn coverage_image(samples: &[(f64, f64)], reachable_m2: f64) -> RgbImage {
    let (w, h, m) = (640u32, 400u32, 40.0);
    let mut cv = Canvas {
        img: RgbImage::from_pixel(w, h, Rgb([255, 255, 255])),
    };
    let max_d = samples.iter().map(|s| s.0).fold(1.0, f64::max);
    let max_a = samples
        .iter()
        .map(|s| s.1)
        .fold(reachable_m2.max(1.0), f64::max)
        * 1.05;
    let (pw, ph) = (f64::from(w) - 2.0 * m, f64::from(h) - 2.0 * m);
    let at = |d: f64, a: f64| (m + d / max_d * pw, f64::from(h) - m - a / max_a * ph);
    let axis = Rgb([0, 0, 0]);
    cv.line(at(0.0, 0.0), at(max_d, 0.0), 2.0, axis);
    cv.line(at(0.0, 0.0), at(0.0, max_a), 2.0, axis);
    // Ticks every 10 m and every 50 m².
    let mut d = 0.0;
    while d <= max_d {
        let (x, y) = at(d, 0.0);
        cv.line((x, y), (x, y + 6.0), 1.0, axis);
        d += 10.0;
    }
    let mut a = 0.0;
    while a <= max_a {
        let (x, y) = at(0.0, a);
        cv.line((x - 6.0, y), (x, y), 1.0, axis);
        a += 50.0;
    }
    // Reachable floor, dashed.
    let mut d = 0.0;
    while d < max_d {
        let e = (d + max_d / 80.0).min(max_d);
        cv.line(
            at(d, reachable_m2),
            at(e, reachable_m2),
            1.0,
            Rgb([200, 60, 60]),
        );
        d += max_d / 40.0;
    }
    for s in samples.windows(2) {
        cv.line(
            at(s[0].0, s[0].1),
            at(s[1].0, s[1].1),
            2.5,
            Rgb([30, 90, 200]),
        );
    }
    cv.img
}
