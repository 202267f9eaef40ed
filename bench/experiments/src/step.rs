//! The step fixture of the benchmarks: a synthetic, warehouse-like topological map built
//! through the inference core's public builder API, the exact step the benchmarks time,
//! and [`measure_step`] for the `aifnav bench step` command.
//!
//! # The map
//!
//! States sit on a **hexagonal lattice** with `spacing = influence_radius + robot_radius`
//! = 2 m (see [`warehouse_params`]). Lattice rows run along +x, `√3` m apart; odd rows are
//! shifted by half a spacing, so the six neighbours of a site lie exactly in headings
//! 0, 2, 4, 6, 8, 10 (0°, 60°, …, 300°) of the 12 headings. Odd headings (30°, 90°, …)
//! have no neighbour inside their ±15° sector and get no link (except in
//! [`scale_model`], whose states have the spread successors of a learnt map).
//!
//! The floor is roughly square. Every fourth lattice row is a **shelf row** (sites without
//! a state, obstacles for the lidar), with three aisle rows between shelf rows, a
//! **cross-aisle** two sites wide every 12 columns, and a free perimeter aisle. About 85 %
//! of the states are *visited* (observation counts, learnt transitions); the rest, on the
//! +x side of the floor, are *imagined* (the frontier: uniform observation model,
//! predicted transitions only).
//!
//! - Links: visited ↔ visited edges were traversed (`extra` = forward possible = 7);
//!   visited → imagined edges were seen free by the lidar (predicted possible = 5), and
//!   imagined → visited their reverse (reverse predicted possible = 3); imagined ↔
//!   imagined edges are predicted possible (5).
//! - Observations: `n_states / 8` visual ids, each visited state sees one id drawn
//!   uniformly (so ids are reused, ~7 places per id: perceptual aliasing) with count 5
//!   (η_A), and one state in five also saw a second, random view with count 1.
//! - The lidar ([`WarehouseMap::free_distance_at`]) ray-marches the lattice: a point is an
//!   obstacle when its nearest lattice site is a shelf or outside the floor, so the free
//!   distances agree with the map (free space is the union of the Voronoi cells of the
//!   states). Sensor range [`SENSOR_RANGE`] = 12 m; no return reads as the range.
//!
//! Everything is deterministic given the seed (ChaCha8).
//!
//! # The timed step
//!
//! [`prepare_step`] places the robot at an interior visited state near the middle of the
//! floor (`place_at`), runs one untimed step there that decides to move to the east
//! neighbour, and returns the model together with the input of the **next** step: the
//! robot reached that visited neighbour (`MotionOutcome::Reached`, odometry delta = the
//! lattice displacement, the neighbour's observation and lidar). Every timed step is this
//! same step on a fresh clone of the prepared model: infer, learn, grow, plan.
//!
//! The core has no public way to set "the previous action" of a placed robot, so the
//! untimed step steers the planner with a temporary pose goal on the neighbour; the goal
//! is cleared before the timed step, which runs in explore mode.

use std::time::{Duration, Instant};

use aifnav_config::ModelParams;
use aifnav_inference::{
    Action, Decision, Goal, Model, MotionOutcome, StateId, StateStatus, StepInput,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The lidar's range, metres.
pub const SENSOR_RANGE: f64 = 12.0;
/// Headings of the model.
pub const N_HEADINGS: usize = 12;
/// Lattice spacing, metres (`influence_radius + robot_radius` of [`warehouse_params`]).
pub const SPACING: f64 = 2.0;

/// Learnt count on an edge the robot traversed (the forward "possible" rate).
const EXTRA_TRAVERSED: f64 = 7.0;
/// Count on an edge the lidar saw free, forward and reverse ("predicted possible").
const EXTRA_PREDICTED: f64 = 5.0;
const EXTRA_PREDICTED_REVERSE: f64 = 3.0;
/// Observation count of a visit (η_A).
const OBS_COUNT: f64 = 5.0;
/// Count of the occasional second view of a place.
const OBS_NOISE_COUNT: f64 = 1.0;
/// Share of states that are visited.
const VISITED_SHARE: f64 = 0.85;
/// A shelf row every `SHELF_PERIOD` lattice rows (three aisle rows between).
const SHELF_PERIOD: i32 = 4;
/// A cross-aisle (`CROSS_AISLE_WIDTH` sites wide) every `CROSS_AISLE_PERIOD` columns.
const CROSS_AISLE_PERIOD: i32 = 12;
const CROSS_AISLE_WIDTH: i32 = 2;
/// Ray-marching step of the synthetic lidar, metres.
const LIDAR_STEP: f64 = 0.01;

const SQRT3_2: f64 = 0.866_025_403_784_438_6;

/// Model parameters of the warehouse profile: 12 headings, 2 m spacing
/// (`influence_radius` 1.8 m + `robot_radius` 0.2 m), the SPEC defaults otherwise
/// (200 simulations, lookahead 14).
pub fn warehouse_params() -> ModelParams {
    ModelParams {
        n_headings: N_HEADINGS as u32,
        influence_radius: 1.8,
        robot_radius: 0.2,
        ..ModelParams::default()
    }
}

/// [`warehouse_params`] with planning reduced to one simulation of depth one, so a step
/// is essentially inference + learning + growth ("update without planning").
pub fn planning_free_params() -> ModelParams {
    ModelParams {
        num_simulations: 1,
        lookahead: 1,
        ..warehouse_params()
    }
}

/// The floor plan: a hexagonal lattice (odd rows shifted by half a spacing) with shelf
/// rows and cross-aisles, and which state (if any) sits on each site.
#[derive(Debug, Clone)]
pub struct WarehouseMap {
    /// Lattice columns (along +x) and rows (along +y, `√3` m apart).
    pub cols: i32,
    pub rows: i32,
    /// States, visited states and distinct observation ids of the generated map.
    pub n_states: usize,
    pub n_visited: usize,
    pub n_observation_ids: u32,
    /// The state the robot was placed at (`place_at`).
    pub current: StateId,
    /// The observation of `current` (its visual id).
    pub observation: u32,
    /// The lidar's free distance per heading at `current`, metres.
    pub free_distance: Vec<f64>,
    /// The lidar's range, metres ([`SENSOR_RANGE`]).
    pub sensor_range: f64,
    /// State on each site (`rows × cols`, row-major), or `None` (a shelf).
    site_state: Vec<Option<StateId>>,
    /// Lattice site `(col, row)` of each state.
    state_site: Vec<(i32, i32)>,
    /// Visual id each visited state shows (`None` for imagined states).
    state_obs: Vec<Option<u32>>,
}

impl WarehouseMap {
    /// Pose of lattice site `(c, r)`.
    pub fn site_pose(c: i32, r: i32) -> [f64; 2] {
        [
            SPACING * (f64::from(c) + 0.5 * f64::from(r & 1)),
            SPACING * SQRT3_2 * f64::from(r),
        ]
    }

    /// Is `(c, r)` a shelf site (or off the floor)?
    pub fn is_shelf(&self, c: i32, r: i32) -> bool {
        !self.on_floor(c, r) || is_shelf_site(self.cols, self.rows, c, r)
    }

    fn on_floor(&self, c: i32, r: i32) -> bool {
        (0..self.cols).contains(&c) && (0..self.rows).contains(&r)
    }

    /// The state on site `(c, r)`, if any.
    pub fn state_at(&self, c: i32, r: i32) -> Option<StateId> {
        if self.on_floor(c, r) {
            self.site_state[(r * self.cols + c) as usize]
        } else {
            None
        }
    }

    /// Lattice site of state `s`.
    pub fn site_of(&self, s: StateId) -> (i32, i32) {
        self.state_site[s as usize]
    }

    /// The lattice neighbour of `s` in heading `k` (even headings only; `None` for odd
    /// headings, shelves and the floor's edge).
    pub fn neighbour(&self, s: StateId, k: usize) -> Option<StateId> {
        let (c, r) = self.site_of(s);
        let (nc, nr) = hex_neighbour(c, r, k)?;
        self.state_at(nc, nr)
    }

    /// The visual id state `s` shows to the camera (imagined states have never been
    /// seen: they get an id past the known ones, a new view).
    pub fn observation_of(&self, s: StateId) -> u32 {
        self.state_obs[s as usize].unwrap_or(self.n_observation_ids)
    }

    /// Is the point an obstacle (its nearest lattice site is a shelf or off the floor)?
    pub fn is_obstacle(&self, p: [f64; 2]) -> bool {
        let (c, r) = nearest_site(p);
        self.is_shelf(c, r)
    }

    /// The synthetic lidar at `pose`: per heading, the distance to the first obstacle,
    /// or [`SENSOR_RANGE`] when there is none in range.
    pub fn free_distance_at(&self, pose: [f64; 2]) -> Vec<f64> {
        (0..N_HEADINGS)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / N_HEADINGS as f64;
                let (dx, dy) = (a.cos(), a.sin());
                let steps = (SENSOR_RANGE / LIDAR_STEP).round() as usize;
                (1..=steps)
                    .map(|i| i as f64 * LIDAR_STEP)
                    .find(|&t| self.is_obstacle([pose[0] + t * dx, pose[1] + t * dy]))
                    .unwrap_or(SENSOR_RANGE)
            })
            .collect()
    }

    /// The input of a step at `current` right after `place_at` (no motion, no odometry).
    pub fn step_input(&self) -> StepInput<'_> {
        StepInput {
            observation: self.observation,
            free_distance: &self.free_distance,
            sensor_range: self.sensor_range,
            odometry_delta: [0.0, 0.0],
            heading_offset: 0.0,
            heading_error: None,
            motion: MotionOutcome::None,
        }
    }
}

fn is_shelf_site(cols: i32, rows: i32, c: i32, r: i32) -> bool {
    r % SHELF_PERIOD == 2
        && r + 2 < rows
        && c % CROSS_AISLE_PERIOD >= CROSS_AISLE_WIDTH
        && c + 2 < cols
}

/// Neighbour site of `(c, r)` in even heading `k` (odd-r offset layout).
fn hex_neighbour(c: i32, r: i32, k: usize) -> Option<(i32, i32)> {
    let odd = r & 1;
    match k {
        0 => Some((c + 1, r)),
        2 => Some((c + odd, r + 1)),
        4 => Some((c - 1 + odd, r + 1)),
        6 => Some((c - 1, r)),
        8 => Some((c - 1 + odd, r - 1)),
        10 => Some((c + odd, r - 1)),
        _ => None,
    }
}

/// The lattice site nearest to `p` (cube rounding of the axial coordinates).
fn nearest_site(p: [f64; 2]) -> (i32, i32) {
    let rf = p[1] / (SPACING * SQRT3_2);
    let qf = p[0] / SPACING - rf / 2.0;
    let sf = -qf - rf;
    let (mut q, mut r, s) = (qf.round(), rf.round(), sf.round());
    let (dq, dr, ds) = ((q - qf).abs(), (r - rf).abs(), (s - sf).abs());
    if dq > dr && dq > ds {
        q = -r - s;
    } else if dr > ds {
        r = -q - s;
    }
    let (q, r) = (q as i32, r as i32);
    (q + (r - (r & 1)) / 2, r)
}

/// Number of states on a `cols × rows` floor.
fn floor_states(cols: i32, rows: i32) -> usize {
    let shelves_per_row = (0..cols)
        .filter(|&c| is_shelf_site(cols, rows, c, 2))
        .count();
    let shelf_rows = (0..rows)
        .filter(|&r| is_shelf_site(cols, rows, 2, r))
        .count();
    (cols * rows) as usize - shelves_per_row * shelf_rows
}

/// Floor dimensions for about `n` states, roughly square (`2·cols ≈ √3·rows` metres).
fn floor_size(n: usize) -> (i32, i32) {
    // States per site is about 0.8; start from that estimate and search nearby.
    square_floor(n, 0.8, 3, floor_states)
}

/// The roughly square floor (`2·cols ≈ √3·rows` metres) on which `states(cols, rows)`
/// is nearest `n`, searched `span` columns around the estimate from `per_site` states
/// per lattice site.
fn square_floor(n: usize, per_site: f64, span: i32, states: fn(i32, i32) -> usize) -> (i32, i32) {
    let rows_of = |cols: i32| ((f64::from(cols) * 2.0 / (2.0 * SQRT3_2)).round() as i32).max(2);
    let guess = ((n.max(4) as f64 / (per_site * 1.1547)).sqrt().round() as i32).max(2);
    (guess.saturating_sub(span).max(2)..=guess + span)
        .map(|c| (c, rows_of(c)))
        .min_by_key(|&(c, r)| states(c, r).abs_diff(n))
        .expect("non-empty range")
}

/// The frontier column of [`scale_model`]: the last one within [`VISITED_SHARE`] of the
/// floor's width that runs through the middle of a shelf block (so the frontier places
/// are in aisles between shelves, not in a cross-aisle or the open perimeter).
fn frontier_column(cols: i32) -> i32 {
    let limit = ((f64::from(cols) * VISITED_SHARE) as i32).max(1);
    (0..=limit)
        .rev()
        .find(|&c| (4..10).contains(&(c % CROSS_AISLE_PERIOD)) && c + 2 < cols)
        .unwrap_or(limit)
}

/// States of [`scale_model`] on a `cols × rows` floor: the sites west of the frontier
/// column.
fn scale_floor_states(cols: i32, rows: i32) -> usize {
    let x = WarehouseMap::site_pose(frontier_column(cols), 0)[0];
    (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (c, r)))
        .filter(|&(c, r)| !is_shelf_site(cols, rows, c, r) && WarehouseMap::site_pose(c, r)[0] < x)
        .count()
}

/// Floor dimensions for about `n` states of [`scale_model`].
fn scale_floor_size(n: usize) -> (i32, i32) {
    square_floor(n, 0.65, 6, scale_floor_states)
}

/// Builds the warehouse map of about `n_states` states with [`warehouse_params`] and
/// places the robot at a visited state in the middle. See the crate docs for the layout.
pub fn warehouse_model(n_states: usize, seed: u64) -> (Model, WarehouseMap) {
    warehouse_model_with(warehouse_params(), n_states, seed)
}

/// [`warehouse_model`] with other model parameters (the spacing must stay 2 m).
pub fn warehouse_model_with(
    params: ModelParams,
    n_states: usize,
    seed: u64,
) -> (Model, WarehouseMap) {
    build_warehouse(params, n_states, seed, Layout::Aliased)
}

/// The map of `aifnav bench scale` (see `crate::scale`): the same floor, but every state
/// is visited and has a view of its own (state `k` sees observation `k` with count 5: one
/// stored view per place), and the floor east of the frontier (a column through the
/// middle of a shelf block) is free but unmapped (no state), so a robot at the frontier
/// sees new space and grows into it. About `n_states` states.
pub fn scale_model(params: ModelParams, n_states: usize, seed: u64) -> (Model, WarehouseMap) {
    build_warehouse(params, n_states, seed, Layout::OneViewPerPlace)
}

/// Observations and frontier of the generated map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// `n / 8` shared ids, ~15 % of the states imagined ([`warehouse_model`]).
    Aliased,
    /// Visited states only, one id each, unmapped floor beyond the frontier
    /// ([`scale_model`]).
    OneViewPerPlace,
}

fn build_warehouse(
    params: ModelParams,
    n_states: usize,
    seed: u64,
    layout: Layout,
) -> (Model, WarehouseMap) {
    assert_eq!(
        params.n_headings as usize, N_HEADINGS,
        "the warehouse map uses 12 headings"
    );
    assert!(
        (params.spacing() - SPACING).abs() < 1e-9,
        "the warehouse map needs a 2 m spacing (influence_radius + robot_radius)"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let one_view = layout == Layout::OneViewPerPlace;
    let (cols, rows) = if one_view {
        scale_floor_size(n_states)
    } else {
        floor_size(n_states)
    };
    let mut model = Model::new(params, seed).expect("valid warehouse parameters");

    let sites = state_sites(cols, rows);
    let frontier_x = frontier_x(&sites, cols, one_view);
    let (site_state, state_site, state_obs) = add_site_states(
        &mut model, &mut rng, &sites, cols, rows, frontier_x, one_view,
    );

    let mut map = WarehouseMap {
        cols,
        rows,
        n_states: model.n_states(),
        n_visited: model.n_visited(),
        n_observation_ids: model.n_observations(),
        current: 0,
        observation: 0,
        free_distance: Vec::new(),
        sensor_range: SENSOR_RANGE,
        site_state,
        state_site,
        state_obs,
    };
    link_lattice(&mut model, &map);
    if one_view {
        link_learnt_spread(&mut model, &map, &mut rng);
    }
    let current = robot_start(&model, &map);
    model.place_at(current);
    map.current = current;
    map.observation = map.observation_of(current);
    map.free_distance = map.free_distance_at(model.state_pose(current));
    (model, map)
}

/// The lattice sites that hold a state (all but the shelves), row by row.
fn state_sites(cols: i32, rows: i32) -> Vec<(i32, i32)> {
    let mut sites: Vec<(i32, i32)> = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            if !is_shelf_site(cols, rows, c, r) {
                sites.push((c, r));
            }
        }
    }
    sites
}

/// Where the frontier starts (x, m): the +x side holding ~15 % of the states, or the
/// frontier column of a one-view-per-place floor.
fn frontier_x(sites: &[(i32, i32)], cols: i32, one_view: bool) -> f64 {
    let mut xs: Vec<f64> = sites
        .iter()
        .map(|&(c, r)| WarehouseMap::site_pose(c, r)[0])
        .collect();
    xs.sort_by(f64::total_cmp);
    if one_view {
        WarehouseMap::site_pose(frontier_column(cols), 0)[0]
    } else {
        xs[((xs.len() as f64 * VISITED_SHARE).round() as usize).min(xs.len() - 1)]
    }
}

/// Adds a state per site (visited before `frontier_x`, imagined beyond, none beyond in
/// one-view layouts) with its observations; returns site → state, state → site and
/// state → observation.
#[allow(clippy::type_complexity)]
fn add_site_states(
    model: &mut Model,
    rng: &mut ChaCha8Rng,
    sites: &[(i32, i32)],
    cols: i32,
    rows: i32,
    frontier_x: f64,
    one_view: bool,
) -> (Vec<Option<StateId>>, Vec<(i32, i32)>, Vec<Option<u32>>) {
    let n_ids = (sites.len() / 8).max(2) as u32;
    let mut site_state = vec![None; (cols * rows) as usize];
    let mut state_site = Vec::with_capacity(sites.len());
    let mut state_obs = Vec::with_capacity(sites.len());
    let mut next_view = 0u32;
    for &(c, r) in sites {
        let pose = WarehouseMap::site_pose(c, r);
        let visited = pose[0] < frontier_x;
        if one_view && !visited {
            // Unmapped floor beyond the frontier.
            continue;
        }
        if one_view {
            let s = model.add_state(
                pose,
                if visited {
                    StateStatus::Visited
                } else {
                    StateStatus::Imagined
                },
            );
            site_state[(r * cols + c) as usize] = Some(s);
            state_site.push((c, r));
            state_obs.push(visited.then(|| {
                model.observe(s, next_view, OBS_COUNT);
                next_view += 1;
                next_view - 1
            }));
            continue;
        }
        let status = if visited {
            StateStatus::Visited
        } else {
            StateStatus::Imagined
        };
        let s = model.add_state(pose, status);
        site_state[(r * cols + c) as usize] = Some(s);
        state_site.push((c, r));
        state_obs.push(if visited {
            let o = rng.random_range(0..n_ids);
            model.observe(s, o, OBS_COUNT);
            if rng.random_bool(0.2) {
                model.observe(s, rng.random_range(0..n_ids), OBS_NOISE_COUNT);
            }
            Some(o)
        } else {
            None
        });
    }
    (site_state, state_site, state_obs)
}

/// Links each state to its neighbours in the six lattice headings.
fn link_lattice(model: &mut Model, map: &WarehouseMap) {
    for s in 0..map.n_states as StateId {
        let from_visited = model.state_status(s) == StateStatus::Visited;
        for k in (0..N_HEADINGS).step_by(2) {
            let Some(to) = map.neighbour(s, k) else {
                continue;
            };
            let to_visited = model.state_status(to) == StateStatus::Visited;
            let extra = match (from_visited, to_visited) {
                (true, true) => EXTRA_TRAVERSED,
                (true, false) | (false, false) => EXTRA_PREDICTED,
                (false, true) => EXTRA_PREDICTED_REVERSE,
            };
            model.link(s, k, to, extra);
        }
    }
}

/// Share of [`scale_model`]'s visited states whose headings spread over several places.
const SPREAD_SHARE: f64 = 0.35;
/// Count of a spread edge: what a few noisy moves teach.
const EXTRA_SPREAD: f64 = 1.0;

/// The successors a learnt map has beyond the lattice's six ([`scale_model`] only).
///
/// On a real floor odometry noise and turns that end between two places spread a heading
/// over several successors: the 100 m run's map (12,420 states) has 7.1 a state on
/// average, a third of its states more than 8 and one 41, where the lattice gives every
/// state 6. So a share [`SPREAD_SHARE`] of the visited states gets, in each odd heading,
/// each of the two neighbours beside it with probability ½, and in each even heading the
/// place two steps away with probability ¼ (8–24 successors, 13.5 on average); each
/// other visited state, in each odd heading, one neighbour beside it with probability
/// 1/12. All with the count [`EXTRA_SPREAD`]: what a few noisy moves teach, so the
/// lattice's edges stay the likely ones.
fn link_learnt_spread(model: &mut Model, map: &WarehouseMap, rng: &mut ChaCha8Rng) {
    for s in 0..map.n_states as StateId {
        if model.state_status(s) != StateStatus::Visited {
            continue;
        }
        let spread = rng.random_bool(SPREAD_SHARE);
        for k in 0..N_HEADINGS {
            let mut to: Vec<StateId> = Vec::new();
            if k % 2 == 1 {
                let sides = [k - 1, (k + 1) % N_HEADINGS];
                if spread {
                    to.extend(
                        sides
                            .iter()
                            .filter(|_| rng.random_bool(0.5))
                            .filter_map(|&j| map.neighbour(s, j)),
                    );
                } else if rng.random_bool(1.0 / 12.0) {
                    to.extend(map.neighbour(s, sides[rng.random_range(0..2)]));
                }
            } else if spread && rng.random_bool(0.25) {
                to.extend(map.neighbour(s, k).and_then(|n| map.neighbour(n, k)));
            }
            for t in to {
                model.link(s, k, t, EXTRA_SPREAD);
            }
        }
    }
}

/// The robot's state: the visited state nearest the middle whose six neighbours are
/// visited (an open aisle crossing, away from the frontier when the floor allows).
fn robot_start(model: &Model, map: &WarehouseMap) -> StateId {
    let (cols, rows) = (map.cols, map.rows);
    let centre = [f64::from(cols), SQRT3_2 * f64::from(rows - 1)];
    let dist2 = |s: StateId| {
        let p = model.state_pose(s);
        (p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2)
    };
    let interior = |s: StateId| {
        model.state_status(s) == StateStatus::Visited
            && (0..N_HEADINGS).step_by(2).all(|k| {
                map.neighbour(s, k)
                    .is_some_and(|t| model.state_status(t) == StateStatus::Visited)
            })
    };
    let best = |pred: &dyn Fn(StateId) -> bool| {
        (0..map.n_states as StateId)
            .filter(|&s| pred(s))
            .min_by(|&a, &b| dist2(a).total_cmp(&dist2(b)).then(a.cmp(&b)))
    };
    best(&interior)
        .or_else(|| best(&|s| model.state_status(s) == StateStatus::Visited))
        .expect("the map has a visited state")
}

/// A model ready for the benchmarked step, and that step's input.
#[derive(Debug, Clone)]
pub struct PreparedStep {
    /// The model after the untimed step at `from` (which decided to move to `to`). Clone
    /// it for each timed step.
    pub model: Model,
    pub map: WarehouseMap,
    /// Where the robot was, where it arrived, and the action that took it there.
    pub from: StateId,
    pub to: StateId,
    pub action: Action,
    /// The timed step's input: the observation and lidar at `to`.
    pub observation: u32,
    pub free_distance: Vec<f64>,
    pub odometry_delta: [f64; 2],
}

impl PreparedStep {
    /// The input of the timed step: `Reached`, the lattice displacement, `to`'s view.
    pub fn input(&self) -> StepInput<'_> {
        StepInput {
            observation: self.observation,
            free_distance: &self.free_distance,
            sensor_range: self.map.sensor_range,
            odometry_delta: self.odometry_delta,
            heading_offset: 0.0,
            heading_error: None,
            motion: MotionOutcome::Reached,
        }
    }

    /// Runs the timed step on a clone of the prepared model.
    pub fn run(&self) -> (Model, Decision) {
        let mut m = self.model.clone();
        let d = m
            .update(&self.input())
            .expect("the benchmark step is valid");
        (m, d)
    }
}

/// Builds the map (with `params`), places the robot in the middle, and runs the untimed
/// step that sends it to its east neighbour (heading 0; any lattice neighbour if the
/// planner prefers another one). The returned input is the arrival there.
pub fn prepare_step(params: ModelParams, n_states: usize, seed: u64) -> PreparedStep {
    let (mut model, map) = warehouse_model_with(params, n_states, seed);
    let from = map.current;
    let east = map
        .neighbour(from, 0)
        .or_else(|| {
            (0..N_HEADINGS)
                .step_by(2)
                .find_map(|k| map.neighbour(from, k))
        })
        .expect("the start state has a lattice neighbour");
    let [gx, gy] = model.state_pose(east);
    model
        .set_goal(Goal::pose(gx, gy, 0.5))
        .expect("a finite goal pose");
    let d = model
        .update(&map.step_input())
        .expect("the placement step is valid");
    model.clear_goal();
    let to = d.target_state;
    assert_ne!(
        to, from,
        "the placement step must decide to move (got {:?})",
        d.action
    );
    let (p, q) = (model.state_pose(from), model.state_pose(to));
    PreparedStep {
        observation: map.observation_of(to),
        free_distance: map.free_distance_at(q),
        odometry_delta: [q[0] - p[0], q[1] - p[1]],
        action: d.action,
        from,
        to,
        model,
        map,
    }
}

/// What [`measure_step`] reports (printed as JSON by `aifnav bench step`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepStats {
    /// States of the generated map.
    pub states: usize,
    /// Median and 99th percentile of a full step, microseconds.
    pub median_us: f64,
    pub p99_us: f64,
    /// `heap_bytes() / states` of the model.
    pub bytes_per_state: f64,
}

/// Builds a warehouse map of about `n_states` states and times `iterations` full steps
/// (`Model::update`: infer, learn, grow, plan with 200 simulations, lookahead 14), each on
/// a fresh clone of the prepared model, cloned outside the timed region.
pub fn measure_step(n_states: usize, iterations: usize, seed: u64) -> StepStats {
    measure_step_with(warehouse_params(), n_states, iterations, seed)
}

/// [`measure_step`] with other model parameters (e.g. [`planning_free_params`]).
pub fn measure_step_with(
    params: ModelParams,
    n_states: usize,
    iterations: usize,
    seed: u64,
) -> StepStats {
    let prepared = prepare_step(params, n_states, seed);
    let input = prepared.input();
    let mut times: Vec<Duration> = Vec::with_capacity(iterations);
    for _ in 0..iterations.max(1) {
        let mut m = prepared.model.clone();
        let t0 = Instant::now();
        let d = m.update(&input);
        times.push(t0.elapsed());
        std::hint::black_box(d).expect("the benchmark step is valid");
        drop(std::hint::black_box(m));
    }
    times.sort_unstable();
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let states = prepared.model.n_states();
    StepStats {
        states,
        median_us: us(percentile(&times, 0.5)),
        p99_us: us(percentile(&times, 0.99)),
        bytes_per_state: prepared.model.heap_bytes() as f64 / states as f64,
    }
}

/// Nearest-rank percentile of sorted values (zero for none).
pub(crate) fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() as f64 * p).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// Mean number of links (heading, successor other than the state itself) per visited
/// state.
pub fn mean_links_per_visited(model: &Model) -> f64 {
    let mut links = 0usize;
    let mut visited = 0usize;
    for s in 0..model.n_states() as StateId {
        if model.state_status(s) == StateStatus::Visited {
            visited += 1;
            model.for_each_edge(s, |_, to, p| links += usize::from(to != s && p > 0.0));
        }
    }
    links as f64 / visited.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_has_the_requested_size() {
        for n in [100, 1_000, 10_000, 100_000] {
            let (m, map) = warehouse_model(n, 1);
            let got = m.n_states();
            assert!(got.abs_diff(n) * 10 <= n, "asked {n}, got {got}");
            assert_eq!(map.n_states, got);
            let share = m.n_visited() as f64 / got as f64;
            assert!((0.78..=0.92).contains(&share), "visited share {share}");
            assert_eq!(m.state_status(map.current), StateStatus::Visited);
            // Roughly square.
            let (w, h) = (
                2.0 * f64::from(map.cols),
                2.0 * SQRT3_2 * f64::from(map.rows),
            );
            assert!((0.8..1.25).contains(&(w / h)), "{w} × {h} m");
        }
    }

    #[test]
    fn the_scale_map_has_one_view_per_place_and_unmapped_floor_beyond() {
        for n in [1_000, 10_000] {
            let (m, map) = scale_model(warehouse_params(), n, 1);
            let got = m.n_states();
            assert!(got.abs_diff(n) * 10 <= n, "asked {n}, got {got}");
            assert_eq!(m.n_visited(), got);
            assert_eq!(m.n_observations() as usize, got);
            for s in 0..got as StateId {
                assert_eq!(map.observation_of(s), s);
                assert_eq!(m.state_observation(s), Some(s));
            }
            // East of the frontier: free floor without states.
            let unmapped = (0..map.rows)
                .flat_map(|r| (0..map.cols).map(move |c| (c, r)))
                .filter(|&(c, r)| !map.is_shelf(c, r) && map.state_at(c, r).is_none())
                .count();
            assert!(unmapped * 20 > got, "{unmapped} unmapped sites");
        }
    }

    /// The scale map's states have a learnt map's successor spread (the 100 m run's: 7.1
    /// on average, a third above 8, up to 41), and the lattice's edges stay the likely
    /// ones.
    #[test]
    fn the_scale_map_has_a_learnt_maps_successor_spread() {
        let (m, map) = scale_model(warehouse_params(), 10_000, 1);
        let n = m.n_states();
        let mut counts = Vec::with_capacity(n);
        for s in 0..n as StateId {
            let mut k = 0usize;
            m.for_each_edge(s, |_, to, _| k += usize::from(to != s));
            counts.push(k);
            for h in (0..N_HEADINGS).step_by(2) {
                if let Some(t) = map.neighbour(s, h) {
                    assert!(m.transition_prob(s, Action::Heading(h as u16), t) > 0.5);
                }
            }
        }
        let mean = counts.iter().sum::<usize>() as f64 / n as f64;
        let above_8 = counts.iter().filter(|&&k| k > 8).count() as f64 / n as f64;
        let max = counts.iter().copied().max().unwrap_or(0);
        assert!((7.0..=10.0).contains(&mean), "{mean} successors per state");
        assert!(
            (0.25..=0.45).contains(&above_8),
            "{above_8} of the states above 8"
        );
        assert!(max >= 18, "at most {max} successors");
    }

    #[test]
    fn about_six_links_per_visited_state() {
        let (m, _) = warehouse_model(10_000, 2);
        let l = mean_links_per_visited(&m);
        assert!((3.0..=8.0).contains(&l), "{l} links per visited state");
    }

    #[test]
    fn lattice_geometry_and_lidar_agree() {
        let (m, map) = warehouse_model(1_000, 3);
        for s in 0..m.n_states() as StateId {
            let (c, r) = map.site_of(s);
            assert_eq!(nearest_site(m.state_pose(s)), (c, r));
            for k in (0..N_HEADINGS).step_by(2) {
                if let Some(t) = map.neighbour(s, k) {
                    let (p, q) = (m.state_pose(s), m.state_pose(t));
                    let a = (q[1] - p[1])
                        .atan2(q[0] - p[0])
                        .to_degrees()
                        .rem_euclid(360.0);
                    assert!((a - 30.0 * k as f64).abs() < 1e-6, "heading {k}: {a}°");
                    assert!(((q[0] - p[0]).hypot(q[1] - p[1]) - SPACING).abs() < 1e-9);
                    assert!(m.transition_prob(s, Action::Heading(k as u16), t) > 0.5);
                }
            }
        }
        // At the robot, a heading whose neighbour exists is free beyond it (with the
        // robot's margin); one whose neighbour is a shelf is blocked before it.
        let s = map.current;
        for k in (0..N_HEADINGS).step_by(2) {
            let d = map.free_distance[k];
            match map.neighbour(s, k) {
                Some(_) => assert!(d > SPACING + 0.2, "heading {k}: {d}"),
                None => assert!(d < SPACING, "heading {k}: {d}"),
            }
        }
    }

    #[test]
    fn deterministic_from_the_seed() {
        let a = prepare_step(warehouse_params(), 1_000, 5);
        let b = prepare_step(warehouse_params(), 1_000, 5);
        assert_eq!(a.model.snapshot(), b.model.snapshot());
        assert_eq!(a.run().1, b.run().1);
        let c = prepare_step(warehouse_params(), 1_000, 6);
        assert_ne!(a.model.snapshot(), c.model.snapshot());
    }

    #[test]
    fn the_benchmark_step_moves_to_a_neighbour() {
        for n in [100, 1_000, 10_000] {
            let p = prepare_step(warehouse_params(), n, 4);
            assert_eq!(p.model.state_status(p.to), StateStatus::Visited, "n = {n}");
            assert!((p.odometry_delta[0].hypot(p.odometry_delta[1]) - SPACING).abs() < 1e-9);
            let (m, d) = p.run();
            assert_eq!(d.state, p.to, "n = {n}: the robot is where it arrived");
            assert!(d.confidence > 0.8, "n = {n}: {d:?}");
            assert!(!m.is_lost(), "n = {n}");
            assert_eq!(
                d.mode,
                aifnav_inference::Mode::Explore,
                "n = {n}: the goal was cleared"
            );
            assert_ne!(d.target_state, d.state, "n = {n}: {d:?}");
            let (a, b) = (m.state_pose(d.state), m.state_pose(d.target_state));
            let dist = (b[0] - a[0]).hypot(b[1] - a[1]);
            assert!(
                (dist - SPACING).abs() < 1e-6,
                "n = {n}: target {dist} m away: {d:?}"
            );
            assert!(m.transition_prob(d.state, d.action, d.target_state) > 0.0);
        }
    }

    #[test]
    fn planning_free_step_is_the_same_step() {
        let full = prepare_step(warehouse_params(), 1_000, 7);
        let free = prepare_step(planning_free_params(), 1_000, 7);
        assert_eq!((full.from, full.to), (free.from, free.to));
        assert_eq!(free.run().1.state, free.to);
    }

    #[test]
    fn stats_serialise_as_json() {
        let s = measure_step(100, 3, 1);
        assert!(s.states > 90 && s.median_us > 0.0 && s.p99_us >= s.median_us);
        assert!(s.bytes_per_state > 0.0);
        let v: serde_json::Value = serde_json::to_value(s).unwrap();
        for k in ["states", "median_us", "p99_us", "bytes_per_state"] {
            assert!(v.get(k).is_some(), "{k} missing from {v}");
        }
    }
}
