//! Differential-drive robot: unicycle kinematics (exact arc integration) with velocity and
//! acceleration limits, and a circular footprint that cannot overlap any non-free cell
//! (occupied, unknown or outside the map) nor any box.

use crate::core::error::{SimError, non_negative, positive};
use crate::core::geom::{BoxObstacle, Pose2, wrap_angle};
use crate::core::map::OccupancyGrid;
use aifnav_config::{BaseParams, SimParams as ProfileSim};
use serde::{Deserialize, Serialize};

/// A velocity command (`geometry_msgs/Twist` in the robot frame): m/s forward, rad/s CCW.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CmdVel {
    pub linear: f64,
    pub angular: f64,
}

impl CmdVel {
    pub const STOP: CmdVel = CmdVel {
        linear: 0.0,
        angular: 0.0,
    };
    pub const fn new(linear: f64, angular: f64) -> Self {
        CmdVel { linear, angular }
    }
    pub fn is_finite(&self) -> bool {
        self.linear.is_finite() && self.angular.is_finite()
    }
}

/// The robot's body and drive limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Footprint radius, metres.
    pub radius: f64,
    /// Maximum forward speed, m/s.
    pub max_linear: f64,
    /// Maximum reverse speed (a positive number), m/s.
    pub max_reverse: f64,
    /// Maximum turn rate, rad/s.
    pub max_angular: f64,
    /// Linear acceleration (and deceleration) limit, m/s².
    pub max_linear_accel: f64,
    /// Angular acceleration limit, rad/s².
    pub max_angular_accel: f64,
    /// A collision is counted when a blocked step follows at least this long (seconds)
    /// of unblocked motion, so pushing against a wall counts once.
    pub collision_debounce: f64,
}

impl Default for RobotParams {
    /// The default profile's robot (see [`RobotParams::from_profile`]).
    fn default() -> Self {
        Self::from_profile(&BaseParams::default(), &ProfileSim::default())
    }
}

impl RobotParams {
    /// The body and drive limits of a profile's `[base]`, reversing as fast as it drives
    /// forward, with `[sim]`'s collision debounce.
    pub fn from_profile(base: &BaseParams, sim: &ProfileSim) -> Self {
        RobotParams {
            radius: base.radius,
            max_linear: base.max_linear,
            max_reverse: base.max_linear,
            max_angular: base.max_angular,
            max_linear_accel: base.max_linear_accel,
            max_angular_accel: base.max_angular_accel,
            collision_debounce: sim.collision_debounce_s,
        }
    }
}

impl RobotParams {
    pub fn validate(&self) -> Result<(), SimError> {
        positive("robot.radius", self.radius)?;
        non_negative("robot.max_linear", self.max_linear)?;
        non_negative("robot.max_reverse", self.max_reverse)?;
        non_negative("robot.max_angular", self.max_angular)?;
        positive("robot.max_linear_accel", self.max_linear_accel)?;
        positive("robot.max_angular_accel", self.max_angular_accel)?;
        non_negative("robot.collision_debounce", self.collision_debounce)?;
        Ok(())
    }
}

/// Whether a disc of radius `r` (metres) at map-frame (x, y) overlaps a non-free grid cell
/// (touching a cell's edge is not overlapping). Exact: the distance from the centre to each
/// nearby cell square is compared with `r`.
pub fn grid_circle_collides(grid: &OccupancyGrid, x: f64, y: f64, r: f64) -> bool {
    let (gx, gy) = grid.world_to_grid(x, y);
    if !(gx.is_finite() && gy.is_finite()) {
        return true;
    }
    let rc = r / grid.resolution();
    let rc2 = rc * rc;
    let x0 = (gx - rc).floor() as i64;
    let x1 = (gx + rc).floor() as i64;
    let y0 = (gy - rc).floor() as i64;
    let y1 = (gy + rc).floor() as i64;
    for iy in y0..=y1 {
        let fy = iy as f64;
        let dy = (fy - gy).max(gy - (fy + 1.0)).max(0.0);
        let dy2 = dy * dy;
        if dy2 >= rc2 {
            continue;
        }
        for ix in x0..=x1 {
            if grid.is_solid(ix, iy) {
                let fx = ix as f64;
                let dx = (fx - gx).max(gx - (fx + 1.0)).max(0.0);
                if dx * dx + dy2 < rc2 {
                    return true;
                }
            }
        }
    }
    false
}

/// Whether the footprint at (x, y) is free of the grid and of every box not in `ignore`.
pub fn footprint_free(
    grid: &OccupancyGrid,
    boxes: &[BoxObstacle],
    ignore: &[bool],
    x: f64,
    y: f64,
    r: f64,
) -> bool {
    if grid_circle_collides(grid, x, y, r) {
        return false;
    }
    boxes
        .iter()
        .enumerate()
        .all(|(i, b)| ignore.get(i).copied().unwrap_or(false) || !b.overlaps_circle(x, y, r))
}

/// The pose reached by driving at (v, w) for `t` seconds from `p` (exact arc).
#[inline]
pub fn integrate_arc(p: &Pose2, v: f64, w: f64, t: f64) -> Pose2 {
    let dth = w * t;
    let ds = v * t;
    let half = 0.5 * dth;
    let chord = if half.abs() < 1e-9 {
        ds
    } else {
        ds * half.sin() / half
    };
    let a = p.yaw + half;
    Pose2::new(
        p.x + chord * a.cos(),
        p.y + chord * a.sin(),
        wrap_angle(p.yaw + dth),
    )
}

/// Outcome of one fixed physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The pose before the step.
    pub from: Pose2,
    /// The pose after the step.
    pub to: Pose2,
    /// The translation was cut short by contact.
    pub blocked: bool,
}

/// The robot's true state: pose in the map frame and current velocities.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DiffDrive {
    pub pose: Pose2,
    /// Current forward speed, m/s.
    pub linear: f64,
    /// Current turn rate, rad/s.
    pub angular: f64,
}

impl DiffDrive {
    pub fn new(pose: Pose2) -> Self {
        DiffDrive {
            pose,
            linear: 0.0,
            angular: 0.0,
        }
    }

    /// Advances one step of `dt` seconds towards `cmd` (clamped to the speed limits, reached
    /// within the acceleration limits). If the footprint would overlap the grid or a box, the
    /// robot moves to the last free point of its path (within 1/4096 of the step), keeps its
    /// rotation (a disc can always turn in place) and its forward speed drops to zero.
    /// Boxes that already overlap the footprint when the step starts (one was put onto the
    /// robot) are ignored so the robot can drive out.
    pub fn step(
        &mut self,
        cmd: CmdVel,
        dt: f64,
        params: &RobotParams,
        grid: &OccupancyGrid,
        boxes: &[BoxObstacle],
    ) -> StepOutcome {
        let r = params.radius;
        let target_v = cmd.linear.clamp(-params.max_reverse, params.max_linear);
        let target_w = cmd.angular.clamp(-params.max_angular, params.max_angular);
        let dv = params.max_linear_accel * dt;
        let dw = params.max_angular_accel * dt;
        self.linear += (target_v - self.linear).clamp(-dv, dv);
        self.angular += (target_w - self.angular).clamp(-dw, dw);

        let from = self.pose;
        let (v, w) = (self.linear, self.angular);
        // allocates only in the rare case of a box already overlapping the robot
        let ignore: Vec<bool> = if boxes.iter().any(|b| b.overlaps_circle(from.x, from.y, r)) {
            boxes
                .iter()
                .map(|b| b.overlaps_circle(from.x, from.y, r))
                .collect()
        } else {
            Vec::new()
        };
        let free = |p: &Pose2| -> bool { footprint_free(grid, boxes, &ignore, p.x, p.y, r) };

        let full = integrate_arc(&from, v, w, dt);
        if v == 0.0 {
            self.pose = full;
            return StepOutcome {
                from,
                to: full,
                blocked: false,
            };
        }
        // Check along the path so a large step cannot tunnel through a thin wall.
        let ds = (v * dt).abs();
        let n = ((ds / (0.25 * r)).ceil() as usize).max(1);
        let mut lo = 0.0;
        let mut hi = None;
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let p = if k == n {
                full
            } else {
                integrate_arc(&from, v, w, f * dt)
            };
            if free(&p) {
                lo = f;
            } else {
                hi = Some(f);
                break;
            }
        }
        let Some(mut hi) = hi else {
            self.pose = full;
            return StepOutcome {
                from,
                to: full,
                blocked: false,
            };
        };
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            if free(&integrate_arc(&from, v, w, mid * dt)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let part = integrate_arc(&from, v, w, lo * dt);
        let to = Pose2::new(part.x, part.y, full.yaw);
        self.pose = to;
        self.linear = 0.0;
        StepOutcome {
            from,
            to,
            blocked: true,
        }
    }
}
