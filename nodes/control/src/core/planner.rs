//! The built-in local planner: drives a differential-drive base to a goal in the odometry
//! frame, around what the lidar shows, and decides reached / blocked / aborted.
//!
//! Pure logic: no I/O, no clock. Time comes in as the stamp of each update (the scan's
//! `sensor_ns`, simulated or real), so a lock-step simulation is reproducible.
//!
//! # Behaviour
//!
//! Every [`LocalPlanner::update`] takes the odometry pose, the scan and its time:
//!
//! - **Obstacles** are the scan's returns (`range_min <= r <= range_max`; NaN, `inf`,
//!   out-of-range beams carry no obstacle), transformed into the robot frame with
//!   `lidar.mount_yaw` and `lidar.mount_x`. For a heading `θ` the *free distance* is how far
//!   the robot's centre can travel straight along `θ` before a disc of an inflated radius
//!   around it touches a return (a swept-disc corridor check, exact for a round robot).
//!   Two inflations are used: the **stop radius** `base.radius + control.safety_distance`,
//!   the hard limit, and the **plan radius** (stop radius plus `max(safety_distance, 5 cm)`)
//!   that the direction choice prefers, to keep a margin in open space.
//! - **Direction choice** (a vector-field-histogram-like gap selection): candidate headings
//!   are the goal bearing plus every 5° (a grid fixed in the odometry frame), restricted
//!   to a fan of ±[`MAX_DETOUR_DEG`] around the goal bearing. Let `L` be the remaining
//!   distance (less the settle radius) capped at [`LOOKAHEAD_M`]. A candidate `φ` away from the goal bearing is *clear* when it is
//!   free for `L / cos φ`, the travel that gains `L` towards the target (and the scan's
//!   range covers that): a short obstacle leaves clear detours around it, an endless wall
//!   does not. In order:
//!   1. the cheapest clear candidate, with the plan radius, else with the stop radius;
//!   2. else the goal bearing itself while it still has room (free distance above 1 cm):
//!      the robot closes in on what blocks it, slowing down, up to the stop radius;
//!   3. else (the goal direction is closed) the cheapest candidate free for a short
//!      detour, `2 · base.radius + safety_distance` (or `L` if shorter): the robot stops
//!      and rotates towards it;
//!   4. else there is no way: *obstructed*.
//!
//!   The cost is the angle to the goal bearing plus small terms for turning, for
//!   changing the previous choice and (more) for switching the detour to the other side
//!   of the goal bearing. Hysteresis: a direction within one step of the previous choice
//!   stays clear down to 80 % of its free length and may lie 15° outside the fan, so a
//!   borderline gap does not flicker open and shut as the beams sweep over an obstacle,
//!   and a detour is not dropped as the goal bearing turns while the robot drives it.
//! - **Command**: above `control.turn_in_place_deg` of heading error to the chosen
//!   direction the robot turns in place (until the error falls below half of it), else it
//!   drives with `linear_gain · distance`, scaled down with the heading error (full speed
//!   within a quarter of the threshold), limited by `base.max_linear` and by the
//!   clearance straight ahead: linear slow-down within twice the braking distance (at
//!   least 0.4 m), a 5 cm/s creep for the last centimetres, never crossing the stop radius
//!   within a tick (zero forward speed when the clearance ahead is 0, while it still
//!   rotates towards a free direction). Yaw rate is
//!   `angular_gain · error`, limited by `base.max_angular`. Acceleration limits
//!   (`base.max_linear_accel`, `base.max_angular_accel`) apply to speeding up; braking is
//!   immediate.
//!
//! # Outcomes
//!
//! - **Reached** when the distance to the target is at most the *settle radius*
//!   `max(control.goal_tolerance, goal.tolerance / 2)`. The goal's tolerance is the Gaussian
//!   sigma of the target state's position: inference sends half its influence radius
//!   (0.25 m for `rosbot_xl`, 0.4 m for `turtlebot3_lds`, 0.9 m for `turtlebot3_waffle`
//!   with states 2 m apart), so the robot stops within a quarter of the influence radius
//!   of the state: well inside it, without hunting for the exact point. When the robot stops short (blocked or timed out) but within the *accept
//!   radius* `max(control.goal_tolerance, goal.tolerance)` (the message's contract) it
//!   still counts as reached.
//! - **Blocked** (`NoProgress`) when the distance to the target has not shrunk by
//!   `control.min_progress` for `control.blocked_timeout_s` (while turning in place, every
//!   5° of heading gained towards the target also counts as progress); `NoScan` when that
//!   happens while the scan is unusable (no beams or broken geometry: the robot stops);
//!   `Obstructed` when no direction is left (case 4 above: the goal direction is
//!   obstructed within the remaining distance and there is no detour) for
//!   [`OBSTRUCTION_CONFIRM_S`] seconds (or `blocked_timeout_s` if shorter), with the robot
//!   stopped.
//! - **Aborted** (`Timeout`) after `control.motion_timeout_s`; (`InvalidOdometry`) at once
//!   when the pose is not finite (the robot cannot know where it is).
//! - A **STAY** goal is reached after [`STAY_DWELL_S`] seconds of stamp time at zero
//!   velocity, so a stationary agent still lets simulated time advance.
//!
//! After an outcome the planner is idle (zero command) until the next goal.

use std::f64::consts::{PI, TAU};

use aifnav_config::{BaseParams, ControlParams, LidarParams};
use aifnav_messages::{Goal, MessageError, MotionOutcome, Scan, wrap_angle};

/// A planar pose `(x, y, yaw)`, metres and radians.
pub type Pose = (f64, f64, f64);

/// Half-width of the fan of candidate headings around the goal bearing, degrees. A wider
/// turn is not a detour but a different route: that is the topological planner's call.
pub const MAX_DETOUR_DEG: f64 = 75.0;
/// Angular step of the candidate headings, degrees.
pub const CANDIDATE_STEP_DEG: f64 = 5.0;
/// How far ahead a heading must be free to count as clear, metres (capped by the remaining
/// distance and the lidar's range).
pub const LOOKAHEAD_M: f64 = 1.5;
/// Dwell of a STAY goal before it is reported reached, seconds of stamp time.
pub const STAY_DWELL_S: f64 = 0.5;
/// How long "no usable direction" must persist before `Blocked(Obstructed)`, seconds.
pub const OBSTRUCTION_CONFIRM_S: f64 = 1.0;
/// Heading gained towards the target (while turning in place) that counts as progress.
const ANGULAR_PROGRESS_RAD: f64 = 5.0 * PI / 180.0;
/// Longest time step used for acceleration limits, seconds (a stamp gap is not a licence
/// to jump to full speed).
const MAX_DT_S: f64 = 0.5;
/// Free distance along the goal direction below which it counts as closed, metres.
const APPROACH_MIN_M: f64 = 0.01;
/// Slowest forward speed while closing in on an obstacle ahead, m/s.
const CREEP_SPEED: f64 = 0.05;
/// Share of its free length a direction near the previous choice needs to stay clear.
const CLEAR_HYSTERESIS: f64 = 0.8;
/// Extra fan width for the previous choice, radians.
const FAN_HYSTERESIS: f64 = 15.0 * PI / 180.0;
/// Cost of switching the detour to the other side of the goal bearing, radians.
const SIDE_SWITCH_COST: f64 = 0.5;
/// Weight of the turn from the current heading in the direction cost.
const TURN_WEIGHT: f64 = 0.2;
/// Weight of the change from the previous choice in the direction cost.
const HYSTERESIS_WEIGHT: f64 = 0.2;

/// Why a motion ended blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BlockedReason {
    /// No progress of `min_progress` towards the target for `blocked_timeout_s`.
    NoProgress,
    /// No free direction towards the target (goal direction obstructed, no detour).
    Obstructed,
    /// No progress because the scan was unusable (no beams, broken geometry).
    NoScan,
}

/// Why a motion was aborted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AbortReason {
    /// `motion_timeout_s` elapsed.
    Timeout,
    /// The odometry pose was not finite.
    InvalidOdometry,
}

/// What the planner is doing, or how the motion just ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// No goal.
    Idle,
    /// Driving to (or dwelling at) the goal.
    Driving,
    /// The goal was reached (this update; the planner is idle afterwards).
    Reached,
    /// The motion ended blocked (this update).
    Blocked { reason: BlockedReason },
    /// The motion was aborted (this update).
    Aborted { reason: AbortReason },
}

impl Status {
    /// The motion outcome to report, for an ending status.
    pub fn outcome(self) -> Option<MotionOutcome> {
        match self {
            Status::Reached => Some(MotionOutcome::Reached),
            Status::Blocked { .. } => Some(MotionOutcome::Blocked),
            Status::Aborted { .. } => Some(MotionOutcome::Aborted),
            Status::Idle | Status::Driving => None,
        }
    }

    /// Whether the motion ended with this update.
    pub fn is_final(self) -> bool {
        self.outcome().is_some()
    }
}

/// The result of one [`LocalPlanner::update`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// `(linear m/s, angular rad/s)` in the robot frame, within the base's limits.
    pub cmd: (f64, f64),
    pub status: Status,
    /// The last finite pose seen (the pose to report), `(0, 0, 0)` before any.
    pub pose: Pose,
    /// Path length driven towards the current (or just ended) goal, metres.
    pub distance: f64,
    /// Distance to the target, metres, when driving to a goal with a finite pose.
    pub distance_to_goal: Option<f64>,
    /// Free distance straight ahead at the stop radius, metres (capped at the lookahead),
    /// when a usable scan was seen this update.
    pub clearance_ahead: Option<f64>,
    /// The chosen direction of travel in the robot frame, radians, when one exists.
    pub heading: Option<f64>,
}

/// A goal the planner refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// The goal failed its own validation.
    #[error("invalid goal: {0}")]
    InvalidGoal(#[from] MessageError),
}

/// The motion towards one goal.
#[derive(Debug, Clone)]
struct Motion {
    goal: Goal,
    /// Stamp time of the first update, and its bookkeeping.
    started: Option<f64>,
    best_distance: f64,
    best_bearing: f64,
    progress_at: f64,
    distance: f64,
    prev_pose: Option<Pose>,
    obstructed_since: Option<f64>,
    turning: bool,
    /// Previous chosen direction, odometry frame.
    prev_direction: Option<f64>,
}

/// Tuning derived once from the robot profile.
#[derive(Debug, Clone, Copy)]
struct Tuning {
    goal_tolerance: f64,
    blocked_timeout: f64,
    min_progress: f64,
    motion_timeout: f64,
    linear_gain: f64,
    angular_gain: f64,
    turn_in_place: f64,
    nominal_dt: f64,
    max_linear: f64,
    max_angular: f64,
    max_linear_accel: f64,
    max_angular_accel: f64,
    stop_radius: f64,
    plan_radius: f64,
    min_detour: f64,
    slow_distance: f64,
    obstruction_confirm: f64,
    mount_x: f64,
    mount_yaw: f64,
    range_min: f64,
    range_max: f64,
}

/// `v` if finite and `> 0`, else `default` (the profile is validated at load; this only
/// keeps a hand-built one from producing NaN commands).
fn positive_or(v: f64, default: f64) -> f64 {
    if v.is_finite() && v > 0.0 { v } else { default }
}

fn finite_or(v: f64, default: f64) -> f64 {
    if v.is_finite() { v } else { default }
}

impl Tuning {
    fn new(c: &ControlParams, b: &BaseParams, l: &LidarParams) -> Self {
        let dc = ControlParams::default();
        let db = BaseParams::default();
        let dl = LidarParams::default();
        let radius = positive_or(b.radius, db.radius);
        let safety = finite_or(c.safety_distance, dc.safety_distance).max(0.0);
        let max_linear = positive_or(b.max_linear, db.max_linear);
        let max_linear_accel = positive_or(b.max_linear_accel, db.max_linear_accel);
        let nominal_dt = 1.0 / positive_or(c.rate_hz, dc.rate_hz);
        let blocked_timeout = positive_or(c.blocked_timeout_s, dc.blocked_timeout_s);
        let range_min = finite_or(l.range_min, dl.range_min).max(0.0);
        let range_max = positive_or(l.range_max, dl.range_max).max(range_min);
        // Braking distance at full speed plus one tick, doubled: where slowing starts.
        let braking = max_linear * max_linear / (2.0 * max_linear_accel) + max_linear * nominal_dt;
        Self {
            goal_tolerance: positive_or(c.goal_tolerance, dc.goal_tolerance),
            blocked_timeout,
            min_progress: positive_or(c.min_progress, dc.min_progress),
            motion_timeout: positive_or(c.motion_timeout_s, dc.motion_timeout_s),
            linear_gain: positive_or(c.linear_gain, dc.linear_gain),
            angular_gain: positive_or(c.angular_gain, dc.angular_gain),
            turn_in_place: finite_or(c.turn_in_place_deg, dc.turn_in_place_deg)
                .clamp(2.0, 180.0)
                .to_radians(),
            nominal_dt,
            max_linear,
            max_angular: positive_or(b.max_angular, db.max_angular),
            max_linear_accel,
            max_angular_accel: positive_or(b.max_angular_accel, db.max_angular_accel),
            stop_radius: radius + safety,
            plan_radius: radius + safety + safety.max(0.05),
            min_detour: 2.0 * radius + safety,
            slow_distance: (2.0 * braking).max(0.4),
            obstruction_confirm: OBSTRUCTION_CONFIRM_S.min(blocked_timeout),
            mount_x: finite_or(l.mount_x, 0.0),
            mount_yaw: finite_or(l.mount_yaw, 0.0),
            range_min,
            range_max,
        }
    }
}

/// A candidate heading and its free distances.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Robot frame, radians.
    theta: f64,
    /// Angle to the goal bearing, radians.
    off_goal: f64,
    /// Free length that makes it clear, metres.
    need: f64,
    free_plan: f64,
    free_stop: f64,
}

/// The built-in local planner (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct LocalPlanner {
    tuning: Tuning,
    motion: Option<Motion>,
    /// Monotonic stamp time and the last raw stamp (time that runs backwards is held).
    now: Option<f64>,
    last_raw: f64,
    last_cmd: (f64, f64),
    last_pose: Option<Pose>,
    /// Scratch: obstacle points in the robot frame, candidates.
    points: Vec<[f64; 2]>,
    /// `range_max` of the last usable scan, metres.
    scan_range: f64,
    candidates: Vec<Candidate>,
}

impl LocalPlanner {
    /// A planner for a robot profile's `[control]`, `[base]` and `[lidar]` sections.
    pub fn new(control: &ControlParams, base: &BaseParams, lidar: &LidarParams) -> Self {
        Self {
            tuning: Tuning::new(control, base, lidar),
            motion: None,
            now: None,
            last_raw: 0.0,
            last_cmd: (0.0, 0.0),
            last_pose: None,
            points: Vec::new(),
            scan_range: 0.0,
            candidates: Vec::new(),
        }
    }

    /// Starts driving to `goal` (validated), replacing any current goal. The motion's
    /// timers start at the next update.
    pub fn set_goal(&mut self, goal: Goal) -> Result<(), PlannerError> {
        goal.validate()?;
        self.motion = Some(Motion {
            goal,
            started: None,
            best_distance: f64::INFINITY,
            best_bearing: f64::INFINITY,
            progress_at: 0.0,
            distance: 0.0,
            prev_pose: None,
            obstructed_since: None,
            turning: false,
            prev_direction: None,
        });
        Ok(())
    }

    /// Drops the current goal without an outcome; returns it.
    pub fn cancel(&mut self) -> Option<Goal> {
        self.motion.take().map(|m| m.goal)
    }

    /// The goal being driven to.
    pub fn goal(&self) -> Option<&Goal> {
        self.motion.as_ref().map(|m| &m.goal)
    }

    /// Path length driven towards the current goal, metres (0 without one).
    pub fn distance_driven(&self) -> f64 {
        self.motion.as_ref().map_or(0.0, |m| m.distance)
    }

    /// The last finite pose passed to [`Self::update`].
    pub fn last_pose(&self) -> Option<Pose> {
        self.last_pose
    }

    /// `(settle, accept)` radii for a goal: reached when within `settle`; a motion that
    /// stops (blocked, timed out) within `accept` is still reached. See the module docs.
    pub fn reach_radii(&self, goal: &Goal) -> (f64, f64) {
        let tol = positive_or(goal.tolerance, self.tuning.goal_tolerance);
        let settle = self.tuning.goal_tolerance.max(tol / 2.0);
        let accept = self.tuning.goal_tolerance.max(tol);
        (settle, accept)
    }

    /// Free distance along `heading` (robot frame) for `scan`, at the stop radius, capped
    /// at the lookahead; `None` when the scan is unusable. For tools and tests.
    pub fn free_distance(&mut self, scan: &Scan, heading: f64) -> Option<f64> {
        if !self.collect_points(scan) {
            return None;
        }
        let cap = LOOKAHEAD_M.min(self.scan_range);
        Some(free_along(
            &self.points,
            heading,
            self.tuning.stop_radius,
            cap,
        ))
    }

    /// One control step: the odometry pose, the scan (sensor frame) and its stamp time in
    /// seconds. Never panics; see the module docs for the behaviour.
    pub fn update(&mut self, pose: Pose, scan: &Scan, t: f64) -> ControlOutput {
        let (now, dt) = self.advance_clock(t);
        let pose_ok = pose.0.is_finite() && pose.1.is_finite() && pose.2.is_finite();
        if pose_ok {
            self.last_pose = Some(pose);
        }
        let Some(mut m) = self.motion.take() else {
            self.last_cmd = (0.0, 0.0);
            return self.output((0.0, 0.0), Status::Idle, 0.0);
        };
        if !pose_ok {
            let reason = AbortReason::InvalidOdometry;
            return self.finish(&m, Status::Aborted { reason });
        }
        let out = self.step(&mut m, pose, scan, now, dt);
        if !out.status.is_final() {
            self.motion = Some(m);
        }
        out
    }

    fn step(
        &mut self,
        m: &mut Motion,
        pose: Pose,
        scan: &Scan,
        now: f64,
        dt: f64,
    ) -> ControlOutput {
        let t = self.tuning;
        let (x, y, yaw) = pose;
        let elapsed = odometer(m, pose, now);

        if m.goal.is_stay() {
            if elapsed >= STAY_DWELL_S {
                return self.finish(m, Status::Reached);
            }
            self.last_cmd = (0.0, 0.0);
            return self.output((0.0, 0.0), Status::Driving, m.distance);
        }

        let (dx, dy) = (m.goal.x - x, m.goal.y - y);
        let d = dx.hypot(dy);
        let bearing = wrap_angle(dy.atan2(dx) - yaw);
        let (settle, accept) = self.reach_radii(&m.goal);
        if d <= settle {
            return self.finish(m, Status::Reached);
        }
        // Stopping short but within the goal's own tolerance still reaches it.
        let stopped = |reason: Status| if d <= accept { Status::Reached } else { reason };
        if elapsed >= t.motion_timeout {
            let s = stopped(Status::Aborted {
                reason: AbortReason::Timeout,
            });
            return self.finish(m, s);
        }

        note_progress(m, d, bearing, now, t.min_progress);
        let stalled = now - m.progress_at >= t.blocked_timeout;

        if !self.collect_points(scan) {
            // Blind: stop and wait; blocked once the progress timer runs out.
            m.obstructed_since = None;
            if stalled {
                let s = stopped(Status::Blocked {
                    reason: BlockedReason::NoScan,
                });
                return self.finish(m, s);
            }
            return self.hold(m, d, None);
        }

        let range = self.scan_range;
        let cap = LOOKAHEAD_M.min(range);
        let need = (d - settle).max(0.05);
        let progress = need.min(cap);
        let usable = need.min(t.min_detour).min(cap);
        let prev = m.prev_direction.map(|p| wrap_angle(p - yaw));
        let clearance = free_along(&self.points, 0.0, t.stop_radius, cap);
        let choice = self.choose(yaw, bearing, progress, usable, prev, range);

        let Some(theta) = choice else {
            return self.obstructed(m, now, stalled, d, d <= accept, clearance);
        };
        m.obstructed_since = None;
        if stalled {
            let s = stopped(Status::Blocked {
                reason: BlockedReason::NoProgress,
            });
            return self.finish(m, s);
        }
        m.prev_direction = Some(wrap_angle(theta + yaw));
        let cmd = self.drive_command(m, theta, d, clearance, dt);
        self.last_cmd = cmd;
        let mut out = self.output(cmd, Status::Driving, m.distance);
        out.distance_to_goal = Some(d);
        out.clearance_ahead = Some(clearance);
        out.heading = Some(theta);
        out
    }

    /// The goal direction is obstructed and no detour exists: stop, confirm, report
    /// (`within`: stopping here is within the goal's own tolerance, so it is reached).
    fn obstructed(
        &mut self,
        m: &mut Motion,
        now: f64,
        stalled: bool,
        d: f64,
        within: bool,
        clearance: f64,
    ) -> ControlOutput {
        let t = self.tuning;
        let stopped = |reason: Status| if within { Status::Reached } else { reason };
        let since = *m.obstructed_since.get_or_insert(now);
        if now - since >= t.obstruction_confirm {
            let s = stopped(Status::Blocked {
                reason: BlockedReason::Obstructed,
            });
            return self.finish(m, s);
        }
        if stalled {
            let s = stopped(Status::Blocked {
                reason: BlockedReason::NoProgress,
            });
            return self.finish(m, s);
        }
        self.hold(m, d, Some(clearance))
    }

    /// Stands still while driving: a zero command, with the distance to the goal (and
    /// the clearance ahead, when known).
    fn hold(&mut self, m: &Motion, d: f64, clearance: Option<f64>) -> ControlOutput {
        self.last_cmd = (0.0, 0.0);
        let mut out = self.output((0.0, 0.0), Status::Driving, m.distance);
        out.distance_to_goal = Some(d);
        out.clearance_ahead = clearance;
        out
    }

    /// The command towards direction `theta` (robot frame) at distance `d` with
    /// `clearance` ahead: turn in place above the threshold (with hysteresis), else
    /// drive and steer; slewed from the last command.
    fn drive_command(
        &self,
        m: &mut Motion,
        theta: f64,
        d: f64,
        clearance: f64,
        dt: f64,
    ) -> (f64, f64) {
        let t = self.tuning;
        let err = theta;
        if err.abs() > t.turn_in_place || clearance <= 0.0 {
            m.turning = true;
        } else if err.abs() < t.turn_in_place / 2.0 {
            m.turning = false;
        }
        let angular = (t.angular_gain * err).clamp(-t.max_angular, t.max_angular);
        let linear = if m.turning {
            0.0
        } else {
            let step = dt.max(t.nominal_dt);
            // Full speed within a quarter of the threshold, none at the threshold.
            let align = ((t.turn_in_place - err.abs()) / (0.75 * t.turn_in_place)).clamp(0.0, 1.0);
            // Slow down linearly within the slow-down distance, creep the last bit, and
            // never cross the stop radius within a tick.
            let by_clearance = (t.max_linear * (clearance / t.slow_distance).clamp(0.0, 1.0))
                .max(CREEP_SPEED.min(t.max_linear));
            (t.linear_gain * d)
                .min(t.max_linear)
                .min(by_clearance)
                .min(clearance / step)
                .max(0.0)
                * align
        };
        (
            slew(linear, self.last_cmd.0, t.max_linear_accel * dt),
            slew(angular, self.last_cmd.1, t.max_angular_accel * dt),
        )
    }

    /// The direction to travel (robot frame): see the module docs for the order.
    /// `progress` is what a clear direction must gain towards the target, `usable` the
    /// free length of a short detour, `range` how far the scan can vouch for.
    fn choose(
        &mut self,
        yaw: f64,
        bearing: f64,
        progress: f64,
        usable: f64,
        prev: Option<f64>,
        range: f64,
    ) -> Option<f64> {
        self.collect_candidates(yaw, bearing, progress, usable, prev, range);
        self.pick_candidate(bearing, usable, prev)
    }

    /// Fills `candidates`: the goal bearing, then the fixed grid, each within the detour
    /// fan with what it needs and its free lengths.
    fn collect_candidates(
        &mut self,
        yaw: f64,
        bearing: f64,
        progress: f64,
        usable: f64,
        prev: Option<f64>,
        range: f64,
    ) {
        let t = &self.tuning;
        let fan = MAX_DETOUR_DEG.to_radians();
        let step = CANDIDATE_STEP_DEG.to_radians();
        let n = (TAU / step).round() as usize;
        self.candidates.clear();
        let mut push = |theta: f64, points: &[[f64; 2]]| {
            let off_goal = wrap_angle(theta - bearing);
            // Hysteresis near the previous choice: a borderline gap does not flicker open
            // and shut, and a detour is not dropped as the goal bearing turns while the
            // robot drives around an obstacle.
            let near_prev = prev.is_some_and(|p| wrap_angle(theta - p).abs() <= step + 1e-9);
            let limit = if near_prev { fan + FAN_HYSTERESIS } else { fan };
            if off_goal.abs() > limit + 1e-9 {
                return;
            }
            // Gaining `progress` along the goal direction takes progress / cos(off) of
            // travel along this one.
            let mut need = progress / off_goal.cos().max(fan.cos());
            if near_prev {
                need *= CLEAR_HYSTERESIS;
            }
            let cap = need.max(usable).min(range);
            let free_stop = free_along(points, theta, t.stop_radius, cap);
            let free_plan = if free_stop > 0.0 {
                free_along(points, theta, t.plan_radius, cap)
            } else {
                0.0
            };
            self.candidates.push(Candidate {
                theta,
                off_goal,
                need,
                free_plan,
                free_stop,
            });
        };
        // The goal bearing itself comes first; the grid is fixed in the odometry frame so
        // that turning on the spot does not move the candidates.
        push(bearing, &self.points);
        for k in 0..n {
            push(wrap_angle(k as f64 * step - yaw), &self.points);
        }
    }

    /// The direction among `candidates`, in the order of the module docs.
    fn pick_candidate(&self, bearing: f64, usable: f64, prev: Option<f64>) -> Option<f64> {
        let step = CANDIDATE_STEP_DEG.to_radians();
        // The side of the goal bearing the previous choice was on (detours commit to one).
        let prev_side = prev
            .map(|p| wrap_angle(p - bearing))
            .filter(|o| o.abs() > step)
            .map(f64::signum);
        let cost = |c: &Candidate| {
            let switch = prev_side.is_some_and(|s| c.off_goal * s < -step);
            c.off_goal.abs()
                + TURN_WEIGHT * c.theta.abs()
                + prev.map_or(0.0, |p| HYSTERESIS_WEIGHT * wrap_angle(c.theta - p).abs())
                + if switch { SIDE_SWITCH_COST } else { 0.0 }
        };
        let cheapest = |ok: &dyn Fn(&Candidate) -> bool| {
            self.candidates
                .iter()
                .filter(|c| ok(c))
                .min_by(|a, b| cost(a).total_cmp(&cost(b)))
                .map(|c| c.theta)
        };
        const EPS: f64 = 1e-9;
        // 1. A clear direction: free for its progress (with margin, then without).
        if let Some(theta) = cheapest(&|c| c.free_plan >= c.need - EPS)
            .or_else(|| cheapest(&|c| c.free_stop >= c.need - EPS))
        {
            return Some(theta);
        }
        // 2. No clear way: keep closing in along the goal direction while it has room.
        let goal_dir = self.candidates[0];
        if goal_dir.free_stop > APPROACH_MIN_M {
            return Some(goal_dir.theta);
        }
        // 3. The goal direction is closed: turn to a direction free for a short detour.
        cheapest(&|c| c.free_plan >= usable - EPS)
            .or_else(|| cheapest(&|c| c.free_stop >= usable - EPS))
    }

    /// Obstacle points in the robot frame; `false` when the scan is unusable.
    fn collect_points(&mut self, scan: &Scan) -> bool {
        self.points.clear();
        let ranges = scan.ranges();
        let a0 = f64::from(scan.angle_min);
        let inc = f64::from(scan.angle_increment);
        if ranges.is_empty() || !a0.is_finite() || !inc.is_finite() || inc <= 0.0 {
            return false;
        }
        let t = &self.tuning;
        let (smin, smax) = (f64::from(scan.range_min), f64::from(scan.range_max));
        let (rmin, rmax) = if smin.is_finite() && smax.is_finite() && smin >= 0.0 && smax > smin {
            (smin, smax)
        } else {
            (t.range_min, t.range_max)
        };
        self.scan_range = rmax;
        // Returns beyond this cannot constrain a free distance (at most the range).
        let reach = rmax + t.plan_radius + t.mount_x.abs();
        for (i, &r) in ranges.iter().enumerate() {
            let r = f64::from(r);
            // NaN fails both comparisons; inf and out-of-range beams carry no obstacle.
            if !(r >= rmin && r <= rmax) || r > reach {
                continue;
            }
            let (s, c) = (a0 + i as f64 * inc + t.mount_yaw).sin_cos();
            self.points.push([t.mount_x + r * c, r * s]);
        }
        true
    }

    fn advance_clock(&mut self, raw: f64) -> (f64, f64) {
        let raw = if raw.is_finite() { raw } else { self.last_raw };
        let (now, dt) = match self.now {
            None => (raw, self.tuning.nominal_dt),
            Some(now) => {
                // Time that runs backwards (a restarted source) is held, not undone.
                let dt = (raw - self.last_raw).max(0.0);
                (now + dt, dt.min(MAX_DT_S))
            }
        };
        self.now = Some(now);
        self.last_raw = raw;
        (now, dt)
    }

    fn finish(&mut self, m: &Motion, status: Status) -> ControlOutput {
        self.motion = None;
        self.last_cmd = (0.0, 0.0);
        self.output((0.0, 0.0), status, m.distance)
    }

    fn output(&self, cmd: (f64, f64), status: Status, distance: f64) -> ControlOutput {
        ControlOutput {
            cmd,
            status,
            pose: self.last_pose.unwrap_or((0.0, 0.0, 0.0)),
            distance,
            distance_to_goal: None,
            clearance_ahead: None,
            heading: None,
        }
    }
}

/// How far the centre can move along `theta` before a disc of `radius` touches a point,
/// capped at `cap`; 0 when a point ahead is already inside the disc.
fn free_along(points: &[[f64; 2]], theta: f64, radius: f64, cap: f64) -> f64 {
    let (s, c) = theta.sin_cos();
    let r2 = radius * radius;
    let mut best = cap;
    for p in points {
        let along = c * p[0] + s * p[1];
        if along <= 0.0 {
            // Moving along theta takes the robot away from this point.
            continue;
        }
        let lateral = c * p[1] - s * p[0];
        let l2 = lateral * lateral;
        if l2 >= r2 {
            continue;
        }
        let f = along - (r2 - l2).sqrt();
        if f < best {
            if f <= 0.0 {
                return 0.0;
            }
            best = f;
        }
    }
    best
}

/// Adds the way since the last pose to the motion's distance; returns the time since
/// the motion started (its first update).
fn odometer(m: &mut Motion, pose: Pose, now: f64) -> f64 {
    let (x, y, _) = pose;
    let start = *m.started.get_or_insert(now);
    if let Some((px, py, _)) = m.prev_pose {
        m.distance += (x - px).hypot(y - py);
    }
    m.prev_pose = Some(pose);
    now - start
}

/// Progress towards the target resets the blocked timer: `d` closer by `min_progress`,
/// or (turning) the bearing closer by [`ANGULAR_PROGRESS_RAD`]. The first update sets
/// the reference: `best_distance` starts infinite.
fn note_progress(m: &mut Motion, d: f64, bearing: f64, now: f64, min_progress: f64) {
    if d <= m.best_distance - min_progress {
        m.best_distance = d;
        m.best_bearing = bearing.abs();
        m.progress_at = now;
    } else if m.turning && bearing.abs() <= m.best_bearing - ANGULAR_PROGRESS_RAD {
        m.best_bearing = bearing.abs();
        m.progress_at = now;
    }
}

/// Rate-limits speeding up by `max_step`; slowing down (and reversing through zero) is
/// immediate.
fn slew(target: f64, prev: f64, max_step: f64) -> f64 {
    let prev = if target * prev <= 0.0 { 0.0 } else { prev };
    if target.abs() > prev.abs() {
        prev + (target - prev).clamp(-max_step, max_step)
    } else {
        target
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_along_is_the_swept_disc_distance() {
        // A point 1 m ahead on the axis: the disc of 0.25 touches it after 0.75 m.
        let pts = [[1.0, 0.0]];
        assert!((free_along(&pts, 0.0, 0.25, 5.0) - 0.75).abs() < 1e-12);
        // Offset laterally by 0.2: sqrt(0.25² - 0.2²) = 0.15.
        let pts = [[1.0, 0.2]];
        assert!((free_along(&pts, 0.0, 0.25, 5.0) - 0.85).abs() < 1e-12);
        // Beside or behind: free up to the cap.
        assert_eq!(free_along(&[[1.0, 0.3]], 0.0, 0.25, 5.0), 5.0);
        assert_eq!(free_along(&[[-0.1, 0.0]], 0.0, 0.25, 5.0), 5.0);
        // Inside the disc and ahead: blocked; turning away frees it.
        assert_eq!(free_along(&[[0.1, 0.0]], 0.0, 0.25, 5.0), 0.0);
        assert_eq!(free_along(&[[0.1, 0.0]], PI, 0.25, 5.0), 5.0);
    }

    #[test]
    fn slew_limits_speeding_up_only() {
        assert!((slew(1.0, 0.0, 0.1) - 0.1).abs() < 1e-12);
        assert!((slew(1.0, 0.5, 0.1) - 0.6).abs() < 1e-12);
        assert_eq!(slew(0.2, 0.5, 0.1), 0.2);
        assert!((slew(-1.0, 0.5, 0.1) + 0.1).abs() < 1e-12);
        assert_eq!(slew(0.0, 0.5, 0.1), 0.0);
    }
}
