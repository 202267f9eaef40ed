//! The supervisor behind `aifnav explore`: launches the simulator, perception, the planner
//! (inference, or the frontier explorer) and control as separate OS processes over
//! iceoryx2, supervises them (a crashed node is restarted; inference resumes from its
//! checkpoint, perception from its view journal, the simulator from its resume point),
//! shows progress, and writes the run's results; or, with
//! [`run_in_process`], runs the same nodes in this process ([`crate::lockstep`]).

pub use crate::planner::Planner;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_messages::{Belief, SimStatus};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_transport::{Bus, waitset};
use anyhow::{Context, bail};
use iceoryx2::prelude::CallbackProgression;
use serde::Serialize;

use crate::decisions::{Decision, Memory, RecordSummary};
use crate::render::{
    FirstVisits, FrameOrigin, MapPicture, Pose, belief_offsets, coverage_image, map_image, pose_at,
    read_trajectory,
};

/// Settings of one exploration run.
#[derive(Debug, Clone)]
pub struct ExploreConfig {
    pub world: String,
    pub robot: String,
    /// Start pose in the map frame; the world's own start when `None`.
    pub start: Option<[f64; 3]>,
    pub max_distance: f64,
    /// Step limit; [`step_limit`] of the map's reachable floor when `None`.
    pub max_steps: Option<u64>,
    /// Stop once this share of the reachable floor has been seen (ground truth, for
    /// tests and demos); `None`: stop on the agent's own verdict only.
    pub stop_coverage: Option<f64>,
    /// Stop when the agent declares exploration complete (the default; off for runs
    /// that must last a given number of steps).
    pub stop_on_complete: bool,
    pub seed: u64,
    pub out: PathBuf,
    pub realtime: bool,
    /// Wall-clock limit of the whole run.
    pub timeout: Duration,
    /// Service prefix; a unique one per run when `None`.
    pub prefix: Option<String>,
    pub progress: bool,
    /// Extra simulator arguments (e.g. a scenario file).
    pub sim_args: Vec<OsString>,
    /// The `aifnav` executable whose `node` subcommand runs each node; this process's
    /// own executable when `None`.
    pub exe: Option<PathBuf>,
    /// Who decides where to go next.
    pub planner: Planner,
    /// Keep the stack up once the agent has nothing left to do: inference holds (takes
    /// no step) until the goal service brings a goal, and the run ends on a signal or a
    /// limit, not on the verdict (active inference only; `stop_on_complete` is then off).
    pub hold: bool,
}

/// Latency statistics of one hop, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencyStats {
    pub samples: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl LatencyStats {
    pub fn from_ns(mut v: Vec<u64>) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_unstable();
        let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize] as f64 / 1e6;
        Self {
            samples: v.len(),
            p50_ms: q(0.5),
            p99_ms: q(0.99),
            max_ms: *v.last().unwrap() as f64 / 1e6,
        }
    }
}

/// How far the agent's states are from where the robot truly was at their first visit
/// (map frame, metres; see [`crate::render::belief_offsets`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StateErrorStats {
    /// Visited states with a first visit on record.
    pub states: usize,
    pub median_m: f64,
    pub p90_m: f64,
    pub max_m: f64,
}

impl StateErrorStats {
    /// Of a set of distances (`None` when empty).
    pub fn from_errors(mut e: Vec<f64>) -> Option<Self> {
        if e.is_empty() {
            return None;
        }
        e.sort_by(f64::total_cmp);
        let q = |f: f64| e[((e.len() - 1) as f64 * f).round() as usize];
        Some(Self {
            states: e.len(),
            median_m: q(0.5),
            p90_m: q(0.9),
            max_m: e[e.len() - 1],
        })
    }
}

/// How far the agent's frame drifted from the ground truth over a run, from the beliefs'
/// headings (the odometry's yaw at each capture minus the agent's heading offset; the
/// odometry's own for the frontier explorer) and, for a planner whose belief is its
/// odometry pose (frontier), their positions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DriftStats {
    /// Heading error at the last step, degrees (absolute).
    pub heading_end_deg: f64,
    /// Largest heading error over the run, degrees.
    pub heading_max_deg: f64,
    /// Position error at the last step, metres (frontier only).
    pub position_end_m: Option<f64>,
    /// Largest position error, metres (frontier only).
    pub position_max_m: Option<f64>,
}

impl DriftStats {
    /// From the beliefs of a run (`positions`: whether their x, y are the odometry's).
    pub fn of(
        trace: &FirstVisits,
        origin: FrameOrigin,
        trajectory: &[Pose],
        positions: bool,
    ) -> Option<Self> {
        let mut d = DriftStats::default();
        let mut pos = (0.0f64, 0.0f64);
        let mut any = false;
        for r in trace.rows() {
            let Some(t) = pose_at(trajectory, r.t) else {
                continue;
            };
            if !(r.yaw.is_finite() && r.x.is_finite() && r.y.is_finite()) {
                continue;
            }
            any = true;
            let e = aifnav_messages::wrap_angle(r.yaw + origin.yaw - t.yaw)
                .abs()
                .to_degrees();
            d.heading_end_deg = e;
            d.heading_max_deg = d.heading_max_deg.max(e);
            let (x, y) = origin.apply([r.x, r.y]);
            let pe = (x - t.x).hypot(y - t.y);
            pos = (pe, pos.1.max(pe));
        }
        if positions {
            d.position_end_m = Some(pos.0);
            d.position_max_m = Some(pos.1);
        }
        any.then_some(d)
    }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    pub world: String,
    pub robot: String,
    /// `aif` or `frontier`.
    pub planner: String,
    /// The start pose, map frame `[x, y, yaw]`.
    pub start: [f64; 3],
    pub seed: u64,
    pub steps: u64,
    pub distance_m: f64,
    pub covered_m2: f64,
    pub reachable_m2: f64,
    pub coverage: f64,
    pub states: u32,
    pub visited_states: usize,
    pub observations: u32,
    pub collisions: u32,
    pub restarts: u32,
    /// Times the belief's state count went down (must be 0: nothing learnt is lost).
    pub state_count_drops: u32,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub stop_reason: String,
    /// `complete` (the agent's own verdict: nothing reachable is worth exploring),
    /// `step_limit`, `distance_limit`, `coverage` (`stop_coverage` reached), `timeout` or
    /// `interrupted`.
    pub verdict: String,
    /// The step at which the agent first declared exploration complete.
    pub complete_at_step: Option<u64>,
    /// The step limit of the run.
    pub max_steps: u64,
    /// Panorama capture to observation (perception). The latencies are measured on the
    /// host clock by a run as processes; a run in process (`--in-process`) measures none
    /// (`samples` 0): its clock is the simulated one, on which a hop takes no time.
    pub latency_observation: LatencyStats,
    /// Observation to decision (inference, including the model's compute).
    pub latency_decision: LatencyStats,
    /// Panorama capture to decision: the whole chain from sensor to goal.
    pub latency_sensor_to_goal: LatencyStats,
    /// The agent's states against the ground truth at their first visit (`None`: no
    /// cognitive map, or no visit on record).
    pub state_position_error: Option<StateErrorStats>,
    /// The odometry's drift from the ground truth (`None`: no belief on record).
    pub odometry_drift: Option<DriftStats>,
    /// `--via-ros2`: what went over DDS (`None` for a run over iceoryx2 only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dds: Option<DdsSummary>,
    /// The per-decision record of `latency.csv` and `latency.png`, summed up (`None`:
    /// a run in process, which measures no latency; see [`crate::decisions`]).
    pub decision_record: Option<RecordSummary>,
    /// A run in process: the nodes' compute per decision, without transport
    /// (`compute.csv`, see [`crate::lockstep::ComputeRow`]); `None` for a run as
    /// processes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compute: Option<ComputeSummary>,
}

/// The nodes' compute per decision in a run in process, on the host clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ComputeSummary {
    /// Perception, panorama to observation, every decision.
    pub perception: LatencyStats,
    /// The planner, observation to decision, every decision.
    pub planner: LatencyStats,
    /// States at the start and the end of the last tenth of the decisions.
    pub last_tenth_states: [u32; 2],
    /// Perception over the last tenth of the decisions (the largest map).
    pub perception_last_tenth: LatencyStats,
    /// The planner over the last tenth.
    pub planner_last_tenth: LatencyStats,
}

impl ComputeSummary {
    /// The figures of `rows` (`None` when there is none).
    pub fn of(rows: &[crate::lockstep::ComputeRow]) -> Option<Self> {
        if rows.is_empty() {
            return None;
        }
        let tail = &rows[rows.len() - rows.len().div_ceil(10)..];
        let stats = |rows: &[crate::lockstep::ComputeRow],
                     f: fn(&crate::lockstep::ComputeRow) -> u64| {
            LatencyStats::from_ns(rows.iter().map(f).collect())
        };
        Some(Self {
            perception: stats(rows, |r| r.perception_ns),
            planner: stats(rows, |r| r.planner_ns),
            last_tenth_states: [tail[0].states, tail[tail.len() - 1].states],
            perception_last_tenth: stats(tail, |r| r.perception_ns),
            planner_last_tenth: stats(tail, |r| r.planner_ns),
        })
    }
}

/// A closed loop over ROS 2 ([`run_via_ros2`]): the simulator as a ROS 2 robot on a
/// service prefix of its own, the gateway in front of the pipeline, DDS between them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViaRos2 {
    /// Nav2 mode: the gateway sends the agent's goals to a stand-in `navigate_to_pose`
    /// server (node `nav2-stand-in`, the built-in controller behind the action) on the
    /// robot's side; no control node in the pipeline.
    pub nav2: bool,
    /// The DDS domain of the loop.
    pub domain_id: u16,
}

/// The DDS domain of `--via-ros2` by default: away from ROS 2's default 0 and the low ids
/// robots are usually given, so a loop on a lab's network does not talk to its robots.
pub const VIA_ROS2_DEFAULT_DOMAIN_ID: u16 = 77;

/// What went over DDS in a `--via-ros2` run: each node's counters as it wrote them with
/// `--stats-file` (`null` if a node wrote none).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DdsSummary {
    /// The DDS domain.
    pub domain_id: u16,
    /// Nav2 mode.
    pub nav2: bool,
    /// The gateway (`aifnav_gateway::process::GatewayCounters`): scans, odometry and
    /// images received, captures published, commands sent.
    pub gateway: serde_json::Value,
    /// The robot's side (`sim-ros2`, `aifnav_ros2_robot::sim_bridge::BridgeCounters`):
    /// scans, odometry and images published, commands received.
    pub robot: serde_json::Value,
    /// Nav2 mode: the stand-in server (`aifnav_ros2_robot::nav2_server::ServerCounters`).
    pub nav2_server: serde_json::Value,
}

/// The `--stats-file` of node `name` in `out`.
fn stats_file(out: &Path, name: &str) -> PathBuf {
    out.join(format!("{name}_stats.json"))
}

/// A `--stats-file` read back (`null` when missing or not JSON, with a warning).
fn read_stats(out: &Path, name: &str) -> serde_json::Value {
    let path = stats_file(out, name);
    match std::fs::read_to_string(&path)
        .map_err(anyhow::Error::from)
        .and_then(|t| Ok(serde_json::from_str(&t)?))
    {
        Ok(v) => v,
        Err(e) => {
            tracing::warn!("no counters from node {name} ({}): {e}", path.display());
            serde_json::Value::Null
        }
    }
}

struct NodeProc {
    name: &'static str,
    args: Vec<OsString>,
    child: Child,
    restarts: u32,
    /// Restarts since the stack last made progress (a belief of a later step): a node
    /// that keeps failing has failed this many times in a row.
    failures: u32,
}

fn spawn(exe: &Path, name: &'static str, args: &[OsString], logs: &Path) -> anyhow::Result<Child> {
    use std::os::unix::process::CommandExt;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(logs.join(format!("{name}.log")))
        .with_context(|| format!("cannot open the log of node {name}"))?;
    let mut cmd = Command::new(exe);
    cmd.arg("node")
        .arg(name)
        .args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        // A process group of its own: a terminal's Ctrl-C (SIGINT to the foreground
        // group) reaches only the supervisor, which stops the nodes in its order. The
        // node still dies with the supervisor (below), and reads no terminal (stdin is
        // null, its output goes to its log).
        .process_group(0);
    // SAFETY: getpid(2) is async-signal-safe.
    let supervisor = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the forked child before exec and calls only the
    // async-signal-safe prctl(2) and getppid(2); it allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            // The node gets SIGTERM (and stops cleanly) when the supervisor dies, even
            // by SIGKILL.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The supervisor died before the line above: do not start an orphan.
            if libc::getppid() != supervisor {
                return Err(std::io::Error::other("the supervisor is gone"));
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start node {name} ({})", exe.display()))?;
    tracing::info!(node = name, pid = child.id(), "started");
    Ok(child)
}

fn terminate(p: &mut NodeProc, grace: Duration) {
    if let Ok(Some(_)) = p.child.try_wait() {
        return;
    }
    // SAFETY: kill(2) on a child PID we own; no memory is touched.
    unsafe {
        libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM);
    }
    let until = Instant::now() + grace;
    while Instant::now() < until {
        if let Ok(Some(_)) = p.child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::warn!(node = p.name, "did not stop on SIGTERM; killing");
    let _ = p.child.kill();
    let _ = p.child.wait();
}

/// The running nodes of a stack. Every way out of the supervisor (an error on `?`, a
/// panic, the normal end) drops it, and dropping it stops whatever still runs; a
/// supervisor killed outright takes its nodes with it by their parent-death signal
/// (see [`spawn`]).
struct Nodes(Vec<NodeProc>);

impl Nodes {
    /// `d` with the resident memory of perception, the planner and all nodes, now.
    fn with_memory(&self, mut d: Decision) -> Decision {
        let of = |p: &NodeProc| Memory::of_pid(p.child.id());
        let named = |names: &[&str]| self.0.iter().find(|p| names.contains(&p.name)).and_then(of);
        d.perception = named(&["perception"]);
        d.planner = named(&["inference", "frontier"]);
        d.nodes_rss_kb = self
            .0
            .iter()
            .map(|p| of(p).map(|m| m.rss_kb))
            .sum::<Option<u64>>();
        d
    }

    /// Stops the nodes in this order (SIGTERM, then SIGKILL after `grace`).
    fn stop_in_order(&mut self, order: &[&str], grace: Duration) {
        for name in order {
            if let Some(p) = self.0.iter_mut().find(|p| p.name == *name) {
                terminate(p, grace);
            }
        }
    }
}

impl Drop for Nodes {
    fn drop(&mut self) {
        for p in &mut self.0 {
            terminate(p, Duration::from_secs(5));
        }
    }
}

/// Steps per state-sized cell of reachable floor in [`step_limit`].
pub const STEPS_PER_CELL: f64 = 4.0;
/// The smallest step limit of [`step_limit`].
pub const MIN_STEP_LIMIT: u64 = 300;

/// The default step limit: `max(300, ⌈4 · A / spacing²⌉)` for `A` m² of floor reachable
/// from the start, with `spacing` the distance between neighbouring states: a map
/// holds about `A / spacing²` states and each is worth a few steps (reaching it, and the
/// way back past it).
pub fn step_limit(reachable_m2: f64, spacing: f64) -> u64 {
    let cells = reachable_m2 / (spacing * spacing);
    ((STEPS_PER_CELL * cells).ceil() as u64).max(MIN_STEP_LIMIT)
}

/// A start pose the robot cannot be placed at.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartError {
    /// The pose lies outside the map.
    #[error(
        "start pose ({:.2}, {:.2}) is outside the map; the nearest free pose is {}",
        pose[0], pose[1], fmt_pose(nearest)
    )]
    OutsideMap {
        pose: [f64; 3],
        nearest: Option<[f64; 2]>,
    },
    /// The robot's footprint (radius `radius`) at the pose overlaps an obstacle or
    /// unknown space.
    #[error(
        "start pose ({:.2}, {:.2}) is not free: a robot of radius {radius} m there overlaps an obstacle or unknown space; the nearest free pose is {}",
        pose[0], pose[1], fmt_pose(nearest)
    )]
    NotFree {
        pose: [f64; 3],
        radius: f64,
        nearest: Option<[f64; 2]>,
    },
}

fn fmt_pose(p: &Option<[f64; 2]>) -> String {
    match p {
        Some([x, y]) => format!("{x:.2},{y:.2}"),
        None => "none (the map has no free place for the robot)".into(),
    }
}

/// Checks that a robot of radius `radius` fits at `pose` (map frame) on `grid`.
pub fn check_start(
    grid: &aifnav_sim::OccupancyGrid,
    pose: [f64; 3],
    radius: f64,
) -> Result<(), StartError> {
    let inside = grid.world_to_cell(pose[0], pose[1]).is_some();
    if inside && aifnav_sim::core::robot::footprint_free(grid, &[], &[], pose[0], pose[1], radius) {
        return Ok(());
    }
    let nearest = nearest_free(grid, pose[0], pose[1], radius);
    Err(if inside {
        StartError::NotFree {
            pose,
            radius,
            nearest,
        }
    } else {
        StartError::OutsideMap { pose, nearest }
    })
}

/// The centre of the grid cell nearest to `(x, y)` where a robot of radius `radius` fits.
pub fn nearest_free(
    grid: &aifnav_sim::OccupancyGrid,
    x: f64,
    y: f64,
    radius: f64,
) -> Option<[f64; 2]> {
    let mut best: Option<([f64; 2], f64)> = None;
    for iy in 0..grid.height() {
        for ix in 0..grid.width() {
            if grid.cells()[grid.index(ix, iy)] != aifnav_sim::CellState::Free {
                continue;
            }
            let (cx, cy) = grid.cell_center(ix, iy);
            let d2 = (cx - x).powi(2) + (cy - y).powi(2);
            if best.is_some_and(|b| b.1 <= d2) {
                continue;
            }
            if aifnav_sim::core::robot::footprint_free(grid, &[], &[], cx, cy, radius) {
                best = Some(([cx, cy], d2));
            }
        }
    }
    best.map(|b| b.0)
}

/// Perception's view journal in a run's output folder (beside `model.ckpt`): a restarted
/// perception node loads it and its view ids go on.
pub const VIEWS_FILE: &str = "views.journal";

/// The simulator's resume point in a run's output folder (and its journal,
/// `sim.ckpt.journal`): a restarted simulator continues the world from it (the robot's
/// pose, odometry, time, random streams, coverage and output files), so a crashed
/// simulator costs the run nothing (see `aifnav_sim::resume`).
pub const SIM_RESUME_FILE: &str = "sim.ckpt";

/// The iceoryx2 node name of the supervisor with this process id.
pub fn supervisor_node_name(pid: u32) -> String {
    format!("aifnav_supervisor_{pid}")
}

/// The progress line of a supervised run: elapsed time, steps (against the limit, if
/// any) and `msg`; hidden when `show` is off.
fn progress_bar(show: bool, max_steps: Option<u64>) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let (b, template) = match max_steps {
        Some(n) => (
            indicatif::ProgressBar::new(n),
            "{elapsed_precise} [{bar:30}] step {pos}/{len}  {msg}",
        ),
        None => (
            indicatif::ProgressBar::no_length(),
            "{elapsed_precise} step {pos}  {msg}",
        ),
    };
    b.set_style(
        indicatif::ProgressStyle::with_template(template)
            .expect("valid template")
            .progress_chars("=> "),
    );
    b
}

/// What the supervisor learns from the stack's beliefs (and its own restarts).
#[derive(Default)]
struct BeliefLog {
    visits: FirstVisits,
    steps: u64,
    states: u32,
    observations: u32,
    state_count_drops: u32,
    restarts: u32,
    complete_at_step: Option<u64>,
    /// The planner's own verdict: nothing reachable is left to explore.
    planner_complete: bool,
    lat_obs: Vec<u64>,
    lat_dec: Vec<u64>,
    lat_all: Vec<u64>,
    /// One entry a decision with the whole stamp chain, the nodes' memory read with it.
    decisions: Vec<Decision>,
}

impl BeliefLog {
    /// Takes a belief; whether exploration was declared complete with it (first time).
    fn on_belief(&mut self, b: &Belief) -> bool {
        self.visits.on_belief(b);
        self.steps = self.steps.max(b.step);
        if b.mode == aifnav_messages::Mode::Complete as u32 {
            self.planner_complete = true;
        }
        if b.state_count < self.states {
            self.state_count_drops += 1;
        }
        self.states = b.state_count;
        self.observations = b.observation_count;
        let mut newly_complete = false;
        if b.exploration_complete()
            && b.mode() == Ok(aifnav_messages::Mode::Explore)
            && self.complete_at_step.is_none()
        {
            self.complete_at_step = Some(b.step);
            newly_complete = true;
        }
        if let Some(d) = b.stamps.ingest_to_observation() {
            self.lat_obs.push(d.as_nanos() as u64);
        }
        if let Some(d) = b.stamps.observation_to_decision() {
            self.lat_dec.push(d.as_nanos() as u64);
        }
        if let Some(d) = b.stamps.ingest_to_decision() {
            self.lat_all.push(d.as_nanos() as u64);
        }
        newly_complete
    }

    /// `complete` once the agent has called exploration complete, else `exploring`.
    fn activity(&self) -> &'static str {
        if self.complete_at_step.is_some() {
            "complete"
        } else {
            "exploring"
        }
    }

    /// Panorama → observation, observation → decision, panorama → decision.
    fn latencies(&self) -> [LatencyStats; 3] {
        [&self.lat_obs, &self.lat_dec, &self.lat_all].map(|v| LatencyStats::from_ns(v.clone()))
    }
}

/// What the supervisor does with a node that exited.
enum NodeExit {
    /// Start it again (a crash).
    Restart,
    /// The run is over (the lock-step simulator finished).
    Finished,
}

/// The supervision of a running stack: beliefs followed, dead nodes restarted, the
/// progress line, until a stop reason, a finished node or SIGINT/SIGTERM.
struct Supervision<'a> {
    exe: &'a Path,
    logs: &'a Path,
    belief_sub: &'a aifnav_transport::Sub<Belief>,
    bar: &'a indicatif::ProgressBar,
    /// Print how to send goals once exploration is complete (`--hold`), with this prefix.
    hold_prefix: Option<&'a str>,
    /// Keep the per-decision record (`latency.csv`; an exploration's, not a robot run's,
    /// which may last for days).
    record_decisions: bool,
}

impl Supervision<'_> {
    /// Runs until `on_tick` (every 100 ms, after the restarts) gives a stop reason
    /// (returned), `on_exit` says a node finished the run, or a signal (`None` both).
    fn run(
        &self,
        procs: &mut Nodes,
        log: &mut BeliefLog,
        mut on_exit: impl FnMut(&str, std::process::ExitStatus) -> NodeExit,
        mut on_tick: impl FnMut(&BeliefLog) -> Option<&'static str>,
    ) -> anyhow::Result<Option<&'static str>> {
        let ws = waitset()?;
        let belief_guard = ws.attach_notification(self.belief_sub.listener())?;
        let tick = ws.attach_interval(Duration::from_millis(100))?;
        let mut failure: Option<anyhow::Error> = None;
        let mut reason = None;
        let result = ws.wait_and_process(|id| {
            if id.has_event_from(&belief_guard) {
                let _ = self.belief_sub.drain(|b| {
                    if b.step > log.steps {
                        // The stack makes progress: no node is failing in a row.
                        procs.0.iter_mut().for_each(|p| p.failures = 0);
                    }
                    if self.record_decisions
                        && let Some(d) = Decision::of_belief(&b)
                    {
                        log.decisions.push(procs.with_memory(d));
                    }
                    if log.on_belief(&b)
                        && let Some(prefix) = self.hold_prefix
                    {
                        let line = format!(
                            "exploration complete at step {}: holding for goals, e.g. `aifnav goal --prefix {prefix} --frame map --pose X,Y --wait` (Ctrl-C ends the run)",
                            b.step
                        );
                        if self.bar.is_hidden() {
                            println!("{line}");
                        } else {
                            self.bar.println(line);
                        }
                    }
                });
            }
            if id.has_event_from(&tick) {
                // Supervision: restart what died.
                for p in &mut procs.0 {
                    if let Ok(Some(code)) = p.child.try_wait() {
                        if let NodeExit::Finished = on_exit(p.name, code) {
                            return CallbackProgression::Stop;
                        }
                        p.restarts += 1;
                        p.failures += 1;
                        log.restarts += 1;
                        tracing::warn!(node = p.name, %code, restarts = p.restarts, "node exited; restarting");
                        if p.failures > 5 {
                            failure = Some(anyhow::anyhow!(
                                "node {} keeps failing (see {}/{}.log)",
                                p.name,
                                self.logs.display(),
                                p.name
                            ));
                            return CallbackProgression::Stop;
                        }
                        match spawn(self.exe, p.name, &p.args, self.logs) {
                            Ok(c) => p.child = c,
                            Err(e) => {
                                failure = Some(e);
                                return CallbackProgression::Stop;
                            }
                        }
                    }
                }
                if let Some(r) = on_tick(log) {
                    reason = Some(r);
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        });
        self.bar.finish_and_clear();
        if let Some(e) = failure {
            return Err(e);
        }
        if let Err(e) = result {
            bail!("supervisor waitset failed: {e:?}");
        }
        Ok(reason)
    }
}

/// Starts `nodes` (name, arguments) in this order.
fn start_nodes(
    exe: &Path,
    nodes: Vec<(&'static str, Vec<OsString>)>,
    logs: &Path,
) -> anyhow::Result<Nodes> {
    let mut procs = Nodes(Vec::new());
    for (name, args) in nodes {
        let child = spawn(exe, name, &args, logs)?;
        procs.0.push(NodeProc {
            name,
            args,
            child,
            restarts: 0,
            failures: 0,
        });
    }
    Ok(procs)
}

/// A stack killed earlier (SIGKILL, power cut) leaves its iceoryx2 resources behind.
fn remove_stale_iceoryx2_nodes() {
    match aifnav_transport::remove_dead_nodes() {
        Ok(c) if c.removed + c.failed > 0 => tracing::info!(
            removed = c.removed,
            failed = c.failed,
            "removed the stale resources of dead iceoryx2 nodes"
        ),
        Ok(_) => {}
        Err(e) => tracing::warn!("cannot look for dead iceoryx2 nodes: {e}"),
    }
}

/// Runs one exploration and writes its results into `cfg.out`.
pub fn run(cfg: &ExploreConfig) -> anyhow::Result<Summary> {
    run_with(cfg, None)
}

/// Runs one exploration as [`run`] does, but as a closed loop over ROS 2: the simulator
/// is a ROS 2 robot (node `sim` on a service prefix of its own, the pipeline's prefix
/// with `_robot`, streaming its camera, and node `sim-ros2` publishing its scans,
/// odometry and panoramas over DDS and taking `/cmd_vel` from DDS), and the gateway stands
/// in front of perception, inference and control (or, with `ros2.nav2`, in front of
/// perception and inference, sending goals to node `nav2-stand-in`). Every sensor message
/// and command of the robot goes through DDS; the supervisor still reads the simulator's
/// ground truth and coverage from its own iceoryx2 topics (instrumentation, not the
/// robot's data path). Real time only: lock-step through DDS would need the simulator to
/// wait for answers that DDS gives no handshake for, so `cfg.realtime` is taken as on.
/// The profile the nodes get is written to `cfg.out/robot.toml`: the simulated robot has
/// a 360° camera (`camera.panoramic = true`: the simulator renders one), and in Nav2 mode
/// `control.backend = "nav2"`. Each DDS node writes its counters, which `summary.json`
/// gets as `dds`.
pub fn run_via_ros2(cfg: &ExploreConfig, ros2: ViaRos2) -> anyhow::Result<Summary> {
    run_with(cfg, Some(ros2))
}

/// The robot profile of a `--via-ros2` run, written to `out/robot.toml`; its path.
fn write_ros2_profile(
    profile: &RobotProfile,
    ros2: ViaRos2,
    out: &Path,
) -> anyhow::Result<PathBuf> {
    let mut p = profile.clone();
    p.camera.panoramic = true;
    if ros2.nav2 {
        p.control.backend = aifnav_config::ControlBackend::Nav2;
    }
    let text = toml::to_string(&p).context("cannot write the robot profile as TOML")?;
    let path = out.join("robot.toml");
    // Checked as every node will read it.
    RobotProfile::from_toml_str(&text, &path.display().to_string())
        .context("the robot profile written for --via-ros2 does not read back")?;
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// The iceoryx2 prefix of the simulated robot in a `--via-ros2` run with pipeline prefix
/// `prefix`.
pub fn robot_prefix(prefix: &str) -> String {
    format!("{}_robot/", prefix.trim_end_matches('/'))
}

/// The nodes of a `--via-ros2` run in start order (robot side first).
fn ros2_nodes(ros2: ViaRos2) -> Vec<&'static str> {
    let mut v = vec!["sim", "sim-ros2"];
    if ros2.nav2 {
        v.push("nav2-stand-in");
    }
    v.extend(["gateway", "perception", "inference"]);
    if !ros2.nav2 {
        v.push("control");
    }
    v
}

fn run_with(cfg: &ExploreConfig, ros2: Option<ViaRos2>) -> anyhow::Result<Summary> {
    let realtime_cfg;
    let cfg = match ros2 {
        Some(_) => {
            anyhow::ensure!(
                cfg.planner == Planner::Aif,
                "--via-ros2 runs the active-inference agent (the frontier explorer needs no gateway test)"
            );
            realtime_cfg = ExploreConfig {
                realtime: true,
                ..cfg.clone()
            };
            &realtime_cfg
        }
        None => cfg,
    };
    anyhow::ensure!(
        !cfg.hold || cfg.planner == Planner::Aif,
        "--hold needs the active-inference planner: the frontier explorer takes no goals"
    );
    let profile = RobotProfile::resolve(&cfg.robot)?;
    let world = aifnav_sim::World::resolve(&cfg.world)
        .with_context(|| format!("cannot load world {}", cfg.world))?;
    // Refuse an impossible start before any node runs.
    let start = cfg
        .start
        .unwrap_or([world.start.x, world.start.y, world.start.yaw]);
    check_start(&world.grid, start, profile.base.radius)?;
    let reachable_m2 =
        aifnav_sim::Coverage::new(&world.grid, start[0], start[1], profile.base.radius)
            .stats()
            .reachable_m2;
    let max_steps = cfg
        .max_steps
        .unwrap_or_else(|| step_limit(reachable_m2, profile.model.spacing()));
    let out = &cfg.out;
    let logs = create_logs_dir(out)?;
    let checkpoint = out.join("model.ckpt");
    // Perception's views, beside the model they are the observations of.
    let views = out.join(VIEWS_FILE);
    let node_names: Vec<&'static str> = match ros2 {
        Some(r) => ros2_nodes(r),
        None => cfg.planner.nodes().to_vec(),
    };
    remove_previous_run_files(&node_names, &logs, &checkpoint, &views);
    let sim_resume = out.join(SIM_RESUME_FILE);
    let _ = std::fs::remove_file(&sim_resume);
    let _ = std::fs::remove_file(aifnav_sim::resume::journal_path(&sim_resume));
    let prefix = cfg
        .prefix
        .clone()
        .unwrap_or_else(|| format!("aifnav_{}_{}/", std::process::id(), cfg.seed));
    let names = ServiceNames::new(&prefix)?;
    let exe = node_exe(&cfg.exe)?;
    let ros2_cfg;
    let (node_cfg, sim_prefix) = match ros2 {
        Some(r) => {
            for n in ["gateway", "sim-ros2", "nav2-stand-in"] {
                let _ = std::fs::remove_file(stats_file(out, n));
            }
            let path = write_ros2_profile(&profile, r, out)?;
            ros2_cfg = ExploreConfig {
                robot: path.display().to_string(),
                ..cfg.clone()
            };
            (&ros2_cfg, robot_prefix(&prefix))
        }
        None => (cfg, prefix.clone()),
    };
    let mut sim_extra = sim_extra_args(node_cfg, max_steps);
    if ros2.is_some() {
        sim_extra.push("--camera-stream".into());
    }
    let args_of = |name: &str| match ros2 {
        Some(r) => ros2_node_args(
            node_cfg,
            r,
            name,
            &prefix,
            &sim_prefix,
            &sim_extra,
            &checkpoint,
            &views,
        ),
        None => explore_node_args(node_cfg, name, &prefix, &sim_extra, &checkpoint, &views),
    };

    // Listen before anything publishes.
    let bus = open_supervisor_bus(names)?;
    let sim_bus = match ros2 {
        Some(_) => Some(Bus::new(
            ServiceNames::new(&sim_prefix)?,
            &format!("{}_robot", supervisor_node_name(std::process::id())),
        )?),
        None => None,
    };
    let status_sub = sim_bus
        .as_ref()
        .unwrap_or(&bus)
        .subscriber::<SimStatus>(Topic::SimStatus)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;
    let mut procs = start_nodes(
        &exe,
        node_names.iter().map(|&n| (n, args_of(n))).collect(),
        &logs,
    )?;

    let bar = progress_bar(cfg.progress, Some(max_steps));
    let started = Instant::now();
    let mut sim_finished = false;
    let mut summary = Summary {
        world: world.name.clone(),
        robot: profile.name.clone(),
        planner: cfg.planner.label().into(),
        start,
        seed: cfg.seed,
        max_steps,
        ..Summary::default()
    };
    let mut log = BeliefLog::default();
    let mut status = SimStatus::default();
    let hold_prefix = cfg.hold.then_some(prefix.as_str());
    let sup = Supervision {
        exe: &exe,
        logs: &logs,
        belief_sub: &belief_sub,
        bar: &bar,
        hold_prefix,
        record_decisions: true,
    };
    let result = sup.run(
        &mut procs,
        &mut log,
        |name, code| {
            if !cfg.realtime && name == "sim" && code.success() {
                // Lock-step: the simulator applied the stop rules and finished.
                sim_finished = true;
                NodeExit::Finished
            } else {
                NodeExit::Restart
            }
        },
        |log| {
            if let Ok(Some(s)) = status_sub.latest() {
                status = s;
            }
            bar.set_position(log.steps.min(max_steps));
            bar.set_message(format!(
                "distance {:.1} m  coverage {:.0}%  states {}  {}",
                status.distance,
                100.0 * status.coverage(),
                log.states,
                log.activity()
            ));
            explore_stop_reason(cfg, log, &status, started, max_steps)
        },
    );
    copy_log_counts(&log, &mut summary);
    if let Ok(Some(r)) = &result {
        summary.stop_reason = r.to_string();
    }
    bar.finish_and_clear();
    if summary.stop_reason.is_empty() {
        summary.stop_reason = "interrupted".into();
    }
    summary.verdict = summary.stop_reason.clone();
    // Stop control first (no more motion), then the rest; inference writes its final
    // checkpoint and the simulator flushes its files on SIGTERM.
    procs.stop_in_order(
        &[
            "control",
            "nav2-stand-in",
            "gateway",
            "sim-ros2",
            "perception",
            cfg.planner.node(),
            "sim",
        ],
        Duration::from_secs(10),
    );
    result?;
    if let Some(r) = ros2 {
        summary.dds = Some(DdsSummary {
            domain_id: r.domain_id,
            nav2: r.nav2,
            gateway: read_stats(out, "gateway"),
            robot: read_stats(out, "sim-ros2"),
            nav2_server: if r.nav2 {
                read_stats(out, "nav2-stand-in")
            } else {
                serde_json::Value::Null
            },
        });
    }
    if sim_finished {
        summary.stop_reason = String::new();
    }
    summary.wall_time_s = started.elapsed().as_secs_f64();
    [
        summary.latency_observation,
        summary.latency_decision,
        summary.latency_sensor_to_goal,
    ] = log.latencies();
    log.visits
        .write_beliefs_csv(&out.join("beliefs.csv"))
        .context("cannot write beliefs.csv")?;
    summary.decision_record = RecordSummary::of(&log.decisions);
    crate::decisions::write(
        out,
        &crate::decisions::title(
            &summary.world,
            &summary.robot,
            &summary.planner,
            summary.seed,
        ),
        &log.decisions,
    )?;
    write_results(cfg, &world, &checkpoint, &log.visits, &mut summary)?;
    Ok(summary)
}

/// Creates `out/logs` (and `out`) and returns its path.
fn create_logs_dir(out: &Path) -> anyhow::Result<PathBuf> {
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    Ok(logs)
}

/// The `aifnav` executable the nodes run: `exe`, else this process's own.
fn node_exe(exe: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    Ok(match exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().context("cannot find the aifnav executable")?,
    })
}

/// Removes stale iceoryx2 nodes, then opens the supervisor's own bus on `names`.
fn open_supervisor_bus(names: ServiceNames) -> anyhow::Result<Bus> {
    remove_stale_iceoryx2_nodes();
    Ok(Bus::new(names, &supervisor_node_name(std::process::id()))?)
}

/// Removes what a previous run left in `out` (model, journal, views, the logs of `nodes`).
fn remove_previous_run_files(nodes: &[&str], logs: &Path, checkpoint: &Path, views: &Path) {
    // A new run starts from an empty map and fresh logs (a restarted node appends).
    let _ = std::fs::remove_file(checkpoint);
    let _ = std::fs::remove_file(aifnav_inference::adapter::journal_path(checkpoint));
    let _ = std::fs::remove_file(views);
    for name in nodes {
        let _ = std::fs::remove_file(logs.join(format!("{name}.log")));
    }
}

/// The simulator's own arguments (world, seed, out, start, clock mode, extras).
fn sim_extra_args(cfg: &ExploreConfig, max_steps: u64) -> Vec<OsString> {
    let mut sim_extra: Vec<OsString> = vec![
        "--world".into(),
        cfg.world.clone().into(),
        "--seed".into(),
        cfg.seed.to_string().into(),
        "--out".into(),
        cfg.out.clone().into(),
        // A restarted simulator continues the world where it was.
        "--resume".into(),
        cfg.out.join(SIM_RESUME_FILE).into(),
    ];
    if let Some([x, y, yaw]) = cfg.start {
        sim_extra.push("--start".into());
        sim_extra.push(format!("{x},{y},{yaw}").into());
    }
    if cfg.realtime {
        // Re-send the tick and re-capture after 2 s without an answer: a node that
        // started late or was restarted sees no history until the next send.
        sim_extra.extend(["--wait-timeout".into(), "2".into(), "--realtime".into()]);
    } else {
        // Lock-step is deterministic: the simulator publishes nothing before perception,
        // inference and control are connected (no start-up capture is lost, so no timeout
        // re-send), and it ends the run itself at a tick the protocol fixes.
        sim_extra.extend(lockstep_sim_args(cfg, max_steps));
    }
    sim_extra.extend(cfg.sim_args.iter().cloned());
    sim_extra
}

/// The command-line arguments of node `name` in an exploration.
fn explore_node_args(
    cfg: &ExploreConfig,
    name: &str,
    prefix: &str,
    sim_extra: &[OsString],
    checkpoint: &Path,
    views: &Path,
) -> Vec<OsString> {
    let common = |extra: &[OsString]| -> Vec<OsString> {
        let mut v: Vec<OsString> = vec![
            "--prefix".into(),
            prefix.to_owned().into(),
            "--robot".into(),
            cfg.robot.clone().into(),
        ];
        v.extend_from_slice(extra);
        v
    };
    let mut control_extra: Vec<OsString> = Vec::new();
    if cfg.realtime {
        control_extra.push("--realtime".into());
    }
    match name {
        "sim" => common(sim_extra),
        "inference" => {
            let mut v: Vec<OsString> = vec![
                "--checkpoint".into(),
                checkpoint.to_owned().into(),
                "--seed".into(),
                cfg.seed.to_string().into(),
            ];
            if cfg.hold {
                v.push("--hold".into());
            }
            common(&v)
        }
        "perception" => common(&["--views".into(), views.to_owned().into()]),
        "control" => common(&control_extra),
        // The frontier explorer keeps no checkpoint and draws no random numbers.
        _ => common(&[]),
    }
}

/// The command-line arguments of node `name` in a `--via-ros2` run: the simulator and
/// its ROS 2 side on `sim_prefix`, the pipeline on `prefix`, the DDS nodes on
/// `ros2.domain_id` with their counters in `cfg.out`.
#[allow(clippy::too_many_arguments)]
fn ros2_node_args(
    cfg: &ExploreConfig,
    ros2: ViaRos2,
    name: &str,
    prefix: &str,
    sim_prefix: &str,
    sim_extra: &[OsString],
    checkpoint: &Path,
    views: &Path,
) -> Vec<OsString> {
    let dds = |prefix: &str| -> Vec<OsString> {
        vec![
            "--prefix".into(),
            prefix.to_owned().into(),
            "--robot".into(),
            cfg.robot.clone().into(),
            "--ros-domain-id".into(),
            ros2.domain_id.to_string().into(),
            "--stats-file".into(),
            stats_file(&cfg.out, name).into(),
        ]
    };
    match name {
        "sim" => explore_node_args(cfg, name, sim_prefix, sim_extra, checkpoint, views),
        "sim-ros2" => dds(sim_prefix),
        "nav2-stand-in" | "gateway" => dds(prefix),
        _ => explore_node_args(cfg, name, prefix, sim_extra, checkpoint, views),
    }
}

/// Why the supervisor ends an exploration now, if it does (`None`: go on).
fn explore_stop_reason(
    cfg: &ExploreConfig,
    log: &BeliefLog,
    status: &SimStatus,
    started: Instant,
    max_steps: u64,
) -> Option<&'static str> {
    // In lock-step the simulator ends an active-inference run on its verdict
    // itself (at the end of that step's motion, reproducibly); the frontier
    // explorer, which sends no goal once complete, is stopped here.
    if log.planner_complete
        || (cfg.realtime && cfg.stop_on_complete && log.complete_at_step.is_some())
    {
        Some("complete")
    } else if !cfg.realtime {
        // Lock-step: the simulator applies the limits itself (see above).
        (started.elapsed() >= cfg.timeout).then_some("timeout")
    } else if log.steps >= max_steps {
        Some("step_limit")
    } else if status.distance >= cfg.max_distance {
        Some("distance_limit")
    } else if cfg
        .stop_coverage
        .is_some_and(|c| status.reachable_m2 > 0.0 && status.coverage() >= c)
    {
        Some("coverage")
    } else if started.elapsed() >= cfg.timeout {
        Some("timeout")
    } else {
        None
    }
}

/// Copies the belief log's counts (restarts, steps, states, …) into `summary`.
fn copy_log_counts(log: &BeliefLog, summary: &mut Summary) {
    summary.restarts = log.restarts;
    summary.steps = log.steps;
    summary.states = log.states;
    summary.observations = log.observations;
    summary.state_count_drops = log.state_count_drops;
    summary.complete_at_step = log.complete_at_step;
}

/// Settings of a run on a real robot ([`run_robot`]).
#[derive(Debug, Clone)]
pub struct RobotConfig {
    /// Robot profile: a shipped name or a `.toml` file.
    pub robot: String,
    /// Results, logs, and the robot's memory: the inference checkpoint
    /// ([`ROBOT_CHECKPOINT`]) and perception's views ([`VIEWS_FILE`]), kept from one run to
    /// the next (a run resumes the map it left).
    pub out: PathBuf,
    /// Service prefix.
    pub prefix: String,
    /// DDS domain of the robot's ROS 2 graph; the gateway's own default
    /// (`ROS_DOMAIN_ID`, else 0) when `None`.
    pub ros_domain_id: Option<u16>,
    /// Seed of the planner.
    pub seed: u64,
    /// Wall-clock limit; none when `None` (the run ends on SIGINT/SIGTERM).
    pub timeout: Option<Duration>,
    pub progress: bool,
    /// The `aifnav` executable; this process's own when `None`.
    pub exe: Option<PathBuf>,
}

/// The inference checkpoint of a robot run, in its `out` folder.
pub const ROBOT_CHECKPOINT: &str = "model.ckpt";

/// The nodes of a robot run, in start order; stopped in [`ROBOT_STOP_ORDER`].
pub const ROBOT_NODES: [&str; 4] = ["gateway", "perception", "inference", "control"];
/// Control first (no more motion; the gateway then sends the base its last zero command),
/// inference last (it writes its checkpoint on SIGTERM).
pub const ROBOT_STOP_ORDER: [&str; 4] = ["control", "gateway", "perception", "inference"];

/// What `summary.json` of a robot run holds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RobotSummary {
    pub robot: String,
    pub planner: String,
    pub prefix: String,
    /// The agent's steps (over every run on this checkpoint).
    pub steps: u64,
    pub states: u32,
    pub visited_states: usize,
    pub observations: u32,
    /// Beliefs received during this run.
    pub beliefs: usize,
    pub restarts: u32,
    /// Times the belief's state count went down (must be 0: nothing learnt is lost).
    pub state_count_drops: u32,
    pub wall_time_s: f64,
    /// `interrupted` (SIGINT/SIGTERM) or `timeout`.
    pub stop_reason: String,
    /// The step at which the agent declared exploration complete during this run.
    pub complete_at_step: Option<u64>,
    /// The checkpoint the model was left in.
    pub checkpoint: PathBuf,
    pub latency_observation: LatencyStats,
    pub latency_decision: LatencyStats,
    pub latency_sensor_to_goal: LatencyStats,
}

/// Runs the stack on a real robot: the gateway in the simulator's place, perception,
/// inference and control (real time), supervised as [`run`] supervises an exploration
/// (restarts, the progress line), until SIGINT/SIGTERM or the timeout. Then it stops the
/// nodes in [`ROBOT_STOP_ORDER`] and writes `beliefs.csv` and `summary.json` into
/// `cfg.out`, the model's figures read back from the checkpoint inference left.
pub fn run_robot(cfg: &RobotConfig) -> anyhow::Result<RobotSummary> {
    let profile = RobotProfile::resolve(&cfg.robot)?;
    let names = ServiceNames::new(&cfg.prefix)?;
    let out = &cfg.out;
    let logs = create_logs_dir(out)?;
    let checkpoint = out.join(ROBOT_CHECKPOINT);
    let views = out.join(VIEWS_FILE);
    let exe = node_exe(&cfg.exe)?;
    let args_of = |name: &str| robot_node_args(cfg, name, &checkpoint, &views);
    let bus = open_supervisor_bus(names)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;
    let mut procs = start_nodes(&exe, ROBOT_NODES.map(|n| (n, args_of(n))).to_vec(), &logs)?;
    let bar = progress_bar(cfg.progress, None);
    let started = Instant::now();
    let mut log = BeliefLog::default();
    let sup = Supervision {
        exe: &exe,
        logs: &logs,
        belief_sub: &belief_sub,
        bar: &bar,
        hold_prefix: None,
        record_decisions: false,
    };
    let result = sup.run(
        &mut procs,
        &mut log,
        |_, _| NodeExit::Restart,
        |log| {
            bar.set_position(log.steps);
            bar.set_message(format!(
                "states {}  observations {}  {}",
                log.states,
                log.observations,
                log.activity()
            ));
            cfg.timeout
                .is_some_and(|t| started.elapsed() >= t)
                .then_some("timeout")
        },
    );
    procs.stop_in_order(&ROBOT_STOP_ORDER, Duration::from_secs(10));
    let reason = result?;
    let summary = robot_summary(cfg, &profile, &log, started, reason, &checkpoint)?;
    log.visits
        .write_beliefs_csv(&out.join("beliefs.csv"))
        .context("cannot write beliefs.csv")?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .context("cannot write summary.json")?;
    Ok(summary)
}

/// The command-line arguments of node `name` in a robot run.
fn robot_node_args(
    cfg: &RobotConfig,
    name: &str,
    checkpoint: &Path,
    views: &Path,
) -> Vec<OsString> {
    let mut v: Vec<OsString> = vec![
        "--prefix".into(),
        cfg.prefix.clone().into(),
        "--robot".into(),
        cfg.robot.clone().into(),
    ];
    match name {
        "gateway" => {
            if let Some(d) = cfg.ros_domain_id {
                v.extend(["--ros-domain-id".into(), d.to_string().into()]);
            }
        }
        "inference" => v.extend([
            "--checkpoint".into(),
            checkpoint.to_owned().into(),
            "--seed".into(),
            cfg.seed.to_string().into(),
        ]),
        "perception" => v.extend(["--views".into(), views.to_owned().into()]),
        "control" => v.push("--realtime".into()),
        _ => {}
    }
    v
}

/// The summary of a robot run: the belief log's figures, then the checkpoint's model.
fn robot_summary(
    cfg: &RobotConfig,
    profile: &RobotProfile,
    log: &BeliefLog,
    started: Instant,
    reason: Option<&'static str>,
    checkpoint: &Path,
) -> anyhow::Result<RobotSummary> {
    let mut summary = RobotSummary {
        robot: profile.name.clone(),
        planner: Planner::Aif.label().into(),
        prefix: cfg.prefix.clone(),
        steps: log.steps,
        states: log.states,
        observations: log.observations,
        beliefs: log.visits.rows().len(),
        restarts: log.restarts,
        state_count_drops: log.state_count_drops,
        wall_time_s: started.elapsed().as_secs_f64(),
        stop_reason: reason.unwrap_or("interrupted").into(),
        complete_at_step: log.complete_at_step,
        checkpoint: checkpoint.to_owned(),
        ..RobotSummary::default()
    };
    [
        summary.latency_observation,
        summary.latency_decision,
        summary.latency_sensor_to_goal,
    ] = log.latencies();
    if let Some(node) = read_model(checkpoint)? {
        let model = node.model();
        summary.steps = summary.steps.max(node.goal_seq());
        summary.states = model.n_states() as u32;
        summary.visited_states = model.n_visited();
        summary.observations = model.n_observations();
    }
    Ok(summary)
}

/// The inference node a checkpoint (and the journal of the steps after it) holds; `None`
/// if inference wrote none (it never started).
fn read_model(
    checkpoint: &Path,
) -> anyhow::Result<Option<aifnav_inference::adapter::InferenceNode>> {
    Ok(aifnav_inference::persist::read(checkpoint)
        .context("cannot read the inference checkpoint")?
        .map(|r| r.0))
}

/// Runs one exploration with the nodes in this process on the simulated clock
/// (`crate::lockstep`), recording every node input in `run.mcap`, and writes the
/// same results as [`run`]. Lock-step only; `timeout` and `progress` do not apply (no
/// wall clock decides anything), and of the simulator arguments only `--scenario NAME|FILE`.
pub fn run_in_process(cfg: &ExploreConfig) -> anyhow::Result<Summary> {
    run_in_process_with(cfg, true)
}

/// [`run_in_process`], recording the run (`run.mcap`) only if `record`: a recording
/// holds every panorama, about 1.8 MB a decision.
pub fn run_in_process_with(cfg: &ExploreConfig, record: bool) -> anyhow::Result<Summary> {
    anyhow::ensure!(!cfg.realtime, "--in-process runs in lock-step only");
    let profile = RobotProfile::resolve(&cfg.robot)?;
    let world = aifnav_sim::World::resolve(&cfg.world)
        .with_context(|| format!("cannot load world {}", cfg.world))?;
    let mut scenario = None;
    let mut args = cfg.sim_args.iter();
    while let Some(a) = args.next() {
        match (a.to_str(), args.next()) {
            (Some("--scenario"), Some(name)) => {
                let name = name.to_string_lossy();
                scenario = Some(aifnav_sim::Scenario::source(&name)?.1);
            }
            _ => bail!("--in-process: unsupported simulator argument {a:?}"),
        }
    }
    std::fs::create_dir_all(&cfg.out)
        .with_context(|| format!("cannot create {}", cfg.out.display()))?;
    // A run in process measures no latency: no record of an earlier run may stay.
    for f in [crate::decisions::LATENCY_CSV, crate::decisions::LATENCY_PNG] {
        let _ = std::fs::remove_file(cfg.out.join(f));
    }
    let spec = crate::lockstep::RunSpec {
        world: cfg.world.clone(),
        robot: cfg.robot.clone(),
        start: cfg.start,
        seed: cfg.seed,
        scenario,
        max_steps: cfg.max_steps.unwrap_or_else(|| {
            let start = cfg
                .start
                .unwrap_or([world.start.x, world.start.y, world.start.yaw]);
            let reachable =
                aifnav_sim::Coverage::new(&world.grid, start[0], start[1], profile.base.radius)
                    .stats()
                    .reachable_m2;
            step_limit(reachable, profile.model.spacing())
        }),
        max_distance: cfg.max_distance,
        stop_coverage: cfg.stop_coverage,
        // The frontier explorer's runs always end on its verdict (as `run` stops them).
        stop_on_complete: cfg.stop_on_complete || cfg.planner == Planner::Frontier,
        planner: cfg.planner,
    };
    let started = Instant::now();
    if !record {
        let _ = std::fs::remove_file(cfg.out.join(crate::record::RECORDING_FILE));
    }
    let r = crate::lockstep::run(&spec, &cfg.out, record)?;
    r.first_visits
        .write_beliefs_csv(&cfg.out.join("beliefs.csv"))
        .context("cannot write beliefs.csv")?;
    let mut summary = Summary {
        world: world.name.clone(),
        robot: profile.name.clone(),
        planner: cfg.planner.label().into(),
        start: cfg
            .start
            .unwrap_or([world.start.x, world.start.y, world.start.yaw]),
        seed: cfg.seed,
        steps: r.steps,
        states: r.states,
        observations: r.observations,
        state_count_drops: r.state_count_drops,
        stop_reason: r.stop_reason,
        // No latency: on the simulated clock every hop takes no time (`samples` 0), and
        // no `latency.csv` / `latency.png` (`decision_record` stays `None`); the nodes'
        // compute instead.
        compute: ComputeSummary::of(&r.compute),
        ..Summary::default()
    };
    summary.wall_time_s = started.elapsed().as_secs_f64();
    let checkpoint = cfg.out.join(crate::lockstep::CHECKPOINT_FILE);
    write_results(cfg, &world, &checkpoint, &r.first_visits, &mut summary)?;
    Ok(summary)
}

/// The simulator's own summary of the run.
#[derive(Debug, serde::Deserialize)]
struct SimSummary {
    sim_time_s: f64,
    distance_m: f64,
    covered_m2: f64,
    reachable_m2: f64,
    collisions: u32,
    odom_origin: [f64; 3],
    #[serde(default)]
    stop_reason: String,
}

/// The simulator arguments of a lock-step run: the readiness handshake (perception,
/// control and the planner subscribe odometry; perception, control and the frontier
/// explorer the scan; perception the panorama) and the limits.
pub fn lockstep_sim_args(cfg: &ExploreConfig, max_steps: u64) -> Vec<OsString> {
    let subscribers = match cfg.planner {
        Planner::Aif => "odom=3,scan=2,panorama=1",
        Planner::Frontier => "odom=3,scan=3,panorama=1",
    };
    let mut v: Vec<OsString> = vec![
        "--await-subscribers".into(),
        subscribers.into(),
        "--max-steps".into(),
        max_steps.to_string().into(),
        "--max-distance".into(),
        cfg.max_distance.to_string().into(),
    ];
    if let Some(c) = cfg.stop_coverage {
        v.extend(["--stop-coverage".into(), c.to_string().into()]);
    }
    if cfg.stop_on_complete && cfg.planner == Planner::Aif {
        v.push("--stop-on-complete".into());
    }
    v
}

/// The columns `a` and `b` of a CSV file with a header (rows that do not parse are skipped).
pub fn read_csv_pairs(path: &Path, a: &str, b: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let ia = header
        .iter()
        .position(|h| *h == a)
        .with_context(|| format!("{}: no column {a}", path.display()))?;
    let ib = header
        .iter()
        .position(|h| *h == b)
        .with_context(|| format!("{}: no column {b}", path.display()))?;
    Ok(lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(ia)?.parse().ok()?, f.get(ib)?.parse().ok()?))
        })
        .collect())
}

fn write_results(
    cfg: &ExploreConfig,
    world: &aifnav_sim::World,
    checkpoint: &Path,
    trace: &FirstVisits,
    summary: &mut Summary,
) -> anyhow::Result<()> {
    let visits = trace.visits();
    let out = &cfg.out;
    let sim = read_sim_summary(out)?;
    apply_sim_summary(summary, &sim);

    // The frontier explorer has no cognitive map: map.png shows its trajectory only.
    let node =
        match cfg.planner {
            // The checkpoint and the journal of the steps after it (a node killed at the
            // end has not compacted).
            Planner::Aif => Some(read_model(checkpoint)?.with_context(|| {
                format!("inference wrote no checkpoint {}", checkpoint.display())
            })?),
            Planner::Frontier => None,
        };
    let model = node.as_ref().map(|n| n.model());
    if let (Some(node), Some(model)) = (&node, model) {
        // Steps over the whole run: a restarted inference counts its beliefs from 1
        // again, its goal sequence goes on from the checkpoint.
        summary.steps = summary.steps.max(node.goal_seq());
        summary.states = model.n_states() as u32;
        summary.visited_states = model.n_visited();
        summary.observations = model.n_observations();
    }

    let trajectory = read_trajectory(&out.join("trajectory.csv"))?;
    let [x, y, yaw] = sim.odom_origin;
    let origin = FrameOrigin { x, y, yaw };
    summary.odometry_drift =
        DriftStats::of(trace, origin, &trajectory, cfg.planner == Planner::Frontier);
    if let Some(m) = model {
        FirstVisits::write_csv_of(visits, &out.join("visits.csv"))
            .context("cannot write visits.csv")?;
        summary.state_position_error = StateErrorStats::from_errors(
            belief_offsets(m, origin, &trajectory, visits)
                .iter()
                .map(|o| o.error())
                .collect(),
        );
    }
    let run = format!(
        "{}, {}, planner {}, seed {}",
        summary.world, summary.robot, summary.planner, summary.seed
    );
    let odometry: Vec<[f64; 2]> = if model.is_none() {
        trace.rows().iter().map(|r| [r.x, r.y]).collect()
    } else {
        Vec::new()
    };
    let picture = MapPicture {
        title: format!("Map frame: {run}"),
        subtitle: map_subtitle(summary),
        model,
        origin,
        trajectory: &trajectory,
        visits,
        odometry: &odometry,
    };
    map_image(&world.grid, &picture)?
        .save(out.join("map.png"))
        .context("cannot write map.png")?;
    let coverage = read_csv_pairs(&out.join("coverage.csv"), "distance_m", "covered_m2")?;
    coverage_image(
        &format!("Floor seen against distance driven: {run}"),
        &coverage,
        sim.reachable_m2,
    )?
    .save(out.join("coverage.png"))
    .context("cannot write coverage.png")?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(summary)? + "\n",
    )
    .context("cannot write summary.json")?;
    Ok(())
}

/// Reads the simulator's `sim_summary.json` in `out`.
fn read_sim_summary(out: &Path) -> anyhow::Result<SimSummary> {
    serde_json::from_str(
        &std::fs::read_to_string(out.join("sim_summary.json"))
            .context("the simulator wrote no sim_summary.json")?,
    )
    .context("invalid sim_summary.json")
}

/// Takes the simulator's figures into `summary`, and its stop reason and verdict when
/// the supervisor gave none.
fn apply_sim_summary(summary: &mut Summary, sim: &SimSummary) {
    summary.distance_m = sim.distance_m;
    summary.covered_m2 = sim.covered_m2;
    summary.reachable_m2 = sim.reachable_m2;
    summary.coverage = if sim.reachable_m2 > 0.0 {
        sim.covered_m2 / sim.reachable_m2
    } else {
        0.0
    };
    summary.collisions = sim.collisions;
    summary.sim_time_s = sim.sim_time_s;
    if summary.stop_reason.is_empty() {
        summary.stop_reason = sim.stop_reason.clone();
    }
    // In lock-step the simulator ends the run on the limits, under its own names.
    summary.verdict = match summary.stop_reason.as_str() {
        "max_steps" => "step_limit",
        "max_distance" => "distance_limit",
        other => other,
    }
    .to_string();
}

/// The lines under `map.png`'s title: what the run did, then its position errors.
fn map_subtitle(summary: &Summary) -> Vec<String> {
    let mut subtitle = vec![format!(
        "{} steps, {:.0} m driven, {:.1} % of the reachable floor ({:.0} m²) seen, verdict {}",
        summary.steps,
        summary.distance_m,
        100.0 * summary.coverage,
        summary.reachable_m2,
        summary.verdict
    )];
    let mut errors = Vec::new();
    if let Some(e) = summary.state_position_error {
        errors.push(format!(
            "belief vs. truth per state: median {:.2} m, max {:.1} m",
            e.median_m, e.max_m
        ));
    }
    if let Some(d) = summary.odometry_drift {
        let mut s = format!("heading drift up to {:.0}°", d.heading_max_deg);
        if let Some(p) = d.position_max_m {
            s.push_str(&format!(", position drift up to {p:.2} m"));
        }
        errors.push(s);
    }
    if !errors.is_empty() {
        subtitle.push(errors.join("; "));
    }
    subtitle
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_via_ros2_run_puts_the_robot_on_its_own_prefix_with_a_360_camera() {
        assert_eq!(robot_prefix("aifnav_12_1/"), "aifnav_12_1_robot/");
        ServiceNames::new(&robot_prefix("a/b/")).expect("a valid prefix");
        assert_eq!(
            ros2_nodes(ViaRos2 {
                nav2: false,
                domain_id: 77
            }),
            [
                "sim",
                "sim-ros2",
                "gateway",
                "perception",
                "inference",
                "control"
            ]
        );
        let nav2 = ViaRos2 {
            nav2: true,
            domain_id: 77,
        };
        assert_eq!(
            ros2_nodes(nav2),
            [
                "sim",
                "sim-ros2",
                "nav2-stand-in",
                "gateway",
                "perception",
                "inference"
            ]
        );
        let dir = tempfile::tempdir().unwrap();
        let shipped = RobotProfile::builtin("turtlebot3_lds").unwrap();
        assert!(!shipped.camera.panoramic);
        let path = write_ros2_profile(&shipped, nav2, dir.path()).unwrap();
        let p = RobotProfile::resolve(&path.display().to_string()).unwrap();
        assert!(p.camera.panoramic);
        assert_eq!(p.control.backend, aifnav_config::ControlBackend::Nav2);
        assert_eq!(
            (p.name.as_str(), p.lidar.range_max),
            ("turtlebot3_lds", 3.5)
        );
        // The simulator renders the camera's size only when the profile has a [camera].
        assert!(aifnav_sim::config::has_camera_section(
            &path.display().to_string()
        ));
    }
}
