//! The exploration benchmark (`aifnav bench explore`): both planners on every world with
//! every lidar profile, from seeded start poses, several runs in parallel, each with its
//! own output folder; then the figures of each world × profile × planner ([`report`]).
//!
//! By default each run hosts the nodes in this process on the simulated clock
//! ([`aifnav_launch::supervisor::run_in_process`], the lock-step runtime), so every run,
//! of either planner, is reproducible bit for bit and is recorded (`run.mcap`, replayed
//! by `aifnav replay`; kept for the failed runs, or for all with `keep_recordings`). With [`Hosting::Processes`] each run is the supervisor's
//! multi-process run instead ([`aifnav_launch::supervisor::run`]: the simulator,
//! perception, the planner and control as processes of the `aifnav` executable, each run
//! with its own service prefix), as a robot runs them.

pub mod report;
pub mod starts;
pub mod stats;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_launch::render::read_trajectory;
use aifnav_launch::supervisor::{self, ExploreConfig, Planner};
use aifnav_sim::World;

pub use starts::{StartRules, StartsError, sample_starts};

/// The shipped worlds the benchmark runs on by default (`tolman` is a maze for the
/// route experiment, not an exploration task).
pub const DEFAULT_WORLDS: [&str; 3] = ["warehouse", "house", "mini_warehouse"];
/// The lidar profiles it runs with by default (12 m and 3.5 m).
pub const DEFAULT_ROBOTS: [&str; 2] = ["turtlebot3_waffle", "turtlebot3_lds"];
/// The shares of the reachable floor whose distance is reported.
pub const LEVELS: [f64; 3] = [0.8, 0.9, 0.95];
/// The share a run must reach not to count as a failure.
pub const SUCCESS_SHARE: f64 = 0.9;
/// Less new floor than this over a stretch is "no new floor" (stall rule), m².
pub const STALL_MIN_GAIN_M2: f64 = 1.0;

/// The start poses of each world (by name), map frame `[x, y, yaw]`.
pub type StartPoses = BTreeMap<String, Vec<[f64; 3]>>;

/// Where the nodes of each run live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hosting {
    /// In the benchmark's process, on the simulated clock (`aifnav explore --in-process`):
    /// every run reproducible bit for bit, recorded in its `run.mcap`.
    #[default]
    InProcess,
    /// As processes of the `aifnav` executable over iceoryx2 (`aifnav explore`), in
    /// lock-step; a frontier run then depends on process timing.
    Processes,
}

impl Hosting {
    /// The `aifnav explore` flag that hosts a run this way (empty for processes).
    pub fn explore_flag(self) -> &'static str {
        match self {
            Hosting::InProcess => " --in-process",
            Hosting::Processes => "",
        }
    }
}

/// Settings of a benchmark.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Shipped world names or Nav2 map YAML paths.
    pub worlds: Vec<String>,
    /// Robot profiles (names or `.toml` paths).
    pub robots: Vec<String>,
    pub planners: Vec<Planner>,
    /// Start poses per world.
    pub starts: usize,
    /// Seed of the start poses; start `k` runs with seed `seed + k`.
    pub seed: u64,
    /// Runs at a time.
    pub jobs: usize,
    /// Step limit of every run (`None`: the supervisor's default for the world).
    pub max_steps: Option<u64>,
    pub max_distance: f64,
    /// Wall-clock limit of one run hosted as processes (an in-process run ends on the
    /// simulated clock's limits only).
    pub timeout: Duration,
    /// Where each run's nodes live.
    pub hosting: Hosting,
    /// Keep the recording (`run.mcap`) of every in-process run, not only of the failed
    /// ones (a warehouse run's is most of a gigabyte; a run that succeeded replays from
    /// its command).
    pub keep_recordings: bool,
    /// Record the in-process runs at all (`false`: no `run.mcap` is written, so a failed
    /// run replays from its command only; a variant study of many benchmarks runs without
    /// the 0.5–0.8 GB each failed warehouse run's recording takes).
    pub record: bool,
    /// Clearance of the start poses beyond the robot's radius, metres.
    pub clearance: f64,
    /// Start poses at least this far apart where the floor allows, metres.
    pub min_separation: f64,
    /// A run that drives this far without new floor before 90 % has stalled, metres.
    pub stall_distance: f64,
    /// Where each run writes its files (`<work>/<run id>/`).
    pub work: PathBuf,
    /// The `aifnav` executable that runs the nodes (this process's when `None`).
    pub exe: Option<PathBuf>,
    pub progress: bool,
    /// The command line, for the report.
    pub command_line: String,
}

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A world cannot be loaded.
    #[error("world {world}: {source}")]
    World {
        world: String,
        #[source]
        source: Box<aifnav_sim::MapError>,
    },
    /// A robot profile cannot be loaded.
    #[error("robot {robot}: {source}")]
    Robot {
        robot: String,
        #[source]
        source: Box<aifnav_config::ProfileError>,
    },
    /// No start poses could be drawn.
    #[error(transparent)]
    Starts(#[from] StartsError),
    /// The configuration is out of range (the message says which field and why).
    #[error("{0}")]
    Invalid(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The section of a file the report rewrites has broken markers.
    #[error("{path}: {source}")]
    Section {
        path: PathBuf,
        #[source]
        source: report::SectionError,
    },
    /// A plot could not be drawn.
    #[error(transparent)]
    Render(#[from] aifnav_launch::render::RenderError),
}

/// One run of the benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// `<world>_<robot>_<planner>_s<k>`.
    pub id: String,
    /// As given (a name or a YAML path).
    pub world: String,
    /// The world's name.
    pub world_name: String,
    /// As given.
    pub robot: String,
    /// The profile's name.
    pub robot_name: String,
    /// The profile's `base.radius`, metres: the disc whose clearance the run is measured
    /// by (read with the profile when the benchmark is planned).
    pub robot_radius: f64,
    pub planner: Planner,
    /// Index of the start pose, from 0.
    pub start_index: usize,
    pub start: [f64; 3],
    pub seed: u64,
}

/// What a finished run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMetrics {
    pub steps: u64,
    pub distance_m: f64,
    pub reachable_m2: f64,
    /// Final share of the reachable floor seen.
    pub coverage: f64,
    /// Distance driven to each of [`LEVELS`].
    pub to_level: [Option<f64>; 3],
    /// How the run ended (`complete`, `step_limit`, `distance_limit`, `timeout`, ...).
    pub verdict: String,
    pub collisions: u32,
    /// Smallest clearance between the robot's disc and the map's obstacles along the
    /// ground-truth trajectory, metres.
    pub min_clearance_m: Option<f64>,
    /// Longest stretch without new floor before 90 %.
    pub stall: stats::Stall,
    /// Median over the agent's visited states of the distance between where it believes
    /// a state is and where the robot was at its first visit, metres (`None`: no
    /// cognitive map).
    pub state_error_median_m: Option<f64>,
    /// Largest heading error of the odometry over the run, degrees.
    pub heading_drift_max_deg: Option<f64>,
    /// `(distance m, share)` of `coverage.csv`.
    pub curve: Vec<(f64, f64)>,
    /// Wall-clock time of the run, seconds.
    pub wall_s: f64,
}

/// Why a run counts as a failure.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// The run did not finish (the supervisor's error).
    Error(String),
    /// It ended on a limit (steps, distance, wall clock) below 90 %.
    LimitBelow { verdict: String, coverage: f64 },
    /// The planner declared exploration complete below 90 %.
    CompleteBelow { coverage: f64 },
    /// It drove `distance_m` without new floor before reaching 90 %.
    Stalled { stall: stats::Stall },
    /// The robot collided.
    Collisions(u32),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Error(e) => write!(f, "did not finish: {e}"),
            Failure::LimitBelow { verdict, coverage } => write!(
                f,
                "ended on the {} at {:.1} %",
                verdict.replace('_', " "),
                100.0 * coverage
            ),
            Failure::CompleteBelow { coverage } => {
                write!(f, "declared complete at {:.1} %", 100.0 * coverage)
            }
            Failure::Stalled { stall } => write!(
                f,
                "stalled: {:.0} m without new floor from {:.0} m driven, at {:.1} %",
                stall.distance_m,
                stall.from_m,
                100.0 * stall.share
            ),
            Failure::Collisions(n) => write!(f, "{n} collision(s)"),
        }
    }
}

/// A run and what came of it.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub spec: RunSpec,
    pub outcome: Result<RunMetrics, String>,
    pub failures: Vec<Failure>,
}

/// The whole benchmark.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub config: BenchConfig,
    /// Start poses per world name.
    pub starts: StartPoses,
    pub results: Vec<RunResult>,
    pub wall_time: Duration,
}

impl BenchConfig {
    fn validate(&self) -> Result<(), BenchError> {
        let bad = |m: String| Err(BenchError::Invalid(m));
        if self.worlds.is_empty() {
            return bad("no world to run on".into());
        }
        if self.robots.is_empty() {
            return bad("no robot profile to run with".into());
        }
        if self.planners.is_empty() {
            return bad("no planner to run".into());
        }
        if !(1..=1000).contains(&self.starts) {
            return bad(format!("starts = {}: must be in 1..=1000", self.starts));
        }
        if self.jobs == 0 {
            return bad("jobs = 0: must be at least 1".into());
        }
        if self.max_steps == Some(0) {
            return bad("max_steps = 0: must be at least 1".into());
        }
        if !(self.max_distance > 0.0 && self.max_distance.is_finite()) {
            return bad(format!(
                "max_distance = {}: must be a positive number of metres",
                self.max_distance
            ));
        }
        if self.timeout.is_zero() {
            return bad("timeout = 0: must be positive".into());
        }
        if !(self.stall_distance > 0.0 && self.stall_distance.is_finite()) {
            return bad(format!(
                "stall_distance = {}: must be a positive number of metres",
                self.stall_distance
            ));
        }
        Ok(())
    }
}

/// The runs of a benchmark, in a stable order (world, robot, planner, start), and the
/// start poses of each world. Loads every world and profile first, so a typo fails at
/// once.
pub fn plan(cfg: &BenchConfig) -> Result<(Vec<RunSpec>, StartPoses), BenchError> {
    cfg.validate()?;
    let mut robots = Vec::new();
    for r in &cfg.robots {
        let p = RobotProfile::resolve(r).map_err(|e| BenchError::Robot {
            robot: r.clone(),
            source: Box::new(e),
        })?;
        robots.push((r.clone(), p));
    }
    let radius = robots
        .iter()
        .map(|(_, p)| p.base.radius)
        .fold(0.0, f64::max);
    let mut specs = Vec::new();
    let mut starts = BTreeMap::new();
    for w in &cfg.worlds {
        let world = World::resolve(w).map_err(|e| BenchError::World {
            world: w.clone(),
            source: Box::new(e),
        })?;
        if starts.contains_key(&world.name) {
            return Err(BenchError::Invalid(format!(
                "world {w}: a world named {} is already in the benchmark",
                world.name
            )));
        }
        // One set of starts per world, for the largest robot: every profile and planner
        // starts from the same poses.
        let poses = sample_starts(
            &world,
            StartRules {
                radius,
                clearance: cfg.clearance,
                min_separation: cfg.min_separation,
            },
            cfg.starts,
            cfg.seed,
        )?;
        for (r, profile) in &robots {
            for &planner in &cfg.planners {
                for (k, &start) in poses.iter().enumerate() {
                    specs.push(RunSpec {
                        id: format!(
                            "{}_{}_{}_s{}",
                            world.name,
                            profile.name,
                            planner.label(),
                            k + 1
                        ),
                        world: w.clone(),
                        world_name: world.name.clone(),
                        robot: r.clone(),
                        robot_name: profile.name.clone(),
                        robot_radius: profile.base.radius,
                        planner,
                        start_index: k,
                        start,
                        seed: cfg.seed + k as u64,
                    });
                }
            }
        }
        starts.insert(world.name.clone(), poses);
    }
    Ok((specs, starts))
}

/// The one command that replays a run (same world, robot, planner, start, seed, limits
/// and hosting; lock-step).
pub fn replay_command(cfg: &BenchConfig, spec: &RunSpec) -> String {
    let [x, y, yaw] = spec.start;
    let mut c = format!(
        "aifnav explore{} --planner {} --world {} --robot {} --start {x},{y},{yaw} --seed {} --max-distance {}",
        cfg.hosting.explore_flag(),
        spec.planner.label(),
        spec.world,
        spec.robot,
        spec.seed,
        cfg.max_distance,
    );
    if cfg.hosting == Hosting::Processes {
        c.push_str(&format!(" --timeout {}", cfg.timeout.as_secs_f64()));
    }
    if let Some(n) = cfg.max_steps {
        c.push_str(&format!(" --max-steps {n}"));
    }
    c.push_str(&format!(" --out out/replay/{}", spec.id));
    c
}

fn explore_config(cfg: &BenchConfig, spec: &RunSpec, index: usize) -> ExploreConfig {
    ExploreConfig {
        world: spec.world.clone(),
        robot: spec.robot.clone(),
        start: Some(spec.start),
        max_distance: cfg.max_distance,
        max_steps: cfg.max_steps,
        stop_coverage: None,
        stop_on_complete: true,
        seed: spec.seed,
        out: cfg.work.join(&spec.id),
        realtime: false,
        timeout: cfg.timeout,
        prefix: Some(format!("aifnav_bench_{}_{index}/", std::process::id())),
        progress: false,
        sim_args: Vec::new(),
        exe: cfg.exe.clone(),
        planner: spec.planner,
        hold: false,
    }
}

/// Runs one spec and measures it.
fn run_one(cfg: &BenchConfig, spec: &RunSpec, index: usize, world: &World) -> RunResult {
    let ecfg = explore_config(cfg, spec, index);
    let _ = std::fs::remove_dir_all(&ecfg.out);
    let started = Instant::now();
    let outcome = match cfg.hosting {
        Hosting::InProcess => supervisor::run_in_process_with(&ecfg, cfg.record),
        Hosting::Processes => supervisor::run(&ecfg),
    }
    .map_err(|e| format!("{e:#}"))
    .and_then(|s| measure(&ecfg.out, world, spec.robot_radius, &s))
    .map(|mut m| {
        m.wall_s = started.elapsed().as_secs_f64();
        m
    });
    let failures = failures(&outcome, cfg.stall_distance);
    if failures.is_empty() && !cfg.keep_recordings {
        let _ = std::fs::remove_file(ecfg.out.join(aifnav_launch::record::RECORDING_FILE));
    }
    RunResult {
        spec: spec.clone(),
        outcome,
        failures,
    }
}

/// The figures of a finished run from its files; `radius` is the robot's (the profile
/// the run was given, read when the benchmark was planned: the summary holds only the
/// profile's own `name`, which need not be a built-in profile's).
fn measure(
    out: &Path,
    world: &World,
    radius: f64,
    s: &supervisor::Summary,
) -> Result<RunMetrics, String> {
    let samples = supervisor::read_csv_pairs(&out.join("coverage.csv"), "distance_m", "covered_m2")
        .map_err(|e| format!("{e:#}"))?;
    let reach = s.reachable_m2;
    let trajectory: Vec<(f64, f64)> = read_trajectory(&out.join("trajectory.csv"))
        .map_err(|e| e.to_string())?
        .iter()
        .map(|p| (p.x, p.y))
        .collect();
    Ok(RunMetrics {
        steps: s.steps,
        distance_m: s.distance_m,
        reachable_m2: reach,
        coverage: s.coverage,
        to_level: LEVELS.map(|l| stats::distance_to(&samples, reach, l)),
        verdict: s.verdict.clone(),
        collisions: s.collisions,
        min_clearance_m: stats::min_clearance(&world.grid, &trajectory, radius),
        stall: stats::longest_stall(&samples, reach, SUCCESS_SHARE, STALL_MIN_GAIN_M2),
        state_error_median_m: s.state_position_error.map(|e| e.median_m),
        heading_drift_max_deg: s.odometry_drift.map(|d| d.heading_max_deg),
        curve: samples
            .iter()
            .map(|&(d, a)| (d, if reach > 0.0 { a / reach } else { 0.0 }))
            .collect(),
        wall_s: 0.0,
    })
}

/// The failures of a run (none for a run that reached 90 % without stall or collision).
pub fn failures(outcome: &Result<RunMetrics, String>, stall_distance: f64) -> Vec<Failure> {
    let m = match outcome {
        Ok(m) => m,
        Err(e) => return vec![Failure::Error(e.clone())],
    };
    let mut f = Vec::new();
    if m.coverage < SUCCESS_SHARE {
        f.push(if m.verdict == "complete" {
            Failure::CompleteBelow {
                coverage: m.coverage,
            }
        } else {
            Failure::LimitBelow {
                verdict: m.verdict.clone(),
                coverage: m.coverage,
            }
        });
    }
    if m.stall.distance_m >= stall_distance {
        f.push(Failure::Stalled { stall: m.stall });
    }
    if m.collisions > 0 {
        f.push(Failure::Collisions(m.collisions));
    }
    f
}

/// Runs every spec, `cfg.jobs` at a time, and returns the results in spec order.
pub fn run_all(cfg: &BenchConfig, specs: &[RunSpec]) -> Result<Vec<RunResult>, BenchError> {
    let mut worlds: BTreeMap<String, World> = BTreeMap::new();
    for s in specs {
        if !worlds.contains_key(&s.world) {
            let w = World::resolve(&s.world).map_err(|e| BenchError::World {
                world: s.world.clone(),
                source: Box::new(e),
            })?;
            worlds.insert(s.world.clone(), w);
        }
    }
    std::fs::create_dir_all(&cfg.work).map_err(|e| BenchError::Io {
        path: cfg.work.clone(),
        source: e,
    })?;
    let bar = if cfg.progress {
        let b = indicatif::ProgressBar::new(specs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] run {pos}/{len} (eta {eta})  {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; specs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..cfg.jobs.min(specs.len()) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(spec) = specs.get(i) else { break };
                    let r = run_one(cfg, spec, i, &worlds[&spec.world]);
                    bar.inc(1);
                    bar.set_message(match &r.outcome {
                        Ok(m) => format!(
                            "{}: {:.1} % in {:.0} m ({})",
                            spec.id,
                            100.0 * m.coverage,
                            m.distance_m,
                            m.verdict
                        ),
                        Err(_) => format!("{}: failed", spec.id),
                    });
                    results.lock().expect("no worker panicked")[i] = Some(r);
                }
            });
        }
    });
    bar.finish_and_clear();
    Ok(results
        .into_inner()
        .expect("no worker panicked")
        .into_iter()
        .map(|r| r.expect("every run was taken"))
        .collect())
}

/// Plans and runs a benchmark.
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, BenchError> {
    let started = Instant::now();
    let (specs, starts) = plan(cfg)?;
    let results = run_all(cfg, &specs)?;
    Ok(BenchReport {
        config: cfg.clone(),
        starts,
        results,
        wall_time: started.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> BenchConfig {
        BenchConfig {
            worlds: vec!["mini_warehouse".into(), "house".into()],
            robots: vec!["turtlebot3_lds".into()],
            planners: vec![Planner::Aif, Planner::Frontier],
            starts: 3,
            seed: 4,
            jobs: 2,
            max_steps: Some(20),
            max_distance: 400.0,
            timeout: Duration::from_secs(600),
            hosting: Hosting::InProcess,
            keep_recordings: false,
            record: true,
            clearance: 0.3,
            min_separation: 1.5,
            stall_distance: 30.0,
            work: PathBuf::from("/nonexistent"),
            exe: None,
            progress: false,
            command_line: String::new(),
        }
    }

    #[test]
    fn plan_crosses_worlds_robots_planners_and_starts() {
        let (specs, starts) = plan(&cfg()).unwrap();
        assert_eq!(specs.len(), 2 * 2 * 3);
        assert_eq!(starts.len(), 2);
        // Both planners start from the same poses with the same seeds.
        for k in 0..3 {
            let a = &specs[k];
            let f = &specs[3 + k];
            assert_eq!((a.planner, f.planner), (Planner::Aif, Planner::Frontier));
            assert_eq!((a.start, a.seed), (f.start, f.seed));
            assert_eq!(a.seed, 4 + k as u64);
        }
        assert_eq!(specs[0].id, "mini_warehouse_turtlebot3_lds_aif_s1");
        let ids: std::collections::BTreeSet<_> = specs.iter().map(|s| &s.id).collect();
        assert_eq!(ids.len(), specs.len(), "ids are unique");
    }

    #[test]
    fn bad_settings_fail_before_any_run() {
        let mut c = cfg();
        c.worlds = vec!["atlantis".into()];
        let e = plan(&c).unwrap_err().to_string();
        assert!(e.contains("atlantis"), "{e}");
        let mut c = cfg();
        c.robots = vec!["r2d2".into()];
        assert!(plan(&c).unwrap_err().to_string().contains("r2d2"));
        let mut c = cfg();
        c.starts = 0;
        assert!(plan(&c).unwrap_err().to_string().contains("starts"));
        let mut c = cfg();
        c.worlds = vec!["house".into(), "house".into()];
        assert!(plan(&c).unwrap_err().to_string().contains("already"));
    }

    #[test]
    fn the_replay_command_names_everything_that_decides_the_run() {
        let c = cfg();
        let (specs, _) = plan(&c).unwrap();
        let s = &specs[4];
        let cmd = replay_command(&c, s);
        let [x, y, yaw] = s.start;
        for part in [
            "aifnav explore --in-process --planner frontier".to_string(),
            format!("--world {}", s.world),
            format!("--robot {}", s.robot),
            format!("--start {x},{y},{yaw}"),
            format!("--seed {}", s.seed),
            "--max-steps 20".into(),
            "--max-distance 400".into(),
        ] {
            assert!(cmd.contains(&part), "{cmd} lacks {part}");
        }
        // The start prints back to the same numbers.
        let printed: Vec<f64> = format!("{x},{y},{yaw}")
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(printed, s.start.to_vec());
        // In-process runs end on the simulated clock only; runs as processes also on the
        // wall clock, so their command carries the timeout.
        assert!(!cmd.contains("--timeout"), "{cmd}");
        let mut p = c.clone();
        p.hosting = Hosting::Processes;
        let cmd = replay_command(&p, s);
        assert!(
            cmd.starts_with("aifnav explore --planner frontier") && cmd.contains("--timeout 600"),
            "{cmd}"
        );
        for (k, s) in specs.iter().enumerate() {
            let cmd = replay_command(&c, s);
            let start = cmd
                .split("--start ")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap();
            assert!(
                start
                    .split(',')
                    .all(|v| v.split('.').nth(1).is_none_or(|d| d.len() <= 2)),
                "run {k}: {start}"
            );
        }
    }

    fn metrics(coverage: f64, verdict: &str, stall: f64, collisions: u32) -> RunMetrics {
        RunMetrics {
            steps: 10,
            distance_m: 50.0,
            reachable_m2: 100.0,
            coverage,
            to_level: [None; 3],
            verdict: verdict.into(),
            collisions,
            min_clearance_m: Some(0.1),
            stall: stats::Stall {
                distance_m: stall,
                from_m: 3.0,
                share: 0.5,
            },
            state_error_median_m: None,
            heading_drift_max_deg: None,
            curve: Vec::new(),
            wall_s: 1.0,
        }
    }

    #[test]
    fn failures_name_each_way_a_run_falls_short() {
        assert!(failures(&Ok(metrics(0.95, "complete", 10.0, 0)), 30.0).is_empty());
        assert_eq!(
            failures(&Ok(metrics(0.74, "complete", 10.0, 0)), 30.0),
            vec![Failure::CompleteBelow { coverage: 0.74 }]
        );
        let f = failures(&Ok(metrics(0.6, "step_limit", 45.0, 2)), 30.0);
        assert_eq!(f.len(), 3, "{f:?}");
        assert!(matches!(&f[0], Failure::LimitBelow { verdict, .. } if verdict == "step_limit"));
        assert!(matches!(f[1], Failure::Stalled { .. }));
        assert_eq!(f[2], Failure::Collisions(2));
        assert!(
            f[1].to_string().contains("45 m without new floor"),
            "{}",
            f[1]
        );
        assert!(matches!(
            failures(&Err("boom".into()), 30.0)[..],
            [Failure::Error(_)]
        ));
    }
}
