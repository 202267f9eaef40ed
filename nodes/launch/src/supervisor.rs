//! The supervisor behind `aifnav explore`: launches the simulator, perception, inference
//! and control as separate OS processes over iceoryx2, supervises them (a crashed node is
//! restarted; inference resumes from its checkpoint), shows progress, and writes the run's
//! results.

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

use crate::render::{FrameOrigin, coverage_image, map_image};

/// Settings of one exploration run.
#[derive(Debug, Clone)]
pub struct ExploreConfig {
    pub world: String,
    pub robot: String,
    /// Start pose in the map frame; the world's own start when `None`.
    pub start: Option<[f64; 3]>,
    pub max_distance: f64,
    pub max_steps: u64,
    /// Stop once this share of the reachable floor has been seen.
    pub stop_coverage: f64,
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

/// What `summary.json` holds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    pub world: String,
    pub robot: String,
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
    /// Panorama capture to observation (perception).
    pub latency_observation: LatencyStats,
    /// Observation to decision (inference, including the model's compute).
    pub latency_decision: LatencyStats,
    /// Panorama capture to decision: the whole chain from sensor to goal.
    pub latency_sensor_to_goal: LatencyStats,
}

/// The nodes, in start order.
const NODES: [&str; 4] = ["sim", "perception", "inference", "control"];

struct NodeProc {
    name: &'static str,
    args: Vec<OsString>,
    child: Child,
    restarts: u32,
}

fn spawn(exe: &Path, name: &'static str, args: &[OsString], logs: &Path) -> anyhow::Result<Child> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(logs.join(format!("{name}.log")))
        .with_context(|| format!("cannot open the log of node {name}"))?;
    let child = Command::new(exe)
        .arg("node")
        .arg(name)
        .args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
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

/// Runs one exploration and writes its results into `cfg.out`.
pub fn run(cfg: &ExploreConfig) -> anyhow::Result<Summary> {
    let profile = RobotProfile::resolve(&cfg.robot)?;
    let world = aifnav_sim::World::resolve(&cfg.world)
        .with_context(|| format!("cannot load world {}", cfg.world))?;
    let out = &cfg.out;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let checkpoint = out.join("model.ckpt");
    // A new run starts from an empty map and fresh logs (a restarted node appends).
    let _ = std::fs::remove_file(&checkpoint);
    for name in NODES {
        let _ = std::fs::remove_file(logs.join(format!("{name}.log")));
    }
    let prefix = cfg
        .prefix
        .clone()
        .unwrap_or_else(|| format!("aifnav_{}_{}/", std::process::id(), cfg.seed));
    let names = ServiceNames::new(&prefix)?;
    let exe = match &cfg.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().context("cannot find the aifnav executable")?,
    };

    let common = |extra: &[OsString]| -> Vec<OsString> {
        let mut v: Vec<OsString> = vec![
            "--prefix".into(),
            prefix.clone().into(),
            "--robot".into(),
            cfg.robot.clone().into(),
        ];
        v.extend_from_slice(extra);
        v
    };
    let mut sim_extra: Vec<OsString> = vec![
        // Re-send the tick and re-capture after 2 s without an answer: a node that
        // started late or was restarted sees no history until the next send.
        "--wait-timeout".into(),
        "2".into(),
        "--world".into(),
        cfg.world.clone().into(),
        "--seed".into(),
        cfg.seed.to_string().into(),
        "--out".into(),
        out.clone().into(),
    ];
    if let Some([x, y, yaw]) = cfg.start {
        sim_extra.push("--start".into());
        sim_extra.push(format!("{x},{y},{yaw}").into());
    }
    if cfg.realtime {
        sim_extra.push("--realtime".into());
    }
    sim_extra.extend(cfg.sim_args.iter().cloned());
    let mut control_extra: Vec<OsString> = Vec::new();
    if cfg.realtime {
        control_extra.push("--realtime".into());
    }
    let args_of = |name: &str| -> Vec<OsString> {
        match name {
            "sim" => common(&sim_extra),
            "inference" => common(&[
                "--checkpoint".into(),
                checkpoint.clone().into(),
                "--seed".into(),
                cfg.seed.to_string().into(),
            ]),
            "control" => common(&control_extra),
            _ => common(&[]),
        }
    };

    // Listen before anything publishes.
    let bus = Bus::new(names, "aifnav_supervisor")?;
    let status_sub = bus.subscriber::<SimStatus>(Topic::SimStatus)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;

    let mut procs = Vec::new();
    for name in NODES {
        let args = args_of(name);
        let child = spawn(&exe, name, &args, &logs)?;
        procs.push(NodeProc {
            name,
            args,
            child,
            restarts: 0,
        });
    }

    let bar = if cfg.progress {
        let b = indicatif::ProgressBar::new(cfg.max_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] step {pos}/{len}  {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };

    let started = Instant::now();
    let mut summary = Summary {
        world: world.name.clone(),
        robot: profile.name.clone(),
        seed: cfg.seed,
        ..Summary::default()
    };
    let mut status = SimStatus::default();
    let mut last_states = 0u32;
    let (mut lat_obs, mut lat_dec, mut lat_all) = (Vec::new(), Vec::new(), Vec::new());
    let mut failure: Option<anyhow::Error> = None;

    let ws = waitset()?;
    let belief_guard = ws.attach_notification(belief_sub.listener())?;
    let tick = ws.attach_interval(Duration::from_millis(100))?;
    let result = ws.wait_and_process(|id| {
        if id.has_event_from(&belief_guard) {
            let _ = belief_sub.drain(|b| {
                summary.steps = summary.steps.max(b.step);
                if b.state_count < last_states {
                    summary.state_count_drops += 1;
                }
                last_states = b.state_count;
                summary.states = b.state_count;
                summary.observations = b.observation_count;
                if let Some(d) = b.stamps.ingest_to_observation() {
                    lat_obs.push(d.as_nanos() as u64);
                }
                if let Some(d) = b.stamps.observation_to_decision() {
                    lat_dec.push(d.as_nanos() as u64);
                }
                if let Some(d) = b.stamps.ingest_to_decision() {
                    lat_all.push(d.as_nanos() as u64);
                }
            });
        }
        if id.has_event_from(&tick) {
            if let Ok(Some(s)) = status_sub.latest() {
                status = s;
            }
            // Supervision: restart what died.
            for p in &mut procs {
                if let Ok(Some(code)) = p.child.try_wait() {
                    p.restarts += 1;
                    summary.restarts += 1;
                    tracing::warn!(node = p.name, %code, restarts = p.restarts, "node exited; restarting");
                    if p.restarts > 5 {
                        failure = Some(anyhow::anyhow!(
                            "node {} keeps failing (see {}/{}.log)",
                            p.name,
                            logs.display(),
                            p.name
                        ));
                        return CallbackProgression::Stop;
                    }
                    match spawn(&exe, p.name, &p.args, &logs) {
                        Ok(c) => p.child = c,
                        Err(e) => {
                            failure = Some(e);
                            return CallbackProgression::Stop;
                        }
                    }
                }
            }
            bar.set_position(summary.steps.min(cfg.max_steps));
            bar.set_message(format!(
                "distance {:.1} m  coverage {:.0}%  states {}",
                status.distance,
                100.0 * status.coverage(),
                summary.states
            ));
            let reason = if summary.steps >= cfg.max_steps {
                Some("max_steps")
            } else if status.distance >= cfg.max_distance {
                Some("max_distance")
            } else if status.reachable_m2 > 0.0 && status.coverage() >= cfg.stop_coverage {
                Some("coverage")
            } else if started.elapsed() >= cfg.timeout {
                Some("timeout")
            } else {
                None
            };
            if let Some(r) = reason {
                summary.stop_reason = r.to_string();
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    bar.finish_and_clear();
    if summary.stop_reason.is_empty() {
        summary.stop_reason = "interrupted".into();
    }
    // Stop control first (no more motion), then the rest; inference writes its final
    // checkpoint and the simulator flushes its files on SIGTERM.
    for name in ["control", "perception", "inference", "sim"] {
        if let Some(p) = procs.iter_mut().find(|p| p.name == name) {
            terminate(p, Duration::from_secs(10));
        }
    }
    if let Some(e) = failure {
        return Err(e);
    }
    if let Err(e) = result {
        bail!("supervisor waitset failed: {e:?}");
    }
    summary.wall_time_s = started.elapsed().as_secs_f64();
    summary.latency_observation = LatencyStats::from_ns(lat_obs);
    summary.latency_decision = LatencyStats::from_ns(lat_dec);
    summary.latency_sensor_to_goal = LatencyStats::from_ns(lat_all);
    write_results(cfg, &world, &checkpoint, &mut summary)?;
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
}

fn read_csv_pairs(path: &Path, a: &str, b: &str) -> anyhow::Result<Vec<(f64, f64)>> {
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
    summary: &mut Summary,
) -> anyhow::Result<()> {
    let out = &cfg.out;
    let sim: SimSummary = serde_json::from_str(
        &std::fs::read_to_string(out.join("sim_summary.json"))
            .context("the simulator wrote no sim_summary.json")?,
    )
    .context("invalid sim_summary.json")?;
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

    let node = aifnav_inference::node::InferenceNode::load_checkpoint(checkpoint)
        .context("cannot read the inference checkpoint")?;
    let model = node.model();
    summary.states = model.n_states() as u32;
    summary.visited_states = model.n_visited();
    summary.observations = model.n_observations();

    let trajectory = read_csv_pairs(&out.join("trajectory.csv"), "x", "y")?;
    let [x, y, yaw] = sim.odom_origin;
    let img = map_image(&world.grid, model, FrameOrigin { x, y, yaw }, &trajectory);
    img.save(out.join("map.png"))
        .context("cannot write map.png")?;
    let coverage = read_csv_pairs(&out.join("coverage.csv"), "distance_m", "covered_m2")?;
    coverage_image(&coverage, sim.reachable_m2)
        .save(out.join("coverage.png"))
        .context("cannot write coverage.png")?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(summary)? + "\n",
    )
    .context("cannot write summary.json")?;
    Ok(())
}
