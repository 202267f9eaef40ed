//! The per-decision record of a run as processes (`aifnav explore` without
//! `--in-process`): for every belief inference publishes with a complete stamp chain, the
//! step, the model's state count, the host-clock latency from the panorama's publication
//! to the decision, and the resident memory of the nodes at that moment (`VmRSS` and
//! `RssAnon` of `/proc/<pid>/status`). Written as `latency.csv` and drawn as
//! `latency.png` (latency and memory against the number of states).
//!
//! A run in process has no such record: its clock is the simulated one, on which a hop
//! takes no time, and its nodes share one process, so no node's memory is its own.

use std::path::Path;

use aifnav_messages::Belief;
use image::{Rgb, RgbImage};
use plotters::prelude::*;
use serde::Serialize;

use crate::render::{INK, RenderError, draw_err, font, rgb, text, with_plotters};
use crate::supervisor::LatencyStats;

/// The record's file in a run's output folder.
pub const LATENCY_CSV: &str = "latency.csv";
/// Its picture.
pub const LATENCY_PNG: &str = "latency.png";
/// The header of [`LATENCY_CSV`]. Latencies in milliseconds, memory in KiB (as
/// `/proc` gives it); an empty field is a figure that could not be read (a node being
/// restarted).
pub const LATENCY_HEADER: &str = "decision,step,states,observations,sensor_to_goal_ms,observation_ms,inference_ms,rss_perception_kb,rss_planner_kb,rss_nodes_kb,anon_perception_kb,anon_planner_kb";

/// Resident memory of one process, KiB.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    /// `VmRSS`: every resident page, the shared memory it maps included.
    pub rss_kb: u64,
    /// `RssAnon`: its own heap and stacks.
    pub anon_kb: u64,
}

impl Memory {
    /// Parses the text of `/proc/<pid>/status` (`None` without a `VmRSS` line).
    pub fn parse_status(status: &str) -> Option<Memory> {
        let field = |name: &str| -> Option<u64> {
            status.lines().find_map(|l| {
                let rest = l.strip_prefix(name)?.strip_prefix(':')?;
                rest.split_whitespace().next()?.parse().ok()
            })
        };
        Some(Memory {
            rss_kb: field("VmRSS")?,
            anon_kb: field("RssAnon").unwrap_or(0),
        })
    }

    /// Of the process `pid`, now (`None`: gone, or not readable).
    pub fn of_pid(pid: u32) -> Option<Memory> {
        Memory::parse_status(&std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?)
    }
}

/// What the supervisor measured at one decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The belief's step.
    pub step: u64,
    /// States in the model (visited and imagined).
    pub states: u32,
    pub observations: u32,
    /// Panorama published to decision published, host clock.
    pub sensor_to_goal_ns: u64,
    /// Panorama to observation (perception).
    pub observation_ns: Option<u64>,
    /// Observation to decision (inference).
    pub inference_ns: Option<u64>,
    pub perception: Option<Memory>,
    /// The planner node (inference, or the frontier explorer).
    pub planner: Option<Memory>,
    /// `VmRSS` summed over the four nodes (`None` when one could not be read). The
    /// iceoryx2 shared memory each node maps counts once per node.
    pub nodes_rss_kb: Option<u64>,
}

impl Decision {
    /// The decision a belief reports, if its stamps hold the whole chain from the
    /// panorama to the decision (the memory figures left for the caller to read).
    pub fn of_belief(b: &Belief) -> Option<Decision> {
        let ns = |d: std::time::Duration| d.as_nanos() as u64;
        Some(Decision {
            step: b.step,
            states: b.state_count,
            observations: b.observation_count,
            sensor_to_goal_ns: ns(b.stamps.ingest_to_decision()?),
            observation_ns: b.stamps.ingest_to_observation().map(ns),
            inference_ns: b.stamps.observation_to_decision().map(ns),
            perception: None,
            planner: None,
            nodes_rss_kb: None,
        })
    }

    fn latency_ms(&self) -> f64 {
        self.sensor_to_goal_ns as f64 / 1e6
    }
}

/// Writes `decisions` as [`LATENCY_CSV`] text.
pub fn to_csv(decisions: &[Decision]) -> String {
    let mut s = String::with_capacity(64 * (decisions.len() + 1));
    s.push_str(LATENCY_HEADER);
    s.push('\n');
    let ms = |v: Option<u64>| v.map_or(String::new(), |v| format!("{:.4}", v as f64 / 1e6));
    let kb = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
    for (i, d) in decisions.iter().enumerate() {
        s.push_str(&format!(
            "{},{},{},{},{:.4},{},{},{},{},{},{},{}\n",
            i + 1,
            d.step,
            d.states,
            d.observations,
            d.latency_ms(),
            ms(d.observation_ns),
            ms(d.inference_ns),
            kb(d.perception.map(|m| m.rss_kb)),
            kb(d.planner.map(|m| m.rss_kb)),
            kb(d.nodes_rss_kb),
            kb(d.perception.map(|m| m.anon_kb)),
            kb(d.planner.map(|m| m.anon_kb)),
        ));
    }
    s
}

/// Why `latency.csv` could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: expected the header {LATENCY_HEADER}")]
    Header { path: std::path::PathBuf },
    #[error("{path}: line {line}: {what}")]
    Row {
        path: std::path::PathBuf,
        line: usize,
        what: String,
    },
}

/// Reads a [`LATENCY_CSV`] back (as [`to_csv`] wrote it).
pub fn read_csv(path: &Path) -> Result<Vec<Decision>, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    if lines.next() != Some(LATENCY_HEADER) {
        return Err(ReadError::Header {
            path: path.to_path_buf(),
        });
    }
    let n = LATENCY_HEADER.split(',').count();
    lines
        .enumerate()
        .map(|(i, l)| {
            let bad = |what: String| ReadError::Row {
                path: path.to_path_buf(),
                line: i + 2,
                what,
            };
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != n {
                return Err(bad(format!("expected {n} fields, found {}", f.len())));
            }
            let opt = |k: usize| -> Result<Option<f64>, ReadError> {
                if f[k].is_empty() {
                    return Ok(None);
                }
                f[k].parse::<f64>()
                    .map(Some)
                    .map_err(|e| bad(format!("field {} {:?}: {e}", k + 1, f[k])))
            };
            let req = |k: usize| opt(k)?.ok_or_else(|| bad(format!("field {} is empty", k + 1)));
            let ns = |ms: f64| (ms * 1e6).round() as u64;
            let kb = |k: usize| Ok::<_, ReadError>(opt(k)?.map(|v| v as u64));
            let mem = |rss: usize, anon: usize| -> Result<Option<Memory>, ReadError> {
                Ok(kb(rss)?.map(|rss_kb| Memory {
                    rss_kb,
                    anon_kb: kb(anon).ok().flatten().unwrap_or(0),
                }))
            };
            Ok(Decision {
                step: req(1)? as u64,
                states: req(2)? as u32,
                observations: req(3)? as u32,
                sensor_to_goal_ns: ns(req(4)?),
                observation_ns: opt(5)?.map(ns),
                inference_ns: opt(6)?.map(ns),
                perception: mem(7, 10)?,
                planner: mem(8, 11)?,
                nodes_rss_kb: kb(9)?,
            })
        })
        .collect()
}

/// Latency over a stretch of the run, with the states it spans.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stretch {
    pub states_from: u32,
    pub states_to: u32,
    pub latency: LatencyStats,
}

impl Stretch {
    fn of(d: &[Decision]) -> Stretch {
        Stretch {
            states_from: d.first().map_or(0, |d| d.states),
            states_to: d.last().map_or(0, |d| d.states),
            latency: LatencyStats::from_ns(d.iter().map(|d| d.sensor_to_goal_ns).collect()),
        }
    }
}

/// What `summary.json` says of the record (`decision_record`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RecordSummary {
    /// Rows of `latency.csv`.
    pub decisions: usize,
    pub states_first: u32,
    pub states_last: u32,
    /// Panorama to goal over the first tenth of the decisions (at least one).
    pub first_tenth: Stretch,
    /// … and over the last tenth.
    pub last_tenth: Stretch,
    /// Decisions until the model first held its final number of states (the map's
    /// growth; what follows adds no state).
    pub growth_decisions: usize,
    /// Panorama to goal over the first and the last tenth of the growth.
    pub growth_first_tenth: Stretch,
    pub growth_last_tenth: Stretch,
    /// Resident memory (`VmRSS`) at the first and the last decision, KiB.
    pub rss_perception_first_kb: Option<u64>,
    pub rss_perception_last_kb: Option<u64>,
    pub rss_planner_first_kb: Option<u64>,
    pub rss_planner_last_kb: Option<u64>,
    pub rss_nodes_first_kb: Option<u64>,
    pub rss_nodes_last_kb: Option<u64>,
    /// Growth of the planner's and perception's `VmRSS` between the first and the last
    /// decision, per state added, bytes (`None` when no state was added).
    pub planner_bytes_per_state: Option<f64>,
    pub perception_bytes_per_state: Option<f64>,
    /// Perception's growth per distinct view added, bytes.
    pub perception_bytes_per_view: Option<f64>,
}

impl RecordSummary {
    /// Of a record (`None` when it is empty).
    pub fn of(decisions: &[Decision]) -> Option<RecordSummary> {
        let (first, last) = (decisions.first()?, decisions.last()?);
        let tenth = |n: usize| n.div_ceil(10).max(1);
        let all = tenth(decisions.len());
        let growth = decisions
            .iter()
            .position(|d| d.states == last.states)
            .map_or(decisions.len(), |i| i + 1);
        let g = tenth(growth);
        let per = |added: u32, a: Option<Memory>, b: Option<Memory>| {
            let (a, b) = (a?, b?);
            (added > 0).then(|| (b.rss_kb as f64 - a.rss_kb as f64) * 1024.0 / f64::from(added))
        };
        let states_added = last.states.saturating_sub(first.states);
        let views_added = last.observations.saturating_sub(first.observations);
        Some(RecordSummary {
            decisions: decisions.len(),
            states_first: first.states,
            states_last: last.states,
            first_tenth: Stretch::of(&decisions[..all]),
            last_tenth: Stretch::of(&decisions[decisions.len() - all..]),
            growth_decisions: growth,
            growth_first_tenth: Stretch::of(&decisions[..g]),
            growth_last_tenth: Stretch::of(&decisions[growth - g..growth]),
            rss_perception_first_kb: first.perception.map(|m| m.rss_kb),
            rss_perception_last_kb: last.perception.map(|m| m.rss_kb),
            rss_planner_first_kb: first.planner.map(|m| m.rss_kb),
            rss_planner_last_kb: last.planner.map(|m| m.rss_kb),
            rss_nodes_first_kb: first.nodes_rss_kb,
            rss_nodes_last_kb: last.nodes_rss_kb,
            planner_bytes_per_state: per(states_added, first.planner, last.planner),
            perception_bytes_per_state: per(states_added, first.perception, last.perception),
            perception_bytes_per_view: per(views_added, first.perception, last.perception),
        })
    }
}

/// Writes `latency.csv` and draws `latency.png` into `out`.
pub fn write(out: &Path, title: &str, decisions: &[Decision]) -> anyhow::Result<()> {
    use anyhow::Context;
    std::fs::write(out.join(LATENCY_CSV), to_csv(decisions))
        .with_context(|| format!("cannot write {LATENCY_CSV}"))?;
    latency_image(title, decisions)?
        .save(out.join(LATENCY_PNG))
        .with_context(|| format!("cannot write {LATENCY_PNG}"))?;
    Ok(())
}

/// The title of `latency.png`.
pub fn title(world: &str, robot: &str, planner: &str, seed: u64) -> String {
    // The frontier explorer keeps no states: its record is drawn against the decision.
    let against = if planner == "frontier" {
        "the decision"
    } else {
        "states"
    };
    format!(
        "Decision latency and resident memory against {against}: {world}, {robot}, planner {planner}, seed {seed}"
    )
}

/// Draws `latency.png` of a run's folder `out` again from its `latency.csv` (the title
/// from its `summary.json`); returns the record's summary.
pub fn redraw(out: &Path) -> anyhow::Result<Option<RecordSummary>> {
    use anyhow::Context;
    #[derive(serde::Deserialize)]
    struct Run {
        world: String,
        robot: String,
        planner: String,
        seed: u64,
    }
    let decisions = read_csv(&out.join(LATENCY_CSV))?;
    let summary = out.join("summary.json");
    let run: Run = serde_json::from_str(
        &std::fs::read_to_string(&summary)
            .with_context(|| format!("cannot read {}", summary.display()))?,
    )
    .with_context(|| format!("{}: not a run's summary", summary.display()))?;
    latency_image(
        &title(&run.world, &run.robot, &run.planner, run.seed),
        &decisions,
    )?
    .save(out.join(LATENCY_PNG))
    .with_context(|| format!("cannot write {LATENCY_PNG}"))?;
    Ok(RecordSummary::of(&decisions))
}

/// The window of the running median and p99: the last `window(n)` decisions.
pub fn window(n: usize) -> usize {
    (n / 40).clamp(20, 200)
}

/// The running median and p99 of `v` over trailing windows of `w` values (the first
/// `w - 1` over the values so far).
pub fn running_quantiles(v: &[f64], w: usize) -> Vec<(f64, f64)> {
    let w = w.max(1);
    let mut sorted: Vec<f64> = Vec::with_capacity(w);
    let mut out = Vec::with_capacity(v.len());
    for (i, &x) in v.iter().enumerate() {
        let at = sorted.partition_point(|&s| s < x);
        sorted.insert(at, x);
        if i >= w {
            let old = v[i - w];
            let k = sorted.partition_point(|&s| s < old);
            sorted.remove(k);
        }
        let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f).round() as usize];
        out.push((q(0.5), q(0.99)));
    }
    out
}

const POINTS: Rgb<u8> = Rgb([70, 120, 210]);
const MEDIAN: Rgb<u8> = Rgb([20, 40, 120]);
const P99: Rgb<u8> = Rgb([215, 40, 40]);
const PERCEPTION: Rgb<u8> = Rgb([30, 150, 70]);
const PLANNER: Rgb<u8> = Rgb([200, 40, 200]);
const NODES: Rgb<u8> = Rgb([20, 20, 20]);

/// `latency.png`, four panels: at the top the decision latency (panorama to goal, ms)
/// of every decision with its running median and p99, and the resident memory (MB) of
/// perception, the planner and the four nodes together, both against the number of
/// states in the model (against the decision for a planner without states: the
/// frontier explorer); below, the same latency over the run (against the decision, one
/// a step, which goes on once the map stops growing) and the map's growth (states and
/// distinct views).
pub fn latency_image(title: &str, decisions: &[Decision]) -> Result<RgbImage, RenderError> {
    // Drawn in the record's order, the decision's number for its step: a restarted
    // inference counts its steps from 1 again, the record goes on.
    let numbered: Vec<Decision> = decisions
        .iter()
        .enumerate()
        .map(|(i, d)| Decision {
            step: i as u64 + 1,
            ..*d
        })
        .collect();
    let decisions = numbered.as_slice();
    let by_states = decisions.iter().any(|d| d.states > 0);
    let x_of = |d: &Decision| {
        if by_states {
            f64::from(d.states)
        } else {
            d.step as f64
        }
    };
    let x_desc = if by_states {
        "states in the model (visited and imagined)"
    } else {
        "decision, one a step (this planner keeps no states)"
    };
    let x_max = decisions.iter().map(x_of).fold(1.0, f64::max) * 1.02;
    let step_of = |d: &Decision| d.step as f64;
    let step_max = decisions.iter().map(step_of).fold(1.0, f64::max) * 1.02;
    let n = decisions.len();
    let (w, h, head) = (1400u32, 1100u32, 40u32);
    let mut img = RgbImage::from_pixel(w, h + head, Rgb([255, 255, 255]));
    with_plotters(&mut img, |root| {
        text(root, title, (14, 10), 19, INK)?;
        let body = root.margin(head, 0, 0, 0);
        let panels = body.split_evenly((2, 2));
        let by = if by_states { "states" } else { "decisions" };
        latency_chart(
            &panels[0],
            &format!("Decision latency, panorama to goal, against {by} ({n} decisions)"),
            decisions,
            &x_of,
            x_desc,
            x_max,
        )?;
        memory_chart(&panels[1], decisions, &x_of, x_desc, x_max)?;
        latency_chart(
            &panels[2],
            "Decision latency, panorama to goal, over the run",
            decisions,
            &step_of,
            "decision, one a step",
            step_max,
        )?;
        growth_chart(&panels[3], decisions, step_max)
    })?;
    Ok(img)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn latency_chart(
    area: &Area<'_>,
    caption: &str,
    decisions: &[Decision],
    x_of: &dyn Fn(&Decision) -> f64,
    x_desc: &str,
    x_max: f64,
) -> Result<(), RenderError> {
    let lat: Vec<f64> = decisions.iter().map(Decision::latency_ms).collect();
    // Room above the points for the legend.
    let hi = lat.iter().copied().fold(1.0, f64::max) * 1.3;
    let w = window(decisions.len());
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(16, INK))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..hi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("latency (ms)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(13, INK))
        .axis_desc_style(font(14, INK))
        .bold_line_style(RGBColor(218, 218, 218))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(draw_err)?;
    let points = rgb(POINTS).mix(0.35);
    chart
        .draw_series(
            decisions
                .iter()
                .map(|d| Circle::new((x_of(d), d.latency_ms()), 2, points.filled())),
        )
        .map_err(draw_err)?
        .label("one decision")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, points.filled()));
    let q = running_quantiles(&lat, w);
    for (k, colour, name) in [(0, MEDIAN, "median"), (1, P99, "p99")] {
        let style = rgb(colour).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                decisions.iter().zip(&q).map(|(d, q)| {
                    let v = if k == 0 { q.0 } else { q.1 };
                    (x_of(d), v)
                }),
                style,
            ))
            .map_err(draw_err)?
            .label(format!("running {name} of the last {w} decisions"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

fn memory_chart(
    area: &Area<'_>,
    decisions: &[Decision],
    x_of: &dyn Fn(&Decision) -> f64,
    x_desc: &str,
    x_max: f64,
) -> Result<(), RenderError> {
    let mb = |kb: u64| kb as f64 / 1024.0;
    let y_max = decisions
        .iter()
        .filter_map(|d| d.nodes_rss_kb)
        .map(mb)
        .fold(1.0, f64::max)
        * 1.4;
    let mut chart = ChartBuilder::on(area)
        .caption("Resident memory of the nodes (VmRSS)", font(16, INK))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("resident memory (MiB)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(13, INK))
        .axis_desc_style(font(14, INK))
        .bold_line_style(RGBColor(218, 218, 218))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(draw_err)?;
    type Pick = fn(&Decision) -> Option<u64>;
    let series: [(&str, Rgb<u8>, Pick); 3] = [
        ("the four nodes together", NODES, |d| d.nodes_rss_kb),
        ("the planner node (inference or frontier)", PLANNER, |d| {
            d.planner.map(|m| m.rss_kb)
        }),
        ("perception", PERCEPTION, |d| d.perception.map(|m| m.rss_kb)),
    ];
    for (name, colour, pick) in series {
        let style = rgb(colour).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                decisions
                    .iter()
                    .filter_map(|d| Some((x_of(d), mb(pick(d)?)))),
                style,
            ))
            .map_err(draw_err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

/// The model's states and perception's stored views against the decision.
fn growth_chart(area: &Area<'_>, decisions: &[Decision], x_max: f64) -> Result<(), RenderError> {
    let y_max = decisions
        .iter()
        .map(|d| f64::from(d.states.max(d.observations)))
        .fold(10.0, f64::max)
        * 1.3;
    let mut chart = ChartBuilder::on(area)
        .caption("Growth of the map over the run", font(16, INK))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("decision, one a step")
        .y_desc("count")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(13, INK))
        .axis_desc_style(font(14, INK))
        .bold_line_style(RGBColor(218, 218, 218))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(draw_err)?;
    type Pick = fn(&Decision) -> u32;
    let series: [(&str, Rgb<u8>, Pick); 2] = [
        ("states in the model (visited and imagined)", PLANNER, |d| {
            d.states
        }),
        ("distinct views (observations)", PERCEPTION, |d| {
            d.observations
        }),
    ];
    for (name, colour, pick) in series {
        let style = rgb(colour).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                decisions
                    .iter()
                    .map(|d| (d.step as f64, f64::from(pick(d)))),
                style,
            ))
            .map_err(draw_err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

fn legend<'a, 'b: 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    at: SeriesLabelPosition,
) -> Result<(), RenderError> {
    chart
        .configure_series_labels()
        .position(at)
        .margin(12)
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(140, 140, 140))
        .label_font(font(13, INK))
        .draw()
        .map_err(draw_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_file_gives_resident_and_anonymous_memory() {
        let status = "Name:\taifnav\nVmPeak:\t  900 kB\nVmRSS:\t   51234 kB\nRssAnon:\t   20480 kB\nRssFile:\t 1000 kB\n";
        assert_eq!(
            Memory::parse_status(status),
            Some(Memory {
                rss_kb: 51234,
                anon_kb: 20480
            })
        );
        assert_eq!(Memory::parse_status("Name:\tx\n"), None);
        let own = Memory::of_pid(std::process::id()).expect("this process's status");
        assert!(own.rss_kb > 0 && own.anon_kb <= own.rss_kb, "{own:?}");
    }

    #[test]
    fn running_quantiles_follow_a_trailing_window() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        let q = running_quantiles(&v, 3);
        assert_eq!(q[0], (1.0, 1.0));
        assert_eq!(q[1], (2.0, 2.0));
        // The window of the last value holds 8, 9, 10.
        assert_eq!(q[9], (9.0, 10.0));
        // A spike leaves the window after w values.
        let mut s = vec![1.0; 10];
        s[2] = 100.0;
        let q = running_quantiles(&s, 3);
        assert_eq!(q[3].1, 100.0);
        assert_eq!(q[5].1, 1.0);
    }

    fn decision(step: u64, states: u32, ms: f64) -> Decision {
        Decision {
            step,
            states,
            observations: states / 2,
            sensor_to_goal_ns: (ms * 1e6).round() as u64,
            observation_ns: Some(1_000_000),
            inference_ns: None,
            perception: Some(Memory {
                rss_kb: 40_000 + u64::from(states),
                anon_kb: 10_000,
            }),
            planner: Some(Memory {
                rss_kb: 30_000 + 2 * u64::from(states),
                anon_kb: 5_000,
            }),
            nodes_rss_kb: Some(120_000 + 3 * u64::from(states)),
        }
    }

    #[test]
    fn the_record_is_written_one_row_a_decision_and_summarised() {
        let d: Vec<Decision> = (1..=50)
            .map(|i| decision(i, 10 * i as u32, 5.0 + i as f64 / 10.0))
            .collect();
        let csv = to_csv(&d);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(LATENCY_CSV);
        std::fs::write(&path, &csv).unwrap();
        assert_eq!(read_csv(&path).unwrap(), d, "read back as written");
        std::fs::write(&path, csv.replace(",5.1000,", ",x,")).unwrap();
        let e = read_csv(&path).unwrap_err();
        assert!(matches!(e, ReadError::Row { line: 2, .. }), "{e}");
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], LATENCY_HEADER);
        assert_eq!(lines.len(), 51);
        assert_eq!(
            lines[1],
            "1,1,10,5,5.1000,1.0000,,40010,30020,120030,10000,5000"
        );
        let s = RecordSummary::of(&d).unwrap();
        assert_eq!((s.decisions, s.states_first, s.states_last), (50, 10, 500));
        assert_eq!(s.first_tenth.states_to, 50);
        assert_eq!(s.last_tenth.states_from, 460);
        assert!(s.first_tenth.latency.p50_ms < s.last_tenth.latency.p50_ms);
        // 2 KiB per state added to the planner, 1 KiB to perception.
        assert_eq!(s.planner_bytes_per_state, Some(2048.0));
        assert_eq!(s.perception_bytes_per_state, Some(1024.0));
        assert_eq!(s.growth_decisions, 50, "the states grew to the end");
        assert_eq!(s.perception_bytes_per_view, Some(2048.0));
        // A stall after the growth: the growth's stretches end where the states stop.
        let mut stalled = d.clone();
        stalled.extend((51..=100).map(|i| decision(i, 500, 1.0)));
        let s = RecordSummary::of(&stalled).unwrap();
        assert_eq!((s.decisions, s.growth_decisions), (100, 50));
        assert_eq!(s.growth_last_tenth.states_to, 500);
        assert_eq!(s.growth_last_tenth.latency.p50_ms, 9.8);
        assert_eq!(s.last_tenth.latency.p50_ms, 1.0);
        assert!(RecordSummary::of(&[]).is_none());
    }

    #[test]
    fn the_picture_draws_points_lines_and_text() {
        let d: Vec<Decision> = (1..=300)
            .map(|i| decision(i, i as u32, 4.0 + (i % 7) as f64))
            .collect();
        let img = latency_image("test", &d).unwrap();
        assert_eq!(img.dimensions(), (1400, 1140));
        let count = |c: Rgb<u8>| {
            img.pixels()
                .filter(|p| (0..3).all(|k| p[k].abs_diff(c[k]) < 8))
                .count()
        };
        assert!(count(P99) > 300, "p99 line");
        assert!(count(PLANNER) > 300, "planner memory line");
        assert!(count(PERCEPTION) > 300, "perception memory line");
        let dark = img
            .pixels()
            .filter(|p| p[0] < 100 && p[1] < 100 && p[2] < 100)
            .count();
        assert!(dark > 3_000, "{dark} dark pixels of text, axes and lines");
    }
}
