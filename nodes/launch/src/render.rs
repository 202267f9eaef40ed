//! Pictures of a run: the cognitive map over the occupancy map (the paper's map figure),
//! and coverage against distance driven (one run, or many runs of a benchmark).
//!
//! Text is drawn with DejaVu Sans (a Latin-1 subset, `fonts/`, Bitstream Vera licence)
//! embedded in the binary, so a picture looks the same on every machine.
//!
//! # Frames
//! `trajectory.csv` is the ground truth in the map frame. The agent's states live in its
//! own frame: odometry, whose origin is the start pose ([`FrameOrigin`], the simulator's
//! `odom_origin`), corrected by the agent where it recognises a place. A state is drawn
//! where the agent believes it is, carried into the map frame by the start pose; where
//! the robot truly was when it first believed to be in that state (its [`FirstVisit`])
//! is marked and joined to it by a thin line, so drift and wrong beliefs show as long
//! lines ([`belief_offsets`]).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use aifnav_inference::{Model, StateStatus};
use aifnav_messages::Belief;
use aifnav_sim::core::map::{CellState, OccupancyGrid};
use image::{Rgb, RgbImage};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The embedded font (DejaVu Sans, Latin-1 subset; `fonts/LICENSE`).
const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans-subset.ttf");
/// The family name the font is registered under.
const FAMILY: &str = "sans-serif";

/// The error of a plotters drawing on the bitmap backend.
pub type DrawError = plotters::drawing::DrawingAreaErrorKind<
    <BitMapBackend<'static> as plotters::prelude::DrawingBackend>::ErrorType,
>;

/// Why a picture could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The embedded font did not load.
    #[error("the embedded font does not load")]
    Font,
    /// The drawing backend failed.
    #[error("drawing failed: {0}")]
    Draw(#[source] DrawError),
    /// A file of the run could not be read.
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file of the run does not start with the header it should.
    #[error("{path}: expected the header {expected}")]
    Header {
        path: PathBuf,
        expected: &'static str,
    },
    /// A field of a file of the run is not a number.
    #[error("{path}: line {line}: {source}")]
    Number {
        path: PathBuf,
        line: usize,
        #[source]
        source: std::num::ParseFloatError,
    },
    /// A line of a file of the run has the wrong number of fields.
    #[error("{path}: line {line}: expected {expected} fields, found {found}")]
    Fields {
        path: PathBuf,
        line: usize,
        expected: usize,
        found: usize,
    },
}

pub(crate) fn draw_err(e: DrawError) -> RenderError {
    RenderError::Draw(e)
}

fn register_font() -> Result<(), RenderError> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok =
        *OK.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(RenderError::Font) }
}

/// Draws on `img` through plotters (text, charts) and writes the result back.
pub(crate) fn with_plotters(
    img: &mut RgbImage,
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), RenderError>,
) -> Result<(), RenderError> {
    register_font()?;
    let (w, h) = img.dimensions();
    let buf: &mut [u8] = img;
    let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
    f(&root)?;
    root.present().map_err(draw_err)
}

pub(crate) fn rgb(c: Rgb<u8>) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// A text style of the embedded font, `px` pixels high.
pub(crate) fn font(px: u32, c: Rgb<u8>) -> TextStyle<'static> {
    (FAMILY, px).into_font().color(&rgb(c))
}

pub(crate) fn text(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    s: &str,
    at: (i32, i32),
    px: u32,
    c: Rgb<u8>,
) -> Result<(), RenderError> {
    root.draw(&Text::new(s.to_string(), at, font(px, c)))
        .map_err(draw_err)
}

/// A rigid transform from the agent's (odometry) frame into the map frame: the pose of
/// the odometry frame's origin (the start pose) in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOrigin {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl FrameOrigin {
    /// A point of the odometry frame in the map frame.
    pub fn apply(&self, p: [f64; 2]) -> (f64, f64) {
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        (self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1])
    }
}

/// One ground-truth sample of `trajectory.csv` (map frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Simulated time, seconds.
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// Reads `trajectory.csv` (`t,x,y,yaw`).
pub fn read_trajectory(path: &Path) -> Result<Vec<Pose>, RenderError> {
    let text = std::fs::read_to_string(path).map_err(|source| RenderError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    if lines.next() != Some("t,x,y,yaw") {
        return Err(RenderError::Header {
            path: path.to_path_buf(),
            expected: "t,x,y,yaw",
        });
    }
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<f64> = l
                .split(',')
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|source| RenderError::Number {
                    path: path.to_path_buf(),
                    line: i + 2,
                    source,
                })?;
            match f.as_slice() {
                &[t, x, y, yaw] => Ok(Pose { t, x, y, yaw }),
                _ => Err(RenderError::Fields {
                    path: path.to_path_buf(),
                    line: i + 2,
                    expected: 4,
                    found: f.len(),
                }),
            }
        })
        .collect()
}

/// The ground-truth sample nearest in time to `t` (`trajectory` sorted by time).
pub fn pose_at(trajectory: &[Pose], t: f64) -> Option<Pose> {
    let i = trajectory.partition_point(|p| p.t < t);
    let after = trajectory.get(i);
    let before = i.checked_sub(1).and_then(|j| trajectory.get(j));
    match (before, after) {
        (Some(b), Some(a)) => Some(if t - b.t <= a.t - t { *b } else { *a }),
        (b, a) => b.or(a).copied(),
    }
}

/// The first step at which the agent believed to be in a state (its most likely state,
/// not while lost), and the simulated time of that step's capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstVisit {
    pub state: u32,
    pub step: u64,
    /// Simulated time of the capture the belief came from, seconds.
    pub t: f64,
}

/// The header of `visits.csv`.
pub const VISITS_HEADER: &str = "state,step,t";

/// One belief of the run, as `beliefs.csv` has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefRow {
    pub step: u64,
    /// Simulated time of the capture, seconds.
    pub t: f64,
    /// Believed position, the agent's frame.
    pub x: f64,
    pub y: f64,
    /// Heading: the odometry's at the capture.
    pub yaw: f64,
    pub state: u32,
    pub probability: f32,
    pub mode: u32,
}

/// The header of `beliefs.csv`.
pub const BELIEFS_HEADER: &str = "step,t,x,y,yaw,state,probability,mode";

/// [`FirstVisit`]s (and every belief) gathered from the belief stream.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FirstVisits {
    seen: Vec<bool>,
    visits: Vec<FirstVisit>,
    rows: Vec<BeliefRow>,
}

impl FirstVisits {
    /// Notes the belief's state if the agent believes itself there for the first time.
    pub fn on_belief(&mut self, b: &Belief) {
        self.rows.push(BeliefRow {
            step: b.step,
            t: b.stamps.sensor_ns as f64 * 1e-9,
            x: b.x,
            y: b.y,
            yaw: b.yaw,
            state: b.state,
            probability: b.probability,
            mode: b.mode,
        });
        if b.state == Belief::NO_STATE || b.mode() == Ok(aifnav_messages::Mode::Lost) {
            return;
        }
        let s = b.state as usize;
        if s >= self.seen.len() {
            self.seen.resize(s + 1, false);
        }
        if !self.seen[s] {
            self.seen[s] = true;
            self.visits.push(FirstVisit {
                state: b.state,
                step: b.step,
                t: b.stamps.sensor_ns as f64 * 1e-9,
            });
        }
    }

    pub fn visits(&self) -> &[FirstVisit] {
        &self.visits
    }

    pub fn rows(&self) -> &[BeliefRow] {
        &self.rows
    }

    /// Writes `beliefs.csv` ([`BELIEFS_HEADER`]): one row per belief.
    pub fn write_beliefs_csv(&self, path: &Path) -> std::io::Result<()> {
        let mut s = String::from(BELIEFS_HEADER);
        s.push('\n');
        for r in &self.rows {
            s.push_str(&format!(
                "{},{:.6},{:.4},{:.4},{:.5},{},{:.4},{}\n",
                r.step, r.t, r.x, r.y, r.yaw, r.state, r.probability, r.mode
            ));
        }
        std::fs::write(path, s)
    }

    /// Writes `visits.csv` ([`VISITS_HEADER`]).
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        Self::write_csv_of(&self.visits, path)
    }

    /// Writes `visits` as `visits.csv` ([`VISITS_HEADER`]).
    pub fn write_csv_of(visits: &[FirstVisit], path: &Path) -> std::io::Result<()> {
        let mut s = String::from(VISITS_HEADER);
        s.push('\n');
        for v in visits {
            s.push_str(&format!("{},{},{:.6}\n", v.state, v.step, v.t));
        }
        std::fs::write(path, s)
    }
}

/// A visited state where the agent believes it is and where the robot was at its first
/// visit, both in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefOffset {
    pub state: u32,
    pub believed: (f64, f64),
    pub truth: (f64, f64),
}

impl BeliefOffset {
    pub fn error(&self) -> f64 {
        (self.believed.0 - self.truth.0).hypot(self.believed.1 - self.truth.1)
    }
}

/// Each first-visited state of `model`: its believed position (carried into the map frame
/// by `origin`) and the ground truth at its first visit.
pub fn belief_offsets(
    model: &Model,
    origin: FrameOrigin,
    trajectory: &[Pose],
    visits: &[FirstVisit],
) -> Vec<BeliefOffset> {
    visits
        .iter()
        .filter(|v| (v.state as usize) < model.n_states())
        .filter_map(|v| {
            let truth = pose_at(trajectory, v.t)?;
            Some(BeliefOffset {
                state: v.state,
                believed: origin.apply(model.state_pose(v.state)),
                truth: (truth.x, truth.y),
            })
        })
        .collect()
}

/// Where each state of `model` is drawn on the map (map frame): a state with a first
/// visit on record at the robot's true position then; any other state (imagined, or
/// visited without a record) where the agent believes it, shifted by the error of the
/// visited state nearest to it in the agent's frame (the map around it is drawn with
/// the same offset). Also returns, per state, whether it was placed by its own visit.
pub fn state_layout(
    model: &Model,
    origin: FrameOrigin,
    trajectory: &[Pose],
    visits: &[FirstVisit],
) -> (Vec<(f64, f64)>, Vec<bool>) {
    let n = model.n_states();
    let believed: Vec<(f64, f64)> = (0..n as u32)
        .map(|s| origin.apply(model.state_pose(s)))
        .collect();
    let mut pos = believed.clone();
    let mut own = vec![false; n];
    let mut anchors: Vec<(usize, (f64, f64))> = Vec::new();
    for o in belief_offsets(model, origin, trajectory, visits) {
        let s = o.state as usize;
        if !own[s] {
            own[s] = true;
            pos[s] = o.truth;
            anchors.push((s, (o.truth.0 - o.believed.0, o.truth.1 - o.believed.1)));
        }
    }
    if !anchors.is_empty() {
        for s in 0..n {
            if own[s] {
                continue;
            }
            let b = believed[s];
            let (_, off) = anchors
                .iter()
                .min_by(|a, c| {
                    let da = (believed[a.0].0 - b.0).hypot(believed[a.0].1 - b.1);
                    let dc = (believed[c.0].0 - b.0).hypot(believed[c.0].1 - b.1);
                    da.total_cmp(&dc)
                })
                .expect("anchors is not empty");
            pos[s] = (b.0 + off.0, b.1 + off.1);
        }
    }
    (pos, own)
}

/// A fixed, distinct colour per observation id (same id, same colour).
pub fn observation_colour(o: u32) -> Rgb<u8> {
    let h = o.wrapping_mul(2_654_435_761).rotate_left(13) ^ 0x9E37_79B9;
    let hue = (h % 360) as f64;
    let (r, g, b) = hsv(hue, 0.75, 0.85);
    Rgb([r, g, b])
}

fn hsv(h: f64, s: f64, v: f64) -> (u8, u8, u8) {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let q = |u: f64| ((u + m) * 255.0).round() as u8;
    (q(r), q(g), q(b))
}

struct Canvas {
    img: RgbImage,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    /// Mixes `c` into the pixel with weight `alpha`.
    fn blend(&mut self, x: i64, y: i64, c: Rgb<u8>, alpha: f64) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            let p = self.img.get_pixel_mut(x as u32, y as u32);
            for k in 0..3 {
                p[k] = (f64::from(p[k]) * (1.0 - alpha) + f64::from(c[k]) * alpha).round() as u8;
            }
        }
    }

    /// A one-pixel line mixed into the picture (each pixel once).
    fn faint_line(&mut self, a: (f64, f64), b: (f64, f64), c: Rgb<u8>, alpha: f64) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = len.ceil().max(1.0) as usize;
        let mut last = None;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let p = (
                (a.0 + t * (b.0 - a.0)).round() as i64,
                (a.1 + t * (b.1 - a.1)).round() as i64,
            );
            if last != Some(p) {
                self.blend(p.0, p.1, c, alpha);
                last = Some(p);
            }
        }
    }

    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
        for y in y0..y1 {
            for x in x0..x1 {
                self.put(x, y, c);
            }
        }
    }

    fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb<u8>) {
        let ri = r.ceil() as i64 + 1;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.round() as i64 + dx, cy.round() as i64 + dy);
                let (fx, fy) = (x as f64 - cx, y as f64 - cy);
                if fx * fx + fy * fy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    fn ring(&mut self, cx: f64, cy: f64, r: f64, width: f64, c: Rgb<u8>) {
        let ri = (r + width).ceil() as i64 + 1;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.round() as i64 + dx, cy.round() as i64 + dy);
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                if (d - r).abs() <= width / 2.0 {
                    self.put(x, y, c);
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb<u8>) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if width <= 1.0 {
                self.put(x.round() as i64, y.round() as i64, c);
            } else {
                self.disc(x, y, width / 2.0, c);
            }
        }
    }

    /// The start marker: a green disc with a tick along the heading.
    fn start_marker(&mut self, (x, y): (f64, f64), yaw: f64) {
        self.disc(x, y, 7.0, Rgb([255, 255, 255]));
        self.disc(x, y, 5.5, START);
        self.line(
            (x, y),
            (x + 11.0 * yaw.cos(), y - 11.0 * yaw.sin()),
            2.5,
            START,
        );
    }

    /// The end marker: a black-edged magenta square.
    fn end_marker(&mut self, (x, y): (f64, f64)) {
        let (x, y) = (x.round() as i64, y.round() as i64);
        self.rect(x - 5, y - 5, x + 6, y + 6, Rgb([20, 20, 20]));
        self.rect(x - 3, y - 3, x + 4, y + 4, END);
    }
}

const TRAJECTORY: Rgb<u8> = Rgb([90, 150, 230]);
const ODOMETRY: Rgb<u8> = Rgb([240, 150, 40]);
const OFFSET: Rgb<u8> = Rgb([215, 40, 40]);
const START: Rgb<u8> = Rgb([20, 150, 60]);
const END: Rgb<u8> = Rgb([200, 40, 200]);
pub(crate) const INK: Rgb<u8> = Rgb([20, 20, 20]);
const IMAGINED: Rgb<u8> = Rgb([140, 140, 140]);

/// Where the map is drawn in the picture: pixels per cell, and the map's top-left corner.
#[derive(Debug, Clone, Copy)]
struct MapView {
    scale: f64,
    left: f64,
    top: f64,
    rows: f64,
}

impl MapView {
    /// Pixel of a map-frame point.
    fn px(&self, grid: &OccupancyGrid, x: f64, y: f64) -> (f64, f64) {
        let (gx, gy) = grid.world_to_grid(x, y);
        (
            self.left + gx * self.scale,
            self.top + (self.rows - gy) * self.scale,
        )
    }
}

/// Smallest width of `map.png`, pixels (room for the title and the legend).
const MIN_MAP_WIDTH: u32 = 760;
const TITLE_BAND: u32 = 68;

/// What `map.png` shows besides the occupancy map.
pub struct MapPicture<'a> {
    /// First line of the title (world, robot, planner, seed).
    pub title: String,
    /// Lines under it (what the run did), at most two.
    pub subtitle: Vec<String>,
    /// The agent's cognitive map (`None`: a planner without one, e.g. frontier).
    pub model: Option<&'a Model>,
    /// The pose of the agent's frame in the map frame.
    pub origin: FrameOrigin,
    /// Ground truth, map frame.
    pub trajectory: &'a [Pose],
    /// First visits of the states (for the belief-vs-truth marks).
    pub visits: &'a [FirstVisit],
    /// The planner's own path (its frame; drawn through `origin`), e.g. a frontier
    /// explorer's odometry; empty: none.
    pub odometry: &'a [[f64; 2]],
}

/// The cognitive map over the occupancy map, all in the map frame: the ground-truth
/// trajectory (thin blue), edges as grey lines whose width grows with the transition
/// probability, visited states as discs coloured by their observation at the robot's
/// true position at their first visit ([`state_layout`]), imagined states as grey rings,
/// a thin red line from each visited state to a small red ring where the agent believes
/// it is, the planner's odometry path if given (orange), the start and the end of the
/// run; a scale bar and a legend.
pub fn map_image(grid: &OccupancyGrid, pic: &MapPicture<'_>) -> Result<RgbImage, RenderError> {
    let (w, h) = (grid.width() as u32, grid.height() as u32);
    let scale = MIN_MAP_WIDTH.div_ceil(w.max(1)).clamp(2, 8);
    let map_w = w * scale;
    let width = map_w.max(MIN_MAP_WIDTH);
    let legend_rows: u32 = if pic.model.is_some() { 4 } else { 2 };
    let legend_band = 16 + 22 * legend_rows;
    let height = TITLE_BAND + h * scale + legend_band;
    let view = MapView {
        scale: f64::from(scale),
        left: f64::from((width - map_w) / 2),
        top: f64::from(TITLE_BAND),
        rows: f64::from(h),
    };
    let mut cv = Canvas {
        img: RgbImage::from_pixel(width, height, Rgb([255, 255, 255])),
    };
    draw_cells(&mut cv, grid, &view, scale);
    let px = |x: f64, y: f64| view.px(grid, x, y);
    if pic.model.is_none() {
        draw_trajectory(&mut cv, grid, &view, pic.trajectory);
    }
    if !pic.odometry.is_empty() {
        for p in pic.odometry.windows(2) {
            let (a, b) = (pic.origin.apply(p[0]), pic.origin.apply(p[1]));
            cv.line(px(a.0, a.1), px(b.0, b.1), 1.0, ODOMETRY);
        }
    }
    let r_state = (0.9 * view.scale).clamp(4.0, 6.0);
    if let Some(model) = pic.model {
        draw_model(&mut cv, grid, &view, model, pic, r_state);
    }
    if let (Some(first), Some(last)) = (pic.trajectory.first(), pic.trajectory.last()) {
        cv.end_marker(px(last.x, last.y));
        cv.start_marker(px(first.x, first.y), first.yaw - grid.origin().yaw);
    }

    // What was drawn beyond the map (a belief far off) is cut at its edges.
    let white = Rgb([255, 255, 255]);
    let (map_l, map_r) = (view.left as i64, view.left as i64 + i64::from(map_w));
    let map_b = i64::from(TITLE_BAND + h * scale);
    cv.rect(0, 0, i64::from(width), i64::from(TITLE_BAND), white);
    cv.rect(0, map_b, i64::from(width), i64::from(height), white);
    cv.rect(0, 0, map_l, i64::from(height), white);
    cv.rect(map_r, 0, i64::from(width), i64::from(height), white);

    let bar = draw_scale_bar(&mut cv, grid, &view, h * scale);
    let ly = f64::from(TITLE_BAND + h * scale) + 14.0;
    let labels = draw_legend_samples(&mut cv, pic.model.is_some(), ly, width, r_state);
    draw_map_text(&mut cv, pic, &bar, &labels)?;
    Ok(cv.img)
}

/// Paints each occupancy cell as a `scale`-pixel square (free, occupied or unknown).
fn draw_cells(cv: &mut Canvas, grid: &OccupancyGrid, view: &MapView, scale: u32) {
    let (w, h) = (grid.width() as u32, grid.height() as u32);
    for iy in 0..h {
        for ix in 0..w {
            let c = match grid.state(i64::from(ix), i64::from(iy)) {
                CellState::Free => Rgb([250, 250, 250]),
                CellState::Occupied => Rgb([60, 60, 60]),
                CellState::Unknown => Rgb([200, 200, 205]),
            };
            let x0 = view.left as i64 + i64::from(ix * scale);
            let y0 = view.top as i64 + i64::from((h - 1 - iy) * scale);
            cv.rect(x0, y0, x0 + i64::from(scale), y0 + i64::from(scale), c);
        }
    }
}

/// Draws the ground-truth trajectory as a thin blue line.
fn draw_trajectory(cv: &mut Canvas, grid: &OccupancyGrid, view: &MapView, trajectory: &[Pose]) {
    let px = |x: f64, y: f64| view.px(grid, x, y);
    for p in trajectory.windows(2) {
        cv.line(px(p[0].x, p[0].y), px(p[1].x, p[1].y), 1.5, TRAJECTORY);
    }
}

/// Draws the cognitive map: edges, the trajectory over them, belief offsets, then states.
fn draw_model(
    cv: &mut Canvas,
    grid: &OccupancyGrid,
    view: &MapView,
    model: &Model,
    pic: &MapPicture<'_>,
    r_state: f64,
) {
    let px = |x: f64, y: f64| view.px(grid, x, y);
    let (layout, _) = state_layout(model, pic.origin, pic.trajectory, pic.visits);
    let state_px = |s: u32| {
        let (x, y) = layout[s as usize];
        px(x, y)
    };
    let n = model.n_states() as u32;
    for s in 0..n {
        let a = state_px(s);
        model.for_each_edge(s, |_, to, p| {
            if to != s && p >= 0.1 {
                let b = state_px(to);
                let shade = (200.0 - 170.0 * p).clamp(0.0, 255.0) as u8;
                cv.line(a, b, 1.0 + 3.0 * p, Rgb([shade, shade, shade]));
            }
        });
    }
    // The path over the edges, under the states.
    draw_trajectory(cv, grid, view, pic.trajectory);
    for o in belief_offsets(model, pic.origin, pic.trajectory, pic.visits) {
        let (b, t) = (px(o.believed.0, o.believed.1), px(o.truth.0, o.truth.1));
        cv.faint_line(t, b, OFFSET, 0.55);
        cv.ring(b.0, b.1, 2.5, 1.2, OFFSET);
    }
    for s in 0..n {
        let (x, y) = state_px(s);
        match model.state_status(s) {
            StateStatus::Visited => {
                let c = model
                    .state_observation(s)
                    .map_or(Rgb([0, 0, 0]), observation_colour);
                cv.disc(x, y, r_state + 1.0, INK);
                cv.disc(x, y, r_state, c);
            }
            StateStatus::Imagined => cv.ring(x, y, r_state, 1.5, IMAGINED),
        }
    }
}

/// The scale bar as drawn: its length in metres and pixels, its left end and ticks.
struct ScaleBar {
    bar_m: f64,
    bar_px: f64,
    bx: f64,
    by: f64,
    ticks: i64,
}

/// Draws the scale bar at the bottom left of the map (`map_h`: the map's height, pixels).
fn draw_scale_bar(cv: &mut Canvas, grid: &OccupancyGrid, view: &MapView, map_h: u32) -> ScaleBar {
    let metres = grid.width() as f64 * grid.resolution();
    let bar_m = [10.0, 5.0, 2.0, 1.0]
        .into_iter()
        .find(|&m| m <= 0.4 * metres)
        .unwrap_or(1.0);
    let px_per_m = view.scale / grid.resolution();
    let bar_px = bar_m * px_per_m;
    let bx = view.left + 12.0;
    let by = view.top + f64::from(map_h) - 14.0;
    cv.rect(
        bx as i64 - 6,
        by as i64 - 26,
        (bx + bar_px) as i64 + 34,
        by as i64 + 8,
        Rgb([255, 255, 255]),
    );
    cv.rect(
        bx as i64,
        by as i64,
        (bx + bar_px) as i64 + 1,
        by as i64 + 3,
        INK,
    );
    let ticks = if bar_m <= 5.0 { bar_m as i64 } else { 2 };
    for k in 0..=ticks {
        let x = bx + bar_px * k as f64 / ticks as f64;
        cv.rect(x as i64, by as i64 - 6, x as i64 + 2, by as i64 + 3, INK);
    }
    ScaleBar {
        bar_m,
        bar_px,
        bx,
        by,
        ticks,
    }
}

/// Draws the legend samples from row `ly`; returns their labels (the text follows
/// through plotters).
fn draw_legend_samples(
    cv: &mut Canvas,
    with_model: bool,
    ly: f64,
    width: u32,
    r_state: f64,
) -> Vec<(f64, f64, String)> {
    let col = [16.0, f64::from(width) / 2.0 + 8.0];
    let row = |k: u32| ly + 22.0 * f64::from(k) + 8.0;
    let mut labels: Vec<(f64, f64, String)> = Vec::new();
    cv.line((col[0], row(0)), (col[0] + 24.0, row(0)), 1.5, TRAJECTORY);
    labels.push((col[0], row(0), "ground-truth path (trajectory.csv)".into()));
    cv.start_marker((col[1] + 8.0, row(0)), 0.0);
    cv.end_marker((col[1] + 30.0, row(0)));
    labels.push((col[1], row(0), "start (heading) · end".into()));
    if with_model {
        cv.disc(col[0] + 12.0, row(1), r_state + 1.0, INK);
        cv.disc(col[0] + 12.0, row(1), r_state, observation_colour(7));
        labels.push((
            col[0],
            row(1),
            "visited state, at its true first-visit pose (colour: view)".into(),
        ));
        cv.ring(col[0] + 12.0, row(2), r_state, 1.5, IMAGINED);
        labels.push((
            col[0],
            row(2),
            "imagined state (shifted like its nearest visited state)".into(),
        ));
        cv.line(
            (col[0], row(3)),
            (col[0] + 24.0, row(3)),
            2.5,
            Rgb([90, 90, 90]),
        );
        labels.push((
            col[0],
            row(3),
            "learnt transition (wider: more probable)".into(),
        ));
        cv.faint_line((col[1], row(1)), (col[1] + 20.0, row(1)), OFFSET, 0.55);
        cv.ring(col[1] + 20.0, row(1), 2.5, 1.2, OFFSET);
        labels.push((
            col[1],
            row(1),
            "where the agent believes that state is".into(),
        ));
    } else {
        cv.line((col[0], row(1)), (col[0] + 24.0, row(1)), 1.0, ODOMETRY);
        labels.push((
            col[0],
            row(1),
            "the planner's odometry path, carried from the start (its map's frame)".into(),
        ));
    }
    labels
}

/// Writes the title, the subtitle, the scale bar's figures and the legend's labels.
fn draw_map_text(
    cv: &mut Canvas,
    pic: &MapPicture<'_>,
    bar: &ScaleBar,
    labels: &[(f64, f64, String)],
) -> Result<(), RenderError> {
    let ScaleBar {
        bar_m,
        bar_px,
        bx,
        by,
        ticks,
    } = *bar;
    let title = pic.title.clone();
    let subtitle: Vec<String> = pic.subtitle.iter().take(2).cloned().collect();
    with_plotters(&mut cv.img, |root| {
        text(root, &title, (12, 6), 18, INK)?;
        for (k, line) in subtitle.iter().enumerate() {
            text(root, line, (12, 28 + 18 * k as i32), 14, Rgb([70, 70, 70]))?;
        }
        let sy = by as i32 - 22;
        text(root, "0", (bx as i32 - 3, sy), 12, INK)?;
        text(
            root,
            &format!("{bar_m:.0} m"),
            ((bx + bar_px) as i32 - 4, sy),
            12,
            INK,
        )?;
        if ticks > 1 && bar_m <= 5.0 {
            let x1 = bx + bar_px / ticks as f64;
            text(root, "1", (x1 as i32 - 3, sy), 12, INK)?;
        }
        for (x, y, s) in labels {
            // The sample takes the first 40 pixels of the entry.
            text(root, s, (*x as i32 + 40, *y as i32 - 8), 13, INK)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// One curve of a coverage chart: `(distance driven m, floor seen %)`.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend entry (`None`: not in the legend).
    pub label: Option<String>,
    pub colour: Rgb<u8>,
    /// Line width, pixels.
    pub width: u32,
    /// Opacity, `(0, 1]`.
    pub opacity: f64,
    pub points: Vec<(f64, f64)>,
}

/// A point marked on a chart, with a note next to it.
#[derive(Debug, Clone)]
pub struct Marker {
    pub at: (f64, f64),
    pub note: String,
    pub colour: Rgb<u8>,
}

/// A chart of floor seen (% of the reachable floor) against distance driven.
#[derive(Debug, Clone)]
pub struct CoverageChart {
    pub title: String,
    pub curves: Vec<Curve>,
    /// The reachable floor, m²: a secondary axis in m² on the right when given.
    pub reachable_m2: Option<f64>,
    /// The x axis ends here (at least 1 m).
    pub x_max: f64,
    /// Dashed reference lines at these shares, percent (e.g. 80, 90, 95).
    pub levels: Vec<f64>,
    pub markers: Vec<Marker>,
}

/// A coverage chart's drawing context: % of the reachable floor on the left axis, m² on
/// the right.
type ChartCtx<'a, 'b> = plotters::chart::DualCoordChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    c: &CoverageChart,
) -> Result<(), RenderError> {
    let x_max = c.x_max.max(1.0);
    let mut chart = chart_with_axes(area, c, x_max)?;
    draw_levels(&mut chart, c, x_max)?;
    draw_curves(&mut chart, c)?;
    draw_markers(&mut chart, area, c)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .margin(12)
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(140, 140, 140))
        .label_font(font(13, INK))
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// Builds the chart on `area` and draws its caption, mesh and axes (the m² axis when the
/// reachable floor is given).
fn chart_with_axes<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    c: &CoverageChart,
    x_max: f64,
) -> Result<ChartCtx<'a, 'b>, RenderError> {
    let y_max = 105.0;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&c.title, font(17, INK))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(64);
    if c.reachable_m2.is_some() {
        builder.right_y_label_area_size(70);
    }
    let reach = c.reachable_m2.unwrap_or(100.0);
    let mut chart = builder
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(draw_err)?
        .set_secondary_coord(0.0..x_max, 0.0..y_max * reach / 100.0);
    chart
        .configure_mesh()
        .x_desc("distance driven (m)")
        .y_desc("floor seen (% of the reachable floor)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(13, INK))
        .axis_desc_style(font(14, INK))
        .bold_line_style(RGBColor(218, 218, 218))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(draw_err)?;
    if c.reachable_m2.is_some() {
        chart
            .configure_secondary_axes()
            .y_desc("floor seen (m²)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(font(13, INK))
            .axis_desc_style(font(14, INK))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(chart)
}

/// Draws the dashed reference levels, one legend entry for them all.
fn draw_levels(
    chart: &mut ChartCtx<'_, '_>,
    c: &CoverageChart,
    x_max: f64,
) -> Result<(), RenderError> {
    for (k, &l) in c.levels.iter().enumerate() {
        let style = RGBColor(150, 150, 150).stroke_width(1);
        let s = chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, l), (x_max, l)],
                6,
                4,
                style,
            ))
            .map_err(draw_err)?;
        if k == 0 {
            let names: Vec<String> = c.levels.iter().map(|l| format!("{l:.0}")).collect();
            s.label(format!("{} % of the reachable floor", names.join(" / ")))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    Ok(())
}

/// Draws the curves, each labelled in the legend if it has a label.
fn draw_curves(chart: &mut ChartCtx<'_, '_>, c: &CoverageChart) -> Result<(), RenderError> {
    for curve in &c.curves {
        let style = rgb(curve.colour)
            .mix(curve.opacity)
            .stroke_width(curve.width);
        let s = chart
            .draw_series(LineSeries::new(curve.points.iter().copied(), style))
            .map_err(draw_err)?;
        if let Some(l) = &curve.label {
            s.label(l.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    Ok(())
}

/// Draws the markers as dots with their notes beside them.
fn draw_markers(
    chart: &mut ChartCtx<'_, '_>,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    c: &CoverageChart,
) -> Result<(), RenderError> {
    for m in &c.markers {
        let colour = rgb(m.colour);
        chart
            .draw_series(std::iter::once(Circle::new(m.at, 4, colour.filled())))
            .map_err(draw_err)?;
        let (px, py) = chart.backend_coord(&m.at);
        area.draw(&Text::new(
            m.note.clone(),
            (px + 7, py + 4),
            font(12, m.colour),
        ))
        .map_err(draw_err)?;
    }
    Ok(())
}

/// Charts side by side (`panel` pixels each), under an optional common title.
pub fn coverage_charts(
    title: Option<&str>,
    charts: &[CoverageChart],
    panel: (u32, u32),
) -> Result<RgbImage, RenderError> {
    let head = if title.is_some() { 34 } else { 0 };
    let n = charts.len().max(1) as u32;
    let mut img = RgbImage::from_pixel(panel.0 * n, panel.1 + head, Rgb([255, 255, 255]));
    with_plotters(&mut img, |root| {
        if let Some(t) = title {
            text(root, t, (14, 8), 19, INK)?;
        }
        let body = root.margin(head, 0, 0, 0);
        let panels = body.split_evenly((1, n as usize));
        for (area, c) in panels.iter().zip(charts) {
            draw_chart(area, c)?;
        }
        Ok(())
    })?;
    Ok(img)
}

/// Distance driven when `share` of `reachable_m2` was first seen (`samples`:
/// `(distance m, seen m²)` in driving order).
pub fn distance_to_share(samples: &[(f64, f64)], reachable_m2: f64, share: f64) -> Option<f64> {
    (reachable_m2 > 0.0)
        .then(|| {
            samples
                .iter()
                .find(|s| s.1 / reachable_m2 >= share)
                .map(|s| s.0)
        })
        .flatten()
}

/// `coverage.png` of one run: floor seen against distance driven, in % of the reachable
/// floor (left) and m² (right), the 80 / 90 / 95 % levels and where the run reached them.
pub fn coverage_image(
    title: &str,
    samples: &[(f64, f64)],
    reachable_m2: f64,
) -> Result<RgbImage, RenderError> {
    let reach = reachable_m2.max(1e-9);
    let points: Vec<(f64, f64)> = samples.iter().map(|s| (s.0, 100.0 * s.1 / reach)).collect();
    let x_max = samples.iter().map(|s| s.0).fold(1.0, f64::max) * 1.02;
    let levels = vec![80.0, 90.0, 95.0];
    let markers = levels
        .iter()
        .filter_map(|&l| {
            let d = distance_to_share(samples, reachable_m2, l / 100.0)?;
            Some(Marker {
                at: (d, l),
                note: format!("{l:.0} % at {d:.0} m"),
                colour: Rgb([30, 90, 200]),
            })
        })
        .collect();
    let chart = CoverageChart {
        title: title.to_string(),
        curves: vec![Curve {
            label: Some(format!("floor seen (reachable: {reachable_m2:.0} m²)")),
            colour: Rgb([30, 90, 200]),
            width: 2,
            opacity: 1.0,
            points,
        }],
        reachable_m2: Some(reachable_m2),
        x_max,
        levels,
        markers,
    };
    coverage_charts(None, &[chart], (820, 500))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> Vec<Pose> {
        (0..10)
            .map(|i| Pose {
                t: f64::from(i) * 0.1,
                x: f64::from(i),
                y: 0.0,
                yaw: 0.0,
            })
            .collect()
    }

    #[test]
    fn pose_at_takes_the_nearest_sample() {
        let t = traj();
        assert_eq!(pose_at(&t, 0.34).unwrap().x, 3.0);
        assert_eq!(pose_at(&t, 0.36).unwrap().x, 4.0);
        assert_eq!(pose_at(&t, -5.0).unwrap().x, 0.0);
        assert_eq!(pose_at(&t, 50.0).unwrap().x, 9.0);
        assert!(pose_at(&[], 1.0).is_none());
    }

    #[test]
    fn frame_origin_rotates_then_translates() {
        let o = FrameOrigin {
            x: 3.0,
            y: 0.75,
            yaw: std::f64::consts::FRAC_PI_2,
        };
        let (x, y) = o.apply([1.0, 0.0]);
        assert!(
            (x - 3.0).abs() < 1e-12 && (y - 1.75).abs() < 1e-12,
            "{x} {y}"
        );
    }

    #[test]
    fn distance_to_share_is_the_first_sample_at_the_level() {
        let s = [(0.0, 0.0), (5.0, 40.0), (9.0, 80.0), (20.0, 95.0)];
        assert_eq!(distance_to_share(&s, 100.0, 0.8), Some(9.0));
        assert_eq!(distance_to_share(&s, 100.0, 0.9), Some(20.0));
        assert_eq!(distance_to_share(&s, 100.0, 0.96), None);
        assert_eq!(distance_to_share(&s, 0.0, 0.5), None);
    }

    #[test]
    fn first_visits_ignore_repeats_and_lost_steps() {
        let mut v = FirstVisits::default();
        let mut b = Belief {
            state: 2,
            step: 1,
            ..Belief::default()
        };
        b.stamps.sensor_ns = 1_500_000_000;
        b.set_mode(aifnav_messages::Mode::Explore);
        v.on_belief(&b);
        b.step = 2;
        v.on_belief(&b);
        b.state = 5;
        b.step = 3;
        b.set_mode(aifnav_messages::Mode::Lost);
        v.on_belief(&b);
        b.set_mode(aifnav_messages::Mode::Explore);
        b.step = 4;
        b.stamps.sensor_ns = 2_000_000_000;
        v.on_belief(&b);
        assert_eq!(
            v.visits(),
            &[
                FirstVisit {
                    state: 2,
                    step: 1,
                    t: 1.5
                },
                FirstVisit {
                    state: 5,
                    step: 4,
                    t: 2.0
                }
            ]
        );
    }

    #[test]
    fn charts_draw_text_and_curves() {
        let samples: Vec<(f64, f64)> = (0..50)
            .map(|i| (f64::from(i), f64::from(i) * 2.0))
            .collect();
        let img = coverage_image("test", &samples, 100.0).unwrap();
        assert_eq!(img.dimensions(), (820, 500));
        // Text and the curve put dark and blue pixels on the white page.
        let dark = img
            .pixels()
            .filter(|p| p[0] < 100 && p[1] < 100 && p[2] < 100)
            .count();
        let blue = img
            .pixels()
            .filter(|p| p[2] > 150 && p[0] < 80 && p[1] < 130)
            .count();
        assert!(dark > 2_000, "{dark} dark pixels");
        assert!(blue > 300, "{blue} blue pixels");
    }

    #[test]
    fn a_bad_trajectory_file_is_refused_with_its_line_and_cause() {
        use std::error::Error as _;
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str, text: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let ok = file("ok.csv", "t,x,y,yaw\n0,1,2,3\n0.05,1.5,2,3\n");
        assert_eq!(read_trajectory(&ok).unwrap().len(), 2);
        let e = read_trajectory(&file("h.csv", "t,x,y\n0,1,2\n")).unwrap_err();
        assert!(matches!(e, RenderError::Header { .. }), "{e}");
        let e = read_trajectory(&file("n.csv", "t,x,y,yaw\n0,1,2,3\n0,x,2,3\n")).unwrap_err();
        assert!(matches!(e, RenderError::Number { line: 3, .. }), "{e}");
        assert!(e.source().is_some(), "{e}: the parse error is its source");
        let e = read_trajectory(&file("f.csv", "t,x,y,yaw\n0,1,2\n")).unwrap_err();
        assert!(
            matches!(
                e,
                RenderError::Fields {
                    line: 2,
                    found: 3,
                    ..
                }
            ),
            "{e}"
        );
        let e = read_trajectory(&dir.path().join("missing.csv")).unwrap_err();
        assert!(
            matches!(e, RenderError::Read { .. }) && e.source().is_some(),
            "{e}"
        );
    }
}
