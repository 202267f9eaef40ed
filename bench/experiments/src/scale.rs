//! The end-to-end scale benchmark (`aifnav bench scale`, issue 9): a synthetic warehouse of
//! N places with one stored view each, and the time of the whole pipeline of one step —
//! perception's match, inference's step and both nodes' persistence — in four cases.
//!
//! # The world
//!
//! The floor is the step fixture's warehouse lattice ([`crate::step::scale_model`]: 2 m
//! between states, a shelf row every fourth row with three aisle rows between, a
//! cross-aisle every 12 columns), built with the TurtleBot3 Waffle profile's model. Every
//! visited state `k` has its own view, observation id `k`; the frontier is one column of
//! imagined states, and the floor beyond it is free but unmapped. Its transitions have the
//! spread of a learnt map: besides the lattice's six, a third of the visited states have
//! weak successors in most headings (8–24 in all, a real map's third above 8), the others
//! now and then one (`link_learnt_spread` in [`crate::step`]). The simulator draws it:
//! an [`OccupancyGrid`] at 0.1 m whose occupied cells are those the fixture's lidar calls
//! obstacles (the Voronoi cells of the shelf sites and the space around the floor), the
//! simulator's renderer makes the profile's 512×128 camera image at each place and its
//! lidar the 360-beam scan. Every non-free component is drawn as structure (the
//! renderer's wall textures: one of 12 colours, a second colour and one of 4 patterns per
//! 0.5 m region): the aisles repeat the same geometry everywhere, with the same floor and
//! ceiling, and differ only by the textures of their shelf faces — look-alike aisles.
//! The stored views are those images preprocessed as the perception node does, stored
//! in its [`ViewMemory`] with the state's position (ids in the model's order) and
//! appended to its view journal, as the node runs with `--views`: the journal is opened
//! with [`ViewStore::open_on_disk`], so the memory keeps only the descriptors and
//! positions, and the full views are read back from the journal through the profile's
//! bounded cache (`[perception] view_cache`, 1,024 views by default) when a match
//! compares them. Storing fills the cache with the last views stored.
//!
//! # The cases
//!
//! Each sample is one step of the real code path, in the order the nodes run it:
//! [`PerceptionNode::on_panorama`] (preprocessing, local-first matching, global index,
//! the reads of the compared views the cache does not hold, lidar sectors), the view
//! journal append ([`ViewStore::append`], fdatasync) of the views
//! it stored, [`InferenceNode::on_observation`] (infer, learn, grow, plan) and
//! [`Persistence::record`] (the step journal entry, fdatasync). Both journals live in a
//! folder on disk (`--dir`, default a fresh temporary folder). Before each sample the
//! inference node is rebuilt from the model of the world (outside the timed region), and
//! one untimed step at the start state decides where the robot goes (a temporary goal on
//! the target steers it; perception matches that step too). The benchmark's own look-ups
//! that choose and diagnose the samples ([`ViewMemory::lookup`]) leave the cache as it is.
//!
//! - `arrival`: the robot arrives at the neighbouring visited state it decided to go to
//!   (a few centimetres and a degree off): a local match, a step that tracks.
//! - `new_place`: the robot arrives at an imagined state of the frontier (a different
//!   one per sample): no stored view matches (local pass, then the global index), a new
//!   view is stored and journaled, the state is visited for the first time and the map
//!   grows into the unmapped floor.
//! - `lost`: instead of arriving, the robot is carried to a far place in an aisle beside
//!   a shelf row; two samples per run: the kidnapped step (perception finds the view
//!   through the global index, inference notices the contradiction and relocalises
//!   over all states) and the next step, lost (perception searches globally only), after
//!   which the agent has relocalised on the right state.
//! - `goal`: a goal request for a pose at the far end of the floor (taken by
//!   [`InferenceNode::on_goal_request`] and journaled), then the arrival step, planned
//!   towards it.
//!
//! A fifth line, `compaction`, times what the inference node's loop pays for a
//! compaction, which it starts after it has published a goal every 1,000 journal
//! entries ([`Persistence::start_background`]: the entries recorded and the process
//! forked, the child seeing the node as it is, copy-on-write; the bench runs the 1,000
//! steps before each compaction, untimed) and finishes at a later step once the
//! compaction's child has written the checkpoint ([`Persistence::finish_background`]:
//! the journal restarted after it): not in a step's latency; its cost per step is that
//! divided by 1,000. The child's own time (encoding the node, checking that it
//! restores, the atomic write with its fsyncs), which runs beside the node, is
//! `background_median_us`, and what it allocated at its peak, per state,
//! `child_peak_bytes_per_state` (memory the machine lends the child while it runs).
//!
//! Resident memory: VmRSS of `/proc/self/status` before and after the model is built,
//! divided by the states, and before and after the views are stored (descriptors,
//! positions, record offsets and the full cache of decoded views), divided by the views.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_inference::adapter::InferenceNode;
use aifnav_inference::persist::{DEFAULT_COMPACTION, Persistence};
use aifnav_inference::{Goal, Model, StateId, StateStatus};
use aifnav_messages::{
    Belief, GoalRequest, Mode, MotionOutcome, MotionResult, Observation, Odom, PanoramaHeader,
    PixelEncoding, Scan, StampChain,
};
use aifnav_perception::adapter::PerceptionNode;
use aifnav_perception::store::{ViewChange, ViewStore};
use aifnav_perception::{
    GlobalSearch, GrayImage, Lookup, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor,
};
use aifnav_sim::{Lidar, OccupancyGrid, PanoramaParams, PanoramaRenderer, Pose2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::step::{N_HEADINGS, SPACING, WarehouseMap, percentile, scale_model};

/// The robot profile of the benchmark (12 headings, 2 m spacing, 12 m lidar, 512×128
/// camera).
pub const ROBOT: &str = "turtlebot3_waffle";
/// Cell size of the drawn world, metres.
const RESOLUTION: f64 = 0.1;
/// Obstacle margin drawn around the floor, metres.
const MARGIN: f64 = 3.0;
/// Side of the regions that share a wall texture, metres.
const REGION: f64 = 0.5;
/// Views up to which a missed kidnapping is also looked up by the exhaustive search.
const DIAGNOSE_VIEWS: usize = 20_000;
/// Views rendered per batch (in parallel) while building.
const BATCH: usize = 2048;

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    #[error("robot profile: {0}")]
    Profile(#[from] aifnav_config::ProfileError),
    #[error("drawing the world: {0}")]
    Map(#[from] aifnav_sim::MapError),
    #[error("drawing the world: {0}")]
    Sim(#[from] aifnav_sim::SimError),
    #[error("perception: {0}")]
    Perception(#[from] aifnav_perception::PerceptionError),
    #[error("perception node: {0}")]
    PerceptionNode(#[from] aifnav_perception::adapter::NodeError),
    #[error("{0}")]
    ViewStore(#[from] aifnav_perception::store::ViewStoreError),
    #[error("{0}")]
    ViewAppend(#[from] aifnav_perception::store::ViewAppendError),
    #[error("inference node: {0}")]
    Inference(#[from] aifnav_inference::adapter::NodeError),
    #[error("goal: {0}")]
    Goal(#[from] aifnav_inference::GoalError),
    #[error("{0}")]
    Recover(#[from] aifnav_inference::persist::RecoverError),
    #[error("{0}")]
    Persist(#[from] aifnav_inference::persist::PersistError),
    #[error("message: {0}")]
    Message(#[from] aifnav_messages::MessageError),
    #[error("benchmark folder: {0}")]
    Io(#[from] std::io::Error),
    /// The world does not allow a case, or a step did not go as the case needs.
    #[error("{0}")]
    Fixture(String),
}

fn ensure(ok: bool, msg: impl FnOnce() -> String) -> Result<(), ScaleError> {
    if ok {
        Ok(())
    } else {
        Err(ScaleError::Fixture(msg()))
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct ScaleConfig {
    /// About this many states (places).
    pub states: usize,
    /// Runs per case (the lost case gives two samples a run; the new-place case at most
    /// one per frontier state).
    pub iterations: usize,
    pub seed: u64,
    /// Folder of the journals and the checkpoint (default: a fresh temporary folder,
    /// removed at the end).
    pub dir: Option<PathBuf>,
    /// Progress messages on stderr.
    pub progress: bool,
    /// Full views perception's cache holds (`None`: the profile's
    /// `[perception] view_cache`).
    pub view_cache: Option<usize>,
}

/// What one sample did (the facts the tests check).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The view id perception reported, and the one of the place (`None`: a new place).
    pub view: u32,
    pub expected_view: Option<u32>,
    pub new_view: bool,
    /// Belief after the step: most likely state, mode.
    pub state: StateId,
    pub expected_state: StateId,
    pub mode: Mode,
    pub states_before: usize,
    pub states_after: usize,
    pub views_before: usize,
    pub views_after: usize,
    /// Bytes of the view journal and the step journal before and after.
    pub view_journal: (u64, u64),
    pub step_journal: (u64, u64),
    /// The status of `expected_state` after the step.
    pub expected_status: StateStatus,
    /// For the goal case: the goal the model holds, and whether the step's target is
    /// nearer the goal than the robot.
    pub goal: Option<Goal>,
    pub toward_goal: bool,
    /// The mode the case expects after this step: lost (the kidnapped step) or not.
    pub expect_lost: bool,
}

impl Outcome {
    /// Whether the step did what its case says (see the module docs).
    pub fn as_expected(&self, case: &str) -> bool {
        let known = Some(self.view) == self.expected_view && !self.new_view;
        let here = self.state == self.expected_state;
        match case {
            "arrival" => known && here && self.mode == Mode::Explore,
            "new_place" => {
                self.new_view
                    && self.view as usize == self.views_before
                    && self.views_after == self.views_before + 1
                    && self.view_journal.1 > self.view_journal.0
                    && here
                    && self.expected_status == StateStatus::Visited
                    && self.states_after > self.states_before
            }
            "lost" if self.expect_lost => known && self.mode == Mode::Lost,
            "lost" => known && here && self.mode != Mode::Lost,
            "goal" => known && here && self.mode == Mode::Goal && self.goal.is_some(),
            _ => false,
        }
    }
}

/// Times of one sample.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    total: Duration,
    perception: Duration,
    inference: Duration,
    persistence: Duration,
    /// The compaction's child (the checkpoint encoded, checked and written beside the
    /// node); not in `total`.
    background: Duration,
    /// What the compaction's child allocated at its peak, bytes.
    child_peak: Option<u64>,
    /// The compaction's two parts in the node's loop: starting it (the entries recorded,
    /// the process forked), finishing it (the journal restarted).
    compaction_parts: (Duration, Duration),
}

/// One line of the report (`--json` prints one per case).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseStats {
    pub case: &'static str,
    pub states: usize,
    pub views: usize,
    /// Perception + inference + persistence of a step, microseconds.
    pub median_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub samples: usize,
    /// Samples that did what the case says ([`Outcome::as_expected`]).
    pub as_expected: usize,
    /// Medians of the three parts.
    pub perception_median_us: f64,
    pub inference_median_us: f64,
    pub persistence_median_us: f64,
    /// `compaction` only: the median time of its child process, which encodes, checks
    /// and writes the checkpoint beside the node (not in `median_us`, which is what the
    /// node's loop pays: the fork, then the journal restarted).
    pub background_median_us: f64,
    /// `compaction` only: the medians of its two parts in the node's loop, starting it
    /// (the entries recorded and the process forked) and finishing it (the journal
    /// restarted after the checkpoint: a new file written with the entries journaled
    /// meanwhile, synced, renamed, the folder synced).
    pub start_median_us: f64,
    pub finish_median_us: f64,
    /// Resident memory of the model per state and of the view memory per view, bytes.
    pub rss_bytes_per_state: f64,
    pub rss_bytes_per_view: f64,
    /// `compaction` only: the median of what its child allocated at its peak (its
    /// resident memory above the node's pages it shares: the encoding and the check's
    /// decoded copy), per state; 0 for the other cases or where `/proc` does not say.
    pub child_peak_bytes_per_state: f64,
    /// Full views perception's cache held at most (the views themselves on disk).
    pub view_cache: usize,
}

/// The whole report.
#[derive(Debug, Clone)]
pub struct ScaleReport {
    pub cases: Vec<CaseStats>,
    /// Per case name, what each sample did.
    pub outcomes: Vec<(&'static str, Vec<Outcome>)>,
    pub states: usize,
    pub views: usize,
    pub rss_bytes_per_state: f64,
    pub rss_bytes_per_view: f64,
    /// Bytes of the global index per view (descriptors only).
    pub index_bytes_per_view: usize,
    /// Views the cache of full views holds at most, and the bytes of images perception
    /// held after the views were stored (the cache, full).
    pub view_cache: usize,
    pub view_image_bytes: usize,
    pub build_time: Duration,
    pub dir: PathBuf,
    /// Kidnappings whose place perception was not going to recognise, and why.
    pub kidnap_misses: Vec<String>,
}

impl ScaleReport {
    /// The outcomes of a case.
    pub fn outcomes(&self, case: &str) -> &[Outcome] {
        self.outcomes
            .iter()
            .find(|(c, _)| *c == case)
            .map_or(&[], |(_, o)| o.as_slice())
    }
}

/// Resident set size of this process, bytes (0 where `/proc` is missing).
pub fn rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// The world drawn for the simulator's renderer and lidar.
struct Drawn {
    grid: OccupancyGrid,
    renderer: PanoramaRenderer,
    lidar: Lidar,
}

impl Drawn {
    fn new(map: &WarehouseMap, profile: &RobotProfile) -> Result<Self, ScaleError> {
        let top = WarehouseMap::site_pose(map.cols - 1, map.rows - 1);
        let (x1, y1) = (
            f64::from(map.cols) * SPACING + MARGIN,
            top[1].max(0.0) + MARGIN,
        );
        let (x0, y0) = (-MARGIN, -MARGIN);
        let (w, h) = (
            ((x1 - x0) / RESOLUTION).ceil() as usize,
            ((y1 - y0) / RESOLUTION).ceil() as usize,
        );
        let mut data = vec![0i8; w * h];
        for iy in 0..h {
            let y = y0 + (iy as f64 + 0.5) * RESOLUTION;
            for ix in 0..w {
                let x = x0 + (ix as f64 + 0.5) * RESOLUTION;
                if map.is_obstacle([x, y]) {
                    data[iy * w + ix] = 100;
                }
            }
        }
        let grid = OccupancyGrid::from_data(w, h, RESOLUTION, Pose2::new(x0, y0, 0.0), data)?;
        let mut params = PanoramaParams::from_profile(
            &profile.sim.render,
            profile.camera.width,
            profile.camera.height,
        );
        // Every shelf is structure, textured per 0.5 m region (see the module docs).
        params.render.fixture_max_area = 0.0;
        params.render.region_size = REGION;
        let renderer = PanoramaRenderer::new(&grid, params)?;
        let lidar = Lidar::new(profile.lidar.clone())?;
        Ok(Self {
            grid,
            renderer,
            lidar,
        })
    }

    /// The camera image at `pose` (RGB8).
    fn panorama(&self, pose: &Pose2) -> Vec<u8> {
        self.renderer.render(&self.grid, &[], pose).data
    }

    /// The scan at `pose` as the simulator publishes it.
    fn scan(&self, pose: &Pose2, stamps: StampChain) -> Result<Scan, ScaleError> {
        let mut s = aifnav_sim::Scan::default();
        self.lidar
            .scan_into::<ChaCha8Rng, _>(&self.grid, &[], pose, None, |_| {}, &mut s);
        Ok(Scan::from_ranges(
            stamps,
            s.angle_min,
            s.angle_increment,
            s.range_min,
            s.range_max,
            &s.ranges,
        )?)
    }
}

/// The preprocessing of the perception node for the camera's width.
fn preprocessor(profile: &RobotProfile) -> Result<Preprocessor, ScaleError> {
    let p = &profile.perception;
    Ok(Preprocessor::new(PanoramaConfig {
        out_width: p.panorama_width as usize,
        out_height: p.panorama_height as usize,
        column0_offset: -PI / f64::from(profile.camera.width),
        ..PanoramaConfig::default()
    })?)
}

/// The benchmark's world and both nodes.
struct Bench {
    profile: RobotProfile,
    map: WarehouseMap,
    model: Model,
    drawn: Drawn,
    perception: PerceptionNode,
    views: ViewStore,
    persist: Persistence,
    /// The perception node's preprocessing (for [`Bench::recognised`]).
    pre: Preprocessor,
    /// Host-time stamps: a counter, so every message is fresh.
    clock: u64,
    rng: ChaCha8Rng,
}

/// Where the robot is and what its odometry says.
#[derive(Debug, Clone, Copy)]
struct At {
    truth: Pose2,
    odom: Pose2,
}

impl Bench {
    fn tick(&mut self) -> u64 {
        self.clock += 1_000_000;
        self.clock
    }

    fn len(path: &Path) -> u64 {
        std::fs::metadata(path).map_or(0, |m| m.len())
    }

    /// Perception of one capture, its view journal appends: the observation, and the time
    /// of perception and of the journal.
    fn perceive(&mut self, at: At) -> Result<(Observation, Duration, Duration), ScaleError> {
        let stamps = StampChain::ingest(self.tick(), self.tick());
        let pixels = self.drawn.panorama(&at.truth);
        let header = PanoramaHeader::new(
            stamps,
            at.odom.yaw,
            self.profile.camera.width,
            self.profile.camera.height,
            PixelEncoding::Rgb8,
        )?;
        let scan = self.drawn.scan(&at.truth, stamps)?;
        let odom = Odom::new(stamps, at.odom.x, at.odom.y, at.odom.yaw, 0.0, 0.0);
        let now = self.tick();
        let t0 = Instant::now();
        let obs = self
            .perception
            .on_panorama(&header, &pixels, &scan, &odom, now)?;
        let changes = self.perception.take_view_changes();
        let t1 = Instant::now();
        for c in &changes {
            self.views.append(c, self.perception.memory_mut())?;
        }
        Ok((obs, t1 - t0, t1.elapsed()))
    }

    /// A fresh inference node on the world's model, the robot placed at `at`, with
    /// journaling on.
    fn node(&self, at: StateId) -> InferenceNode {
        let mut model = self.model.clone();
        // The copy has no spare room in its per-state arrays, so its first new state
        // would copy them all (2–3 MB at 100,000 states). A running node's arrays have
        // the room their last doubling left: it pays that copy once per doubling of
        // the map, not at every new place. Room for the step's growth, as it has.
        model.reserve(256, 16);
        model.place_at(at);
        let mut n = InferenceNode::with_model(model);
        n.set_journaling(true);
        n
    }

    /// The untimed step at `from` that decides to go to `to` (steered by a temporary
    /// goal); returns the node, its goal and the robot's pose.
    fn prepare(
        &mut self,
        from: StateId,
        to: StateId,
    ) -> Result<(InferenceNode, aifnav_messages::Goal, Pose2), ScaleError> {
        let (node, goal, here) = self.try_prepare(from, self.model.state_pose(to))?;
        ensure(goal.target_state == to, || {
            format!(
                "the preparation step at state {from} went to {} instead of {to}",
                goal.target_state
            )
        })?;
        Ok((node, goal, here))
    }

    /// The untimed step at `from`, steered towards `target` by a temporary goal there,
    /// whatever it decided.
    fn try_prepare(
        &mut self,
        from: StateId,
        target: [f64; 2],
    ) -> Result<(InferenceNode, aifnav_messages::Goal, Pose2), ScaleError> {
        let mut node = self.node(from);
        let p = self.model.state_pose(from);
        let yaw = (target[1] - p[1]).atan2(target[0] - p[0]);
        let here = Pose2::new(p[0], p[1], yaw);
        node.set_goal(Goal::pose(target[0], target[1], 0.5))?;
        let (obs, _, _) = self.perceive(At {
            truth: here,
            odom: here,
        })?;
        let (goal, belief) = node.on_observation(&obs, self.tick())?;
        node.clear_goal();
        self.persist.record(&mut node)?;
        self.perception.on_belief(&belief);
        Ok((node, goal, here))
    }

    /// The arrival at the end of `goal` (reached at `odom`, the robot truly at `truth`):
    /// one timed step.
    fn step(
        &mut self,
        node: &mut InferenceNode,
        goal: &aifnav_messages::Goal,
        outcome: MotionOutcome,
        at: At,
        driven: f64,
    ) -> Result<(Observation, Belief, aifnav_messages::Goal, Sample), ScaleError> {
        node.on_motion_result(&MotionResult::for_goal(
            goal,
            outcome,
            (at.odom.x, at.odom.y, at.odom.yaw),
            driven,
            self.tick(),
        ))?;
        // The capture (the simulator drawing the panorama and the scan) is not timed: a
        // camera and a lidar deliver them.
        let (obs, perception, view_journal) = self.perceive(at)?;
        let t1 = Instant::now();
        let (next, belief) = node.on_observation(&obs, self.tick())?;
        let t2 = Instant::now();
        self.persist.record(node)?;
        let t3 = Instant::now();
        self.perception.on_belief(&belief);
        let (inference, persistence) = (t2 - t1, view_journal + (t3 - t2));
        Ok((
            obs,
            belief,
            next,
            Sample {
                total: perception + inference + persistence,
                perception,
                inference,
                persistence,
                ..Sample::default()
            },
        ))
    }

    /// Whether perception would match the view at `at` with a stored view (the same
    /// search as a step, without storing anything).
    fn recognised(&mut self, at: &Pose2) -> Result<bool, ScaleError> {
        Ok(self.lookup(at, Some([at.x, at.y]))?.id.is_some())
    }

    /// The matcher's answer for the view at `at` seen from `predicted` (`None`: lost),
    /// without storing anything.
    fn lookup(&mut self, at: &Pose2, predicted: Option<[f64; 2]>) -> Result<Lookup, ScaleError> {
        let px = self.drawn.panorama(at);
        let pano = PanoramaRef::new(
            &px,
            self.profile.camera.width as usize,
            self.profile.camera.height as usize,
            PixelFormat::Rgb8,
        )?;
        let view = self.pre.process(pano, at.yaw)?;
        Ok(self.perception.memory_mut().lookup(&view, predicted)?)
    }

    /// Why perception will not report `expected` for the kidnapped view at `at`, seen from
    /// `odom` (`None`: it will): a look-alike matched, or the view of the place found by
    /// the exhaustive search and not by the index, or below the threshold for both (the
    /// exhaustive search only up to [`DIAGNOSE_VIEWS`] views).
    fn diagnose_kidnap(
        &mut self,
        at: &Pose2,
        odom: &Pose2,
        expected: Option<u32>,
    ) -> Result<Option<String>, ScaleError> {
        let l = self.lookup(at, Some([odom.x, odom.y]))?;
        if l.id == expected {
            return Ok(None);
        }
        if let Some(id) = l.id {
            let whose = if (id as usize) < self.model.n_states() {
                "a look-alike's view"
            } else {
                "a view stored during the run (after an earlier miss here)"
            };
            return Ok(Some(format!(
                "{whose} matched: view {id} (SSIM {:.3}) instead of {expected:?}",
                l.best_similarity.unwrap_or(f64::NAN)
            )));
        }
        if self.perception.views() > DIAGNOSE_VIEWS {
            return Ok(Some(format!(
                "view {expected:?} not found (best SSIM of the indexed search {:?}); the exhaustive search is not run above {DIAGNOSE_VIEWS} views",
                l.best_similarity
            )));
        }
        let mode = self.perception.memory().config().global;
        self.perception
            .memory_mut()
            .set_global_search(GlobalSearch::Exhaustive)?;
        let e = self.lookup(at, None);
        self.perception.memory_mut().set_global_search(mode)?;
        let e = e?;
        Ok(Some(if e.id == expected {
            format!(
                "view {expected:?} missed by the global index (the exhaustive search finds it, SSIM {:.3})",
                e.best_similarity.unwrap_or(f64::NAN)
            )
        } else {
            format!(
                "view {expected:?} below the threshold (the exhaustive search finds {:?}, best SSIM {:?})",
                e.id, e.best_similarity
            )
        }))
    }

    fn jitter(&mut self, p: [f64; 2], yaw: f64) -> Pose2 {
        Pose2::new(
            p[0] + self.rng.random_range(-0.08..0.08),
            p[1] + self.rng.random_range(-0.08..0.08),
            yaw + self.rng.random_range(-0.03..0.03),
        )
    }

    fn outcome(
        &self,
        node: &InferenceNode,
        obs: &Observation,
        belief: &Belief,
        expected: (Option<u32>, StateId),
        before: (usize, usize, u64, u64),
    ) -> Outcome {
        Outcome {
            view: obs.observation_id,
            expected_view: expected.0,
            new_view: obs.is_new(),
            state: belief.state,
            expected_state: expected.1,
            mode: belief.mode().unwrap_or(Mode::Explore),
            states_before: before.0,
            states_after: node.model().n_states(),
            views_before: before.1,
            views_after: self.perception.views(),
            view_journal: (before.2, Self::len(self.views.path())),
            step_journal: (before.3, self.persist.journal().len_bytes()),
            expected_status: node.model().state_status(expected.1),
            goal: node.model().goal(),
            toward_goal: false,
            expect_lost: false,
        }
    }

    fn before(&self, node: &InferenceNode) -> (usize, usize, u64, u64) {
        (
            node.model().n_states(),
            self.perception.views(),
            Self::len(self.views.path()),
            self.persist.journal().len_bytes(),
        )
    }

    fn view_of(&self, s: StateId) -> Option<u32> {
        (self.model.state_status(s) == StateStatus::Visited).then(|| self.map.observation_of(s))
    }
}

fn median_us(mut v: Vec<Duration>) -> f64 {
    v.sort_unstable();
    percentile(&v, 0.5).as_secs_f64() * 1e6
}

/// Renders and stores one view per visited state, in the order of their ids, and
/// journals them (synced once a batch).
fn store_views(
    bench: &mut Bench,
    profile: &RobotProfile,
    progress: bool,
) -> Result<usize, ScaleError> {
    let visited: Vec<StateId> = (0..bench.model.n_states() as StateId)
        .filter(|&s| bench.model.state_status(s) == StateStatus::Visited)
        .collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let drawn = &bench.drawn;
    let model = &bench.model;
    for (b, batch) in visited.chunks(BATCH).enumerate() {
        let per = batch.len().div_ceil(threads);
        let images: Vec<Result<Vec<GrayImage>, ScaleError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = batch
                .chunks(per)
                .map(|part| {
                    scope.spawn(move || -> Result<Vec<GrayImage>, ScaleError> {
                        let mut pre = preprocessor(profile)?;
                        part.iter()
                            .map(|&s| {
                                let p = model.state_pose(s);
                                let pose = Pose2::new(p[0], p[1], 0.0);
                                let px = drawn.panorama(&pose);
                                let pano = PanoramaRef::new(
                                    &px,
                                    profile.camera.width as usize,
                                    profile.camera.height as usize,
                                    PixelFormat::Rgb8,
                                )?;
                                Ok(pre.process(pano, 0.0)?)
                            })
                            .collect()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a render thread panicked"))
                .collect()
        });
        let mut k = b * BATCH;
        for part in images {
            for img in part? {
                let s = visited[k];
                let pose = Some(model.state_pose(s));
                let memory = bench.perception.memory_mut();
                let id = memory.insert(&img, pose)?;
                bench
                    .views
                    .append_unsynced(&ViewChange::Stored { id, pose }, memory)?;
                ensure(id == bench.map.observation_of(s), || {
                    format!(
                        "view {id} stored for state {s}, whose observation is {}",
                        bench.map.observation_of(s)
                    )
                })?;
                k += 1;
            }
        }
        bench.views.sync()?;
        if progress && (b + 1) % 10 == 0 {
            eprintln!("  {k} of {} views stored", visited.len());
        }
    }
    Ok(visited.len())
}

/// The frontier places of the new-place case: a state whose east site is free floor
/// without a state, and that site's position; nearest the middle row first.
fn frontier_pairs(model: &Model, map: &WarehouseMap) -> Vec<(StateId, [f64; 2])> {
    let mid = map.rows / 2;
    let mut v: Vec<(StateId, [f64; 2])> = (0..model.n_states() as StateId)
        .filter_map(|s| {
            let (c, r) = map.site_of(s);
            (c + 1 < map.cols && !map.is_shelf(c + 1, r) && map.state_at(c + 1, r).is_none())
                .then(|| (s, WarehouseMap::site_pose(c + 1, r)))
        })
        .collect();
    v.sort_by_key(|&(s, _)| (map.site_of(s).1 - mid).abs());
    v
}

/// Kidnap destinations: visited states beside a shelf row (no neighbour towards it) at
/// least a third of the floor away from `from`, farthest first.
fn kidnap_targets(model: &Model, map: &WarehouseMap, from: StateId) -> Vec<StateId> {
    let p = model.state_pose(from);
    let dist = |s: StateId| {
        let q = model.state_pose(s);
        (q[0] - p[0]).hypot(q[1] - p[1])
    };
    let floor = f64::from(map.cols) * SPACING;
    let mut v: Vec<StateId> = (0..model.n_states() as StateId)
        .filter(|&s| model.state_status(s) == StateStatus::Visited)
        .filter(|&s| {
            let (c, r) = map.site_of(s);
            // An aisle row beside a shelf row, away from the cross-aisles and the frontier.
            r % 4 == 1
                && map.is_shelf(c, r + 1)
                && (0..N_HEADINGS).step_by(2).all(|k| {
                    map.neighbour(s, k)
                        .is_none_or(|t| model.state_status(t) == StateStatus::Visited)
                })
        })
        .filter(|&s| dist(s) >= floor / 3.0)
        .collect();
    v.sort_by(|&a, &b| dist(b).total_cmp(&dist(a)).then(a.cmp(&b)));
    v.truncate(64);
    v
}

fn stats(
    case: &'static str,
    samples: &[Sample],
    outcomes: &[Outcome],
    states: usize,
    views: usize,
    per_state: f64,
    per_view: f64,
) -> CaseStats {
    let mut total: Vec<Duration> = samples.iter().map(|s| s.total).collect();
    total.sort_unstable();
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    CaseStats {
        case,
        states,
        views,
        median_us: us(percentile(&total, 0.5)),
        p99_us: us(percentile(&total, 0.99)),
        max_us: us(total.last().copied().unwrap_or_default()),
        samples: samples.len(),
        as_expected: if case == "compaction" {
            samples.len()
        } else {
            outcomes.iter().filter(|o| o.as_expected(case)).count()
        },
        perception_median_us: median_us(samples.iter().map(|s| s.perception).collect()),
        inference_median_us: median_us(samples.iter().map(|s| s.inference).collect()),
        persistence_median_us: median_us(samples.iter().map(|s| s.persistence).collect()),
        background_median_us: median_us(samples.iter().map(|s| s.background).collect()),
        start_median_us: median_us(samples.iter().map(|s| s.compaction_parts.0).collect()),
        finish_median_us: median_us(samples.iter().map(|s| s.compaction_parts.1).collect()),
        rss_bytes_per_state: per_state,
        rss_bytes_per_view: per_view,
        child_peak_bytes_per_state: {
            let mut peaks: Vec<u64> = samples.iter().filter_map(|s| s.child_peak).collect();
            peaks.sort_unstable();
            peaks
                .get(peaks.len() / 2)
                .map_or(0.0, |&m| m as f64 / states.max(1) as f64)
        },
        view_cache: 0,
    }
}

/// Builds the world and times the four cases (and the compaction).
pub fn measure_scale(cfg: &ScaleConfig) -> Result<ScaleReport, ScaleError> {
    let started = Instant::now();
    let profile = RobotProfile::builtin(ROBOT)?;
    let (dir, _tmp) = scale_dir(cfg)?;
    let say = |m: String| {
        if cfg.progress {
            eprintln!("{m}");
        }
    };
    for f in ["views.journal", "model.ckpt", "model.ckpt.journal"] {
        let _ = std::fs::remove_file(dir.join(f));
    }

    let BuiltWorld {
        mut bench,
        states,
        n_views,
        per_state,
        per_view,
        index_bytes_per_view,
        view_image_bytes,
        view_cache,
    } = build_world(cfg, &profile, &dir, &say)?;
    let build_time = started.elapsed();
    say(format!(
        "world built in {:.1} s; timing {} runs per case",
        build_time.as_secs_f64(),
        cfg.iterations
    ));

    let from = bench.map.current;
    let east = bench
        .map
        .neighbour(from, 0)
        .ok_or_else(|| ScaleError::Fixture("the start state has no east neighbour".into()))?;
    // The cases' move: where the node goes when a goal steers it to the east neighbour.
    // On the spread of a learnt map that may be another neighbour (at 100,516 states the
    // start state's planner takes the one at 60°).
    let (_, goal, _) = bench.try_prepare(from, bench.model.state_pose(east))?;
    let to = goal.target_state;
    ensure(
        (0..N_HEADINGS).any(|k| bench.map.neighbour(from, k) == Some(to)),
        || {
            format!(
                "steered to its east neighbour {east}, state {from} went to {to}, not a neighbour"
            )
        },
    )?;
    let mut cases: Vec<(&'static str, Vec<Sample>, Vec<Outcome>)> = Vec::new();
    let iterations = cfg.iterations.max(1);

    let (samples, outs) = time_arrival(&mut bench, from, to, iterations)?;
    cases.push(("arrival", samples, outs));
    let (samples, outs, kidnap_misses) = time_lost(&mut bench, from, to, iterations)?;
    for m in &kidnap_misses {
        say(m.clone());
    }
    cases.push(("lost", samples, outs));
    let (samples, outs) = time_goal(&mut bench, from, to, iterations)?;
    cases.push(("goal", samples, outs));
    let (samples, outs, recognised) = time_new_place(&mut bench, iterations)?;
    if recognised > 0 {
        say(format!(
            "new_place: {recognised} frontier place(s) skipped: perception matches their view with a stored one"
        ));
    }
    cases.insert(1, ("new_place", samples, outs));
    let compactions = time_compaction(&mut bench, from, iterations, STEPS_BETWEEN_COMPACTIONS)?;

    for (case, _, outs) in &cases {
        for (i, o) in outs
            .iter()
            .enumerate()
            .filter(|(_, o)| !o.as_expected(case))
            .take(3)
        {
            say(format!(
                "{case}: sample {i} did not do what the case says: {o:?}"
            ));
        }
    }
    let views_now = bench.perception.views();
    let mut lines: Vec<CaseStats> = cases
        .iter()
        .map(|(c, s, o)| stats(c, s, o, states, n_views, per_state, per_view))
        .collect();
    lines.push(stats(
        "compaction",
        &compactions,
        &[],
        states,
        views_now,
        per_state,
        per_view,
    ));
    for l in &mut lines {
        l.view_cache = view_cache;
    }
    Ok(ScaleReport {
        cases: lines,
        outcomes: cases.into_iter().map(|(c, _, o)| (c, o)).collect(),
        states,
        views: n_views,
        rss_bytes_per_state: per_state,
        rss_bytes_per_view: per_view,
        index_bytes_per_view,
        view_cache,
        view_image_bytes,
        build_time,
        dir,
        kidnap_misses,
    })
}

/// The folder of the run's files: `cfg.dir` (created), else a temporary one (kept alive
/// by the returned guard).
fn scale_dir(cfg: &ScaleConfig) -> Result<(PathBuf, Option<tempfile::TempDir>), ScaleError> {
    Ok(match &cfg.dir {
        Some(d) => {
            std::fs::create_dir_all(d)?;
            (d.clone(), None)
        }
        None => {
            let tmp = tempfile::Builder::new().prefix("aifnav-scale").tempdir()?;
            (tmp.path().to_path_buf(), Some(tmp))
        }
    })
}

/// The built world and what building it measured.
struct BuiltWorld {
    bench: Bench,
    states: usize,
    n_views: usize,
    per_state: f64,
    per_view: f64,
    index_bytes_per_view: usize,
    view_image_bytes: usize,
    view_cache: usize,
}

/// Builds the model, draws the world, opens the stores in `dir` and stores the views,
/// measuring the memory per state and per view.
fn build_world(
    cfg: &ScaleConfig,
    profile: &RobotProfile,
    dir: &Path,
    say: &dyn Fn(String),
) -> Result<BuiltWorld, ScaleError> {
    let rss0 = rss_bytes();
    let (model, map) = scale_model(profile.model.clone(), cfg.states, cfg.seed);
    let rss1 = rss_bytes();
    let states = model.n_states();
    say(format!(
        "{states} states ({} visited) on a {} × {} lattice; drawing the world",
        model.n_visited(),
        map.cols,
        map.rows
    ));
    let drawn = Drawn::new(&map, profile)?;
    let mut perception = PerceptionNode::new(profile)?;
    let view_cache = cfg
        .view_cache
        .unwrap_or(profile.perception.view_cache as usize);
    let (views, dropped) = ViewStore::open_on_disk(
        &dir.join("views.journal"),
        view_cache,
        perception.memory_mut(),
    )?;
    ensure(dropped.is_none(), || {
        "a fresh view journal had a damaged tail".to_string()
    })?;
    let ckpt = dir.join("model.ckpt");
    let (persist, restored, _) = Persistence::open(&ckpt, DEFAULT_COMPACTION, || {
        InferenceNode::with_model(model.clone())
    })?;
    drop(restored);
    let mut bench = Bench {
        profile: profile.clone(),
        map,
        model,
        drawn,
        perception,
        views,
        persist,
        pre: preprocessor(profile)?,
        clock: 1,
        rng: ChaCha8Rng::seed_from_u64(cfg.seed),
    };
    say(format!(
        "rendering and storing {} views",
        bench.model.n_visited()
    ));
    let rss2 = rss_bytes();
    let n_views = store_views(&mut bench, profile, cfg.progress)?;
    let rss3 = rss_bytes();
    let per_state = rss1.saturating_sub(rss0) as f64 / states as f64;
    let per_view = rss3.saturating_sub(rss2) as f64 / n_views.max(1) as f64;
    let index_bytes_per_view = bench.perception.memory().index_bytes_per_view();
    let view_image_bytes = bench.perception.memory().source_resident_bytes();
    Ok(BuiltWorld {
        bench,
        states,
        n_views,
        per_state,
        per_view,
        index_bytes_per_view,
        view_image_bytes,
        view_cache,
    })
}

/// (a) Times the arrival at a known place (`from` → `to`).
fn time_arrival(
    bench: &mut Bench,
    from: StateId,
    to: StateId,
    iterations: usize,
) -> Result<(Vec<Sample>, Vec<Outcome>), ScaleError> {
    let (mut samples, mut outs) = (Vec::new(), Vec::new());
    for _ in 0..iterations {
        let (mut node, goal, here) = bench.prepare(from, to)?;
        let before = bench.before(&node);
        let at = bench.jitter(bench.model.state_pose(to), here.yaw);
        let (obs, belief, _, s) = bench.step(
            &mut node,
            &goal,
            MotionOutcome::Reached,
            At {
                truth: at,
                odom: at,
            },
            SPACING,
        )?;
        samples.push(s);
        outs.push(bench.outcome(&node, &obs, &belief, (bench.view_of(to), to), before));
    }
    Ok((samples, outs))
}

/// The samples and outcomes of the lost case, and why kidnapped places' views were not
/// found (where they were not).
type LostTimings = (Vec<Sample>, Vec<Outcome>, Vec<String>);

/// (c) Times a kidnapping to a far place: the kidnapped step and the next (lost) one;
/// also returns why the views of the kidnapped places were not found, if they were not.
fn time_lost(
    bench: &mut Bench,
    from: StateId,
    to: StateId,
    iterations: usize,
) -> Result<LostTimings, ScaleError> {
    let targets = kidnap_targets(&bench.model, &bench.map, to);
    ensure(!targets.is_empty(), || {
        "no far kidnapping target on this floor".to_string()
    })?;
    let (mut samples, mut outs) = (Vec::new(), Vec::new());
    let mut kidnap_misses = Vec::new();
    for i in 0..iterations {
        let t = targets[i % targets.len()];
        let (mut node, goal, here) = bench.prepare(from, to)?;
        let q = bench.model.state_pose(to);
        let odom = Pose2::new(q[0], q[1], here.yaw);
        let truth = bench.jitter(bench.model.state_pose(t), here.yaw);
        let at = At { truth, odom };
        if let Some(why) = bench.diagnose_kidnap(&truth, &odom, bench.view_of(t))? {
            kidnap_misses.push(format!("lost: run {i}, kidnapped to state {t}: {why}"));
        }
        let before = bench.before(&node);
        let (obs, belief, next, s) =
            bench.step(&mut node, &goal, MotionOutcome::Reached, at, SPACING)?;
        samples.push(s);
        let mut o = bench.outcome(&node, &obs, &belief, (bench.view_of(t), t), before);
        o.expect_lost = true;
        outs.push(o);
        // The robot did not move (its decision while lost is not carried out).
        let before = bench.before(&node);
        let (obs, belief, _, s) = bench.step(&mut node, &next, MotionOutcome::Blocked, at, 0.0)?;
        samples.push(s);
        outs.push(bench.outcome(&node, &obs, &belief, (bench.view_of(t), t), before));
    }
    Ok((samples, outs, kidnap_misses))
}

/// (d) Times a goal set far away (the visited state farthest from `to`), then the
/// arrival step.
fn time_goal(
    bench: &mut Bench,
    from: StateId,
    to: StateId,
    iterations: usize,
) -> Result<(Vec<Sample>, Vec<Outcome>), ScaleError> {
    let pq = bench.model.state_pose(to);
    let far = (0..bench.model.n_states() as StateId)
        .filter(|&s| bench.model.state_status(s) == StateStatus::Visited)
        .max_by(|&a, &b| {
            let d = |s: StateId| {
                let p = bench.model.state_pose(s);
                (p[0] - pq[0]).hypot(p[1] - pq[1])
            };
            d(a).total_cmp(&d(b)).then(b.cmp(&a))
        })
        .expect("visited states");
    let fp = bench.model.state_pose(far);
    let (mut samples, mut outs) = (Vec::new(), Vec::new());
    for _ in 0..iterations {
        let (mut node, goal, here) = bench.prepare(from, to)?;
        let before = bench.before(&node);
        let t0 = Instant::now();
        let reply = node.on_goal_request(&GoalRequest::pose(fp[0], fp[1], 0.75));
        bench.persist.record(&mut node)?;
        let request = t0.elapsed();
        ensure(
            reply.status() == Ok(aifnav_messages::GoalStatus::Accepted),
            || format!("goal request refused: {}", reply.reason()),
        )?;
        let at = bench.jitter(pq, here.yaw);
        let (obs, belief, next, mut s) = bench.step(
            &mut node,
            &goal,
            MotionOutcome::Reached,
            At {
                truth: at,
                odom: at,
            },
            SPACING,
        )?;
        s.total += request;
        s.persistence += request;
        samples.push(s);
        let mut o = bench.outcome(&node, &obs, &belief, (bench.view_of(to), to), before);
        let d = |x: f64, y: f64| (x - fp[0]).hypot(y - fp[1]);
        o.toward_goal = d(next.x, next.y) < d(at.x, at.y);
        outs.push(o);
    }
    Ok((samples, outs))
}

/// (b) Times the arrival at a new place at the frontier: last, so that the other cases
/// see only the world's views; also returns how many frontier places perception took for
/// a stored view (skipped).
fn time_new_place(
    bench: &mut Bench,
    iterations: usize,
) -> Result<(Vec<Sample>, Vec<Outcome>, usize), ScaleError> {
    let pairs = frontier_pairs(&bench.model, &bench.map);
    let (mut samples, mut outs) = (Vec::new(), Vec::new());
    let known = bench.model.n_states() as StateId;
    let mut recognised = 0usize;
    for &(f, site) in &pairs {
        if samples.len() == iterations {
            break;
        }
        let (mut node, goal, here) = bench.try_prepare(f, site)?;
        let g = goal.target_state;
        if g < known {
            // The planner went to a known place: another frontier place.
            continue;
        }
        let at = bench.jitter([goal.x, goal.y], here.yaw);
        if bench.recognised(&at)? {
            // Perception would take it for a stored view (a look-alike): not new to it.
            recognised += 1;
            continue;
        }
        let before = bench.before(&node);
        let (obs, belief, _, s) = bench.step(
            &mut node,
            &goal,
            MotionOutcome::Reached,
            At {
                truth: at,
                odom: at,
            },
            SPACING,
        )?;
        samples.push(s);
        outs.push(bench.outcome(&node, &obs, &belief, (None, g), before));
    }
    Ok((samples, outs, recognised))
}

/// Steps a node runs between two compactions (its policy's interval).
const STEPS_BETWEEN_COMPACTIONS: usize = DEFAULT_COMPACTION.every as usize;

/// Times the compaction (outside the step: after the goal is published, every 1,000
/// entries), at most 3 times: what the node's loop pays (starting it: the entries
/// recorded and the process forked; finishing it: the journal restarted) and, apart, its
/// child's time and peak memory. Before each compaction the node runs the 1,000 steps a node runs between two, untimed: each arrives where
/// the node decided to go and perceives the place (new places, growth and learning, as
/// exploring); `steps` is that walk's length.
fn time_compaction(
    bench: &mut Bench,
    from: StateId,
    iterations: usize,
    steps: usize,
) -> Result<Vec<Sample>, ScaleError> {
    let mut node = bench.node(from);
    let p = bench.model.state_pose(from);
    let here = Pose2::new(p[0], p[1], 0.0);
    let (obs, _, _) = bench.perceive(At {
        truth: here,
        odom: here,
    })?;
    let (mut goal, belief) = node.on_observation(&obs, bench.tick())?;
    bench.persist.record(&mut node)?;
    bench.perception.on_belief(&belief);
    let mut at = here;
    (0..iterations.min(3))
        .map(|_| -> Result<Sample, ScaleError> {
            for _ in 0..steps {
                let (dx, dy) = (goal.x - at.x, goal.y - at.y);
                let yaw = if dx.hypot(dy) > 1e-6 {
                    dy.atan2(dx)
                } else {
                    at.yaw
                };
                let to = Pose2::new(goal.x, goal.y, yaw);
                let (_, _, next, _) = bench.step(
                    &mut node,
                    &goal,
                    MotionOutcome::Reached,
                    At {
                        truth: to,
                        odom: to,
                    },
                    dx.hypot(dy),
                )?;
                (goal, at) = (next, to);
            }
            let t0 = Instant::now();
            bench.persist.start_background(&mut node)?;
            let start = t0.elapsed();
            while bench.persist.background_running()? {
                std::thread::sleep(Duration::from_micros(200));
            }
            let t1 = Instant::now();
            let done = bench
                .persist
                .finish_background()?
                .ok_or_else(|| ScaleError::Fixture("no compaction was running".into()))?;
            let finish = t1.elapsed();
            let d = start + finish;
            Ok(Sample {
                total: d,
                persistence: d,
                background: done.child,
                child_peak: done.child_peak_growth,
                compaction_parts: (start, finish),
                ..Sample::default()
            })
        })
        .collect::<Result<_, ScaleError>>()
}

/// The report as a text table.
pub fn table(r: &ScaleReport) -> String {
    let ms = |us: f64| us / 1000.0;
    let mut s = format!(
        "{} states, {} views (world built in {:.1} s); resident memory {:.0} B per state, {:.0} B per view ({} B of it the global index, {:.0} B the cache of {} full views on disk)\n",
        r.states,
        r.views,
        r.build_time.as_secs_f64(),
        r.rss_bytes_per_state,
        r.rss_bytes_per_view,
        r.index_bytes_per_view,
        r.view_image_bytes as f64 / r.views.max(1) as f64,
        r.view_cache
    );
    s += "case        samples  as expected  median ms  p99 ms  max ms  perception  inference  persistence (medians, ms)  compaction child\n";
    for c in &r.cases {
        s += &format!(
            "{:<11} {:>7}  {:>11}  {:>9.2}  {:>6.2}  {:>6.2}  {:>10.2}  {:>9.2}  {:>11.2}{}\n",
            c.case,
            c.samples,
            c.as_expected,
            ms(c.median_us),
            ms(c.p99_us),
            ms(c.max_us),
            ms(c.perception_median_us),
            ms(c.inference_median_us),
            ms(c.persistence_median_us),
            if c.case == "compaction" {
                format!(
                    "  {:>24.2}  (in the loop: start {:.2}, finish {:.2}; the child's peak {:.0} B per state)",
                    ms(c.background_median_us),
                    ms(c.start_median_us),
                    ms(c.finish_median_us),
                    c.child_peak_bytes_per_state
                )
            } else {
                String::new()
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the benchmark at 200 states and checks that every case did what it says.
    #[test]
    fn every_case_does_what_it_says() {
        let dir = tempfile::tempdir().unwrap();
        let r = measure_scale(&ScaleConfig {
            states: 200,
            iterations: 4,
            seed: 3,
            dir: Some(dir.path().to_path_buf()),
            progress: false,
            // Far fewer than the views: the matches read views from the journal.
            view_cache: Some(16),
        })
        .unwrap();
        for (case, outs) in &r.outcomes {
            for o in outs {
                eprintln!("{case}: {o:?}");
            }
        }
        assert!((100..=300).contains(&r.states), "{} states", r.states);
        assert_eq!(r.views, r.states, "one view per place");
        // Every view on disk, a full cache of 16 in memory.
        assert_eq!((r.view_cache, r.view_image_bytes), (16, 16 * 64 * 256));
        let first = &r.outcomes("arrival")[0];
        assert!(
            first.view_journal.0 >= (r.views * 64 * 256) as u64,
            "{first:?}"
        );
        let names: Vec<&str> = r.cases.iter().map(|c| c.case).collect();
        assert_eq!(
            names,
            ["arrival", "new_place", "lost", "goal", "compaction"]
        );
        for c in &r.cases {
            assert!(c.samples > 0, "{c:?}");
            assert_eq!(c.as_expected, c.samples, "{c:?}");
            assert!(c.median_us > 0.0 && c.median_us <= c.p99_us && c.p99_us <= c.max_us);
            assert_eq!(
                (c.states, c.rss_bytes_per_view),
                (r.states, r.rss_bytes_per_view)
            );
        }
        // An entry (and its fdatasync) per step in the step journal.
        let journaled = |o: &Outcome| o.step_journal.1 > o.step_journal.0;

        // Arrival: the place's own view, the place believed, nothing added.
        let a = r.outcomes("arrival");
        assert_eq!(a.len(), 4);
        for o in a {
            assert_eq!(Some(o.view), o.expected_view, "{o:?}");
            assert!(!o.new_view && o.views_after == o.views_before, "{o:?}");
            assert_eq!(o.state, o.expected_state, "{o:?}");
            assert_eq!(o.mode, Mode::Explore, "{o:?}");
            assert_eq!(o.view_journal.0, o.view_journal.1, "{o:?}");
            assert!(journaled(o), "{o:?}");
        }

        // New place: a new view (the next id), journaled; the new (imagined) state
        // visited; the map grew.
        let n = r.outcomes("new_place");
        assert!(!n.is_empty());
        for o in n {
            assert!(o.new_view, "{o:?}");
            assert_eq!(o.view as usize, o.views_before, "{o:?}");
            assert_eq!(o.views_after, o.views_before + 1, "{o:?}");
            assert!(o.view_journal.1 > o.view_journal.0 + 64 * 256, "{o:?}");
            assert_eq!(o.state, o.expected_state, "{o:?}");
            assert_eq!(o.expected_status, StateStatus::Visited, "{o:?}");
            assert!(o.states_after > o.states_before, "{o:?}");
            assert!(journaled(o), "{o:?}");
        }

        // Lost: kidnapped (the view of the far place found globally, lost), then
        // relocalised on that place.
        let l = r.outcomes("lost");
        assert_eq!(l.len(), 8);
        for pair in l.chunks(2) {
            let (k, next) = (&pair[0], &pair[1]);
            assert_eq!(Some(k.view), k.expected_view, "{k:?}");
            assert_eq!(k.mode, Mode::Lost, "{k:?}");
            assert_eq!(Some(next.view), next.expected_view, "{next:?}");
            assert_ne!(next.mode, Mode::Lost, "{next:?}");
            assert_eq!(next.state, next.expected_state, "{next:?}");
            assert!(!k.new_view && !next.new_view);
            assert!(journaled(k) && journaled(next));
        }

        // Goal: the far goal held, goal mode, the step journaled.
        for o in r.outcomes("goal") {
            assert_eq!(o.mode, Mode::Goal, "{o:?}");
            assert!(o.goal.and_then(|g| g.pose).is_some(), "{o:?}");
            assert_eq!(o.state, o.expected_state, "{o:?}");
            assert!(journaled(o), "{o:?}");
        }

        // The table and the JSON lines.
        let t = table(&r);
        assert!(t.contains("new_place") && t.contains("B per view"), "{t}");
        let v = serde_json::to_value(&r.cases[2]).unwrap();
        for k in ["case", "states", "views", "median_us", "p99_us", "max_us"] {
            assert!(v.get(k).is_some(), "{k} missing from {v}");
        }
    }

    #[test]
    fn rss_is_read() {
        assert!(rss_bytes() > 1 << 20);
    }
}
