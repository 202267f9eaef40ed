//! View memory and matching (SPEC §9): working images → discrete observation ids.
//!
//! Each id owns one stored view (the first image that got it) and, when known, the
//! position where it was stored. [`ViewMemory::match_view`] compares a new view with the
//! stored ones by shift-tolerant SSIM ([`crate::core::ssim`](mod@crate::core::ssim)):
//!
//! 1. **local**: the views stored within `local_radius` of the predicted position,
//!    found through a uniform grid (cell = `local_radius`): the nearest first, then the
//!    others nearest first by global descriptor, at most `local_candidates` in all (where
//!    the robot has stood many times there are dozens of views within the radius; the
//!    ones not compared stay open to the global pass);
//! 2. **global**: the other views, only when the agent is lost or no local view
//!    reaches `match_threshold` (the latter can be turned off: `global_fallback`).
//!    [`GlobalSearch::Indexed`] (default) compares only the `candidates` views nearest
//!    to the query in the [`GlobalIndex`] of shift-invariant descriptors
//!    ([`crate::core::index`]), nearest first: a view that matches nothing costs that many SSIMs
//!    plus a scan of the descriptors. [`GlobalSearch::Exhaustive`] compares all of
//!    them, in the order of their global mean/std distance to the query (a cheap
//!    statistic), so that a good match is usually met early and raises the bar for the
//!    others.
//!
//! The best score `>= match_threshold` gives that id; otherwise the view gets the next
//! id (0, 1, 2, … in order of creation) and is stored ([`ViewMemory::lookup`] does the
//! same search without storing). In the common case (not lost, a
//! view of this place is stored nearby) the cost depends on the number of views near the
//! predicted pose, not on the size of the memory.
//!
//! # Where the full views are
//!
//! The memory keeps in memory, per view, only what picks the candidates: its global
//! descriptor ([`ViewMemory::index_bytes_per_view`]), its position, and the mean and
//! standard deviation of its pixels. The full working image of each candidate is asked
//! of the memory's [`ViewSource`] right before it is compared ([`Access::Keep`] for a
//! match, [`Access::Peek`] for a [`ViewMemory::lookup`], which changes nothing), and
//! given to it when a view is stored. The default source, [`InMemoryViews`], keeps every
//! image; the process layer supplies one that reads them from disk
//! ([`crate::store::JournalViews`]) with [`ViewMemory::set_view_source`]. The source
//! changes where the pixels come from, never the answers: the ids and scores are the
//! same whichever source holds the same views.
//!
//! With `prune` on (default), a comparison stops as soon as it provably cannot beat
//! `max(match_threshold, best so far)` ([`SsimScratch::best_shift_at_least`]): the
//! matched id and its score are exact; only the reported best score of an unmatched view
//! is affected (see [`MatchResult::best_similarity`]).

use std::sync::atomic::{AtomicUsize, Ordering};

use rustc_hash::FxHashMap;

use crate::core::error::{PerceptionError, Result};
use crate::core::gray::GrayImage;
use crate::core::index::{self, Describer, GlobalIndex};
use crate::core::rotation::Profiles;
use crate::core::ssim::{PreparedView, ShiftMatch, SsimParams, SsimScratch};
use crate::core::views::{Access, InMemoryViews, ViewSource};

pub use crate::core::views::ViewId;

/// Matching parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatcherConfig {
    /// SSIM at or above which a view is recognised (default 0.7).
    pub match_threshold: f64,
    /// Radius around the predicted position searched first, metres (default 1.5; a few
    /// times the state spacing plus the expected drift).
    pub local_radius: f64,
    /// Views the local pass compares at most (default [`DEFAULT_LOCAL_CANDIDATES`], at
    /// least 1): the nearest by position, then the others within `local_radius` nearest
    /// to the query's global descriptor ([`crate::core::index`]), ties by position.
    pub local_candidates: usize,
    /// Circular column shifts tried, ± columns (default 8 = ±11.25° at 256 columns); see
    /// [`shift_for_yaw_tolerance`].
    pub max_shift: usize,
    /// Exact early termination of hopeless comparisons (default on).
    pub prune: bool,
    /// Search all views when no local view matches (default on, SPEC §9: this is what
    /// reveals a kidnapping). Off: the global pass runs only when `lost`, and a new place
    /// costs only its local comparisons.
    pub global_fallback: bool,
    /// How the global pass picks the views it compares (default
    /// [`GlobalSearch::Indexed`] with [`DEFAULT_GLOBAL_CANDIDATES`]).
    pub global: GlobalSearch,
    /// SSIM constants (default [`SsimParams::U8`]).
    pub ssim: SsimParams,
    /// Threads that compare candidates side by side (default 2, at least 1; 1 compares
    /// them on the caller's thread): the local pass's after the nearest (compared first,
    /// on its own: at a known place it is usually the match), and the indexed global
    /// pass's; also the threads of the global index's descriptor scan (from
    /// [`crate::core::index::PARALLEL_SCAN_MIN`] views). The answer and the work counted
    /// do not depend on it: the candidates of a batch are compared against the same bar
    /// (the threshold, or the best score before the batch if higher), each thread taking
    /// the next candidate not yet taken, then the results are taken in candidate order.
    pub compare_threads: usize,
}

/// Views the local pass compares at most, by default. Measured on two 2,000-step runs of
/// the 3.5 m lidar (the shipped warehouse, where 36 views lie within the radius on
/// average, and nav2_bringup's warehouse), the best local view was among the nearest by
/// position plus the 15 nearest by descriptor in all 1,251 local matches (among 12 in
/// all but 2), and among the 16 nearest by position alone in all but 17.
pub const DEFAULT_LOCAL_CANDIDATES: usize = 16;

/// Candidates of the global pass by default. Each costs one SSIM shift search (on
/// rendered panoramas the pruning rarely stops one early: flat floor and wall regions keep
/// the score near the threshold), so K bounds the cost of an unmatched view. The recall
/// test (`tests/global_index.rs`) finds the exhaustive search's answer on every query of
/// its photograph set from 8 candidates and of its rendered-panorama set from 32; at 16 it
/// misses 1 of 858 rendered lookups, a look-alike scoring just above `match_threshold`.
pub const DEFAULT_GLOBAL_CANDIDATES: usize = 16;

/// The views the global pass compares by SSIM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GlobalSearch {
    /// Every view not compared by the local pass (cost grows with the memory).
    Exhaustive,
    /// The `candidates` views nearest to the query's descriptor in the global index
    /// (≥ 1): bounded SSIM cost.
    Indexed { candidates: usize },
}

impl Default for MatcherConfig {
    fn default() -> Self {
        Self {
            match_threshold: 0.7,
            local_radius: 1.5,
            local_candidates: DEFAULT_LOCAL_CANDIDATES,
            max_shift: 8,
            prune: true,
            global_fallback: true,
            global: GlobalSearch::Indexed {
                candidates: DEFAULT_GLOBAL_CANDIDATES,
            },
            ssim: SsimParams::U8,
            compare_threads: 2,
        }
    }
}

/// Columns needed to cover a yaw error of `yaw_tolerance` radians at `width` columns per
/// turn (rounded up).
pub fn shift_for_yaw_tolerance(yaw_tolerance: f64, width: usize) -> usize {
    (yaw_tolerance.abs() * width as f64 / std::f64::consts::TAU).ceil() as usize
}

fn check_global(global: GlobalSearch) -> Result<()> {
    if global == (GlobalSearch::Indexed { candidates: 0 }) {
        return Err(PerceptionError::param(
            "global.candidates",
            0,
            "must be >= 1",
        ));
    }
    Ok(())
}

/// Work done by one match.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MatchStats {
    /// Stored views within `local_radius` of the predicted position.
    pub local_candidates: usize,
    /// Whether the global pass ran.
    pub global_search: bool,
    /// Views compared (local + global).
    pub comparisons: usize,
    /// Comparisons abandoned early (every shift provably below the bar).
    pub pruned: usize,
    /// SSIM windows evaluated, all shifts and views together.
    pub windows: u64,
}

/// Outcome of [`ViewMemory::lookup`]: the best stored view, without storing anything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lookup {
    /// The matched view (best score `>= match_threshold`), `None` if no view matches.
    pub id: Option<ViewId>,
    /// As [`MatchResult::best_similarity`].
    pub best_similarity: Option<f64>,
    /// As [`MatchResult::shift`].
    pub shift: i32,
    pub stats: MatchStats,
}

/// Outcome of [`ViewMemory::match_view`] / [`ViewMemory::register_goal`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchResult {
    /// The observation id: the matched view's, or the new one.
    pub id: ViewId,
    /// A new id was created and the view stored.
    pub is_new: bool,
    /// A stored view without a position (a goal view, or one stored while lost) got its
    /// first position, the predicted pose of this match.
    pub located: bool,
    /// The best SSIM evaluated in full. Exact when `is_new` is false (the matched score)
    /// or pruning is off. With pruning and a new view it is the best of the comparisons
    /// that were not abandoned, `None` if all were (all below the threshold) or nothing
    /// was compared (empty memory).
    pub best_similarity: Option<f64>,
    /// Column shift of the best match ([`ShiftMatch::shift`]: the stored view rolled by
    /// `shift` columns aligns with the query), 0 if none.
    pub shift: i32,
    pub stats: MatchStats,
}

/// What the memory keeps of a stored view (its image is in the [`ViewSource`]).
#[derive(Clone, Copy)]
struct Stored {
    pose: Option<[f64; 2]>,
    mean: f32,
    std: f32,
}

type Cell = (i64, i64);

/// Coarse headings searched per candidate while lost ([`crate::core::rotation`]): each adds at most
/// one `±max_shift` SSIM search.
const PROPOSALS: usize = 3;

/// All stored views' ids and positions, the spatial index over them, the global
/// descriptor index ([`ViewMemory::index_bytes_per_view`] bytes per view) and the
/// [`ViewSource`] holding their images.
pub struct ViewMemory {
    cfg: MatcherConfig,
    width: usize,
    height: usize,
    /// Index = id.
    views: Vec<Stored>,
    /// The full images, index = id.
    source: Box<dyn ViewSource>,
    grid: FxHashMap<Cell, Vec<ViewId>>,
    /// Descriptor of every view, index = id.
    index: GlobalIndex,
    describer: Describer,
    /// The query's descriptor (`described`: computed for the current search), and the
    /// global candidates (distance, id).
    descriptor: Vec<u8>,
    described: bool,
    candidates: Vec<(u32, ViewId)>,
    scratch: SsimScratch,
    /// One more scratch per extra thread of `compare_threads`.
    workers: Vec<SsimScratch>,
    /// The images of the candidates compared side by side, and their results (score,
    /// windows evaluated).
    fetched: Vec<GrayImage>,
    results: Vec<(Option<ShiftMatch>, u64)>,
    query: PreparedView,
    /// Whether the current search is for a query facing any way (the agent lost): each
    /// candidate is then searched round the coarse headings [`crate::core::rotation`] proposes, from
    /// the query's profiles and the candidate's, `centres[k]` for the `k`-th fetched.
    any_heading: bool,
    query_profiles: Profiles,
    view_profiles: Profiles,
    centres: Vec<Vec<i32>>,
    /// Reused buffers: local candidates (distance², id) and their ranking by descriptor
    /// (descriptor distance, distance², id), global order (key, id), and per-view marks
    /// of the current match.
    local: Vec<(f64, ViewId)>,
    ranked: Vec<(u32, f64, ViewId)>,
    order: Vec<(f32, ViewId)>,
    mark: Vec<u32>,
    generation: u32,
}

impl std::fmt::Debug for ViewMemory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewMemory")
            .field("cfg", &self.cfg)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("views", &self.views.len())
            .finish_non_exhaustive()
    }
}

impl ViewMemory {
    /// An empty memory for working images of `width × height` (at least 7×7).
    pub fn new(cfg: MatcherConfig, width: usize, height: usize) -> Result<Self> {
        if !(cfg.match_threshold.is_finite() && (-1.0..=1.0).contains(&cfg.match_threshold)) {
            return Err(PerceptionError::param(
                "match_threshold",
                cfg.match_threshold,
                "must be in [-1, 1]",
            ));
        }
        if !(cfg.local_radius.is_finite() && cfg.local_radius > 0.0) {
            return Err(PerceptionError::param(
                "local_radius",
                cfg.local_radius,
                "must be finite and > 0",
            ));
        }
        check_global(cfg.global)?;
        if cfg.local_candidates == 0 {
            return Err(PerceptionError::param(
                "local_candidates",
                cfg.local_candidates,
                "must be >= 1",
            ));
        }
        if cfg.compare_threads == 0 {
            return Err(PerceptionError::param(
                "compare_threads",
                cfg.compare_threads,
                "must be >= 1",
            ));
        }
        // Validates the size against the SSIM window.
        PreparedView::new(&GrayImage::filled(width, height, 0)?)?;
        let describer = Describer::new(width, height)?;
        let mut index = GlobalIndex::new(describer.len())?;
        index.set_threads(cfg.compare_threads)?;
        Ok(Self {
            cfg,
            width,
            height,
            views: Vec::new(),
            source: Box::new(InMemoryViews::default()),
            grid: FxHashMap::default(),
            index,
            describer,
            descriptor: Vec::new(),
            described: false,
            candidates: Vec::new(),
            scratch: SsimScratch::new(cfg.ssim)?,
            workers: (1..cfg.compare_threads)
                .map(|_| SsimScratch::new(cfg.ssim))
                .collect::<Result<_>>()?,
            fetched: Vec::new(),
            results: Vec::new(),
            query: PreparedView::default(),
            any_heading: false,
            query_profiles: Profiles::default(),
            view_profiles: Profiles::default(),
            centres: Vec::new(),
            local: Vec::new(),
            ranked: Vec::new(),
            order: Vec::new(),
            mark: Vec::new(),
            generation: 0,
        })
    }

    pub fn config(&self) -> &MatcherConfig {
        &self.cfg
    }
    /// Width and height of the working images it stores.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    /// Number of ids (= stored views).
    pub fn len(&self) -> usize {
        self.views.len()
    }
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }
    /// Changes how the global pass picks its views (e.g. to compare with the exhaustive
    /// search); the index is kept in both modes.
    pub fn set_global_search(&mut self, global: GlobalSearch) -> Result<()> {
        check_global(global)?;
        self.cfg.global = global;
        Ok(())
    }
    /// Bytes of the global index per stored view (its descriptor).
    pub fn index_bytes_per_view(&self) -> usize {
        self.index.bytes_per_view()
    }
    /// Replaces the source of the full views ([`InMemoryViews`] by default), while the
    /// memory is empty (refused otherwise: the new source would lack the stored views).
    pub fn set_view_source(&mut self, source: Box<dyn ViewSource>) -> Result<()> {
        if !self.is_empty() {
            return Err(PerceptionError::param(
                "view source",
                format!("{} stored views", self.len()),
                "the source can only be replaced while the memory is empty",
            ));
        }
        self.source = source;
        Ok(())
    }
    /// Bytes of images the view source holds in memory ([`ViewSource::resident_bytes`]).
    pub fn source_resident_bytes(&self) -> usize {
        self.source.resident_bytes()
    }
    /// The stored view of `id` (`None` if no such view), from the view source
    /// ([`Access::Peek`]: a cache is left as it is).
    pub fn view(&mut self, id: ViewId) -> Result<Option<&GrayImage>> {
        if id as usize >= self.views.len() {
            return Ok(None);
        }
        self.source
            .get(id, Access::Peek)
            .map(Some)
            .map_err(|error| PerceptionError::ViewSource { id, error })
    }
    /// Tells the view source where the process layer keeps view `id` durably
    /// ([`ViewSource::persisted`]; e.g. the offset of its journal record).
    pub fn persisted(&mut self, id: ViewId, location: u64) -> Result<()> {
        if id as usize >= self.views.len() {
            return Err(PerceptionError::param("view id", id, "no such stored view"));
        }
        self.source
            .persisted(id, location)
            .map_err(|error| PerceptionError::ViewSource { id, error })
    }
    /// Where the view of `id` was stored (`None` for a goal view not yet seen, or a view
    /// stored while lost).
    pub fn pose(&self, id: ViewId) -> Option<[f64; 2]> {
        self.views.get(id as usize).and_then(|s| s.pose)
    }

    /// Matches `view` (a working image) seen at `predicted_pose` (`[x, y]`, metres,
    /// odometry frame). `lost`: skip the local pass and search the views globally, each
    /// at any heading (round the [`crate::core::rotation`] proposals: a robot carried elsewhere faces
    /// a way its odometry does not know; the match's shift then measures that turn); a
    /// new view stored while lost gets no position (it gets one the first time it is
    /// matched while not lost).
    pub fn match_view(
        &mut self,
        view: &GrayImage,
        predicted_pose: [f64; 2],
        lost: bool,
    ) -> Result<MatchResult> {
        if !(predicted_pose[0].is_finite() && predicted_pose[1].is_finite()) {
            return Err(PerceptionError::param(
                "predicted_pose",
                format!("{predicted_pose:?}"),
                "must be finite",
            ));
        }
        self.match_impl(view, (!lost).then_some(predicted_pose), lost)
    }

    /// The search of [`ViewMemory::match_view`] without its effects: which stored view
    /// `view` matches, from `predicted_pose` (`None`: as if lost, every view is
    /// considered). Nothing is stored, no position is assigned, and the view source is
    /// read with [`Access::Peek`] (a cache is left as it is).
    pub fn lookup(&mut self, view: &GrayImage, predicted_pose: Option<[f64; 2]>) -> Result<Lookup> {
        if let Some(p) = predicted_pose
            && !(p[0].is_finite() && p[1].is_finite())
        {
            return Err(PerceptionError::param(
                "predicted_pose",
                format!("{p:?}"),
                "must be finite",
            ));
        }
        let (best, stats) = self.search(view, predicted_pose, false, Access::Peek)?;
        let threshold = self.cfg.match_threshold;
        Ok(Lookup {
            id: best.filter(|(m, _)| m.score >= threshold).map(|(_, id)| id),
            best_similarity: best.map(|(m, _)| m.score),
            shift: best.map_or(0, |(m, _)| m.shift),
            stats,
        })
    }

    /// Registers a goal view (a panorama given by the user, preprocessed to the working
    /// size): if it matches a stored view (all views are searched) its id is returned,
    /// otherwise it gets a new id and is stored without a position; it gets the robot's
    /// position the first time an observation matches it.
    pub fn register_goal(&mut self, view: &GrayImage) -> Result<MatchResult> {
        self.match_impl(view, None, false)
    }

    /// Stores `view` under a new id without matching (e.g. restoring a saved memory).
    pub fn insert(&mut self, view: &GrayImage, pose: Option<[f64; 2]>) -> Result<ViewId> {
        self.check_size(view)?;
        if let Some(p) = pose
            && !(p[0].is_finite() && p[1].is_finite())
        {
            return Err(PerceptionError::param(
                "pose",
                format!("{p:?}"),
                "must be finite",
            ));
        }
        self.described = false;
        Ok(self.store(view, pose))
    }

    /// Gives view `id`, stored without a position, its first position (what a match
    /// does, see [`MatchResult::located`]; e.g. replaying a saved memory). Refused if
    /// `id` is not stored, already has a position, or `pose` is not finite.
    pub fn locate(&mut self, id: ViewId, pose: [f64; 2]) -> Result<()> {
        if !(pose[0].is_finite() && pose[1].is_finite()) {
            return Err(PerceptionError::param(
                "pose",
                format!("{pose:?}"),
                "must be finite",
            ));
        }
        match self.views.get(id as usize) {
            None => Err(PerceptionError::param("view id", id, "no such stored view")),
            Some(v) if v.pose.is_some() => Err(PerceptionError::param(
                "view id",
                id,
                "the view already has a position",
            )),
            Some(_) => {
                self.set_pose(id, pose);
                Ok(())
            }
        }
    }

    fn set_pose(&mut self, id: ViewId, p: [f64; 2]) {
        self.views[id as usize].pose = Some(p);
        let cell = self.cell(p);
        self.grid.entry(cell).or_default().push(id);
    }

    fn check_size(&self, view: &GrayImage) -> Result<()> {
        if (view.width(), view.height()) != (self.width, self.height) {
            return Err(PerceptionError::SizeMismatch {
                a_width: self.width,
                a_height: self.height,
                b_width: view.width(),
                b_height: view.height(),
            });
        }
        Ok(())
    }

    fn cell(&self, p: [f64; 2]) -> Cell {
        let r = self.cfg.local_radius;
        ((p[0] / r).floor() as i64, (p[1] / r).floor() as i64)
    }

    fn store(&mut self, view: &GrayImage, pose: Option<[f64; 2]>) -> ViewId {
        let id = ViewId::try_from(self.views.len()).expect("fewer than 2^32 views");
        // The search that found no match may have described it already.
        self.describe(view).expect("sizes checked on entry");
        let index_id = self
            .index
            .push(&self.descriptor)
            .expect("descriptor of the index's length");
        debug_assert_eq!(index_id, id);
        let (mean, std) = view.mean_std();
        self.source.put(id, view);
        self.views.push(Stored {
            pose,
            mean: mean as f32,
            std: std as f32,
        });
        self.mark.push(0);
        if let Some(p) = pose {
            self.grid.entry(self.cell(p)).or_default().push(id);
        }
        id
    }

    /// The score a comparison must reach to matter, given the best so far: the
    /// threshold, or the best score if higher (no bar without pruning).
    fn bar(&self, best: Option<(ShiftMatch, ViewId)>) -> f64 {
        if self.cfg.prune {
            best.map_or(self.cfg.match_threshold, |(b, _)| {
                b.score.max(self.cfg.match_threshold)
            })
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Takes one comparison's result into `best` and `stats`, as candidates are taken one
    /// after the other: a later one replaces the best only with a strictly higher score.
    fn take(
        r: Option<ShiftMatch>,
        id: ViewId,
        windows: u64,
        best: &mut Option<(ShiftMatch, ViewId)>,
        stats: &mut MatchStats,
    ) {
        stats.comparisons += 1;
        stats.windows += windows;
        match r {
            Some(m) if best.is_none_or(|(b, _)| m.score > b.score) => *best = Some((m, id)),
            Some(_) => {}
            None => stats.pruned += 1,
        }
    }

    /// Compares the prepared query with view `id`; updates `best`.
    fn compare(
        &mut self,
        id: ViewId,
        access: Access,
        best: &mut Option<(ShiftMatch, ViewId)>,
        stats: &mut MatchStats,
    ) -> Result<()> {
        let floor = self.bar(*best);
        let before = self.scratch.stats().windows;
        let img = self
            .source
            .get(id, access)
            .map_err(|error| PerceptionError::ViewSource { id, error })?;
        if self.any_heading {
            self.view_profiles.compute(img);
            self.centres
                .resize_with(self.centres.len().max(1), Vec::new);
            self.query_profiles
                .proposals(&self.view_profiles, PROPOSALS, &mut self.centres[0]);
        }
        let centres: &[i32] = if self.any_heading {
            &self.centres[0]
        } else {
            &[0]
        };
        let r = self
            .scratch
            .best_shift_near_at_least(&self.query, img, centres, self.cfg.max_shift, floor)
            .expect("sizes checked on entry");
        Self::take(r, id, self.scratch.stats().windows - before, best, stats);
        Ok(())
    }

    /// Compares candidates, the most likely first: with `first_alone` the first on its
    /// own (the local pass's nearest view: at a known place it is usually the match, and
    /// its score then raises the bar), then the others on up to `compare_threads` threads,
    /// each against the bar of `best` at that point (not raised by the others, so the work
    /// does not depend on the split), then taken in order as [`Self::compare`] takes them
    /// (a later candidate replaces the best only with a strictly higher score). The
    /// matched id, score and shift are those of comparing them one after the other.
    fn compare_side_by_side(
        &mut self,
        cands: &[(u32, ViewId)],
        first_alone: bool,
        access: Access,
        best: &mut Option<(ShiftMatch, ViewId)>,
        stats: &mut MatchStats,
    ) -> Result<()> {
        let cands = match cands.split_first() {
            Some((&(_, first), rest)) if first_alone => {
                self.compare(first, access, best, stats)?;
                rest
            }
            _ => cands,
        };
        let floor = self.bar(*best);
        let n = cands.len();
        self.fetched.truncate(n);
        for (k, &(_, id)) in cands.iter().enumerate() {
            let img = self
                .source
                .get(id, access)
                .map_err(|error| PerceptionError::ViewSource { id, error })?;
            match self.fetched.get_mut(k) {
                Some(slot) => slot.clone_from(img),
                None => self.fetched.push(img.clone()),
            }
        }
        let any_heading = self.any_heading;
        if any_heading {
            self.centres
                .resize_with(n.max(self.centres.len()), Vec::new);
            for k in 0..n {
                self.view_profiles.compute(&self.fetched[k]);
                self.query_profiles
                    .proposals(&self.view_profiles, PROPOSALS, &mut self.centres[k]);
            }
        }
        self.results.clear();
        self.results.resize(n, (None, 0));
        let (query, max_shift) = (&self.query, self.cfg.max_shift);
        let centres = &self.centres;
        // Each thread takes the next candidate not yet taken, so a thread whose
        // comparisons were pruned early is not left idle while another finishes its share.
        let next = AtomicUsize::new(0);
        let imgs = &self.fetched[..n];
        let run = |scratch: &mut SsimScratch| {
            let mut done = Vec::new();
            loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(img) = imgs.get(k) else { break };
                let before = scratch.stats().windows;
                let c: &[i32] = if any_heading { &centres[k] } else { &[0] };
                let r = scratch
                    .best_shift_near_at_least(query, img, c, max_shift, floor)
                    .expect("sizes checked on entry");
                done.push((k, (r, scratch.stats().windows - before)));
            }
            done
        };
        let helpers = self.workers.len().min(n.saturating_sub(1));
        let (run, results) = (&run, &mut self.results);
        std::thread::scope(|scope| {
            let others: Vec<_> = self.workers[..helpers]
                .iter_mut()
                .map(|scratch| scope.spawn(move || run(scratch)))
                .collect();
            let mine = run(&mut self.scratch);
            let theirs = others
                .into_iter()
                .flat_map(|o| o.join().expect("a comparison thread panicked"));
            for (k, r) in mine.into_iter().chain(theirs) {
                results[k] = r;
            }
        });
        for (&(r, windows), &(_, id)) in self.results.iter().zip(cands) {
            Self::take(r, id, windows, best, stats);
        }
        Ok(())
    }

    /// The best view compared (local pass, then global pass if needed) and the work done.
    fn search(
        &mut self,
        view: &GrayImage,
        pose: Option<[f64; 2]>,
        any_heading: bool,
        access: Access,
    ) -> Result<(Option<(ShiftMatch, ViewId)>, MatchStats)> {
        self.check_size(view)?;
        self.query.prepare(view)?;
        self.any_heading = any_heading;
        if any_heading {
            self.query_profiles.compute(view);
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.mark.fill(0);
            self.generation = 1;
        }
        let generation = self.generation;
        self.described = false;
        let threshold = self.cfg.match_threshold;
        let mut stats = MatchStats::default();
        let mut best: Option<(ShiftMatch, ViewId)> = None;

        // 1. Local pass.
        if let Some(p) = pose {
            self.local_pass(view, p, generation, access, &mut best, &mut stats)?;
        }

        // 2. Global pass, only when needed.
        let no_local_match = best.is_none_or(|(b, _)| b.score < threshold);
        if no_local_match && (pose.is_none() || self.cfg.global_fallback) {
            stats.global_search = true;
            self.global_pass(view, generation, access, &mut best, &mut stats)?;
        }
        Ok((best, stats))
    }

    /// The query's global descriptor, computed once per search.
    fn describe(&mut self, view: &GrayImage) -> Result<()> {
        if !self.described {
            self.describer.describe(view, &mut self.descriptor)?;
            self.described = true;
        }
        Ok(())
    }

    /// The local pass: compares the views indexed within `local_radius` of `p`, the
    /// nearest first, then (beyond `local_candidates`, the others ranked by descriptor)
    /// the others, marking each compared one with `generation`.
    fn local_pass(
        &mut self,
        view: &GrayImage,
        p: [f64; 2],
        generation: u32,
        access: Access,
        best: &mut Option<(ShiftMatch, ViewId)>,
        stats: &mut MatchStats,
    ) -> Result<()> {
        let r = self.cfg.local_radius;
        let (lo, hi) = (
            self.cell([p[0] - r, p[1] - r]),
            self.cell([p[0] + r, p[1] + r]),
        );
        let mut local = std::mem::take(&mut self.local);
        local.clear();
        for cx in lo.0..=hi.0 {
            for cy in lo.1..=hi.1 {
                for &id in self.grid.get(&(cx, cy)).into_iter().flatten() {
                    let q = self.views[id as usize]
                        .pose
                        .expect("indexed views have a pose");
                    let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                    if d2 <= r * r {
                        local.push((d2, id));
                    }
                }
            }
        }
        local.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        stats.local_candidates = local.len();
        let k = self.cfg.local_candidates;
        if local.len() > k {
            // Keep the nearest; rank the others by how like the query they look.
            self.describe(view)?;
            let mut ranked = std::mem::take(&mut self.ranked);
            ranked.clear();
            ranked.extend(local[1..].iter().map(|&(d2, id)| {
                let d = self.index.descriptor(id).expect("every view is indexed");
                (index::distance(&self.descriptor, d), d2, id)
            }));
            ranked.sort_unstable_by(|a, b| {
                a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2))
            });
            local.truncate(1);
            local.extend(ranked[..k - 1].iter().map(|&(_, d2, id)| (d2, id)));
            self.ranked = ranked;
        }
        for &(_, id) in &local {
            self.mark[id as usize] = generation;
        }
        // Nearest first (at a known place it is usually the match).
        let mut cands = std::mem::take(&mut self.candidates);
        cands.clear();
        cands.extend(local.iter().map(|&(_, id)| (0, id)));
        let done = self.compare_side_by_side(&cands, true, access, best, stats);
        self.candidates = cands;
        self.local = local;
        done
    }

    /// The global pass over the views the local pass did not mark: every one (ordered by
    /// mean and deviation) or the index's nearest candidates.
    fn global_pass(
        &mut self,
        view: &GrayImage,
        generation: u32,
        access: Access,
        best: &mut Option<(ShiftMatch, ViewId)>,
        stats: &mut MatchStats,
    ) -> Result<()> {
        match self.cfg.global {
            GlobalSearch::Exhaustive => {
                let (qm, qs) = self.query.mean_std();
                let (qm, qs) = (qm as f32, qs as f32);
                let mut order = std::mem::take(&mut self.order);
                order.clear();
                order.extend(
                    self.views
                        .iter()
                        .enumerate()
                        .filter(|&(i, _)| self.mark[i] != generation)
                        .map(|(i, s)| ((s.mean - qm).abs() + (s.std - qs).abs(), i as ViewId)),
                );
                order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let done = order
                    .iter()
                    .try_for_each(|&(_, id)| self.compare(id, access, best, stats));
                self.order = order;
                done?;
            }
            GlobalSearch::Indexed { candidates } => {
                self.describe(view)?;
                let mut cands = std::mem::take(&mut self.candidates);
                let mark = &self.mark;
                self.index.nearest(
                    &self.descriptor,
                    candidates,
                    |id| mark[id as usize] == generation,
                    &mut cands,
                )?;
                // All side by side: the global pass runs mostly for a new place, where
                // none matches and a first comparison on its own would only add its time.
                let done = self.compare_side_by_side(&cands, false, access, best, stats);
                self.candidates = cands;
                done?;
            }
        }
        Ok(())
    }

    fn match_impl(
        &mut self,
        view: &GrayImage,
        pose: Option<[f64; 2]>,
        any_heading: bool,
    ) -> Result<MatchResult> {
        let (best, stats) = self.search(view, pose, any_heading, Access::Keep)?;
        let threshold = self.cfg.match_threshold;
        let best_similarity = best.map(|(m, _)| m.score);
        Ok(match best {
            Some((m, id)) if m.score >= threshold => {
                // A goal view (or one stored while lost) gets its first position.
                let located = match pose {
                    Some(p) if self.views[id as usize].pose.is_none() => {
                        self.set_pose(id, p);
                        true
                    }
                    _ => false,
                };
                MatchResult {
                    id,
                    is_new: false,
                    located,
                    best_similarity,
                    shift: m.shift,
                    stats,
                }
            }
            _ => MatchResult {
                id: self.store(view, pose),
                is_new: true,
                located: false,
                best_similarity,
                shift: best.map_or(0, |(m, _)| m.shift),
                stats,
            },
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) const W: usize = 32;
    pub(crate) const H: usize = 16;

    /// A `W × H` image of seeded noise (xorshift): unlike any other seed's.
    pub(crate) fn noise(seed: u64) -> GrayImage {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        GrayImage::from_fn(W, H, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u8
        })
        .unwrap()
    }

    /// `img` with a small perturbation (a second look at the same place).
    fn perturbed(img: &GrayImage, seed: u64) -> GrayImage {
        let n = noise(seed);
        GrayImage::from_fn(W, H, |x, y| {
            let v = i32::from(img.get(x, y).unwrap()) + i32::from(n.get(x, y).unwrap() % 9) - 4;
            v.clamp(0, 255) as u8
        })
        .unwrap()
    }

    fn memory() -> ViewMemory {
        ViewMemory::new(MatcherConfig::default(), W, H).unwrap()
    }

    #[test]
    fn same_view_same_id_new_view_new_id() {
        let mut m = memory();
        let a = noise(1);
        let r0 = m.match_view(&a, [0.0, 0.0], false).unwrap();
        assert_eq!((r0.id, r0.is_new, r0.best_similarity), (0, true, None));
        let r1 = m.match_view(&perturbed(&a, 7), [0.2, 0.1], false).unwrap();
        assert_eq!((r1.id, r1.is_new), (0, false));
        assert!(r1.best_similarity.unwrap() > 0.9);
        assert_eq!(r1.stats.local_candidates, 1);
        assert!(!r1.stats.global_search);
        let r2 = m.match_view(&noise(2), [0.3, 0.0], false).unwrap();
        assert_eq!((r2.id, r2.is_new), (1, true));
        let r3 = m.match_view(&noise(3), [5.0, 0.0], false).unwrap();
        assert_eq!((r3.id, r3.is_new), (2, true));
        assert_eq!(m.len(), 3);
        assert_eq!(m.pose(2), Some([5.0, 0.0]));
        // Rotated (heading error) second look: found through the shift search.
        let r4 = m.match_view(&a.rolled(3), [0.0, 0.0], false).unwrap();
        assert_eq!((r4.id, r4.shift), (0, 3));
        assert_eq!(r4.best_similarity, Some(1.0));
    }

    #[test]
    fn local_first_does_not_scan_all_views() {
        let mut m = memory();
        // 400 distinct views on a 20×20 grid with 1 m spacing.
        let mut ids = Vec::new();
        for i in 0..400u64 {
            let p = [(i % 20) as f64, (i / 20) as f64];
            ids.push(m.insert(&noise(100 + i), Some(p)).unwrap());
        }
        let target = 7 * 20 + 12;
        let q = perturbed(&noise(100 + target), 5);
        let r = m.match_view(&q, [12.3, 7.2], false).unwrap();
        assert_eq!((r.id, r.is_new), (ids[target as usize], false));
        assert!(!r.stats.global_search);
        // Within 1.5 m of (12.3, 7.2): at most the 3×3 block plus a few.
        assert!(r.stats.local_candidates <= 12, "{:?}", r.stats);
        assert_eq!(r.stats.comparisons, r.stats.local_candidates);
        // The same match when lost needs the global pass: through the index, over the
        // default number of candidates only.
        let r = m.match_view(&q, [12.3, 7.2], true).unwrap();
        assert_eq!(r.id, ids[target as usize]);
        assert!(r.stats.global_search);
        assert_eq!(r.stats.local_candidates, 0);
        assert_eq!(r.stats.comparisons, DEFAULT_GLOBAL_CANDIDATES);
        // Exhaustive: over everything.
        m.set_global_search(GlobalSearch::Exhaustive).unwrap();
        let r = m.match_view(&q, [12.3, 7.2], true).unwrap();
        assert_eq!(r.id, ids[target as usize]);
        assert_eq!(r.stats.comparisons, 400);
        // Pruning: most of the 400 comparisons are abandoned early.
        assert!(r.stats.pruned > 300, "{:?}", r.stats);
        let full = 400 * 17 * ((W - 6) * (H - 6)) as u64;
        assert!(r.stats.windows < full / 3, "{:?}", r.stats);
        assert!(
            m.set_global_search(GlobalSearch::Indexed { candidates: 0 })
                .is_err()
        );
    }

    /// Where dozens of views lie within the radius (a place the robot stood at many
    /// times), the local pass compares the nearest and then the ones most like the query
    /// by descriptor, `local_candidates` in all; the ones it does not compare stay open to
    /// the global pass.
    #[test]
    fn a_crowded_place_compares_the_nearest_and_the_most_alike() {
        let crowded = |local_candidates| {
            let cfg = MatcherConfig {
                local_candidates,
                ..MatcherConfig::default()
            };
            let mut m = ViewMemory::new(cfg, W, H).unwrap();
            // 40 distinct views within 1 m of the origin, the later the farther.
            for i in 0..40u64 {
                let (r, a) = (0.025 * (i + 1) as f64, 2.4 * i as f64);
                let p = [r * a.cos(), r * a.sin()];
                assert_eq!(m.insert(&noise(500 + i), Some(p)).unwrap(), i as ViewId);
            }
            m
        };
        // The query is the farthest view, seen again.
        let q = perturbed(&noise(539), 5);
        let mut m = crowded(4);
        let r = m.match_view(&q, [0.0, 0.0], false).unwrap();
        assert_eq!((r.id, r.is_new), (39, false));
        assert!(!r.stats.global_search, "{:?}", r.stats);
        assert_eq!(r.stats.local_candidates, 40);
        assert_eq!(r.stats.comparisons, 4);
        // Comparing only the nearest, the local pass misses it and the global pass,
        // which skips only the views already compared, finds it.
        let mut m = crowded(1);
        let r = m.match_view(&q, [0.0, 0.0], false).unwrap();
        assert_eq!((r.id, r.is_new), (39, false));
        assert!(r.stats.global_search);
        assert_eq!(r.stats.comparisons, 1 + DEFAULT_GLOBAL_CANDIDATES);
        let cfg = MatcherConfig {
            local_candidates: 0,
            ..MatcherConfig::default()
        };
        let e = ViewMemory::new(cfg, W, H).unwrap_err().to_string();
        assert!(e.contains("local_candidates"), "{e}");
    }

    #[test]
    fn lookup_matches_without_storing() {
        let mut m = memory();
        let a = noise(1);
        m.match_view(&a, [0.0, 0.0], false).unwrap();
        let l = m.lookup(&perturbed(&a, 2), None).unwrap();
        assert_eq!((l.id, l.stats.global_search), (Some(0), true));
        let l = m.lookup(&noise(9), Some([0.0, 0.0])).unwrap();
        assert_eq!(l.id, None);
        assert_eq!(m.len(), 1);
        assert!(m.lookup(&a, Some([f64::INFINITY, 0.0])).is_err());
        assert_eq!(m.index_bytes_per_view(), 16 * 8);
    }

    #[test]
    fn kidnapped_view_is_found_globally_when_no_local_match() {
        let mut m = memory();
        let far = noise(50);
        m.match_view(&far, [30.0, -4.0], false).unwrap();
        m.match_view(&noise(51), [0.0, 0.0], false).unwrap();
        // Seen at a predicted pose near (0, 0), but it is the far place.
        let r = m
            .match_view(&perturbed(&far, 9), [0.5, 0.0], false)
            .unwrap();
        assert_eq!((r.id, r.is_new), (0, false));
        assert!(r.stats.global_search);
        assert_eq!(r.stats.local_candidates, 1);
        assert_eq!(r.stats.comparisons, 2);
        // The stored pose is not moved.
        assert_eq!(m.pose(0), Some([30.0, -4.0]));
        // Without the global fallback the same view is a new place (unless lost).
        let mut m2 = ViewMemory::new(
            MatcherConfig {
                global_fallback: false,
                ..MatcherConfig::default()
            },
            W,
            H,
        )
        .unwrap();
        m2.match_view(&far, [30.0, -4.0], false).unwrap();
        let r = m2
            .match_view(&perturbed(&far, 9), [0.5, 0.0], false)
            .unwrap();
        assert!(r.is_new && !r.stats.global_search && r.stats.comparisons == 0);
        // When lost, it is recognised (as the copy just stored, which is identical).
        let r = m2
            .match_view(&perturbed(&far, 9), [0.5, 0.0], true)
            .unwrap();
        assert_eq!((r.id, r.is_new, r.stats.global_search), (1, false, true));
    }

    /// A robot carried elsewhere was turned by an angle its odometry does not know: while
    /// lost, a view is matched at any heading (round the coarse headings the profiles
    /// propose), and the shift measures the turn; tracking, the same view beyond the
    /// `±max_shift` search is no match.
    #[test]
    fn a_lost_view_is_matched_at_any_heading() {
        let mut m = memory();
        let a = noise(1);
        m.match_view(&a, [0.0, 0.0], false).unwrap();
        for i in 2..8u64 {
            m.match_view(&noise(i), [3.0 * i as f64, 0.0], false)
                .unwrap();
        }
        let max = m.config().max_shift as isize;
        for turn in [max + 3, 16, -(max + 2), 13] {
            let q = perturbed(&a, 5).rolled(turn);
            let tracked = m.lookup(&q, Some([0.1, 0.0])).unwrap();
            assert_eq!(tracked.id, None, "turn {turn}: {tracked:?}");
            let n = m.len();
            let r = m.match_view(&q, [40.0, 9.0], true).unwrap();
            assert_eq!((r.id, r.is_new), (0, false), "turn {turn}: {r:?}");
            let want = turn.rem_euclid(W as isize) as i32;
            assert_eq!(r.shift.rem_euclid(W as i32), want, "turn {turn}: {r:?}");
            assert!(r.shift.unsigned_abs() as usize <= W / 2);
            assert_eq!(m.len(), n);
        }
    }

    #[test]
    fn pruning_does_not_change_the_ids() {
        let views: Vec<GrayImage> = (0..30).map(|i| noise(300 + i)).collect();
        let run = |prune: bool| {
            let mut m = ViewMemory::new(
                MatcherConfig {
                    prune,
                    ..MatcherConfig::default()
                },
                W,
                H,
            )
            .unwrap();
            let mut out = Vec::new();
            for round in 0..2u64 {
                for (i, v) in views.iter().enumerate() {
                    let q = if round == 0 {
                        v.clone()
                    } else {
                        perturbed(v, i as u64)
                    };
                    let r = m
                        .match_view(&q, [i as f64 * 0.4, 0.0], round == 1 && i % 3 == 0)
                        .unwrap();
                    let s = if r.is_new { None } else { r.best_similarity };
                    out.push((r.id, r.is_new, s));
                }
            }
            out
        };
        assert_eq!(run(true), run(false));
    }

    /// Candidates (local and global) compared on 1, 2, 3 or 16 threads: the same answers
    /// and the same work counted; and the answers (id, score, shift) are those of the
    /// search without pruning, which compares every candidate in full one after the other.
    #[test]
    fn compare_threads_change_neither_answers_nor_work() {
        let views: Vec<GrayImage> = (0..40).map(|i| noise(500 + i)).collect();
        let run = |compare_threads: usize, prune: bool| {
            let mut m = ViewMemory::new(
                MatcherConfig {
                    compare_threads,
                    prune,
                    ..MatcherConfig::default()
                },
                W,
                H,
            )
            .unwrap();
            let mut out = Vec::new();
            // Four views 0.3 m apart per place, places 10 m apart: a local pass has
            // several candidates, a query far from its place needs the global pass.
            let at = |i: usize| [(i / 4) as f64 * 10.0 + (i % 4) as f64 * 0.3, 0.0];
            for (i, v) in views.iter().enumerate() {
                assert!(m.match_view(v, at(i), false).unwrap().is_new);
            }
            for (i, v) in views.iter().enumerate() {
                let q = perturbed(&v.rolled(3), i as u64);
                let [x, y] = at(i);
                // At its place, kidnapped (predicted far from it), lost, and a new view.
                let r = match i % 4 {
                    0 => m.match_view(&q, [x, y], false),
                    1 => m.match_view(&q, [x + 5.0, 50.0], false),
                    2 => m.match_view(&q, [0.0, 0.0], true),
                    _ => m.match_view(&noise(900 + i as u64), [x, y + 0.2], false),
                }
                .unwrap();
                out.push(r);
            }
            out
        };
        let one = run(1, true);
        let global_matches = one
            .iter()
            .filter(|r| !r.is_new && r.stats.global_search && r.stats.comparisons > 1)
            .count();
        let local_matches = one
            .iter()
            .filter(|r| !r.is_new && !r.stats.global_search && r.stats.local_candidates >= 3)
            .count();
        assert!(
            global_matches >= 18,
            "{global_matches} matches found globally"
        );
        assert!(
            local_matches >= 8,
            "{local_matches} matches among local candidates"
        );
        assert!(one.iter().filter(|r| r.is_new).count() >= 8);
        for threads in [2, 3, 16] {
            assert_eq!(run(threads, true), one, "{threads} threads");
        }
        let full = run(2, false);
        for (a, b) in one.iter().zip(&full) {
            assert_eq!(a.is_new, b.is_new);
            if !a.is_new {
                assert_eq!(
                    (a.id, a.shift, a.best_similarity),
                    (b.id, b.shift, b.best_similarity)
                );
            }
        }
        assert!(
            ViewMemory::new(
                MatcherConfig {
                    compare_threads: 0,
                    ..MatcherConfig::default()
                },
                W,
                H
            )
            .is_err()
        );
    }

    #[test]
    fn goal_view_gets_an_id_and_is_recognised_later() {
        let mut m = memory();
        m.match_view(&noise(1), [0.0, 0.0], false).unwrap();
        let goal = noise(2);
        let g = m.register_goal(&goal).unwrap();
        assert_eq!((g.id, g.is_new), (1, true));
        assert_eq!(m.pose(1), None);
        // Registering it again gives the same id.
        assert_eq!(m.register_goal(&perturbed(&goal, 3)).unwrap().id, 1);
        m.match_view(&noise(3), [4.0, 0.0], false).unwrap();
        // The robot arrives there: the goal id, and the view is now located.
        let r = m
            .match_view(&perturbed(&goal, 4), [8.0, 1.0], false)
            .unwrap();
        assert_eq!((r.id, r.is_new), (1, false));
        assert_eq!(m.pose(1), Some([8.0, 1.0]));
        let r = m.match_view(&goal, [8.2, 1.0], false).unwrap();
        assert_eq!(r.id, 1);
        assert!(!r.stats.global_search);
    }

    #[test]
    fn lost_new_views_have_no_pose_and_errors_are_typed() {
        let mut m = memory();
        let r = m.match_view(&noise(1), [1.0, 1.0], true).unwrap();
        assert!(r.is_new);
        assert_eq!(m.pose(r.id), None);
        let wrong = GrayImage::filled(W + 1, H, 0).unwrap();
        assert!(matches!(
            m.match_view(&wrong, [0.0, 0.0], false),
            Err(PerceptionError::SizeMismatch { .. })
        ));
        assert!(m.match_view(&noise(2), [f64::NAN, 0.0], false).is_err());
        assert!(ViewMemory::new(MatcherConfig::default(), 6, 6).is_err());
        assert!(
            ViewMemory::new(
                MatcherConfig {
                    local_radius: 0.0,
                    ..MatcherConfig::default()
                },
                W,
                H
            )
            .is_err()
        );
        assert_eq!(shift_for_yaw_tolerance(0.2, 256), 9);
    }
}
