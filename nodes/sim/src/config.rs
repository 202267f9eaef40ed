//! The command line and the resolved configuration of the simulator process: world,
//! robot profile mapped onto [`SimParams`], start pose, scenario and timing.

use std::path::{Path, PathBuf};
use std::time::Duration;

use aifnav_config::RobotProfile;
use aifnav_messages::ServiceNames;
use anyhow::{Context, bail};
use clap::Parser;

use crate::core::geom::Pose2;
use crate::core::sim::{ScheduledEvent, SimParams};
use crate::core::worlds::World;
use crate::scenario::Scenario;

pub use crate::core::sim::MIN_TRAJECTORY_HZ;

/// `aifnav-sim`: the built-in 2-D simulator as an iceoryx2 process.
#[derive(Debug, Clone, Parser)]
#[command(name = "aifnav-sim", version, about = "aifnav simulator node")]
pub struct Args {
    /// Service-name prefix of the stack.
    #[arg(long, default_value = ServiceNames::DEFAULT_PREFIX)]
    pub prefix: String,
    /// World: a built-in name (warehouse, house, mini_warehouse, tolman) or a Nav2 map
    /// YAML file (default: the scenario's, else warehouse).
    #[arg(long)]
    pub world: Option<String>,
    /// Robot profile: a built-in name or a .toml file (default: the scenario's, else
    /// turtlebot3_waffle).
    #[arg(long)]
    pub robot: Option<String>,
    /// Start pose `x,y,yaw` in the map frame (metres, radians); default: the scenario's,
    /// else the world's.
    #[arg(long, value_name = "X,Y,YAW", allow_hyphen_values = true, value_parser = parse_pose)]
    pub start: Option<Pose2>,
    /// Seed of the lidar noise and the odometry drift.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Tick on the wall clock with the latest command instead of lock-step simulated time.
    #[arg(long)]
    pub realtime: bool,
    /// Scenario: a shipped name (moved_box, kidnapping, kidnapping_unknown, hallucinating_lidar,
    /// odometry_drift) or a YAML file: a list of timed events (`- at: {time: 5.0}` /
    /// `{step: 100}`, `event: {type: add_box | move_box | remove_box | teleport |
    /// lidar_fault | odometry_fault, ...}`), or a mapping `{world, robot, start,
    /// max_steps, events}` (the flags override its fields).
    #[arg(long, value_name = "NAME|FILE")]
    pub scenario: Option<String>,
    /// Directory for trajectory.csv, coverage.csv and sim_summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Stop (exit 0) once this much simulated time has passed, seconds.
    #[arg(long, value_name = "S", value_parser = parse_non_negative)]
    pub max_sim_time: Option<f64>,
    /// Wall-clock seconds without an answer after which lock-step logs that nobody
    /// answers (it keeps waiting). Without `--await-subscribers` it also re-sends the tick
    /// and re-captures then.
    #[arg(long, value_name = "S", default_value_t = 5.0, value_parser = parse_positive)]
    pub wait_timeout: f64,
    /// Lock-step readiness handshake: publish nothing until every listed topic has at
    /// least that many subscribers (and wake-up listeners), e.g.
    /// `odom=3,scan=2,panorama=1`; afterwards a tick is re-sent and re-captured only
    /// when a new subscriber connects (a restarted node), never on a timeout.
    #[arg(long, value_name = "TOPIC=N,...", value_parser = parse_await)]
    pub await_subscribers: Option<AwaitSubscribers>,
    /// Lock-step: end the run once the motion of goal N has ended (default: the
    /// scenario's, else none).
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Lock-step: end the run once this distance has been driven, metres.
    #[arg(long, value_name = "M", value_parser = parse_positive)]
    pub max_distance: Option<f64>,
    /// Lock-step: end the run once this share of the reachable floor has been seen.
    #[arg(long, value_name = "F", value_parser = parse_positive)]
    pub stop_coverage: Option<f64>,
    /// Lock-step: end the run once the motion of the goal that came with the agent's
    /// verdict "exploration complete" has ended.
    #[arg(long)]
    pub stop_on_complete: bool,
    /// Real time: stream panoramas at the profile's `camera.rate_hz` of simulated time
    /// (as a robot's camera streams), besides the captures on motion results. For the
    /// simulator as a ROS 2 robot, whose camera topic a gateway takes its captures from.
    #[arg(long, requires = "realtime")]
    pub camera_stream: bool,
    /// Keep a resume point in FILE (and FILE.journal) and, if it exists, continue the
    /// world from it: the pose, odometry, time, random streams, coverage and output files
    /// where the last process left them (see `aifnav_sim::resume`). A resume point of
    /// another run (world, robot, seed, ...) or a damaged one is refused.
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
}

/// Minimum subscribers per published topic before the first publish (see
/// `--await-subscribers`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AwaitSubscribers {
    pub odom: usize,
    pub scan: usize,
    pub sim_status: usize,
    pub panorama: usize,
}

/// Parses `topic=n,...` over the simulator's topics (odom, scan, sim_status, panorama).
pub fn parse_await(s: &str) -> Result<AwaitSubscribers, String> {
    let mut a = AwaitSubscribers::default();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (topic, n) = part
            .split_once('=')
            .ok_or_else(|| format!("await-subscribers {part:?}: expected TOPIC=N"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("await-subscribers {part:?}: {n:?} is not a count"))?;
        match topic.trim() {
            "odom" => a.odom = n,
            "scan" => a.scan = n,
            "sim_status" => a.sim_status = n,
            "panorama" => a.panorama = n,
            other => {
                return Err(format!(
                    "await-subscribers {part:?}: unknown topic {other:?} (odom, scan, sim_status, panorama)"
                ));
            }
        }
    }
    Ok(a)
}

/// Parses `x,y,yaw` (three finite numbers).
pub fn parse_pose(s: &str) -> Result<Pose2, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "start = {s:?}: expected three comma-separated numbers x,y,yaw"
        ));
    }
    let mut v = [0.0; 3];
    for (i, (p, name)) in parts.iter().zip(["x", "y", "yaw"]).enumerate() {
        let x: f64 = p
            .parse()
            .map_err(|_| format!("start.{name} = {p:?}: not a number"))?;
        if !x.is_finite() {
            return Err(format!("start.{name} = {x}: must be finite"));
        }
        v[i] = x;
    }
    Ok(Pose2::new(v[0], v[1], v[2]))
}

fn parse_non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("{s:?}: must be a finite number >= 0")),
    }
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s:?}: must be a finite number > 0")),
    }
}

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// One control tick per answered scan (the `CmdVel` carrying the tick's stamp).
    LockStep,
    /// One control tick per `1 / control.rate_hz` of wall clock, with the latest command.
    RealTime,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::LockStep => "lockstep",
            Mode::RealTime => "realtime",
        }
    }
}

/// When a lock-step run ends by itself. Each rule is checked at a point of the protocol,
/// never on the wall clock, so the same run always ends at the same tick: the distance and
/// the coverage after every tick's sensing ([`SimCore::stop_after_tick`](crate::adapter::SimCore::stop_after_tick)), the step count
/// when a motion result with a new sequence number arrives ([`SimCore::stop_at_step`](crate::adapter::SimCore::stop_at_step)),
/// instead of capturing the next step's panorama.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StopRules {
    /// Stop once the motion of goal `max_steps` has ended.
    pub max_steps: Option<u64>,
    /// Stop once the ground-truth distance driven reaches this, metres.
    pub max_distance: Option<f64>,
    /// Stop once this share of the reachable floor has been seen.
    pub stop_coverage: Option<f64>,
    /// Stop once the motion of the goal that came with the planner's verdict "exploration
    /// complete" has ended (inference publishes its belief before that goal, so the
    /// simulator has it by then, whatever the timing; in process the frontier explorer's
    /// belief, published after its goal, still reaches the simulator before the motion
    /// result that goal causes).
    pub on_complete: bool,
}

/// Everything the simulator process needs, resolved and validated.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub names: ServiceNames,
    /// iceoryx2 node name.
    pub node_name: String,
    /// The world, with the start pose applied.
    pub world: World,
    pub profile: RobotProfile,
    /// The library's parameters, mapped from the profile (see [`SimParams::from_profile`]).
    pub params: SimParams,
    /// Physics steps per control tick (`params.rate_hz = control.rate_hz · substeps`).
    pub substeps: u32,
    /// Yaw of the camera's column 0 relative to the robot's heading, radians.
    pub camera_mount_yaw: f64,
    pub seed: u64,
    pub mode: Mode,
    pub scenario: Vec<ScheduledEvent>,
    pub out_dir: Option<PathBuf>,
    /// Stop after this much simulated time, seconds.
    pub max_sim_time: Option<f64>,
    /// Lock-step: log "nobody answers" after this long without the answer (and, without
    /// `await_subscribers`, re-send the tick and re-capture).
    pub wait_timeout: Duration,
    /// Lock-step readiness handshake (see [`AwaitSubscribers`]).
    pub await_subscribers: Option<AwaitSubscribers>,
    /// When a lock-step run ends by itself.
    pub stop_rules: StopRules,
    /// Real time: a command older than this is replaced by a stop.
    pub command_timeout: Duration,
    /// Real time: also capture every this many ticks (`--camera-stream`: the profile's
    /// `camera.rate_hz`); `None`: only at start and on motion results.
    pub camera_every_ticks: Option<u64>,
    /// The resume point (`--resume`): kept every tick, continued from at start.
    pub resume: Option<PathBuf>,
    /// When the resume point writes a new snapshot.
    pub resume_policy: crate::resume::CompactPolicy,
}

impl NodeConfig {
    /// A configuration with the defaults of the command line: no scenario, no outputs,
    /// no time limit. `camera_section` says whether the profile has a `[camera]` table
    /// (its size then overrides perception's working size for the panorama).
    pub fn new(
        names: ServiceNames,
        world: World,
        profile: RobotProfile,
        camera_section: bool,
        seed: u64,
        mode: Mode,
    ) -> anyhow::Result<Self> {
        let (params, substeps) = SimParams::from_profile(&profile, camera_section);
        params
            .validate()
            .context("robot profile does not map onto valid simulator parameters")?;
        Ok(Self {
            names,
            node_name: "sim".into(),
            world,
            camera_mount_yaw: profile.camera.mount_yaw,
            profile,
            params,
            substeps,
            seed,
            mode,
            scenario: Vec::new(),
            out_dir: None,
            max_sim_time: None,
            wait_timeout: Duration::from_secs(5),
            await_subscribers: None,
            stop_rules: StopRules::default(),
            command_timeout: Duration::from_millis(500),
            camera_every_ticks: None,
            resume: None,
            resume_policy: crate::resume::DEFAULT_COMPACTION,
        })
    }

    /// Resolves the command line: loads the world, profile and scenario.
    pub fn from_args(args: &Args) -> anyhow::Result<Self> {
        let names = ServiceNames::new(&args.prefix).context("--prefix")?;
        let scenario = match &args.scenario {
            Some(s) => Some(Scenario::resolve(s).context("--scenario")?),
            None => None,
        };
        let sc = scenario.as_ref();
        let robot = args
            .robot
            .clone()
            .or_else(|| sc.and_then(|s| s.robot.clone()))
            .unwrap_or_else(|| "turtlebot3_waffle".into());
        let world_name = args
            .world
            .clone()
            .or_else(|| sc.and_then(|s| s.world.clone()))
            .unwrap_or_else(|| "warehouse".into());
        let profile = RobotProfile::resolve(&robot).context("--robot")?;
        let camera_section = has_camera_section(&robot);
        let mut world = World::resolve(&world_name).context("--world")?;
        if let Some(start) = args.start.or_else(|| sc.and_then(|s| s.start)) {
            world = world.with_start(start);
        }
        let mode = if args.realtime {
            Mode::RealTime
        } else {
            Mode::LockStep
        };
        let mut cfg = Self::new(names, world, profile, camera_section, args.seed, mode)?;
        if let Some(s) = scenario.as_ref() {
            check_teleports(s, &cfg.world, cfg.params.robot.radius)
                .with_context(|| format!("--scenario {}", s.name))?;
            cfg.scenario = s.events.clone();
        }
        cfg.out_dir = args.out.clone();
        cfg.resume = args.resume.clone();
        cfg.max_sim_time = args.max_sim_time;
        cfg.wait_timeout = Duration::from_secs_f64(args.wait_timeout);
        cfg.await_subscribers = args.await_subscribers;
        cfg.stop_rules = StopRules {
            max_steps: args.max_steps.or_else(|| sc.and_then(|s| s.max_steps)),
            max_distance: args.max_distance,
            stop_coverage: args.stop_coverage,
            on_complete: args.stop_on_complete,
        };
        if args.camera_stream {
            cfg.camera_every_ticks = Some(camera_every_ticks(
                cfg.control_rate_hz(),
                cfg.profile.camera.rate_hz,
            )?);
        }
        Ok(cfg)
    }

    /// Control ticks per simulated second.
    pub fn control_rate_hz(&self) -> f64 {
        self.profile.control.rate_hz
    }

    /// Simulated seconds per control tick.
    pub fn tick_seconds(&self) -> f64 {
        f64::from(self.substeps) / self.params.rate_hz
    }

    /// Panorama width and height, pixels.
    pub fn panorama_size(&self) -> (u32, u32) {
        (self.params.panorama.width, self.params.panorama.height)
    }
}

/// Control ticks between two frames of a camera streaming at `camera_hz` (at least 1).
pub fn camera_every_ticks(control_hz: f64, camera_hz: f64) -> anyhow::Result<u64> {
    anyhow::ensure!(
        camera_hz.is_finite() && camera_hz > 0.0,
        "--camera-stream: camera.rate_hz = {camera_hz} must be a positive rate"
    );
    Ok(((control_hz / camera_hz).round() as u64).max(1))
}

/// Whether the profile `name_or_path` (as [`RobotProfile::resolve`] reads it) has a
/// `[camera]` table.
pub fn has_camera_section(name_or_path: &str) -> bool {
    let path = Path::new(name_or_path);
    let text = if name_or_path.ends_with(".toml") || name_or_path.contains('/') || path.is_file() {
        std::fs::read_to_string(path).ok()
    } else {
        RobotProfile::builtin_toml(name_or_path).map(str::to_owned)
    };
    text.and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| t.contains_key("camera"))
}

/// Refuses a teleport onto a pose the robot's disc does not fit at in the world's map
/// (walls do not move; boxes may, so they are checked when the event fires).
pub fn check_teleports(s: &Scenario, world: &World, radius: f64) -> anyhow::Result<()> {
    for (i, e) in s.events.iter().enumerate() {
        if let crate::core::sim::Event::Teleport { pose } = &e.event
            && !crate::core::robot::footprint_free(&world.grid, &[], &[], pose.x, pose.y, radius)
        {
            bail!(
                "events[{i}]: teleport pose ({}, {}) is not free in world {}: the robot's disc of radius {radius} m overlaps a wall or unknown space",
                pose.x,
                pose.y,
                world.name
            );
        }
    }
    Ok(())
}

/// Reads a scenario's events: a shipped name or a YAML file (see [`Scenario`]).
pub fn load_scenario(name_or_path: &str) -> anyhow::Result<Vec<ScheduledEvent>> {
    Ok(Scenario::resolve(name_or_path)?.events)
}

/// Parses a scenario's YAML text (either form, see [`Scenario`]) into its events, every
/// field checked.
pub fn parse_scenario(text: &str) -> anyhow::Result<Vec<ScheduledEvent>> {
    Ok(Scenario::parse("text", text)?.events)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_stream_captures_every_few_ticks_and_needs_real_time() {
        assert_eq!(camera_every_ticks(20.0, 5.0).unwrap(), 4);
        assert_eq!(camera_every_ticks(20.0, 30.0).unwrap(), 1);
        assert!(camera_every_ticks(20.0, 0.0).is_err());
        let parse =
            |v: &[&str]| Args::try_parse_from(std::iter::once("sim").chain(v.iter().copied()));
        assert!(
            parse(&["--camera-stream"]).is_err(),
            "lock-step has no camera stream"
        );
        let cfg = NodeConfig::from_args(
            &parse(&["--realtime", "--camera-stream", "--world", "mini_warehouse"]).unwrap(),
        )
        .unwrap();
        assert_eq!(
            cfg.camera_every_ticks,
            Some(4),
            "turtlebot3_waffle: 20 Hz ticks, 5 Hz camera"
        );
    }

    #[test]
    fn poses_parse_and_reject_garbage() {
        assert_eq!(
            parse_pose("1,-2.5,0.3").unwrap(),
            Pose2::new(1.0, -2.5, 0.3)
        );
        assert_eq!(
            parse_pose(" 1 , 2 , 3 ").unwrap(),
            Pose2::new(1.0, 2.0, 3.0)
        );
        assert!(parse_pose("1,2").unwrap_err().contains("three"));
        assert!(parse_pose("1,x,2").unwrap_err().contains("start.y"));
        assert!(parse_pose("1,2,NaN").unwrap_err().contains("start.yaw"));
        assert!(parse_pose("1,2,inf").is_err());
    }

    #[test]
    fn cli_defaults_and_start_with_minus() {
        let a = Args::parse_from(["aifnav-sim"]);
        assert_eq!(a.prefix, "aifnav/");
        assert_eq!(a.world, None);
        assert_eq!(a.robot, None);
        assert!(!a.realtime && a.start.is_none() && a.out.is_none());
        let a = Args::parse_from(["aifnav-sim", "--start", "-1,2,-0.5", "--max-sim-time", "3"]);
        assert_eq!(a.start, Some(Pose2::new(-1.0, 2.0, -0.5)));
        assert_eq!(a.max_sim_time, Some(3.0));
        assert!(Args::try_parse_from(["aifnav-sim", "--max-sim-time", "-1"]).is_err());
        assert!(Args::try_parse_from(["aifnav-sim", "--start", "1,2"]).is_err());
        let a = Args::parse_from([
            "aifnav-sim",
            "--await-subscribers",
            "odom=3, scan=2,panorama=1",
        ]);
        assert_eq!(
            a.await_subscribers,
            Some(AwaitSubscribers {
                odom: 3,
                scan: 2,
                sim_status: 0,
                panorama: 1
            })
        );
        let e = parse_await("odom=3,goal=1").unwrap_err();
        assert!(e.contains("goal"), "{e}");
        assert!(parse_await("odom=x").unwrap_err().contains("\"x\""));
    }

    #[test]
    fn waffle_maps_onto_sim_params() {
        let p = RobotProfile::builtin("turtlebot3_waffle").unwrap();
        assert!(has_camera_section("turtlebot3_waffle"));
        let (sp, sub) = SimParams::from_profile(&p, true);
        sp.validate().unwrap();
        assert_eq!(sub, 3, "50 Hz physics, 20 Hz control -> 3 steps of 1/60 s");
        assert!((sp.rate_hz - 60.0).abs() < 1e-12);
        assert_eq!(sp.lidar.beams, 360);
        assert_eq!(sp.lidar.range_max, 12.0);
        let mut turned = p.clone();
        turned.lidar.mount_yaw = 0.5;
        turned.camera.mount_yaw = -0.25;
        assert_eq!(
            SimParams::from_profile(&turned, true).0.lidar.mount_yaw,
            0.5
        );
        assert_eq!(sp.robot.radius, 0.22);
        assert_eq!(sp.robot.max_linear, 0.26);
        assert_eq!(sp.odometry.trans_noise, 0.02);
        assert_eq!((sp.panorama.width, sp.panorama.height), (512, 128));
        let (sp, _) = SimParams::from_profile(&p, false);
        assert_eq!((sp.panorama.width, sp.panorama.height), (256, 64));
        // Exact multiples stay exact; slow control keeps >= 10 Hz physics.
        let mut q = p.clone();
        q.sim.rate_hz = 100.0;
        assert_eq!(SimParams::from_profile(&q, true).1, 5);
        q.sim.rate_hz = 1.0;
        q.control.rate_hz = 4.0;
        assert_eq!(SimParams::from_profile(&q, true).1, 3);
    }

    #[test]
    fn every_simulator_parameter_comes_from_the_profile() {
        let waffle = RobotProfile::builtin_toml("turtlebot3_waffle").unwrap();
        let text = waffle
            .replace("wall_height = 2.5", "wall_height = 3.0")
            .replace("fog_distance = 10.0", "fog_distance = 7.0");
        let mut p = RobotProfile::from_toml_str(&text, "test.toml").unwrap();
        p.sim.collision_debounce_s = 0.25;
        p.sim.odom_rot_noise_per_m = 0.0;
        let (sp, _) = SimParams::from_profile(&p, false);
        assert_eq!(sp.panorama.render.wall_height, 3.0);
        assert_eq!(sp.panorama.render.fog_distance, 7.0);
        assert_eq!(sp.panorama.render, p.sim.render);
        assert_eq!(sp.robot.collision_debounce, 0.25);
        assert_eq!(sp.odometry.rot_noise_per_m, 0.0);
        // The library's defaults are the default profile's, not a second set.
        let d = RobotProfile::default();
        assert_eq!(SimParams::default(), SimParams::from_profile(&d, false).0);
        assert_eq!(
            SimParams::default().robot.collision_debounce,
            d.sim.collision_debounce_s
        );
        // A bad render value is refused when the profile is read, naming the field.
        let bad = waffle.replace("camera_height = 0.5", "camera_height = 9.0");
        let e = RobotProfile::from_toml_str(&bad, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.render.camera_height"), "{e}");
    }

    #[test]
    fn scenarios_use_the_library_events() {
        let ev = parse_scenario(
            "- at: {time: 1.5}\n  event: {type: add_box, id: b, obstacle: {pose: {x: 1, y: 2, yaw: 0}, size_x: 0.5, size_y: 0.5}}\n\
             - at: {step: 3}\n  event: {type: remove_box, id: b}\n",
        )
        .unwrap();
        assert_eq!(ev.len(), 2);
        assert!(parse_scenario("  \n").unwrap().is_empty());
        assert!(parse_scenario("- at: {time: 1}\n  event: {type: explode}\n").is_err());
    }
}
