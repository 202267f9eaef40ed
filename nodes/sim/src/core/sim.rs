//! The simulator: one world, one robot, box obstacles, sensors, scenario events and
//! coverage, advanced in lock-step simulated time.
//!
//! Time advances only in [`Simulator::step`], in fixed physics steps of `1 / rate_hz`
//! seconds; a run is reproducible from its seed (the lidar noise and the odometry drift use
//! separate random streams, so how often the lidar is read does not change the drift).

use crate::core::coverage::{Coverage, CoverageStats};
use crate::core::error::{SimError, positive};
use crate::core::geom::{BoxObstacle, Pose2};
use crate::core::lidar::{Lidar, LidarParams, Scan};
use crate::core::map::OccupancyGrid;
use crate::core::odometry::{OdomReading, Odometry, OdometryFault, OdometryParams};
use crate::core::panorama::{Panorama, PanoramaParams, PanoramaRenderer};
use crate::core::robot::{CmdVel, DiffDrive, RobotParams, footprint_free};
use crate::core::worlds::World;
use aifnav_config::RobotProfile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// All simulator parameters. Their defaults are the default robot profile's (see
/// [`SimParams::from_profile`]); fields left out of a YAML or TOML table keep them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Physics rate, Hz (fixed step `1 / rate_hz`).
    pub rate_hz: f64,
    pub robot: RobotParams,
    pub lidar: LidarParams,
    pub odometry: OdometryParams,
    pub panorama: PanoramaParams,
}

impl Default for SimParams {
    /// The default profile's simulator (see [`SimParams::from_profile`]).
    fn default() -> Self {
        Self::from_profile(&RobotProfile::default(), false).0
    }
}

/// Trajectory samples per simulated second the simulator guarantees at least: the physics
/// rate is never below it.
pub const MIN_TRAJECTORY_HZ: f64 = 10.0;

impl SimParams {
    /// The simulator of a robot profile, and the physics steps per control tick. The profile
    /// is the one source of every parameter.
    ///
    /// - Physics runs at a whole multiple of `control.rate_hz`, the smallest at or above
    ///   `sim.rate_hz` and [`MIN_TRAJECTORY_HZ`], so every control tick is a whole number
    ///   of physics steps (50 Hz physics with 20 Hz control becomes 60 Hz: 3 a tick).
    /// - `base` gives the footprint radius and the limits (reverse as fast as forward).
    /// - `lidar` gives beams, ranges and noise; the beams are turned by `mount_yaw` (the
    ///   published scan is in the sensor frame, beam 0 along the sensor's forward axis).
    ///   The sensor sits at the base centre (`mount_x` is not simulated).
    /// - `sim.odom_noise_per_m` / `per_rad` are the odometry drift per √m / per √rad,
    ///   `sim.odom_rot_noise_per_m` the heading drift per √m, `sim.collision_debounce_s`
    ///   the contact debounce, and `[sim.render]` the panorama renderer: the simulator has
    ///   no parameter the profile does not give.
    /// - The panorama is `camera.width × camera.height` (of a rig: its cameras side by
    ///   side, `camera.panorama_width()` columns) if the profile has a `[camera]` section,
    ///   else `perception.panorama_width × panorama_height`.
    pub fn from_profile(profile: &RobotProfile, camera_section: bool) -> (Self, u32) {
        let control = profile.control.rate_hz;
        let physics_min = profile.sim.rate_hz.max(MIN_TRAJECTORY_HZ);
        // The epsilon keeps exact multiples exact (100 / 20 = 5, not 6).
        let substeps = ((physics_min / control) - 1e-9).ceil().max(1.0) as u32;
        let (width, height) = if camera_section {
            (profile.camera.panorama_width(), profile.camera.height)
        } else {
            (
                profile.perception.panorama_width,
                profile.perception.panorama_height,
            )
        };
        let params = SimParams {
            rate_hz: control * f64::from(substeps),
            robot: RobotParams::from_profile(&profile.base, &profile.sim),
            lidar: profile.lidar.clone(),
            odometry: OdometryParams::from_profile(&profile.sim),
            panorama: PanoramaParams::from_profile(&profile.sim.render, width, height),
        };
        (params, substeps)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("rate_hz", self.rate_hz)?;
        if self.rate_hz > 10_000.0 {
            return Err(SimError::param("rate_hz", self.rate_hz, "must be <= 10000"));
        }
        self.robot.validate()?;
        self.lidar.validate()?;
        self.odometry.validate()?;
        self.panorama.validate()?;
        Ok(())
    }
}

/// A scenario event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Event {
    /// Adds a box (ids are unique).
    AddBox { id: String, obstacle: BoxObstacle },
    /// Moves a box to a new pose (centre and yaw, map frame).
    MoveBox { id: String, pose: Pose2 },
    /// Removes a box.
    RemoveBox { id: String },
    /// Moves the robot without notice (kidnapping): ground truth jumps, velocities drop to
    /// zero, odometry is *not* told. Rejected if the footprint would not be free.
    Teleport { pose: Pose2 },
    /// A hallucinating lidar: for `duration` seconds (for the rest of the run when left
    /// out), in every scan each beam whose bearing lies in `sector` (every beam when left
    /// out) reads `range_max` with probability `fraction` (default 1), whatever it would
    /// hit: it "sees" through walls and boxes. The draws come from a random stream of
    /// their own (from the run's seed), so the run stays reproducible and the lidar noise
    /// and odometry drift are those of the run without the fault. A new fault replaces
    /// the one in force. The noise-free scan ([`Simulator::scan_noiseless`]) and the
    /// coverage (what the lidar truly sees) are not affected.
    LidarFault {
        #[serde(default)]
        sector: Option<Sector>,
        #[serde(default = "one")]
        fraction: f64,
        #[serde(default)]
        duration: Option<f64>,
    },
    /// A systematic odometry error ([`OdometryFault`]) for `duration` seconds (for the
    /// rest of the run when left out): the measured translation is multiplied by `scale`
    /// (default 1), the measured rotation by `turn_scale` (default 1), and
    /// `heading_bias_per_m` radians (default 0) are added per metre driven. The random
    /// drift of the profile goes on on top. A new fault replaces the one in force.
    OdometryFault {
        #[serde(default = "one")]
        scale: f64,
        #[serde(default = "one")]
        turn_scale: f64,
        #[serde(default)]
        heading_bias_per_m: f64,
        #[serde(default)]
        duration: Option<f64>,
    },
}

fn one() -> f64 {
    1.0
}

/// Bearings in the lidar's frame (0 = the sensor's forward axis, CCW), radians: from
/// `from` counter-clockwise to `to` (a sector may wrap through ±π; `to - from >= 2π` is
/// every bearing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sector {
    pub from: f64,
    pub to: f64,
}

impl Sector {
    /// Whether bearing `b` (radians, sensor frame) lies in the sector.
    pub fn contains(&self, b: f64) -> bool {
        let width = self.to - self.from;
        if width >= std::f64::consts::TAU {
            return true;
        }
        let width = width.rem_euclid(std::f64::consts::TAU);
        (b - self.from).rem_euclid(std::f64::consts::TAU) <= width + 1e-12
    }
}

fn check_duration(field: &str, d: Option<f64>) -> Result<(), SimError> {
    match d {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(SimError::param(
            field,
            v,
            "must be a finite number of seconds > 0 (leave it out for the rest of the run)",
        )),
        _ => Ok(()),
    }
}

impl Event {
    /// Checks the event's own fields (what does not depend on the world or the boxes in
    /// it); the error names the field and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        match self {
            Event::AddBox { id, obstacle } => {
                obstacle
                    .validate()
                    .map_err(|(field, value)| SimError::InvalidBox {
                        id: id.clone(),
                        field,
                        value,
                    })
            }
            Event::MoveBox { id, pose } => {
                for (field, v) in [
                    ("pose.x", pose.x),
                    ("pose.y", pose.y),
                    ("pose.yaw", pose.yaw),
                ] {
                    if !v.is_finite() {
                        return Err(SimError::InvalidBox {
                            id: id.clone(),
                            field,
                            value: v,
                        });
                    }
                }
                Ok(())
            }
            Event::RemoveBox { .. } => Ok(()),
            Event::Teleport { pose } => {
                if pose.is_finite() {
                    Ok(())
                } else {
                    Err(SimError::PoseNotFinite {
                        what: "teleport",
                        pose: *pose,
                    })
                }
            }
            Event::LidarFault {
                sector,
                fraction,
                duration,
            } => {
                if let Some(s) = sector {
                    for (field, v) in [
                        ("lidar_fault.sector.from", s.from),
                        ("lidar_fault.sector.to", s.to),
                    ] {
                        if !(v.is_finite() && v.abs() <= 2.0 * std::f64::consts::TAU) {
                            return Err(SimError::param(
                                field,
                                v,
                                "must be a finite bearing in radians within ±4π",
                            ));
                        }
                    }
                }
                if !(fraction.is_finite() && *fraction > 0.0 && *fraction <= 1.0) {
                    return Err(SimError::param(
                        "lidar_fault.fraction",
                        fraction,
                        "must be a probability in (0, 1]",
                    ));
                }
                check_duration("lidar_fault.duration", *duration)
            }
            Event::OdometryFault {
                scale,
                turn_scale,
                heading_bias_per_m,
                duration,
            } => {
                OdometryFault {
                    scale: *scale,
                    turn_scale: *turn_scale,
                    heading_bias_per_m: *heading_bias_per_m,
                }
                .validate()?;
                check_duration("odometry_fault.duration", *duration)
            }
        }
    }
}

/// A lidar fault in force (see [`Event::LidarFault`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ActiveLidarFault {
    sector: Option<Sector>,
    fraction: f64,
    /// Simulated time at which it ends, seconds.
    until: Option<f64>,
}

/// When a scheduled event fires: at the start of the first physics step that begins at or
/// after this simulated time (seconds) / step number, or once the robot has been at a
/// place and left it. Serialised as `{time: 5.0}`, `{step: 500}` or
/// `{visited: {x: 0.6, y: 3.45, radius: 0.5, away: 1.5}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TriggerRepr", into = "TriggerRepr")]
pub enum Trigger {
    Time(f64),
    Step(u64),
    /// The first physics step at which the robot's true position, having slowed below
    /// [`VisitedTrigger::SLOW`] within `radius` of `(x, y)` (map frame, metres) since
    /// the start, is at least `away` from it: an event tied to where the run has been,
    /// not to the clock (a box moved onto a place the robot has visited, a kidnapping
    /// into a part of the map it knows). Driving through the place does not count. The
    /// robot slows on each place it reaches (control brakes on the goal), but need not
    /// stop there: with the next goal already given, it drives on.
    Visited(VisitedTrigger),
}

/// See [`Trigger::Visited`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisitedTrigger {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub away: f64,
}

impl VisitedTrigger {
    /// The speed (m/s) below which the robot counts as reaching a place, not driving
    /// through it: the TurtleBot3s cruise at 0.26 m/s and slow to 0.05–0.1 m/s on the
    /// goal they reach.
    pub const SLOW: f64 = 0.1;

    /// Why the trigger can never fire sensibly, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        if !(self.x.is_finite() && self.y.is_finite()) {
            return Err(format!(
                "trigger visited ({}, {}): must be finite",
                self.x, self.y
            ));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!(
                "trigger visited.radius = {}: must be > 0",
                self.radius
            ));
        }
        if !(self.away.is_finite() && self.away > self.radius) {
            return Err(format!(
                "trigger visited.away = {}: must be finite and more than the radius {}",
                self.away, self.radius
            ));
        }
        Ok(())
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TriggerRepr {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    time: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    step: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    visited: Option<VisitedTrigger>,
}

impl TryFrom<TriggerRepr> for Trigger {
    type Error = String;
    fn try_from(r: TriggerRepr) -> Result<Self, String> {
        match (r.time, r.step, r.visited) {
            (Some(t), None, None) if t.is_finite() && t >= 0.0 => Ok(Trigger::Time(t)),
            (Some(t), None, None) => Err(format!("trigger time = {t}: must be finite and >= 0")),
            (None, Some(n), None) => Ok(Trigger::Step(n)),
            (None, None, Some(v)) => v.check().map(|()| Trigger::Visited(v)),
            _ => Err("a trigger needs exactly one of `time`, `step` or `visited`".into()),
        }
    }
}

impl From<Trigger> for TriggerRepr {
    fn from(t: Trigger) -> Self {
        let mut r = TriggerRepr {
            time: None,
            step: None,
            visited: None,
        };
        match t {
            Trigger::Time(t) => r.time = Some(t),
            Trigger::Step(n) => r.step = Some(n),
            Trigger::Visited(v) => r.visited = Some(v),
        }
        r
    }
}

/// An event with its trigger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledEvent {
    pub at: Trigger,
    pub event: Event,
}

/// What happened to a scheduled event.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecord {
    /// Step count and simulated time when it fired.
    pub step: u64,
    pub time: f64,
    pub event: Event,
    pub result: Result<(), SimError>,
}

/// A lidar fault in force, as a resume point keeps it (see [`Event::LidarFault`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LidarFaultState {
    /// `[from, to]` of the sector, if any.
    pub sector: Option<[f64; 2]>,
    pub fraction: f64,
    pub until: Option<f64>,
}

/// A fired scenario event, as a resume point keeps it: its index in the schedule (the
/// order [`Simulator::schedule`] got them), when it fired, and why it was refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FiredState {
    pub index: u32,
    pub step: u64,
    pub time: f64,
    pub error: Option<String>,
}

/// Everything of a [`Simulator`] that changes once it runs, but the seen floor
/// ([`Coverage::seen_cells`]): with the same world, parameters, seed and schedule,
/// [`Simulator::restore`] continues the run exactly where it was (the random streams go
/// on from the words already drawn).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    pub steps: u64,
    pub accum: f64,
    pub pose: Pose2,
    pub linear: f64,
    pub angular: f64,
    pub odometry: crate::core::odometry::OdometryState,
    pub lidar_rng_word_pos: u128,
    pub fault_rng_word_pos: u128,
    pub lidar_fault: Option<LidarFaultState>,
    pub odometry_fault_until: Option<f64>,
    /// The boxes in the world, with their ids.
    pub boxes: Vec<(String, BoxObstacle)>,
    /// The events still waiting: their schedule index and whether their visited place has
    /// been reached.
    pub pending: Vec<(u32, bool)>,
    pub fired: Vec<FiredState>,
    pub collisions: u64,
    pub blocked_steps: u64,
    pub last_blocked: Option<u64>,
    pub rejected_inputs: u64,
}

/// The simulator.
#[derive(Debug, Clone)]
pub struct Simulator {
    world: World,
    params: SimParams,
    seed: u64,
    dt: f64,
    steps: u64,
    accum: f64,
    robot: DiffDrive,
    odom: Odometry,
    lidar: Lidar,
    lidar_rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    lidar_fault: Option<ActiveLidarFault>,
    /// When the odometry fault in force ends, simulated seconds (`None`: never, or none).
    odometry_fault_until: Option<f64>,
    renderer: PanoramaRenderer,
    coverage: Coverage,
    box_ids: Vec<String>,
    boxes: Vec<BoxObstacle>,
    schedule: Vec<ScheduledEvent>,
    /// Per scheduled event: whether its [`Trigger::Visited`] place has been reached.
    armed: Vec<bool>,
    /// Per scheduled event: its index in the order scheduled.
    schedule_ids: Vec<u32>,
    /// Events scheduled so far.
    scheduled: u32,
    log: Vec<EventRecord>,
    /// Per fired event: its index in the order scheduled.
    log_ids: Vec<u32>,
    collisions: u64,
    blocked_steps: u64,
    last_blocked: Option<u64>,
    rejected_inputs: u64,
    debounce_steps: u64,
}

impl Simulator {
    /// A simulator with the robot at `world.start`, at rest, time 0.
    pub fn new(world: World, params: SimParams, seed: u64) -> Result<Simulator, SimError> {
        params.validate()?;
        let start = world.start;
        if !start.is_finite() {
            return Err(SimError::PoseNotFinite {
                what: "start",
                pose: start,
            });
        }
        if !footprint_free(&world.grid, &[], &[], start.x, start.y, params.robot.radius) {
            return Err(SimError::PoseBlocked {
                what: "start",
                pose: start,
            });
        }
        let mut odom_rng = ChaCha8Rng::seed_from_u64(seed);
        odom_rng.set_stream(2);
        let mut lidar_rng = ChaCha8Rng::seed_from_u64(seed);
        lidar_rng.set_stream(1);
        let mut fault_rng = ChaCha8Rng::seed_from_u64(seed);
        fault_rng.set_stream(3);
        let dt = 1.0 / params.rate_hz;
        Ok(Simulator {
            lidar: Lidar::new(params.lidar.clone())?,
            renderer: PanoramaRenderer::new(&world.grid, params.panorama.clone())?,
            coverage: Coverage::new(&world.grid, start.x, start.y, params.robot.radius),
            odom: Odometry::new(params.odometry.clone(), odom_rng),
            robot: DiffDrive::new(start),
            lidar_rng,
            fault_rng,
            lidar_fault: None,
            odometry_fault_until: None,
            debounce_steps: (params.robot.collision_debounce * params.rate_hz).round() as u64,
            world,
            params,
            seed,
            dt,
            steps: 0,
            accum: 0.0,
            box_ids: Vec::new(),
            boxes: Vec::new(),
            schedule: Vec::new(),
            armed: Vec::new(),
            schedule_ids: Vec::new(),
            scheduled: 0,
            log: Vec::new(),
            log_ids: Vec::new(),
            collisions: 0,
            blocked_steps: 0,
            last_blocked: None,
            rejected_inputs: 0,
        })
    }

    // ----- time -----------------------------------------------------------------------

    /// Advances simulated time by `dt` seconds with the command `cmd` held, in whole
    /// physics steps (a remainder shorter than one step is carried to the next call).
    /// Returns the number of physics steps run. A non-finite command is replaced by a stop;
    /// a negative or non-finite `dt` advances nothing; both count in
    /// [`Simulator::rejected_inputs`].
    pub fn step(&mut self, cmd: CmdVel, dt: f64) -> usize {
        if !(dt.is_finite() && dt >= 0.0) {
            self.rejected_inputs += 1;
            return 0;
        }
        let cmd = if cmd.is_finite() {
            cmd
        } else {
            self.rejected_inputs += 1;
            CmdVel::STOP
        };
        self.accum += dt;
        let eps = 1e-6 * self.dt;
        let mut n = 0;
        while self.accum + eps >= self.dt {
            self.accum -= self.dt;
            self.physics_step(cmd);
            n += 1;
        }
        if self.accum < 0.0 {
            self.accum = 0.0;
        }
        n
    }

    /// Runs exactly one physics step.
    pub fn step_once(&mut self, cmd: CmdVel) {
        let cmd = if cmd.is_finite() {
            cmd
        } else {
            self.rejected_inputs += 1;
            CmdVel::STOP
        };
        self.physics_step(cmd);
    }

    fn physics_step(&mut self, cmd: CmdVel) {
        self.fire_due_events();
        // An odometry fault covers the physics steps that begin in its window.
        if let Some(until) = self.odometry_fault_until
            && self.time() >= until - 1e-6 * self.dt
        {
            self.odom.set_fault(None);
            self.odometry_fault_until = None;
        }
        let out = self.robot.step(
            cmd,
            self.dt,
            &self.params.robot,
            &self.world.grid,
            &self.boxes,
        );
        self.steps += 1;
        if out.blocked {
            self.blocked_steps += 1;
            let new_contact = match self.last_blocked {
                None => true,
                Some(k) => self.steps - k > self.debounce_steps,
            };
            if new_contact {
                self.collisions += 1;
            }
            self.last_blocked = Some(self.steps);
        }
        let delta = out.from.between(&out.to);
        self.odom.update(&delta, self.dt);
    }

    /// Physics step length, seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Physics steps run so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }
    /// Simulated time, nanoseconds.
    pub fn time_ns(&self) -> u64 {
        (self.steps as f64 * self.dt * 1e9).round() as u64
    }

    // ----- sensors --------------------------------------------------------------------

    /// A lidar scan from the true pose (with noise); marks the floor it sees for coverage.
    pub fn scan(&mut self) -> Scan {
        let mut s = Scan::default();
        self.scan_into(&mut s);
        s
    }

    /// [`Simulator::scan`] into a reused buffer.
    pub fn scan_into(&mut self, out: &mut Scan) {
        let cov = &mut self.coverage;
        self.lidar.scan_into(
            &self.world.grid,
            &self.boxes,
            &self.robot.pose,
            Some(&mut self.lidar_rng),
            |i| cov.mark(i),
            out,
        );
        out.stamp_ns = self.time_ns();
        self.apply_lidar_fault(out);
    }

    /// Replaces the beams of the lidar fault in force by `range_max`.
    fn apply_lidar_fault(&mut self, out: &mut Scan) {
        let Some(f) = self.lidar_fault else {
            return;
        };
        if f.until.is_some_and(|u| self.time() >= u - 1e-6 * self.dt) {
            self.lidar_fault = None;
            return;
        }
        let inc = f64::from(out.angle_increment);
        let rmax = out.range_max;
        for (i, r) in out.ranges.iter_mut().enumerate() {
            let bearing = inc * i as f64;
            if f.sector.is_some_and(|s| !s.contains(bearing)) {
                continue;
            }
            if f.fraction >= 1.0 || self.fault_rng.random::<f64>() < f.fraction {
                *r = rmax;
            }
        }
    }

    /// Whether a lidar fault is in force.
    pub fn lidar_fault_active(&self) -> bool {
        self.lidar_fault
            .is_some_and(|f| f.until.is_none_or(|u| self.time() < u - 1e-6 * self.dt))
    }

    /// The systematic odometry error in force (for the next physics step), if any.
    pub fn odometry_fault(&self) -> Option<&OdometryFault> {
        match self.odometry_fault_until {
            Some(u) if self.time() >= u - 1e-6 * self.dt => None,
            _ => self.odom.fault(),
        }
    }

    /// A noise-free scan from the true pose; no coverage, no random numbers drawn.
    pub fn scan_noiseless(&self) -> Scan {
        let mut s = Scan::default();
        self.lidar.scan_into::<ChaCha8Rng, _>(
            &self.world.grid,
            &self.boxes,
            &self.robot.pose,
            None,
            |_| {},
            &mut s,
        );
        s.stamp_ns = self.time_ns();
        s
    }

    /// The panorama from the true pose. `heading` is the odometry yaw (what a real robot
    /// would stamp), column `c` looks at true yaw + 2π·c/width.
    pub fn panorama(&self) -> Panorama {
        let mut p = Panorama::default();
        self.panorama_into(&mut p);
        p
    }

    /// [`Simulator::panorama`] into a reused buffer.
    pub fn panorama_into(&self, out: &mut Panorama) {
        self.renderer
            .render_into(&self.world.grid, &self.boxes, &self.robot.pose, out);
        out.heading = self.odom.pose().yaw;
        out.stamp_ns = self.time_ns();
    }

    /// Bytes of one panorama (`width × height × 3`, RGB8).
    pub fn panorama_len(&self) -> usize {
        self.renderer.byte_len()
    }

    /// Renders the panorama from the true pose straight into `out` (for example a loaned
    /// shared-memory buffer of [`Simulator::panorama_len`] bytes), with the camera turned
    /// by `mount_yaw` (radians, CCW) from the robot's heading: column `c` looks at
    /// true yaw + `mount_yaw` + 2π·c/width. Returns the heading to stamp: odometry yaw +
    /// `mount_yaw`. Fails, leaving `out` untouched, on a wrong buffer length or a
    /// non-finite `mount_yaw`.
    pub fn panorama_into_slice<O: aifnav_messages::ByteSink + ?Sized>(
        &self,
        mount_yaw: f64,
        out: &mut O,
    ) -> Result<f64, SimError> {
        if !mount_yaw.is_finite() {
            return Err(SimError::param(
                "camera mount_yaw",
                mount_yaw,
                "must be finite",
            ));
        }
        let p = self.robot.pose;
        let camera = Pose2::new(p.x, p.y, crate::core::geom::wrap_angle(p.yaw + mount_yaw));
        self.renderer
            .render_slice(&self.world.grid, &self.boxes, &camera, out)?;
        Ok(self.odom.pose().yaw + mount_yaw)
    }

    /// The odometry reading (odometry frame: origin at the start pose).
    pub fn odometry(&self) -> OdomReading {
        let (linear, angular) = self.odom.velocity();
        OdomReading {
            stamp_ns: self.time_ns(),
            pose: self.odom.pose(),
            linear,
            angular,
        }
    }

    /// The robot's true pose in the map frame.
    pub fn ground_truth(&self) -> Pose2 {
        self.robot.pose
    }

    /// The robot's true velocities (m/s, rad/s).
    pub fn ground_truth_velocity(&self) -> (f64, f64) {
        (self.robot.linear, self.robot.angular)
    }

    /// The true pose of the odometry frame in the map frame (the start pose). Without drift
    /// or teleports, `odom_origin().compose(&odometry().pose) == ground_truth()`.
    pub fn odom_origin(&self) -> Pose2 {
        self.world.start
    }

    /// True distance driven, metres.
    pub fn distance_travelled(&self) -> f64 {
        self.odom.distance()
    }

    // ----- contacts -------------------------------------------------------------------

    /// Collisions: contact episodes (see [`RobotParams::collision_debounce`]).
    pub fn collisions(&self) -> u64 {
        self.collisions
    }
    /// Physics steps whose motion was cut short by contact.
    pub fn blocked_steps(&self) -> u64 {
        self.blocked_steps
    }
    /// Whether the last physics step was blocked.
    pub fn in_contact(&self) -> bool {
        self.last_blocked == Some(self.steps) && self.steps > 0
    }
    /// Inputs rejected by [`Simulator::step`] (non-finite command or bad dt).
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected_inputs
    }

    /// Whether the footprint at `pose` is free of the map and the boxes.
    pub fn is_free(&self, pose: &Pose2) -> bool {
        pose.is_finite()
            && footprint_free(
                &self.world.grid,
                &self.boxes,
                &[],
                pose.x,
                pose.y,
                self.params.robot.radius,
            )
    }

    // ----- events ---------------------------------------------------------------------

    /// Applies an event now (its own fields checked by [`Event::validate`] first).
    pub fn apply(&mut self, event: &Event) -> Result<(), SimError> {
        event.validate()?;
        match event {
            Event::AddBox { id, obstacle } => {
                if self.box_ids.iter().any(|b| b == id) {
                    return Err(SimError::DuplicateBox { id: id.clone() });
                }
                self.box_ids.push(id.clone());
                self.boxes.push(*obstacle);
                Ok(())
            }
            Event::MoveBox { id, pose } => {
                let i = self.box_index(id)?;
                self.boxes[i].pose = *pose;
                Ok(())
            }
            Event::RemoveBox { id } => {
                let i = self.box_index(id)?;
                self.box_ids.remove(i);
                self.boxes.remove(i);
                Ok(())
            }
            Event::Teleport { pose } => {
                if !self.is_free(pose) {
                    return Err(SimError::PoseBlocked {
                        what: "teleport",
                        pose: *pose,
                    });
                }
                self.robot = DiffDrive::new(Pose2::new(
                    pose.x,
                    pose.y,
                    crate::core::geom::wrap_angle(pose.yaw),
                ));
                self.last_blocked = None;
                Ok(())
            }
            Event::LidarFault {
                sector,
                fraction,
                duration,
            } => {
                let now = self.time();
                self.lidar_fault = Some(ActiveLidarFault {
                    sector: *sector,
                    fraction: *fraction,
                    until: duration.map(|d| now + d),
                });
                Ok(())
            }
            Event::OdometryFault {
                scale,
                turn_scale,
                heading_bias_per_m,
                duration,
            } => {
                self.odom.set_fault(Some(OdometryFault {
                    scale: *scale,
                    turn_scale: *turn_scale,
                    heading_bias_per_m: *heading_bias_per_m,
                }));
                self.odometry_fault_until = duration.map(|d| self.time() + d);
                Ok(())
            }
        }
    }

    fn box_index(&self, id: &str) -> Result<usize, SimError> {
        self.box_ids
            .iter()
            .position(|b| b == id)
            .ok_or_else(|| SimError::UnknownBox { id: id.to_string() })
    }

    /// Schedules an event (see [`Trigger`]); the outcome goes to [`Simulator::event_log`].
    pub fn schedule(&mut self, at: Trigger, event: Event) {
        self.schedule.push(ScheduledEvent { at, event });
        self.schedule_ids.push(self.scheduled);
        self.scheduled += 1;
    }

    /// Schedules several events.
    pub fn schedule_all(&mut self, events: impl IntoIterator<Item = ScheduledEvent>) {
        for e in events {
            self.schedule(e.at, e.event);
        }
    }

    /// Events still waiting.
    pub fn pending_events(&self) -> &[ScheduledEvent] {
        &self.schedule
    }

    /// Events fired so far, with their outcome.
    pub fn event_log(&self) -> &[EventRecord] {
        &self.log
    }

    fn fire_due_events(&mut self) {
        if self.schedule.is_empty() {
            return;
        }
        let now = self.time();
        let step = self.steps;
        let eps = 1e-6 * self.dt;
        let here = self.robot.pose;
        let slow = self.robot.linear.abs() < VisitedTrigger::SLOW;
        self.armed.resize(self.schedule.len(), false);
        let mut i = 0;
        while i < self.schedule.len() {
            let due = match self.schedule[i].at {
                Trigger::Time(t) => !t.is_finite() || t <= now + eps,
                Trigger::Step(n) => n <= step,
                Trigger::Visited(v) => {
                    let d = (here.x - v.x).hypot(here.y - v.y);
                    if d <= v.radius && slow {
                        self.armed[i] = true;
                    }
                    self.armed[i] && d >= v.away
                }
            };
            if due {
                self.armed.remove(i);
                self.log_ids.push(self.schedule_ids.remove(i));
                let ev = self.schedule.remove(i);
                let result = if let Trigger::Time(t) = ev.at
                    && !t.is_finite()
                {
                    Err(SimError::param("trigger.time", t, "must be finite"))
                } else {
                    self.apply(&ev.event)
                };
                self.log.push(EventRecord {
                    step,
                    time: now,
                    event: ev.event,
                    result,
                });
            } else {
                i += 1;
            }
        }
    }

    /// The boxes with their ids.
    pub fn boxes(&self) -> impl Iterator<Item = (&str, &BoxObstacle)> {
        self.box_ids
            .iter()
            .map(String::as_str)
            .zip(self.boxes.iter())
    }

    /// A box by id.
    pub fn box_by_id(&self, id: &str) -> Option<&BoxObstacle> {
        self.box_index(id).ok().map(|i| &self.boxes[i])
    }

    // ----- resume points --------------------------------------------------------------

    /// What has changed since [`Simulator::new`] (see [`SimState`]).
    pub fn state(&self) -> SimState {
        let mut armed = self.armed.clone();
        armed.resize(self.schedule.len(), false);
        SimState {
            steps: self.steps,
            accum: self.accum,
            pose: self.robot.pose,
            linear: self.robot.linear,
            angular: self.robot.angular,
            odometry: self.odom.state(),
            lidar_rng_word_pos: self.lidar_rng.get_word_pos(),
            fault_rng_word_pos: self.fault_rng.get_word_pos(),
            lidar_fault: self.lidar_fault.map(|f| LidarFaultState {
                sector: f.sector.map(|s| [s.from, s.to]),
                fraction: f.fraction,
                until: f.until,
            }),
            odometry_fault_until: self.odometry_fault_until,
            boxes: self
                .box_ids
                .iter()
                .cloned()
                .zip(self.boxes.iter().copied())
                .collect(),
            pending: self.schedule_ids.iter().copied().zip(armed).collect(),
            fired: self
                .log_ids
                .iter()
                .zip(&self.log)
                .map(|(&index, r)| FiredState {
                    index,
                    step: r.step,
                    time: r.time,
                    error: r.result.as_ref().err().map(ToString::to_string),
                })
                .collect(),
            collisions: self.collisions,
            blocked_steps: self.blocked_steps,
            last_blocked: self.last_blocked,
            rejected_inputs: self.rejected_inputs,
        }
    }

    /// Continues a run from `state` and the floor it had seen (`seen`, grid indices):
    /// call on a simulator just made by [`Simulator::new`] with the run's world,
    /// parameters and seed, and given the run's whole schedule. Refuses (changing
    /// nothing) a state that cannot be this run's: an event index not scheduled, a seen
    /// cell that is not reachable floor, a pose or number that is not finite.
    pub fn restore(&mut self, state: &SimState, seen: &[u32]) -> Result<(), SimError> {
        if self.steps != 0 || !self.log.is_empty() {
            return Err(SimError::param(
                "resume",
                self.steps,
                "a simulator is restored before its first step",
            ));
        }
        for (field, v) in [
            ("accum", state.accum),
            ("pose.x", state.pose.x),
            ("pose.y", state.pose.y),
            ("pose.yaw", state.pose.yaw),
            ("linear", state.linear),
            ("angular", state.angular),
        ] {
            if !v.is_finite() {
                return Err(SimError::param(field, v, "must be finite"));
            }
        }
        let n = self.scheduled;
        let mut used = vec![false; n as usize];
        for i in state
            .pending
            .iter()
            .map(|p| p.0)
            .chain(state.fired.iter().map(|f| f.index))
        {
            if i >= n || std::mem::replace(&mut used[i as usize], true) {
                return Err(SimError::param(
                    "scenario event index",
                    i,
                    format!("not one of the {n} scheduled events (or twice)"),
                ));
            }
        }
        if used.iter().any(|u| !u) {
            return Err(SimError::param(
                "scenario events",
                state.pending.len() + state.fired.len(),
                format!("the run scheduled {n}"),
            ));
        }
        let mut odom = self.odom.clone();
        odom.restore(&state.odometry)?;
        let mut coverage = self.coverage.clone();
        coverage
            .restore_seen(seen)
            .map_err(|c| SimError::param("coverage cell", c, "is not reachable floor"))?;
        let by_id: Vec<ScheduledEvent> = self.schedule.clone();
        self.schedule = state
            .pending
            .iter()
            .map(|p| by_id[p.0 as usize].clone())
            .collect();
        self.armed = state.pending.iter().map(|p| p.1).collect();
        self.schedule_ids = state.pending.iter().map(|p| p.0).collect();
        self.log = state
            .fired
            .iter()
            .map(|f| EventRecord {
                step: f.step,
                time: f.time,
                event: by_id[f.index as usize].event.clone(),
                result: f
                    .error
                    .clone()
                    .map_or(Ok(()), |e| Err(SimError::Restored(e))),
            })
            .collect();
        self.log_ids = state.fired.iter().map(|f| f.index).collect();
        self.odom = odom;
        self.coverage = coverage;
        self.steps = state.steps;
        self.accum = state.accum;
        self.robot = DiffDrive {
            pose: state.pose,
            linear: state.linear,
            angular: state.angular,
        };
        self.lidar_rng.set_word_pos(state.lidar_rng_word_pos);
        self.fault_rng.set_word_pos(state.fault_rng_word_pos);
        self.lidar_fault = state.lidar_fault.map(|f| ActiveLidarFault {
            sector: f.sector.map(|[from, to]| Sector { from, to }),
            fraction: f.fraction,
            until: f.until,
        });
        self.odometry_fault_until = state.odometry_fault_until;
        self.box_ids = state.boxes.iter().map(|b| b.0.clone()).collect();
        self.boxes = state.boxes.iter().map(|b| b.1).collect();
        self.collisions = state.collisions;
        self.blocked_steps = state.blocked_steps;
        self.last_blocked = state.last_blocked;
        self.rejected_inputs = state.rejected_inputs;
        Ok(())
    }

    /// Keeps the floor cells newly seen for [`Simulator::take_new_coverage`] (on) or not.
    pub fn track_new_coverage(&mut self, on: bool) {
        self.coverage.track_new(on);
    }

    /// The floor cells newly seen since the last call (see [`Coverage::take_new`]).
    pub fn take_new_coverage(&mut self) -> Vec<u32> {
        self.coverage.take_new()
    }

    // ----- coverage -------------------------------------------------------------------

    /// Reachable floor seen by the lidar so far and all reachable floor (m²).
    pub fn coverage(&self) -> CoverageStats {
        self.coverage.stats()
    }

    /// The coverage tracker (per-cell masks).
    pub fn coverage_tracker(&self) -> &Coverage {
        &self.coverage
    }

    /// Forgets the seen floor.
    pub fn reset_coverage(&mut self) {
        self.coverage.reset();
    }

    // ----- accessors ------------------------------------------------------------------

    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn grid(&self) -> &OccupancyGrid {
        &self.world.grid
    }
    pub fn params(&self) -> &SimParams {
        &self.params
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn lidar_params(&self) -> &LidarParams {
        self.lidar.params()
    }
    pub fn panorama_params(&self) -> &PanoramaParams {
        self.renderer.params()
    }
}
