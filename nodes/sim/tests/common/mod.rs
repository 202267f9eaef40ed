//! Helpers shared by the integration tests.
#![allow(dead_code)]

use aifnav_sim::core::map::{CellState, OccupancyGrid};
use aifnav_sim::{OdometryParams, Pose2, SimParams, World};

/// A rectangular room whose free interior is exactly [0, w] × [0, h] in the map frame
/// (when `yaw` is 0): `border` cells of wall around it, 0.05 m cells. With a non-zero
/// `yaw` the whole grid is rotated about the map origin.
pub fn room(w: f64, h: f64, yaw: f64) -> OccupancyGrid {
    let res = 0.05;
    let border = 4usize;
    let (nx, ny) = (
        (w / res).round() as usize + 2 * border,
        (h / res).round() as usize + 2 * border,
    );
    let off = border as f64 * res;
    let (s, c) = yaw.sin_cos();
    // origin so that grid point (border, border) is at the map origin
    let origin = Pose2::new(-(c * off - s * off), -(s * off + c * off), yaw);
    let mut g = OccupancyGrid::new(nx, ny, res, origin, CellState::Occupied).unwrap();
    for iy in border..ny - border {
        for ix in border..nx - border {
            g.set(ix, iy, CellState::Free);
        }
    }
    g
}

pub fn room_world(w: f64, h: f64, start: Pose2) -> World {
    World::from_grid("room", room(w, h, 0.0), start)
}

/// The tests' robot (0.5 m/s, 100 Hz physics) without any noise, with a 12 m lidar (rooms up
/// to 12 m across).
pub fn exact_params() -> SimParams {
    // The tests' own robot and physics rate, stated here so that a change to the default
    // profile does not move the figures the tests assert.
    let mut p = SimParams {
        rate_hz: 100.0,
        ..SimParams::default()
    };
    p.robot.radius = 0.2;
    p.robot.max_linear = 0.5;
    p.robot.max_reverse = 0.2;
    p.robot.max_angular = 1.8;
    p.lidar.range_max = 12.0;
    p.lidar.noise_std = 0.0;
    p.odometry = OdometryParams::perfect();
    p
}
