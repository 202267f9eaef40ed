//! The benchmark's report: the figures of each world × profile × planner over its runs
//! ([`group_rows`]), written as a Markdown section between marker comments (so the file
//! can hold other sections, [`replace_section`]), one CSV row per run, and one plot per
//! world (coverage against distance, each run thin, the median thick).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use aifnav_launch::render::{CoverageChart, Curve, coverage_charts};
use aifnav_launch::supervisor::Planner;
use image::Rgb;

use super::stats::{Spread, median_curve};
use super::{
    BenchError, BenchReport, Hosting, LEVELS, RunResult, STALL_MIN_GAIN_M2, SUCCESS_SHARE,
    replay_command,
};

/// Opens the benchmark's section of `RESULTS.md`.
pub const BEGIN: &str =
    "<!-- BEGIN exploration: written by `aifnav bench explore`, regenerated on every run -->";
/// Closes it.
pub const END: &str = "<!-- END exploration -->";
/// Opens the summary table the benchmark writes into the README (`--readme`).
pub const SUMMARY_BEGIN: &str =
    "<!-- BEGIN exploration-summary: written by `aifnav bench explore --readme` -->";
/// Closes it.
pub const SUMMARY_END: &str = "<!-- END exploration-summary -->";

/// Which section of `RESULTS.md` a benchmark run writes: its `## title`, the marker
/// comments around it and the name of its per-run CSV. The default, "Exploration", is the
/// shipped worlds' section ([`BEGIN`], [`END`], `exploration_runs.csv`); another title
/// (runs on other maps, `aifnav bench explore --section`) gets a section of its own
/// beside it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Section {
    title: String,
}

impl Default for Section {
    fn default() -> Self {
        Self {
            title: "Exploration".into(),
        }
    }
}

impl Section {
    /// A section titled `title` (one line, not empty).
    pub fn new(title: &str) -> Result<Self, BenchError> {
        let title = title.trim();
        if title.is_empty() || title.contains(['\n', '\r']) || title.contains("--") {
            return Err(BenchError::Invalid(format!(
                "section {title:?}: must be one non-empty line without `--` (it goes into an HTML comment)"
            )));
        }
        Ok(Self {
            title: title.to_string(),
        })
    }

    /// The `## ` heading.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// The title in lower case with every run of other characters than letters and
    /// digits as one `_`: "Exploration on public maps" → `exploration_on_public_maps`.
    fn slug(&self) -> String {
        let mut out = String::new();
        for c in self.title.chars() {
            if c.is_ascii_alphanumeric() {
                out.push(c.to_ascii_lowercase());
            } else if !out.ends_with('_') {
                out.push('_');
            }
        }
        out.trim_matches('_').to_string()
    }

    /// The opening marker ([`BEGIN`] for the default section).
    pub fn begin(&self) -> String {
        format!(
            "<!-- BEGIN {}: written by `aifnav bench explore`, regenerated on every run -->",
            self.slug()
        )
    }

    /// The closing marker ([`END`] for the default section).
    pub fn end(&self) -> String {
        format!("<!-- END {} -->", self.slug())
    }

    /// The per-run CSV's file name.
    pub fn csv_name(&self) -> String {
        format!("{}_runs.csv", self.slug())
    }
}

/// Why a section cannot be replaced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SectionError {
    /// A marker is there without its partner, or the two are out of order.
    #[error(
        "the marker {0:?} is there without its partner (or they are out of order): fix the file by hand"
    )]
    Unbalanced(String),
}

/// `doc` with the text between `begin` and `end` replaced by `body` (markers kept), or
/// with the section appended when neither marker is there. The rest of `doc` is untouched.
pub fn replace_section(
    doc: &str,
    begin: &str,
    end: &str,
    body: &str,
) -> Result<String, SectionError> {
    let body = body.trim_matches('\n');
    match (doc.find(begin), doc.find(end)) {
        (Some(b), Some(e)) if b + begin.len() <= e => {
            let mut out = String::with_capacity(doc.len() + body.len());
            out.push_str(&doc[..b + begin.len()]);
            out.push('\n');
            out.push_str(body);
            out.push('\n');
            out.push_str(&doc[e..]);
            Ok(out)
        }
        (None, None) => {
            let mut out = doc.trim_end_matches('\n').to_string();
            if !out.is_empty() {
                out.push_str("\n\n");
            }
            out.push_str(&format!("{begin}\n{body}\n{end}\n"));
            Ok(out)
        }
        (Some(_), _) => Err(SectionError::Unbalanced(begin.into())),
        (None, Some(_)) => Err(SectionError::Unbalanced(end.into())),
    }
}

/// The figures of one world × profile × planner over its runs.
#[derive(Debug, Clone)]
pub struct GroupRow {
    pub world: String,
    pub robot: String,
    pub planner: Planner,
    pub runs: usize,
    /// Runs that finished (the rest failed to run at all).
    pub finished: usize,
    /// Distance to each of [`LEVELS`] (unreached: infinite).
    pub to_level: [Option<Spread>; 3],
    pub coverage: Option<Spread>,
    pub distance: Option<Spread>,
    /// Runs that saw 90 % of the reachable floor.
    pub reached: usize,
    pub collisions: u32,
    /// Smallest clearance over the runs, and the median of each run's smallest.
    pub clearance: Option<Spread>,
    /// Runs per verdict.
    pub verdicts: BTreeMap<String, usize>,
    /// Runs with a failure.
    pub failed: usize,
    /// Over the runs: the median belief-vs-truth distance of the agent's states.
    pub state_error: Option<Spread>,
    /// Over the runs: the largest odometry heading error.
    pub heading_drift: Option<Spread>,
}

/// One [`GroupRow`] per world × profile × planner, in the order of the runs.
pub fn group_rows(results: &[RunResult]) -> Vec<GroupRow> {
    let mut order: Vec<(String, String, Planner)> = Vec::new();
    let mut groups: BTreeMap<(String, String, &'static str), Vec<&RunResult>> = BTreeMap::new();
    for r in results {
        let key = (
            r.spec.world_name.clone(),
            r.spec.robot_name.clone(),
            r.spec.planner.label(),
        );
        if !groups.contains_key(&key) {
            order.push((key.0.clone(), key.1.clone(), r.spec.planner));
        }
        groups.entry(key).or_default().push(r);
    }
    order
        .into_iter()
        .map(|(world, robot, planner)| {
            let runs = &groups[&(world.clone(), robot.clone(), planner.label())];
            let ok: Vec<_> = runs
                .iter()
                .filter_map(|r| r.outcome.as_ref().ok())
                .collect();
            let to_level = [0, 1, 2].map(|k| {
                let v: Vec<Option<f64>> = runs
                    .iter()
                    .map(|r| r.outcome.as_ref().ok().and_then(|m| m.to_level[k]))
                    .collect();
                Spread::censored(&v)
            });
            let mut verdicts = BTreeMap::new();
            for r in runs.iter() {
                let v = match &r.outcome {
                    Ok(m) => m.verdict.clone(),
                    Err(_) => "error".into(),
                };
                *verdicts.entry(v).or_insert(0) += 1;
            }
            let clearances: Vec<f64> = ok.iter().filter_map(|m| m.min_clearance_m).collect();
            let state_errors: Vec<f64> = ok.iter().filter_map(|m| m.state_error_median_m).collect();
            let drifts: Vec<f64> = ok.iter().filter_map(|m| m.heading_drift_max_deg).collect();
            GroupRow {
                runs: runs.len(),
                finished: ok.len(),
                to_level,
                coverage: Spread::of(&ok.iter().map(|m| m.coverage).collect::<Vec<_>>()),
                distance: Spread::of(&ok.iter().map(|m| m.distance_m).collect::<Vec<_>>()),
                reached: ok.iter().filter(|m| m.coverage >= SUCCESS_SHARE).count(),
                collisions: ok.iter().map(|m| m.collisions).sum(),
                clearance: Spread::of(&clearances),
                verdicts,
                failed: runs.iter().filter(|r| !r.failures.is_empty()).count(),
                state_error: Spread::of(&state_errors),
                heading_drift: Spread::of(&drifts),
                world,
                robot,
                planner,
            }
        })
        .collect()
}

fn metres(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.0}")
    }
}

/// `median (min–max)` of distances, `∞` for a level not reached.
fn fmt_distance(s: &Option<Spread>) -> String {
    match s {
        None => "–".into(),
        Some(s) if s.finite == 0 => "∞".into(),
        Some(s) => format!("{} ({}–{})", metres(s.median), metres(s.min), metres(s.max)),
    }
}

fn fmt_share(s: &Option<Spread>) -> String {
    s.map_or("–".into(), |s| {
        format!(
            "{:.1} % ({:.1}–{:.1})",
            100.0 * s.median,
            100.0 * s.min,
            100.0 * s.max
        )
    })
}

fn verdict_name(v: &str) -> String {
    v.replace('_', " ")
}

fn fmt_verdicts(v: &BTreeMap<String, usize>) -> String {
    v.iter()
        .map(|(k, n)| format!("{} {n}", verdict_name(k)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn fmt_duration(d: std::time::Duration) -> String {
    let s = d.as_secs();
    if s >= 60 {
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        format!("{:.1} s", d.as_secs_f64())
    }
}

/// The results table (Markdown), one row per world × profile × planner.
pub fn results_table(rows: &[GroupRow]) -> String {
    let mut t = String::from(
        "| world | robot | planner | runs | to 80 % (m) | to 90 % (m) | to 95 % (m) | final floor seen | reached 90 % | driven (m) | ended on | collisions | min clearance (m): worst (median) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {}/{} | {} | {} | {} | {} |",
            r.world,
            r.robot,
            r.planner.label(),
            r.runs,
            fmt_distance(&r.to_level[0]),
            fmt_distance(&r.to_level[1]),
            fmt_distance(&r.to_level[2]),
            fmt_share(&r.coverage),
            r.reached,
            r.runs,
            r.distance.map_or("–".into(), |s| format!(
                "{} ({}–{})",
                metres(s.median),
                metres(s.min),
                metres(s.max)
            )),
            fmt_verdicts(&r.verdicts),
            r.collisions,
            r.clearance
                .map_or("–".into(), |s| format!("{:.2} ({:.2})", s.min, s.median)),
        );
    }
    t
}

/// The localisation table: how far the agent's states are from the truth, and how far
/// the odometry's heading drifted.
pub fn localisation_table(rows: &[GroupRow]) -> String {
    let mut t = String::from(
        "| world | robot | planner | belief vs. truth per state, median (m) | heading drift of the agent's frame, largest (°) |\n|---|---|---|---|---|\n",
    );
    let fmt = |s: &Option<Spread>, d: usize| {
        s.map_or("–".into(), |s| {
            format!("{:.d$} ({:.d$}–{:.d$})", s.median, s.min, s.max, d = d)
        })
    };
    for r in rows {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} |",
            r.world,
            r.robot,
            r.planner.label(),
            fmt(&r.state_error, 2),
            fmt(&r.heading_drift, 0),
        );
    }
    t
}

/// The short table for the README: the median distance to 90 %, how many runs got
/// there, the median final share, collisions.
pub fn summary_table(report: &BenchReport) -> String {
    let rows = group_rows(&report.results);
    let mut t = format!(
        "{} runs, {} start poses per world, from `{}` ({} wall time, {} jobs); full table, plots and failures in [bench/RESULTS.md](bench/RESULTS.md).\n\n",
        report.results.len(),
        report.config.starts,
        report.config.command_line,
        fmt_duration(report.wall_time),
        report.config.jobs,
    );
    t.push_str("| world | robot | planner | to 90 % (median, m) | reached 90 % | final floor seen (median) | collisions |\n|---|---|---|---|---|---|---|\n");
    for r in &rows {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {}/{} | {} | {} |",
            r.world,
            r.robot,
            r.planner.label(),
            r.to_level[1].map_or("–".into(), |s| metres(s.median)),
            r.reached,
            r.runs,
            r.coverage
                .map_or("–".into(), |s| format!("{:.1} %", 100.0 * s.median)),
            r.collisions,
        );
    }
    t
}

/// The file name of a world's plot under `results/`.
pub fn plot_file(world: &str) -> String {
    format!("exploration_{world}.png")
}

/// The benchmark's section of `RESULTS.md` (without the markers). `plots` is the folder
/// of the plots relative to the file.
pub fn section(report: &BenchReport, plots: &str, sec: &Section) -> String {
    let cfg = &report.config;
    let rows = group_rows(&report.results);
    let mut s = String::new();
    let _ = writeln!(s, "## {}\n", sec.title());
    let _ = writeln!(
        s,
        "Generated by `{}`: {} runs in {} wall time, {} at a time on this machine ({} cores).\n",
        cfg.command_line,
        report.results.len(),
        fmt_duration(report.wall_time),
        cfg.jobs,
        std::thread::available_parallelism().map_or(1, |n| n.get()),
    );
    let _ = writeln!(
        s,
        "Every world × lidar profile × planner runs from the same {} start poses per world: uniform over the floor reachable from the world's own start where the robot's disc keeps {} m from every obstacle, at least {} m apart where the floor allows (seed {}); the run from start s1 has seed {}, from s2 the next, and so on. {}, stopped on the planner's verdict, the step limit ({}), {} m{}.\n",
        cfg.starts,
        cfg.clearance,
        cfg.min_separation,
        cfg.seed,
        cfg.seed,
        match cfg.hosting {
            Hosting::InProcess if !cfg.record =>
                "Each run is a lock-step run of the nodes in one process on the simulated clock (`aifnav explore --in-process --no-record`: simulator, perception, planner and control adapters, not recorded)",
            Hosting::InProcess =>
                "Each run is a lock-step run of the nodes in one process on the simulated clock (`aifnav explore --in-process`: simulator, perception, planner and control adapters, every input recorded in the run's `run.mcap`, kept for the failed runs)",
            Hosting::Processes =>
                "Each run is the supervisor's lock-step run (`aifnav explore`: simulator, perception, planner and control as processes)",
        },
        cfg.max_steps.map_or(
            "max(300, 4 · reachable floor / state spacing²)".to_string(),
            |n| format!("{n} steps")
        ),
        cfg.max_distance,
        match cfg.hosting {
            Hosting::InProcess => String::new(),
            Hosting::Processes => format!(", or {} s of wall clock", cfg.timeout.as_secs_f64()),
        },
    );
    let _ = writeln!(
        s,
        "Columns: *to 80/90/95 %*: distance driven until that share of the reachable floor (ground truth: floor cells the robot's disc can reach, seen by the lidar) was seen, median (min–max) over the runs; a run that never got there counts as infinitely far (∞). *final floor seen*: median (min–max). *reached 90 %*: runs that saw 90 %. *ended on*: complete (the planner's own verdict), step limit, distance limit, timeout. *collisions*: contact episodes in the simulator. *min clearance*: the smallest distance between the robot's disc (radius from the profile) and an occupied or unknown map cell along the ground-truth trajectory (`trajectory.csv`), worst run (median of the runs' minima).\n"
    );
    s.push_str(&results_table(&rows));
    s.push('\n');
    let _ = writeln!(s, "### Localisation\n");
    let _ = writeln!(
        s,
        "*belief vs. truth per state*: for each state the agent visited, the distance between where it believes the state is (its own frame, carried into the map frame by the start pose) and where the robot truly was when it first believed to be there; the median over a run's states, then median (min–max) over the runs (the active-inference agent only: the frontier explorer keeps no states). *heading drift of the agent's frame*: the largest error of the heading the planner works in against the ground truth over a run, median (min–max) over the runs: for the active-inference agent the odometry's yaw minus the heading offset it corrects at the places it recognises (`model.heading_gain`), for the frontier explorer the odometry's yaw. Each run's `map.png` draws both (`summary.json`: `state_position_error`, `odometry_drift`).\n"
    );
    s.push_str(&localisation_table(&rows));
    s.push('\n');
    let _ = writeln!(s, "### Start poses (map frame: x m, y m, yaw rad)\n");
    for (w, poses) in &report.starts {
        let list: Vec<String> = poses
            .iter()
            .enumerate()
            .map(|(k, p)| format!("s{}: ({}, {}, {})", k + 1, p[0], p[1], p[2]))
            .collect();
        let _ = writeln!(s, "- {w}: {}", list.join("; "));
    }
    s.push('\n');
    let _ = writeln!(s, "### Floor seen against distance driven\n");
    let _ = writeln!(
        s,
        "Each run thin, the median over the runs thick (a run that ended keeps its final share; the median ends with the planner's longest run).\n"
    );
    for w in report.starts.keys() {
        let _ = writeln!(s, "![{w}]({plots}/{})\n", plot_file(w));
    }
    let failed: Vec<&RunResult> = report
        .results
        .iter()
        .filter(|r| !r.failures.is_empty())
        .collect();
    let _ = writeln!(s, "### Failures\n");
    let _ = writeln!(
        s,
        "A run fails when it ends below {:.0} % of the reachable floor (on a limit, or on a *complete* verdict), when it drives {} m or more without {} m² of new floor before reaching {:.0} % (stalled), when it collides, or when it does not finish. {} of {} runs failed. Each replays with its command (inside the workspace: `cargo run --release -p aifnav -- explore …`){}\n",
        100.0 * SUCCESS_SHARE,
        cfg.stall_distance,
        STALL_MIN_GAIN_M2,
        100.0 * SUCCESS_SHARE,
        failed.len(),
        report.results.len(),
        match cfg.hosting {
            Hosting::InProcess if !cfg.record =>
                ", which gives the same trajectory bit for bit, for either planner, and records it (`run.mcap` in its `--out`) for `aifnav replay`: this benchmark recorded no run.",
            Hosting::InProcess =>
                ", which gives the same trajectory bit for bit, for either planner; `aifnav replay <work>/<run>/run.mcap` re-runs the recorded inputs through the nodes and names the first step that differs.",
            Hosting::Processes =>
                ": a run of the active-inference agent gives the same trajectory (lock-step; a run that ends on its verdict ends at the same tick: the simulator stops it at the end of that step's motion); a run of the frontier explorer as processes does not replay exactly (it plans on the scans that have reached it by then, which depends on process timing), so its command replays the setting, not the trajectory.",
        },
    );
    if !failed.is_empty() {
        s.push_str("| run | failure | replay |\n|---|---|---|\n");
        for r in failed {
            let why: Vec<String> = r.failures.iter().map(|f| f.to_string()).collect();
            let _ = writeln!(
                s,
                "| {} | {} | `{}` |",
                r.spec.id,
                why.join("; ").replace('|', "/"),
                replay_command(cfg, &r.spec)
            );
        }
        s.push('\n');
    }
    let csv = sec.csv_name();
    let _ = writeln!(
        s,
        "Per-run figures: [{plots}/{csv}]({plots}/{csv}). Distances to {} are from each run's `coverage.csv`.",
        LEVELS
            .iter()
            .map(|l| format!("{:.0} %", 100.0 * l))
            .collect::<Vec<_>>()
            .join(", ")
    );
    s
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |v| format!("{v:.digits$}"))
}

/// One row per run.
pub fn runs_csv(report: &BenchReport) -> String {
    let mut s = String::from(
        "id,world,robot,planner,start_x,start_y,start_yaw,seed,steps,distance_m,reachable_m2,coverage,to_80_m,to_90_m,to_95_m,verdict,collisions,min_clearance_m,longest_stall_m,state_error_median_m,heading_drift_max_deg,wall_s,failures\n",
    );
    for r in &report.results {
        let sp = &r.spec;
        let fails: Vec<String> = r.failures.iter().map(|f| f.to_string()).collect();
        let fails = fails.join("; ").replace(['"', ','], " ");
        match &r.outcome {
            Ok(m) => {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{:.2},{:.2},{:.4},{},{},{},{},{},{},{:.1},{},{},{:.1},\"{}\"",
                    sp.id,
                    sp.world_name,
                    sp.robot_name,
                    sp.planner.label(),
                    sp.start[0],
                    sp.start[1],
                    sp.start[2],
                    sp.seed,
                    m.steps,
                    m.distance_m,
                    m.reachable_m2,
                    m.coverage,
                    opt(m.to_level[0], 2),
                    opt(m.to_level[1], 2),
                    opt(m.to_level[2], 2),
                    m.verdict,
                    m.collisions,
                    opt(m.min_clearance_m, 3),
                    m.stall.distance_m,
                    opt(m.state_error_median_m, 2),
                    opt(m.heading_drift_max_deg, 1),
                    m.wall_s,
                    fails
                );
            }
            Err(_) => {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},,,,,,,,error,,,,,,,\"{}\"",
                    sp.id,
                    sp.world_name,
                    sp.robot_name,
                    sp.planner.label(),
                    sp.start[0],
                    sp.start[1],
                    sp.start[2],
                    sp.seed,
                    fails
                );
            }
        }
    }
    s
}

fn planner_colour(p: Planner) -> Rgb<u8> {
    match p {
        Planner::Aif => Rgb([30, 90, 200]),
        Planner::Frontier => Rgb([225, 110, 20]),
    }
}

/// A world's plot: one panel per robot profile, each run thin and the median thick per
/// planner.
pub fn world_plot(report: &BenchReport, world: &str) -> Result<image::RgbImage, BenchError> {
    let runs: Vec<&RunResult> = report
        .results
        .iter()
        .filter(|r| r.spec.world_name == world)
        .collect();
    let mut robots: Vec<&str> = Vec::new();
    for r in &runs {
        if !robots.contains(&r.spec.robot_name.as_str()) {
            robots.push(&r.spec.robot_name);
        }
    }
    let mut charts = Vec::new();
    for robot in robots {
        let mine: Vec<&RunResult> = runs
            .iter()
            .copied()
            .filter(|r| r.spec.robot_name == robot)
            .collect();
        let x_max = mine
            .iter()
            .filter_map(|r| r.outcome.as_ref().ok())
            .map(|m| m.distance_m)
            .fold(1.0, f64::max)
            * 1.02;
        let reach = mine
            .iter()
            .find_map(|r| r.outcome.as_ref().ok())
            .map(|m| m.reachable_m2);
        let mut planners: Vec<Planner> = Vec::new();
        for r in &mine {
            if !planners.contains(&r.spec.planner) {
                planners.push(r.spec.planner);
            }
        }
        let mut curves = Vec::new();
        for p in planners {
            let pc: Vec<Vec<(f64, f64)>> = mine
                .iter()
                .filter(|r| r.spec.planner == p)
                .filter_map(|r| r.outcome.as_ref().ok())
                .map(|m| m.curve.iter().map(|&(d, a)| (d, 100.0 * a)).collect())
                .collect();
            let n = pc.len();
            // The median runs as far as this planner's longest run.
            let p_max = pc
                .iter()
                .filter_map(|c| c.last().map(|l| l.0))
                .fold(0.0, f64::max);
            for (k, c) in pc.iter().enumerate() {
                curves.push(Curve {
                    label: (k == 0).then(|| format!("{}: one run", p.label())),
                    colour: planner_colour(p),
                    width: 1,
                    opacity: 0.45,
                    points: c.clone(),
                });
            }
            curves.push(Curve {
                label: Some(format!("{}: median of {n} runs", p.label())),
                colour: planner_colour(p),
                width: 3,
                opacity: 1.0,
                points: median_curve(&pc, p_max, 600),
            });
        }
        charts.push(CoverageChart {
            title: format!("{world}, {robot}"),
            curves,
            reachable_m2: reach,
            x_max,
            levels: LEVELS.iter().map(|l| 100.0 * l).collect(),
            markers: Vec::new(),
        });
    }
    Ok(coverage_charts(
        Some(&format!(
            "Exploration of {world}: floor seen against distance driven, both planners, {} start poses",
            report.config.starts
        )),
        &charts,
        (760, 500),
    )?)
}

fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), BenchError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| BenchError::Io {
            path: dir.to_path_buf(),
            source: e,
        })?;
    }
    std::fs::write(path, bytes).map_err(|e| BenchError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Replaces the section between `begin` and `end` in the file at `path` with `body` (see
/// [`replace_section`]; a missing file is created).
pub fn update_section(path: &Path, begin: &str, end: &str, body: &str) -> Result<(), BenchError> {
    let doc = match std::fs::read_to_string(path) {
        Ok(d) => d,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => {
            return Err(BenchError::Io {
                path: path.to_path_buf(),
                source: e,
            });
        }
    };
    let new = replace_section(&doc, begin, end, body).map_err(|source| BenchError::Section {
        path: path.to_path_buf(),
        source,
    })?;
    write(path, new)
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Written {
    pub files: Vec<PathBuf>,
}

/// Writes the section into `results_md` (created if missing), the plots and the per-run
/// CSV into `plots_dir`, and, if given, the summary table into `readme`.
pub fn write_report(
    report: &BenchReport,
    results_md: &Path,
    plots_dir: &Path,
    readme: Option<&Path>,
    sec: &Section,
) -> Result<Written, BenchError> {
    let mut w = Written::default();
    for world in report.starts.keys() {
        let img = world_plot(report, world)?;
        let p = plots_dir.join(plot_file(world));
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).map_err(|e| BenchError::Io {
                path: dir.to_path_buf(),
                source: e,
            })?;
        }
        img.save(&p).map_err(|e| BenchError::Io {
            path: p.clone(),
            source: std::io::Error::other(e),
        })?;
        w.files.push(p);
    }
    let csv = plots_dir.join(sec.csv_name());
    write(&csv, runs_csv(report))?;
    w.files.push(csv);
    let rel = relative(plots_dir, results_md.parent().unwrap_or(Path::new("")));
    update_section(
        results_md,
        &sec.begin(),
        &sec.end(),
        &section(report, &rel, sec),
    )?;
    w.files.push(results_md.to_path_buf());
    if let Some(readme) = readme {
        update_section(readme, SUMMARY_BEGIN, SUMMARY_END, &summary_table(report))?;
        w.files.push(readme.to_path_buf());
    }
    Ok(w)
}

/// `target` relative to `base` when it lies under it (else `target` as given).
fn relative(target: &Path, base: &Path) -> String {
    let t = std::path::absolute(target).unwrap_or_else(|_| target.to_path_buf());
    let b = std::path::absolute(base).unwrap_or_else(|_| base.to_path_buf());
    t.strip_prefix(&b)
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| target.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::super::{Failure, RunMetrics, RunSpec, stats::Stall};
    use super::*;

    #[test]
    fn a_section_is_replaced_in_place_and_the_rest_kept() {
        let doc = format!("# Results\n\nintro\n\n{BEGIN}\nold\n{END}\n\n## Other\nkeep\n");
        let new = replace_section(&doc, BEGIN, END, "new body").unwrap();
        assert_eq!(
            new,
            format!("# Results\n\nintro\n\n{BEGIN}\nnew body\n{END}\n\n## Other\nkeep\n")
        );
        // Idempotent.
        assert_eq!(replace_section(&new, BEGIN, END, "new body").unwrap(), new);
        // Appended to a file without the section, created in an empty one.
        let app = replace_section("# Results\n", BEGIN, END, "x").unwrap();
        assert_eq!(app, format!("# Results\n\n{BEGIN}\nx\n{END}\n"));
        assert_eq!(
            replace_section("", BEGIN, END, "x").unwrap(),
            format!("{BEGIN}\nx\n{END}\n")
        );
        // A lone marker is refused rather than clobbering the file.
        assert!(replace_section(&format!("{BEGIN}\nx\n"), BEGIN, END, "y").is_err());
        assert!(replace_section(&format!("{END}\n{BEGIN}\n"), BEGIN, END, "y").is_err());
        // The default section keeps the shipped worlds' markers; another title gets its own.
        let d = Section::default();
        assert_eq!((d.begin(), d.end()), (BEGIN.to_string(), END.to_string()));
        assert_eq!(d.csv_name(), "exploration_runs.csv");
        let other = Section::new("Exploration on public Nav2 maps").unwrap();
        assert_eq!(other.end(), "<!-- END exploration_on_public_nav2_maps -->");
        assert_eq!(other.csv_name(), "exploration_on_public_nav2_maps_runs.csv");
        let both = replace_section(&new, &other.begin(), &other.end(), "theirs").unwrap();
        assert!(both.contains("new body") && both.contains("theirs"));
        assert!(Section::new(" ").is_err() && Section::new("a -- b").is_err());
    }

    fn result(
        world: &str,
        planner: Planner,
        k: usize,
        coverage: f64,
        to90: Option<f64>,
    ) -> RunResult {
        let spec = RunSpec {
            id: format!("{world}_r_{}_s{k}", planner.label()),
            world: world.into(),
            world_name: world.into(),
            robot: "r".into(),
            robot_name: "r".into(),
            robot_radius: 0.2,
            planner,
            start_index: k,
            start: [1.0, 2.0, 0.5],
            seed: k as u64,
        };
        let m = RunMetrics {
            steps: 10,
            distance_m: 100.0 + k as f64,
            reachable_m2: 50.0,
            coverage,
            to_level: [to90.map(|d| d - 5.0), to90, None],
            verdict: if coverage < 0.9 {
                "complete"
            } else {
                "step_limit"
            }
            .into(),
            collisions: 0,
            min_clearance_m: Some(0.1 * (k + 1) as f64),
            stall: Stall::default(),
            state_error_median_m: Some(k as f64),
            heading_drift_max_deg: Some(2.0),
            curve: vec![(0.0, 0.0), (100.0, coverage)],
            wall_s: 1.0,
        };
        let outcome = Ok(m);
        let failures = super::super::failures(&outcome, 30.0);
        RunResult {
            spec,
            outcome,
            failures,
        }
    }

    #[test]
    fn groups_aggregate_runs_with_unreached_levels_as_infinite() {
        let rs = vec![
            result("w", Planner::Aif, 0, 0.95, Some(40.0)),
            result("w", Planner::Aif, 1, 0.80, None),
            result("w", Planner::Aif, 2, 0.99, Some(20.0)),
            result("w", Planner::Frontier, 0, 1.0, Some(10.0)),
        ];
        let g = group_rows(&rs);
        assert_eq!(g.len(), 2);
        let a = &g[0];
        assert_eq!(
            (a.planner, a.runs, a.reached, a.failed),
            (Planner::Aif, 3, 2, 1)
        );
        let d90 = a.to_level[1].unwrap();
        assert_eq!((d90.median, d90.min, d90.max), (40.0, 20.0, f64::INFINITY));
        assert!((a.coverage.unwrap().median - 0.95).abs() < 1e-12);
        assert!((a.clearance.unwrap().min - 0.1).abs() < 1e-12);
        assert_eq!(a.verdicts.get("complete"), Some(&1));
        assert_eq!(a.verdicts.get("step_limit"), Some(&2));
        let table = results_table(&g);
        assert!(
            table.contains("| w | r | aif | 3 | 35 (15–∞) | 40 (20–∞) | ∞ |"),
            "{table}"
        );
        assert!(table.contains("| w | r | frontier | 1 |"), "{table}");
        assert!(table.contains("| 2/3 |"), "{table}");
        assert!(
            matches!(rs[1].failures[..], [Failure::CompleteBelow { .. }]),
            "{:?}",
            rs[1].failures
        );
    }
}
