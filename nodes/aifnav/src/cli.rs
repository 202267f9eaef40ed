//! Command-line interface (clap) and the commands' entry points.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use crate::goal::GoalArgs;
use aifnav_experiments::{rooms::Layout, tolman};

/// The classic Tolman & Honzik layout, shipped in `configs/mazes/tolman.txt`.
pub use aifnav_experiments::tolman::TOLMAN_LAYOUT;

#[derive(Debug, Parser)]
#[command(
    name = "aifnav",
    version,
    about = "Active-inference navigation: explore, reach goals, run experiments and benchmarks"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Explore a world with the whole stack (simulator, perception, inference, control as
    /// separate processes) and write trajectory, coverage, map and summary.
    Explore(ExploreArgs),
    /// Drive a real robot: the gateway (ROS 2) in the simulator's place, perception,
    /// inference and control, supervised, until Ctrl-C; the map is kept in --out.
    Run(RunArgs),
    /// Attach to a running stack and print the latency of each hop, live.
    Latency(LatencyArgs),
    /// Draw `latency.png` of an `explore` run's folder again from its `latency.csv` and
    /// print the record's figures (JSON, as `summary.json`'s `decision_record`).
    LatencyPlot(LatencyPlotArgs),
    /// Send a goal to a running stack through its goal service (a pose or a view, or
    /// clear it); with --wait, follow the agent until it reports the goal reached.
    Goal(GoalArgs),
    /// Write the panorama the robot's camera would capture at a map pose of a world (a
    /// PNG): a goal picture for `aifnav goal --image`.
    Panorama(PanoramaArgs),
    /// Re-run a recording (`run.mcap` of `explore --in-process`) on fresh nodes and check
    /// that every node produces the recorded outputs, input by input.
    Replay(ReplayArgs),
    /// Run one node of the stack in this process (what `explore` spawns).
    #[command(hide = true)]
    Node {
        /// sim, gateway, perception, inference, frontier or control.
        name: String,
        /// The node's own arguments.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Run one of the paper's experiments.
    #[command(subcommand)]
    Experiment(Experiment),
    /// Measure the inference core.
    #[command(subcommand)]
    Bench(Bench),
    /// Write the systemd units of a robot PC (one per node and aifnav.target).
    InstallUnits(InstallUnitsArgs),
    /// Make worlds: Nav2 maps (YAML + PGM) that `explore --world FILE.yaml` takes.
    #[command(subcommand)]
    World(WorldCommand),
}

/// `aifnav world …`.
#[derive(Debug, Subcommand)]
pub enum WorldCommand {
    /// Generate a world of any size, deterministic from a seed.
    Generate(GenerateArgs),
}

/// What `aifnav world generate` can make.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WorldKind {
    /// Blocks of racks with aisles (most alike), cross and main aisles, a loading area
    /// with pillars and pallets, an office.
    Warehouse,
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The kind of world.
    #[arg(value_enum)]
    pub kind: WorldKind,
    /// Floor size, `WIDTHxDEPTH` in metres (each side 20–200), e.g. `100x100`.
    #[arg(long, value_parser = parse_size)]
    pub size: (f64, f64),
    /// Seed of the layout's variations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The map's YAML file (ending in .yaml); the PGM is written beside it, same stem.
    #[arg(long)]
    pub out: PathBuf,
}

/// `WIDTHxDEPTH`, metres, both positive and finite.
fn parse_size(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("{s:?}: expected WIDTHxDEPTH in metres, e.g. 100x100"))?;
    let side = |v: &str| -> Result<f64, String> {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: {v:?} is not a number of metres"))?;
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(format!("{s:?}: {v:?} must be a positive number of metres"))
        }
    };
    Ok((side(a)?, side(b)?))
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Robot profile: a shipped name (turtlebot3_360, turtlebot3_waffle, turtlebot3_lds,
    /// rosbot_xl) or a .toml file. The robot needs a 360° camera (or a camera rig):
    /// turtlebot3_360 is a TurtleBot3 with one.
    #[arg(long)]
    pub robot: String,
    /// Results, logs and the robot's memory (the checkpoint `model.ckpt` and the views
    /// `views.journal`, resumed by the next run in the same folder).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Service-name prefix of the stack's iceoryx2 services.
    #[arg(long, default_value = "aifnav/")]
    pub prefix: String,
    /// DDS domain of the robot's ROS 2 graph (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long, value_parser = clap::value_parser!(u16).range(0..=232))]
    pub ros_domain_id: Option<u16>,
    /// Seed of the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub timeout: Option<f64>,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct InstallUnitsArgs {
    /// Root under which `etc/systemd/system/`, `etc/aifnav/aifnav.env` and
    /// `etc/sysusers.d/aifnav.conf` are written (`/` on the robot PC).
    #[arg(long, default_value = "/")]
    pub prefix: PathBuf,
    /// The aifnav executable the units start (default: this one).
    #[arg(long)]
    pub exe: Option<PathBuf>,
    /// Robot profile: a shipped name or an absolute path to a .toml.
    #[arg(long, default_value = "turtlebot3_waffle")]
    pub robot: String,
    /// Drive the built-in simulator (aifnav-sim) instead of a ROS 2 robot (aifnav-gateway).
    #[arg(long)]
    pub sim: bool,
    /// The simulator's world (with --sim).
    #[arg(long, default_value = "warehouse")]
    pub world: String,
    /// DDS domain of the robot's ROS 2 graph (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=232))]
    pub ros_domain_id: Option<u32>,
}

#[derive(Debug, Subcommand)]
pub enum Experiment {
    /// The Tolman detour maze: route choice with no block, block A, block B.
    Tolman(TolmanArgs),
}

#[derive(Debug, Args)]
pub struct TolmanArgs {
    /// Maze layout file (one character per room: # S G A B 1 2 3 .); default: the classic maze.
    #[arg(long)]
    pub maze: Option<PathBuf>,
    /// Number of agents.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub agents: u32,
    /// Runs per condition.
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// Kidnap the agent back to the start every N steps (0: never).
    #[arg(long, default_value_t = 20)]
    pub kidnap_every: u32,
    /// Step limit of one run.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_steps: u32,
    /// Seed of the whole experiment.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print every step of every agent to stderr.
    #[arg(long)]
    pub trace: bool,
}

#[derive(Debug, Subcommand)]
pub enum Bench {
    /// Time one full inference step on a generated warehouse-like map.
    Step(StepArgs),
    /// Time the whole pipeline of a step (perception match, inference step, journals
    /// with fdatasync) on a rendered warehouse of N places and N views: an arrival, a new
    /// place, a lost step, a far goal.
    Scale(ScaleArgs),
    /// The exploration benchmark: both planners on every shipped world with both lidar
    /// profiles from seeded start poses, in parallel, lock-step; writes the exploration
    /// section of RESULTS.md and a plot per world.
    Explore(Box<BenchExploreArgs>),
    /// Latency side by side in one run: a 360-beam scan and a 1 MiB panorama over
    /// iceoryx2 and over ros2-client DDS (loopback, in a network namespace of its own),
    /// and the gateway's own added latency (DDS reception -> iceoryx2 publish).
    Dds(DdsArgs),
}

#[derive(Debug, Args)]
pub struct DdsArgs {
    /// Measured samples per series.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub samples: u64,
    /// Unmeasured samples before each series.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    pub warmup: u64,
    /// At most this many samples a second per series (lock-step below it).
    #[arg(long, default_value_t = 50.0)]
    pub rate: f64,
    /// A sample not received within this many milliseconds is lost.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    pub timeout_ms: u64,
    /// Rewrite the benchmark's section in this file (bench/RESULTS.md; the rest is kept).
    #[arg(long, value_name = "FILE")]
    pub results: Option<PathBuf>,
    /// Print one JSON object per run instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Measure every series a second time with every thread under SCHED_FIFO at this
    /// priority (1-99; needs root or CAP_SYS_NICE), as a robot PC runs the gateway.
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub sched_fifo: Option<i32>,
}

#[derive(Debug, Args)]
pub struct BenchExploreArgs {
    /// Shipped worlds, comma-separated (default: warehouse, house, mini_warehouse; with
    /// --map only the maps, unless --worlds is given too).
    #[arg(long, value_delimiter = ',')]
    pub worlds: Vec<String>,
    /// A Nav2 map YAML to run on as well (repeatable).
    #[arg(long = "map", value_name = "FILE.yaml")]
    pub maps: Vec<PathBuf>,
    /// Robot profiles, comma-separated (default: turtlebot3_waffle, turtlebot3_lds).
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<String>,
    /// Planners, comma-separated.
    #[arg(long, value_delimiter = ',', value_enum, default_values_t = [PlannerArg::Aif, PlannerArg::Frontier])]
    pub planners: Vec<PlannerArg>,
    /// Start poses per world.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub starts: u64,
    /// Seed of the start poses (start k runs with seed + k - 1).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Runs at a time (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub jobs: Option<u64>,
    /// Step limit of every run (default: each world's, see `aifnav explore`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_steps: Option<u64>,
    /// Distance limit of every run, metres.
    #[arg(long, default_value_t = 400.0)]
    pub max_distance: f64,
    /// Wall-clock limit of one run hosted as processes (`--processes`), seconds (a run
    /// that hangs fails after it).
    #[arg(long, default_value_t = 300.0)]
    pub timeout: f64,
    /// Run each case as processes over iceoryx2 (as `aifnav explore` does) instead of in
    /// this process on the simulated clock (as `aifnav explore --in-process` does, the
    /// default: every run reproducible bit for bit and recorded).
    #[arg(long)]
    pub processes: bool,
    /// Keep every in-process run's recording (`<work>/<run>/run.mcap`, up to a gigabyte
    /// for a long warehouse run), not only the failed runs'.
    #[arg(long, conflicts_with = "no_record")]
    pub keep_recordings: bool,
    /// Record no in-process run (no `run.mcap`: a failed run replays from its command,
    /// not with `aifnav replay`), for a study of many variants: a failed warehouse run's
    /// recording is 0.5–0.8 GB.
    #[arg(long, conflicts_with = "processes")]
    pub no_record: bool,
    /// Free space around the robot's disc at a start pose, metres.
    #[arg(long, default_value_t = 0.3)]
    pub clearance: f64,
    /// Start poses at least this far apart (where the floor allows), metres.
    #[arg(long, default_value_t = 1.5)]
    pub min_separation: f64,
    /// A run that drives this far without new floor before 90 % has stalled, metres.
    #[arg(long, default_value_t = 30.0)]
    pub stall_distance: f64,
    /// Folder of RESULTS.md (its exploration section is rewritten, the rest kept) and
    /// of the plots (`results/`).
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Folder of the runs' own files (one folder per run).
    #[arg(long, default_value = "target/bench-explore")]
    pub work: PathBuf,
    /// Also write the short summary table between its markers in this file (README.md).
    #[arg(long)]
    pub readme: Option<PathBuf>,
    /// Title of the RESULTS.md section to write (its own markers and per-run CSV), e.g.
    /// "Exploration on public Nav2 maps" for runs on other maps beside the shipped
    /// worlds' section.
    #[arg(long, default_value = "Exploration")]
    pub section: String,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct StepArgs {
    /// Number of states of the generated map.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(10..=2_000_000))]
    pub states: u64,
    /// Timed steps.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub iterations: u64,
    /// Seed of the generated map.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ScaleArgs {
    /// Number of places (states) of the generated warehouse; one stored view per
    /// visited place.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(50..=2_000_000))]
    pub states: u64,
    /// Runs per case.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub iterations: u64,
    /// Seed of the generated world.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder of the journals and checkpoint (default: a fresh temporary folder, removed
    /// at the end); on a disk, or fdatasync costs nothing.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Print one JSON object per case.
    #[arg(long)]
    pub json: bool,
    /// No progress messages.
    #[arg(long)]
    pub quiet: bool,
    /// Full views perception's cache holds (the views are on disk, in the view journal;
    /// default: the profile's `[perception] view_cache`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub view_cache: Option<u64>,
}

#[derive(Debug, Args)]
pub struct ExploreArgs {
    /// A shipped world (warehouse, house, mini_warehouse, tolman) or a Nav2 map YAML
    /// (default: the scenario's, else warehouse).
    #[arg(long)]
    pub world: Option<String>,
    /// A shipped robot profile (turtlebot3_waffle, turtlebot3_lds, rosbot_xl) or a .toml
    /// (default: the scenario's, else turtlebot3_waffle).
    #[arg(long)]
    pub robot: Option<String>,
    /// Start pose in the map frame, `x,y[,yaw]` (metres, radians; yaw 0 when left out),
    /// e.g. `--start -7.7,-2.8`; default: the scenario's, else the world's. Refused at
    /// once when the robot does not fit there.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub start: Option<[f64; 3]>,
    /// Stop after driving this far, metres.
    #[arg(long, default_value_t = 400.0)]
    pub max_distance: f64,
    /// Stop after this many agent steps (default: the scenario's, else max(300,
    /// 4 · reachable floor / spacing²), see `explore::step_limit`).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Also stop once this share of the ground-truth reachable floor has been seen
    /// (default: stop on the agent's own verdict only).
    #[arg(long)]
    pub stop_coverage: Option<f64>,
    /// Seed of the simulator and the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder.
    #[arg(long, default_value = "out/explore")]
    pub out: PathBuf,
    /// Real time instead of lock-step simulated time.
    #[arg(long)]
    pub realtime: bool,
    /// Wall-clock limit, seconds (default: 110; none with --hold).
    #[arg(long)]
    pub timeout: Option<f64>,
    /// Service-name prefix (default: unique to this run).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Keep the stack up once the agent has nothing left to do (exploration complete, or
    /// its goal reached): it holds still until `aifnav goal --prefix P …` sends a goal,
    /// and the run ends on Ctrl-C or a limit.
    #[arg(long, conflicts_with = "in_process")]
    pub hold: bool,
    /// A shipped scenario (moved_box, kidnapping, kidnapping_unknown, hallucinating_lidar, odometry_drift;
    /// `configs/scenarios/NAME.yaml`) or a scenario YAML file: timed simulator events
    /// (boxes, teleports, lidar and odometry faults) and, optionally, the world, robot,
    /// start pose and step limit it is meant for (the flags above override them).
    #[arg(long, value_name = "NAME|FILE")]
    pub scenario: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Run the nodes in this process on the simulated clock (lock-step, deterministic)
    /// instead of as processes, and record every node input in `run.mcap`.
    #[arg(long, conflicts_with_all = ["realtime", "prefix"])]
    pub in_process: bool,
    /// With --in-process: no `run.mcap` (a recording holds every panorama, about 1.8 MB
    /// a decision); the run still writes `compute.csv`, each node's compute per decision.
    #[arg(long, requires = "in_process")]
    pub no_record: bool,
    /// Who decides where to go: `aif` (the active-inference agent) or `frontier`
    /// (Yamauchi's frontier explorer, the yardstick; same simulator and control).
    #[arg(long, value_enum, default_value_t = PlannerArg::Aif)]
    pub planner: PlannerArg,
    /// A closed loop over ROS 2: the simulator as a ROS 2 robot (its scans, odometry and
    /// panoramas published over DDS, `/cmd_vel` taken from DDS) and the gateway in front
    /// of the pipeline. Real time (implied).
    #[arg(long, conflicts_with_all = ["in_process", "hold"])]
    pub via_ros2: bool,
    /// With --via-ros2: Nav2 mode. The gateway sends the agent's goals to a stand-in
    /// `navigate_to_pose` server (the built-in controller behind the action), which drives
    /// the robot over DDS.
    #[arg(long, requires = "via_ros2")]
    pub nav2: bool,
    /// With --via-ros2: the DDS domain of the loop (default 77, away from ROS 2's
    /// default 0 and the low ids robots usually have).
    #[arg(long, requires = "via_ros2", value_parser = clap::value_parser!(u16).range(0..=232))]
    pub ros_domain_id: Option<u16>,
}

/// `--planner`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlannerArg {
    Aif,
    Frontier,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (`run.mcap`).
    pub file: PathBuf,
    /// Stop after this input (its index, as a divergence report names it).
    #[arg(long, value_name = "N")]
    pub until_step: Option<u64>,
}

/// `aifnav panorama`.
#[derive(Debug, Args)]
pub struct PanoramaArgs {
    /// A shipped world (warehouse, house, mini_warehouse, tolman) or a Nav2 map YAML.
    #[arg(long, default_value = "warehouse")]
    pub world: String,
    /// A shipped robot profile or a .toml: its camera makes the picture.
    #[arg(long, default_value = "turtlebot3_waffle")]
    pub robot: String,
    /// Map-frame pose of the robot, `x,y[,yaw]` (metres, radians).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub pose: [f64; 3],
    /// The PNG to write.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct LatencyArgs {
    /// Service-name prefix of the running stack.
    #[arg(long, default_value = "aifnav/")]
    pub prefix: String,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seconds between reports.
    #[arg(long, default_value_t = 1.0)]
    pub every: f64,
}

#[derive(Debug, Args)]
pub struct LatencyPlotArgs {
    /// The run's output folder (`explore --out`), with `latency.csv` and `summary.json`.
    pub dir: PathBuf,
}

/// Parses `x,y,yaw` or `x,y` (yaw 0).
pub fn parse_pose(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e} (expected x,y[,yaw])"))?;
    match v.as_slice() {
        _ if !v.iter().all(|f| f.is_finite()) => {
            Err(format!("`{s}`: expected finite numbers x,y[,yaw]"))
        }
        [x, y] => Ok([*x, *y, 0.0]),
        [x, y, yaw] => Ok([*x, *y, *yaw]),
        _ => Err(format!("`{s}`: expected two or three numbers x,y[,yaw]")),
    }
}

fn run_panorama(a: PanoramaArgs) -> anyhow::Result<()> {
    let [x, y, yaw] = a.pose;
    let img = aifnav_sim::render_picture(&a.world, &a.robot, aifnav_sim::Pose2::new(x, y, yaw))?;
    img.save(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {} ({}×{}): {} at ({x:.2}, {y:.2}, {yaw:.2}) in {}",
        a.out.display(),
        img.width(),
        img.height(),
        a.robot,
        a.world
    );
    Ok(())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Explore(a) => run_explore(a),
        Command::Run(a) => run_robot(a),
        Command::Latency(a) => crate::latency::run(&a.prefix, a.duration, a.every),
        Command::LatencyPlot(a) => {
            let r = aifnav_launch::decisions::redraw(&a.dir)?;
            println!("wrote {}", a.dir.join("latency.png").display());
            // The record's figures, as `summary.json`'s `decision_record`.
            println!("{}", serde_json::to_string_pretty(&r)?);
            Ok(())
        }
        Command::Replay(a) => run_replay(a),
        Command::Goal(a) => crate::goal::run(&a),
        Command::Panorama(a) => run_panorama(a),
        Command::Node { name, args } => run_node(&name, args),
        Command::Experiment(Experiment::Tolman(a)) => run_tolman(a),
        Command::Bench(Bench::Step(a)) => run_bench_step(a),
        Command::Bench(Bench::Scale(a)) => run_bench_scale(a),
        Command::Bench(Bench::Explore(a)) => run_bench_explore(*a),
        Command::Bench(Bench::Dds(a)) => run_bench_dds(a),
        Command::InstallUnits(a) => run_install_units(a),
        Command::World(WorldCommand::Generate(a)) => run_world_generate(a),
    }
}

fn run_world_generate(a: GenerateArgs) -> anyhow::Result<()> {
    use aifnav_sim::core::worlds::{WarehouseSpec, generate_warehouse};
    let is_yaml = a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"));
    anyhow::ensure!(
        is_yaml,
        "--out {}: must name the map's YAML file (ending in .yaml); its PGM goes beside it",
        a.out.display()
    );
    let stem = a
        .out
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| format!("--out {}: no usable file name", a.out.display()))?;
    let dir = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let WorldKind::Warehouse = a.kind;
    let (width, height) = a.size;
    let map = generate_warehouse(&WarehouseSpec {
        width,
        height,
        seed: a.seed,
    })
    .context("--size")?;
    let (yaml, pgm) = map.grid.write_nav2(&dir, stem, &map.extras)?;
    // Read back as `explore --world` will, and report what the robot can reach.
    let world = aifnav_sim::World::resolve(&yaml.display().to_string())
        .with_context(|| format!("the written map {} does not load", yaml.display()))?;
    let start = world.start;
    let reachable = aifnav_sim::Coverage::new(
        &world.grid,
        start.x,
        start.y,
        aifnav_config::RobotProfile::resolve("turtlebot3_lds")?
            .base
            .radius,
    )
    .stats()
    .reachable_m2;
    println!(
        "wrote {} and {}: a {width} × {height} m warehouse (seed {}), {} × {} cells, {reachable:.0} m² reachable from the start ({:.1}, {:.1}) by a TurtleBot3",
        yaml.display(),
        pgm.display(),
        a.seed,
        world.grid.width(),
        world.grid.height(),
        start.x,
        start.y,
    );
    Ok(())
}

fn run_install_units(a: InstallUnitsArgs) -> anyhow::Result<()> {
    // The profile must load now, not when systemd first starts a node.
    let profile = aifnav_config::RobotProfile::resolve(&a.robot)
        .with_context(|| format!("--robot {}", a.robot))?;
    if !a.sim {
        warn_without_camera(&profile);
    }
    let exe = match a.exe {
        Some(e) => e,
        None => std::env::current_exe().context("cannot find the aifnav executable")?,
    };
    let ros_domain_id = match a.ros_domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) => v
                .trim()
                .parse::<u32>()
                .ok()
                .filter(|d| *d <= 232)
                .with_context(|| format!("ROS_DOMAIN_ID={v}: expected a domain 0..=232"))?,
            Err(_) => 0,
        },
    };
    let bridge = if a.sim {
        crate::units::Bridge::Sim
    } else {
        crate::units::Bridge::Gateway
    };
    let done = crate::units::install(&a.prefix, &exe, &a.robot, &a.world, bridge, ros_domain_id)?;
    for f in &done.files {
        println!("wrote {}", f.display());
    }
    println!(
        "next: systemd-sysusers; systemctl daemon-reload; systemctl enable --now aifnav.target"
    );
    Ok(())
}

fn run_explore(a: ExploreArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.max_distance > 0.0 && a.max_distance.is_finite(),
        "--max-distance {}: must be a positive number of metres",
        a.max_distance
    );
    let timeout = match a.timeout {
        Some(t) => {
            anyhow::ensure!(
                t > 0.0 && t.is_finite(),
                "--timeout {t}: must be a positive number of seconds"
            );
            std::time::Duration::from_secs_f64(t)
        }
        None if a.hold => std::time::Duration::MAX,
        None => std::time::Duration::from_secs(110),
    };
    if let Some(c) = a.stop_coverage {
        anyhow::ensure!(
            c > 0.0 && c <= 1.0,
            "--stop-coverage {c}: must be in (0, 1]"
        );
    }
    anyhow::ensure!(a.max_steps != Some(0), "--max-steps 0: must be at least 1");
    // A scenario is refused at once (an unknown name lists the shipped ones); its world,
    // robot, start and step limit apply where the flags leave them out.
    let scenario = match &a.scenario {
        Some(s) => Some(aifnav_sim::Scenario::resolve(s).context("--scenario")?),
        None => None,
    };
    let sc = scenario.as_ref();
    let world = a
        .world
        .or_else(|| sc.and_then(|s| s.world.clone()))
        .unwrap_or_else(|| "warehouse".into());
    let robot = a
        .robot
        .or_else(|| sc.and_then(|s| s.robot.clone()))
        .unwrap_or_else(|| "turtlebot3_waffle".into());
    let start = a
        .start
        .or_else(|| sc.and_then(|s| s.start).map(|p| [p.x, p.y, p.yaw]));
    let max_steps = a.max_steps.or_else(|| sc.and_then(|s| s.max_steps));
    let mut sim_args = Vec::new();
    if let Some(s) = &a.scenario {
        sim_args.push("--scenario".into());
        sim_args.push(s.into());
    }
    let cfg = aifnav_launch::supervisor::ExploreConfig {
        world,
        robot,
        start,
        max_distance: a.max_distance,
        max_steps,
        stop_coverage: a.stop_coverage,
        stop_on_complete: !a.hold,
        seed: a.seed,
        out: a.out.clone(),
        realtime: a.realtime,
        timeout,
        hold: a.hold,
        prefix: a.prefix,
        progress: !a.quiet,
        sim_args,
        exe: None,
        planner: a.planner.planner(),
    };
    let s = if a.in_process {
        aifnav_launch::supervisor::run_in_process_with(&cfg, !a.no_record)?
    } else if a.via_ros2 {
        anyhow::ensure!(
            a.planner == PlannerArg::Aif,
            "--via-ros2 runs the active-inference agent (--planner aif)"
        );
        if !a.realtime {
            eprintln!(
                "--via-ros2 runs in real time (--realtime implied): DDS gives the lock-step simulator no handshake to wait on"
            );
        }
        let ros2 = aifnav_launch::supervisor::ViaRos2 {
            nav2: a.nav2,
            domain_id: a
                .ros_domain_id
                .unwrap_or(aifnav_launch::supervisor::VIA_ROS2_DEFAULT_DOMAIN_ID),
        };
        aifnav_launch::supervisor::run_via_ros2(&cfg, ros2)?
    } else {
        aifnav_launch::supervisor::run(&cfg)?
    };
    println!(
        "explored {} with {}: {} steps, {:.1} m driven, {:.1} of {:.1} m² seen ({:.1}%), {} states ({} visited), {} observations, {} collisions, {} restarts; verdict {}{}",
        s.world,
        s.robot,
        s.steps,
        s.distance_m,
        s.covered_m2,
        s.reachable_m2,
        100.0 * s.coverage,
        s.states,
        s.visited_states,
        s.observations,
        s.collisions,
        s.restarts,
        s.verdict,
        s.complete_at_step
            .map_or(String::new(), |k| format!(" at step {k}"))
    );
    if s.latency_decision.samples > 0 {
        println!(
            "decision latency (observation -> goal): p50 {:.2} ms, p99 {:.2} ms; sensor -> goal p50 {:.2} ms",
            s.latency_decision.p50_ms, s.latency_decision.p99_ms, s.latency_sensor_to_goal.p50_ms
        );
    } else {
        println!("decision latency: not measured (in process, on the simulated clock)");
    }
    if let Some(d) = &s.dds {
        println!(
            "over DDS (domain {}{}): gateway {}, robot {}{}",
            d.domain_id,
            if d.nav2 { ", nav2 mode" } else { "" },
            d.gateway,
            d.robot,
            if d.nav2 {
                format!(", navigate_to_pose server {}", d.nav2_server)
            } else {
                String::new()
            }
        );
    }
    match &s.decision_record {
        Some(r) => {
            let latency = |l: &aifnav_launch::supervisor::LatencyStats| {
                format!("{:.2}/{:.2} ms", l.p50_ms, l.p99_ms)
            };
            // Stretches of the map's growth only for a planner that keeps states.
            let growth = if r.states_last > 0 {
                format!(
                    "{} -> {} states, the map grew for the first {}; panorama -> goal p50/p99 {} over the first tenth of the growth, {} over its last tenth, ",
                    r.states_first,
                    r.states_last,
                    r.growth_decisions,
                    latency(&r.growth_first_tenth.latency),
                    latency(&r.growth_last_tenth.latency),
                )
            } else {
                "panorama -> goal p50/p99 ".into()
            };
            println!(
                "latency.png: {} decisions, {growth}{} over the run's first tenth, {} over its last; VmRSS {} {:.1} -> {:.1} MiB, perception {:.1} -> {:.1} MiB",
                r.decisions,
                latency(&r.first_tenth.latency),
                latency(&r.last_tenth.latency),
                s.planner,
                mb(r.rss_planner_first_kb),
                mb(r.rss_planner_last_kb),
                mb(r.rss_perception_first_kb),
                mb(r.rss_perception_last_kb),
            );
        }
        None if a.in_process => println!(
            "latency.png: not drawn (in process the clock is simulated and the nodes share one process: no latency, no memory of a node's own)"
        ),
        None => println!("latency.png: no decision was recorded"),
    }
    if let Some(c) = &s.compute {
        let ms = |l: &aifnav_launch::supervisor::LatencyStats| {
            format!("{:.2}/{:.2}/{:.2} ms", l.p50_ms, l.p99_ms, l.max_ms)
        };
        println!(
            "compute.csv: {} decisions; compute without transport p50/p99/max: perception {}, {} {}; over the last tenth ({} -> {} states): perception {}, {} {}",
            c.planner.samples,
            ms(&c.perception),
            s.planner,
            ms(&c.planner),
            c.last_tenth_states[0],
            c.last_tenth_states[1],
            ms(&c.perception_last_tenth),
            s.planner,
            ms(&c.planner_last_tenth),
        );
    }
    println!("results in {}", a.out.display());
    Ok(())
}

/// KiB as MiB (NaN when not measured).
fn mb(kb: Option<u64>) -> f64 {
    kb.map_or(f64::NAN, |k| k as f64 / 1024.0)
}

/// A real robot whose profile has no 360° camera (nor a rig) gives perception no panorama,
/// so the agent never steps: said before anything starts (the gateway says it again).
fn warn_without_camera(profile: &aifnav_config::RobotProfile) {
    if !profile.camera.panoramic {
        eprintln!(
            "warning: robot {} has camera.panoramic = false: the gateway makes no panoramas, so \
             the agent never steps; use a profile with a 360° camera or a camera rig (e.g. \
             turtlebot3_360, a TurtleBot3 with one)",
            profile.name
        );
    }
}

fn run_robot(a: RunArgs) -> anyhow::Result<()> {
    let timeout = match a.timeout {
        Some(t) => {
            positive("--timeout", t)?;
            Some(std::time::Duration::from_secs_f64(t))
        }
        None => None,
    };
    // Refused at once, before any node starts.
    let profile = aifnav_config::RobotProfile::resolve(&a.robot)
        .with_context(|| format!("--robot {}", a.robot))?;
    warn_without_camera(&profile);
    aifnav_messages::ServiceNames::new(&a.prefix)
        .with_context(|| format!("--prefix {}", a.prefix))?;
    let cfg = aifnav_launch::supervisor::RobotConfig {
        robot: a.robot,
        out: a.out.clone(),
        prefix: a.prefix,
        ros_domain_id: a.ros_domain_id,
        seed: a.seed,
        timeout,
        progress: !a.quiet,
        exe: None,
    };
    let s = aifnav_launch::supervisor::run_robot(&cfg)?;
    println!(
        "ran {} ({}): {} steps, {} states ({} visited), {} observations, {} restarts; the map is in {}",
        s.robot,
        s.stop_reason,
        s.steps,
        s.states,
        s.visited_states,
        s.observations,
        s.restarts,
        s.checkpoint.display()
    );
    println!(
        "decision latency (observation -> goal): p50 {:.2} ms, p99 {:.2} ms; sensor -> goal p50 {:.2} ms",
        s.latency_decision.p50_ms, s.latency_decision.p99_ms, s.latency_sensor_to_goal.p50_ms
    );
    println!("results in {}", a.out.display());
    Ok(())
}

fn run_replay(a: ReplayArgs) -> anyhow::Result<()> {
    use aifnav_launch::replay::{ReplayOptions, ReplayOutcome, replay};
    let outcome = replay(
        &a.file,
        ReplayOptions {
            until_step: a.until_step,
        },
    )
    .with_context(|| format!("cannot replay {}", a.file.display()))?;
    println!("{outcome}");
    match outcome {
        ReplayOutcome::Identical { .. } => Ok(()),
        ReplayOutcome::Diverged(_) => anyhow::bail!("the replay diverged from the recording"),
    }
}

/// Runs one node in this process (the multi-call entry `explore` spawns).
fn run_node(name: &str, args: Vec<std::ffi::OsString>) -> anyhow::Result<()> {
    let argv = std::iter::once(std::ffi::OsString::from(format!("aifnav-{name}"))).chain(args);
    match name {
        "inference" => aifnav_inference::process::main_with_args(argv),
        "frontier" => aifnav_frontier::process::main_with_args(argv),
        "sim" => aifnav_sim::process::main_with_args(argv),
        "perception" => aifnav_perception::process::main_with_args(argv),
        "control" => aifnav_control::process::main_with_args(argv),
        "gateway" => Ok(aifnav_gateway::process::main_with_args(argv)?),
        "sim-ros2" => Ok(aifnav_ros2_robot::sim_bridge::main_with_args(argv)?),
        "nav2-stand-in" => Ok(aifnav_ros2_robot::nav2_server::main_with_args(argv)?),
        other => {
            anyhow::bail!(
                "unknown node `{other}` (expected sim, gateway, perception, inference, frontier, control, sim-ros2 or nav2-stand-in)"
            )
        }
    }
}

fn run_tolman(a: TolmanArgs) -> anyhow::Result<()> {
    let text = match &a.maze {
        Some(p) => std::fs::read_to_string(p)
            .with_context(|| format!("cannot read maze file {}", p.display()))?,
        None => TOLMAN_LAYOUT.to_string(),
    };
    let name = a
        .maze
        .as_ref()
        .map_or("configs/mazes/tolman.txt (built in)".to_string(), |p| {
            p.display().to_string()
        });
    let layout = Layout::parse(&text).with_context(|| format!("invalid maze layout {name}"))?;
    let cfg = tolman::TolmanConfig {
        agents: a.agents as usize,
        runs: a.runs as usize,
        kidnap_every: a.kidnap_every as usize,
        max_steps: a.max_steps as usize,
        seed: a.seed,
        trace: a.trace,
        ..Default::default()
    };
    let (result, _) = tolman::run(&layout, &cfg);
    if a.json {
        println!("{}", serde_json::to_string(&result)?);
    } else {
        println!(
            "Tolman maze {name}: {} agents, {} runs per condition, kidnapped every {} steps, seed {}",
            cfg.agents, cfg.runs, cfg.kidnap_every, cfg.seed
        );
        print!("{}", tolman::table(&result));
    }
    Ok(())
}

impl PlannerArg {
    fn planner(self) -> aifnav_launch::supervisor::Planner {
        match self {
            PlannerArg::Aif => aifnav_launch::supervisor::Planner::Aif,
            PlannerArg::Frontier => aifnav_launch::supervisor::Planner::Frontier,
        }
    }
}

fn positive(name: &str, v: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        v > 0.0 && v.is_finite(),
        "{name} {v}: must be a positive number"
    );
    Ok(())
}

fn run_bench_explore(a: BenchExploreArgs) -> anyhow::Result<()> {
    use aifnav_experiments::exploration::{self, report};
    positive("--max-distance", a.max_distance)?;
    positive("--timeout", a.timeout)?;
    positive("--stall-distance", a.stall_distance)?;
    anyhow::ensure!(
        a.clearance >= 0.0 && a.clearance.is_finite(),
        "--clearance {}: must be a number of metres >= 0",
        a.clearance
    );
    anyhow::ensure!(
        a.min_separation >= 0.0 && a.min_separation.is_finite(),
        "--min-separation {}: must be a number of metres >= 0",
        a.min_separation
    );
    for m in &a.maps {
        anyhow::ensure!(
            m.is_file(),
            "--map {}: no such file (expected a Nav2 map YAML)",
            m.display()
        );
    }
    let mut worlds = a.worlds.clone();
    if worlds.is_empty() && a.maps.is_empty() {
        worlds = exploration::DEFAULT_WORLDS.map(String::from).to_vec();
    }
    worlds.extend(a.maps.iter().map(|m| m.display().to_string()));
    let robots = if a.robots.is_empty() {
        exploration::DEFAULT_ROBOTS.map(String::from).to_vec()
    } else {
        a.robots.clone()
    };
    let mut planners: Vec<_> = Vec::new();
    for p in &a.planners {
        if !planners.contains(&p.planner()) {
            planners.push(p.planner());
        }
    }
    let jobs = a.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let command_line = command_line();
    let cfg = exploration::BenchConfig {
        worlds,
        robots,
        planners,
        starts: a.starts as usize,
        seed: a.seed,
        jobs,
        max_steps: a.max_steps,
        max_distance: a.max_distance,
        timeout: std::time::Duration::from_secs_f64(a.timeout),
        hosting: if a.processes {
            exploration::Hosting::Processes
        } else {
            exploration::Hosting::InProcess
        },
        keep_recordings: a.keep_recordings,
        record: !a.no_record,
        clearance: a.clearance,
        min_separation: a.min_separation,
        stall_distance: a.stall_distance,
        work: a.work.clone(),
        exe: None,
        progress: !a.quiet,
        command_line,
    };
    // Checked before any run starts: a bad title must not waste the benchmark.
    let section = report::Section::new(&a.section)?;
    let (specs, _) = exploration::plan(&cfg)?;
    eprintln!(
        "{} runs, {} at a time; each run's files under {}",
        specs.len(),
        cfg.jobs,
        cfg.work.display()
    );
    let r = exploration::run(&cfg)?;
    let written = report::write_report(
        &r,
        &a.out.join("RESULTS.md"),
        &a.out.join("results"),
        a.readme.as_deref(),
        &section,
    )?;
    print!("{}", report::results_table(&report::group_rows(&r.results)));
    let failed: Vec<_> = r
        .results
        .iter()
        .filter(|x| !x.failures.is_empty())
        .collect();
    println!(
        "{} runs in {:.0} s wall time; {} failed (see the failures in {})",
        r.results.len(),
        r.wall_time.as_secs_f64(),
        failed.len(),
        a.out.join("RESULTS.md").display()
    );
    for f in &written.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn command_line() -> String {
    std::iter::once("aifnav".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

fn run_bench_dds(a: DdsArgs) -> anyhow::Result<()> {
    use aifnav_experiments::dds;
    let cfg = dds::DdsBenchConfig {
        samples: a.samples as usize,
        warmup: a.warmup as usize,
        rate_hz: a.rate,
        timeout: std::time::Duration::from_millis(a.timeout_ms),
        domain_id: 0,
        progress: !a.quiet,
        sched_fifo: a.sched_fifo,
    };
    cfg.validate().context("bench dds")?;
    // Before any thread starts: every DDS participant of the run is in it.
    dds::enter_own_network_namespace()?;
    let reports = dds::run_all(&cfg).context("bench dds")?;
    for r in &reports {
        if a.json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            println!("threads under {}:", r.scheduling);
            print!("{}", dds::table(r));
            println!(
                "iceoryx2 vs DDS, 1 MiB panorama: pixels written in place before the stamp {:.0}x at p50, {:.0}x at p99; written after the stamp {:.0}x at p50, {:.0}x at p99; scan: {:.1}x at p50, {:.1}x at p99",
                r.image_in_place_ratio_p50,
                r.image_in_place_ratio_p99,
                r.image_ratio_p50,
                r.image_ratio_p99,
                r.scan_ratio_p50,
                r.scan_ratio_p99
            );
        }
    }
    if let Some(path) = &a.results {
        dds::write_section(path, &reports, &command_line())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn run_bench_step(a: StepArgs) -> anyhow::Result<()> {
    let stats =
        aifnav_experiments::step::measure_step(a.states as usize, a.iterations as usize, a.seed);
    if a.json {
        println!("{}", serde_json::to_string(&stats)?);
    } else {
        println!(
            "full step at {} states: median {:.1} µs, p99 {:.1} µs, {} bytes/state",
            stats.states, stats.median_us, stats.p99_us, stats.bytes_per_state
        );
    }
    Ok(())
}

fn run_bench_scale(a: ScaleArgs) -> anyhow::Result<()> {
    use aifnav_experiments::scale;
    let cfg = scale::ScaleConfig {
        states: a.states as usize,
        iterations: a.iterations as usize,
        seed: a.seed,
        dir: a.dir,
        progress: !a.quiet,
        view_cache: a.view_cache.map(|n| n as usize),
    };
    let r = scale::measure_scale(&cfg).context("scale benchmark")?;
    if a.json {
        for c in &r.cases {
            println!("{}", serde_json::to_string(c)?);
        }
    } else {
        print!("{}", scale::table(&r));
    }
    Ok(())
}
