//! The generative model and its one-step update (SPEC §3, §6).

use aifnav_config::{ModelParams, OnGoalReached};
use aifnav_messages::wrap_angle;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::core::action::{Action, Headings};
use crate::core::belief::Belief;
use crate::core::consistency::{self, Consistency, LastScan};
use crate::core::error::{GoalError, NewModelError, StepError};
use crate::core::observation_model::ObservationModel;
use crate::core::planner::PlanView;
use crate::core::seen::SeenFloor;
use crate::core::spatial::SpatialIndex;
pub use crate::core::state::{Goal, StateId, StateStatus};
use crate::core::successors::Successors;
use crate::core::transition_model::ActionCounts;

/// Observation ids above this are refused (they would size the model's tables).
pub const MAX_OBSERVATION_ID: u32 = 1 << 24;

/// Prior weight given to every state near the predicted pose, so a robot that ended up
/// somewhere the transition model did not predict is still found by its pose.
const SPATIAL_PRIOR_FLOOR: f64 = 1e-3;
/// Posterior entries below this are dropped (SPEC §3.3).
const POSTERIOR_EPS: f64 = 1e-9;
/// Share of the uniform prior over visited states mixed into the prediction of a
/// confident belief while relocalising, so a wrong hypothesis can be abandoned.
const RELOCALISE_MIXING: f64 = 0.01;
/// Belief mass below which a state is not worth a learning update.
const LEARN_EPS: f64 = 1e-3;
/// While relocalising, the lidar is checked against at most this many states: those
/// most likely by observation, pose and prior. Every other state is charged as if the
/// lidar contradicted it in every heading (it gets no credit it was not checked for), so
/// the cost of a lost step stops growing with the map once it exceeds this many states;
/// a map of at most this many states is checked in full.
pub(crate) const LOST_LIDAR_CHECKS: usize = 1024;

/// Which states of a lost step get their lidar checked: all of them when there are at
/// most [`LOST_LIDAR_CHECKS`] (or when not bounded), else those whose weight is above the
/// budget's threshold (the `LOST_LIDAR_CHECKS`-th largest weight), then the ties at it in
/// state order until the budget is spent.
struct LidarBudget {
    threshold: f64,
    ties: usize,
}

impl LidarBudget {
    /// `weights`: the weights before the lidar, in the order [`Self::admits`] sees them;
    /// `None`: no bound.
    fn new(weights: Option<impl Iterator<Item = f64>>) -> Self {
        let unbounded = Self {
            threshold: f64::NEG_INFINITY,
            ties: 0,
        };
        let Some(weights) = weights else {
            return unbounded;
        };
        let mut ws: Vec<f64> = weights.collect();
        if ws.len() <= LOST_LIDAR_CHECKS {
            return unbounded;
        }
        let (_, kth, _) = ws.select_nth_unstable_by(LOST_LIDAR_CHECKS - 1, |a, b| b.total_cmp(a));
        let threshold = *kth;
        let above = ws.iter().filter(|&&x| x > threshold).count();
        Self {
            threshold,
            ties: LOST_LIDAR_CHECKS - above,
        }
    }

    /// Whether the state of weight `x` (the next in order) is checked.
    fn admits(&mut self, x: f64) -> bool {
        if x > self.threshold {
            return true;
        }
        if x == self.threshold && self.ties > 0 {
            self.ties -= 1;
            return true;
        }
        false
    }
}

/// Outcome of the motion that executed the previous decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MotionOutcome {
    /// No motion was attempted (first step, or the decision was STAY).
    None,
    /// The robot reached the target.
    Reached,
    /// The robot was physically stopped or timed out before the target.
    Blocked,
}

/// The agent's mode, as published in its belief.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    Explore,
    Goal,
    Lost,
}

/// One step's input.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Visual id from perception.
    pub observation: u32,
    /// Free distance per bearing (metres, odometry frame): `n_headings · m` values for an
    /// odd `m`, bearing `i` at `i·2π/(n_headings·m)`; heading `k`'s own direction is
    /// bearing `k·m` and its sector holds bearings `k·m − m/2 ..= k·m + m/2`.
    pub free_distance: &'a [f64],
    /// Range up to which the free distances are meaningful (the lidar's range_max).
    pub sensor_range: f64,
    /// Odometry displacement since the previous step (metres, in the agent's frame: the
    /// odometry's turned by `−heading_offset`).
    pub odometry_delta: [f64; 2],
    /// Outcome of the previous decision's motion.
    pub motion: MotionOutcome,
    /// The heading offset (odometry yaw minus the agent's yaw, radians) the free
    /// distances, the view and the odometry delta were computed with.
    pub heading_offset: f64,
    /// The heading error of that frame measured by the view match (the agent's yaw now
    /// minus its yaw when the matched view was stored, radians), if the view matched.
    pub heading_error: Option<f64>,
}

/// `free` (bearing `i` at `i·2π/n` in the agent's frame) read in the agent's frame turned
/// by `err` radians (the heading offset plus `err`): bearing `j` of the result is bearing
/// `j + err·n/2π` of `free`, rounded to the nearest bearing.
fn turned_free(free: &[f64], err: f64) -> Vec<f64> {
    let n = free.len();
    let e = (err / std::f64::consts::TAU * n as f64).round() as i64;
    (0..n as i64)
        .map(|j| free[(j + e).rem_euclid(n as i64) as usize])
        .collect()
}

/// What the agent decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    pub action: Action,
    /// The state the action leads to with the highest probability.
    pub target_state: StateId,
    /// Its pose (odometry frame).
    pub target_pose: [f64; 2],
    /// Gaussian sigma of the target, metres.
    pub tolerance: f64,
    pub mode: Mode,
    pub goal_reached: bool,
    /// Most likely current state and its probability.
    pub state: StateId,
    pub confidence: f64,
    /// Believed pose after this step.
    pub pose: [f64; 2],
    /// The heading offset after this step (odometry yaw minus the agent's yaw, radians):
    /// a direction `φ` of the agent's frame is `φ + heading_offset` in the odometry frame.
    pub heading_offset: f64,
    /// Observation surprise of this step, nats.
    pub surprise: f64,
    /// States created in this step.
    pub new_states: u32,
    /// The agent's own verdict on exploration (after this step's growth).
    pub exploration: crate::core::planner::ExplorationStatus,
}

/// Relocalisation bookkeeping while lost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct LostState {
    pub steps: u32,
    pub consistent: u32,
    pub last_argmax: Option<StateId>,
}

/// Counters of what the model did, for monitoring and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelStats {
    pub steps: u64,
    pub times_lost: u64,
    pub relocalisations: u64,
    pub goals_reached: u64,
}

/// The generative model: states, observation and transition counts, beliefs, goal.
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) params: ModelParams,
    pub(crate) seed: u64,
    pub(crate) headings: Headings,
    pub(crate) poses: Vec<Vector2<f64>>,
    pub(crate) visited: Vec<bool>,
    pub(crate) visited_ids: Vec<StateId>,
    pub(crate) index: SpatialIndex,
    pub(crate) obs: ObservationModel,
    pub(crate) trans: Vec<ActionCounts>,
    pub(crate) belief: Belief,
    pub(crate) pose: Vector2<f64>,
    /// Variance of the believed pose relative to the map (per axis, m²): grows with the
    /// odometry driven, shrinks when a pose correction weighs in a visited state's
    /// position.
    pub(crate) pose_var: f64,
    /// Odometry yaw minus the agent's yaw, radians (SPEC §9's believed yaw): corrected at
    /// known places by the heading error the view match measured.
    pub(crate) heading_offset: f64,
    pub(crate) last_action: Option<Action>,
    pub(crate) lost: Option<LostState>,
    pub(crate) goal: Option<Goal>,
    pub(crate) goal_reached: bool,
    pub(crate) stats: ModelStats,
    pub(crate) last_plan: Vec<crate::core::planner::PlanChild>,
    /// Every state's successors in one record for the planner (derived from `trans`,
    /// refreshed at every step, never persisted).
    pub(crate) successors: Successors,
    /// Scratch of [`Self::refresh_successors`].
    touched: Vec<u32>,
    /// The floor the lidar has seen, in the raw odometry frame.
    pub(crate) seen: SeenFloor,
    /// Per state: the share of an imagined state's novelty its place is worth, from the
    /// edge of the seen floor near it (1 for a state never measured); empty with the seen
    /// floor off.
    pub(crate) seen_gain: Vec<f32>,
    /// The raw odometry position (the deltas integrated, turned back by the heading
    /// offset): the seen floor's frame (zero with the seen floor off).
    pub(crate) odom: Vector2<f64>,
    /// Scratch of [`Self::see_floor`].
    seen_scratch: Vec<StateId>,
    /// The previous step's scan, for the scan-to-scan check of the next
    /// ([`crate::core::consistency`]).
    pub(crate) last_scan: Option<LastScan>,
    /// This step's scan-to-scan check.
    scan_check: Consistency,
    /// The lost episode began with a scan the odometry cannot explain: the odometry's
    /// pose is known wrong, so it gets no say in the relocalisation (no false alarm to
    /// fall back on).
    pub(crate) odometry_refuted: bool,
    /// While lost, the heading offset the latest view match measured (the offset the
    /// observation was computed with plus the match's heading error: a kidnapping turns
    /// the robot too, by any angle); `None` until a lost step's view matches.
    pub(crate) lost_heading: Option<f64>,
}

impl Model {
    /// A model with no states. `seed` makes planning deterministic.
    pub fn new(params: ModelParams, seed: u64) -> Result<Self, NewModelError> {
        params.validate()?;
        let n = params.n_headings as usize;
        let seen = SeenFloor::new(params.seen_floor.cell);
        Ok(Self {
            headings: Headings::new(n),
            index: SpatialIndex::new(params.influence_radius),
            obs: ObservationModel::new(params.alpha0),
            trans: (0..n).map(|_| ActionCounts::new()).collect(),
            params,
            seed,
            poses: Vec::new(),
            visited: Vec::new(),
            visited_ids: Vec::new(),
            belief: Belief::default(),
            pose: Vector2::zeros(),
            pose_var: 0.0,
            heading_offset: 0.0,
            last_action: None,
            lost: None,
            goal: None,
            goal_reached: false,
            stats: ModelStats::default(),
            last_plan: Vec::new(),
            successors: Successors::default(),
            touched: Vec::new(),
            seen,
            seen_gain: Vec::new(),
            odom: Vector2::zeros(),
            seen_scratch: Vec::new(),
            last_scan: None,
            scan_check: Consistency::default(),
            lost_heading: None,
            odometry_refuted: false,
        })
    }

    // ----- accessors -------------------------------------------------------------------

    pub fn params(&self) -> &ModelParams {
        &self.params
    }
    pub fn n_states(&self) -> usize {
        self.poses.len()
    }
    pub fn n_visited(&self) -> usize {
        self.visited_ids.len()
    }
    /// Number of known observation ids.
    pub fn n_observations(&self) -> u32 {
        self.obs.n_obs()
    }
    pub fn belief(&self) -> &Belief {
        &self.belief
    }
    /// Believed position (the agent's frame).
    pub fn pose(&self) -> [f64; 2] {
        [self.pose.x, self.pose.y]
    }
    /// The heading offset: a direction `φ` of the agent's frame is `φ + heading_offset`
    /// in the odometry frame (0 with `heading_gain = 0`).
    pub fn heading_offset(&self) -> f64 {
        self.heading_offset
    }
    pub fn state_pose(&self, s: StateId) -> [f64; 2] {
        let p = self.poses[s as usize];
        [p.x, p.y]
    }
    pub fn state_status(&self, s: StateId) -> StateStatus {
        if self.visited[s as usize] {
            StateStatus::Visited
        } else {
            StateStatus::Imagined
        }
    }
    /// The observation most often seen at `s` (None for a state never visited).
    pub fn state_observation(&self, s: StateId) -> Option<u32> {
        self.obs.dominant(s)
    }
    /// `P(o | s)`.
    pub fn observation_likelihood(&self, o: u32, s: StateId) -> f64 {
        self.obs.likelihood(o, s)
    }
    /// `P(s' | s, a)`.
    pub fn transition_prob(&self, s: StateId, a: Action, to: StateId) -> f64 {
        match a {
            Action::Stay => f64::from(u8::from(s == to)),
            Action::Heading(k) => self.trans[k as usize].prob(s, to),
        }
    }
    /// The `k` states nearest `p`, by distance then id, nearest first, with their
    /// distances (all of them when there are at most `k`). The spatial index is searched
    /// in growing discs, so the cost follows `k` where the states are about as dense as
    /// the index's cells; a disc whose cells outnumber the states scans every state.
    pub fn nearest_states(&self, p: [f64; 2], k: usize) -> Vec<(f64, StateId)> {
        let n = self.n_states();
        if k == 0 {
            return Vec::new();
        }
        let dist = |s: StateId| {
            let q = self.poses[s as usize];
            (q.x - p[0]).hypot(q.y - p[1])
        };
        let cell = self.params.influence_radius;
        let mut found = Vec::new();
        let mut r = cell;
        loop {
            let cells = (2.0 * r / cell + 2.0).powi(2);
            if n <= k || cells > n as f64 {
                found = (0..n as StateId).map(|s| (dist(s), s)).collect();
                break;
            }
            found.clear();
            self.index.for_each_near(Vector2::new(p[0], p[1]), r, |s| {
                let d = dist(s);
                if d <= r {
                    found.push((d, s));
                }
            });
            if found.len() >= k {
                break;
            }
            r *= 2.0;
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        found.truncate(k);
        found
    }

    /// Calls `f(heading, to, P(to | s, heading))` for every stored successor of `s`.
    pub fn for_each_edge(&self, s: StateId, mut f: impl FnMut(usize, StateId, f64)) {
        for (k, t) in self.trans.iter().enumerate() {
            t.for_each_successor(s, |to, p| f(k, to, p));
        }
    }
    pub fn mode(&self) -> Mode {
        if self.lost.is_some() {
            Mode::Lost
        } else if self.goal.is_some() {
            Mode::Goal
        } else {
            Mode::Explore
        }
    }
    pub fn is_lost(&self) -> bool {
        self.lost.is_some()
    }
    pub fn goal(&self) -> Option<Goal> {
        self.goal
    }
    /// The agent's own verdict on exploration from its current belief and map.
    pub fn exploration_status(&self) -> crate::core::planner::ExplorationStatus {
        crate::core::planner::exploration_status(&self.plan_view())
    }
    /// The root actions of the last plan (empty when the last decision needed none).
    pub fn last_plan(&self) -> &[crate::core::planner::PlanChild] {
        &self.last_plan
    }
    pub fn stats(&self) -> ModelStats {
        self.stats
    }
    /// Heap memory held by the model, bytes (states, counts, index).
    pub fn heap_bytes(&self) -> usize {
        self.poses.capacity() * 16
            + self.visited.capacity()
            + self.visited_ids.capacity() * 4
            + self.index.heap_bytes()
            + self.obs.heap_bytes()
            + self.trans.iter().map(|t| t.heap_bytes()).sum::<usize>()
            + self.successors.heap_bytes()
            + self.belief.len() * 16
    }

    // ----- goals -----------------------------------------------------------------------

    /// Sets the goal and switches to goal mode.
    pub fn set_goal(&mut self, goal: Goal) -> Result<(), GoalError> {
        if goal.observation.is_none() && goal.pose.is_none() {
            return Err(GoalError::Empty);
        }
        if let Some(o) = goal.observation
            && o > MAX_OBSERVATION_ID
        {
            return Err(GoalError::ObservationOutOfRange(o));
        }
        if let Some([x, y, r]) = goal.pose {
            for (field, v) in [("pose.x", x), ("pose.y", y), ("pose.radius", r)] {
                if !v.is_finite() || (field == "pose.radius" && v <= 0.0) {
                    return Err(GoalError::InvalidPose {
                        field,
                        value: v.to_string(),
                    });
                }
            }
        }
        if let Some(o) = goal.observation {
            self.obs.ensure_obs(o);
        }
        self.goal = Some(goal);
        self.goal_reached = false;
        Ok(())
    }

    /// Clears the goal and goes back to exploring.
    pub fn clear_goal(&mut self) {
        self.goal = None;
        self.goal_reached = false;
    }

    /// Recomputes the sum of each transition column from its counts (what a restore of
    /// a format-4 snapshot does), and refreshes the planner's successor records of the
    /// columns whose sum changed in its last bits (the successor cache's test).
    #[cfg(test)]
    pub fn recompute_derived(&mut self) {
        for t in &mut self.trans {
            t.recompute_sums();
        }
        self.refresh_successors();
    }

    /// Makes room for `states` more states and `observations` more observation ids
    /// without reallocating. Growing the model otherwise reallocates its per-state arrays
    /// now and then (each doubles when full), and a copy of a model (`clone`, a restored
    /// checkpoint) has no room to spare: its first new state copies every array. Changes
    /// nothing the model computes.
    pub fn reserve(&mut self, states: usize, observations: usize) {
        self.poses.reserve(states);
        self.visited.reserve(states);
        self.visited_ids.reserve(states);
        self.obs.reserve(states, observations);
        for t in &mut self.trans {
            t.reserve(states);
        }
        self.successors.reserve(states);
    }

    // ----- building maps directly (benchmarks, tests, tools) ----------------------------

    /// Adds a state at `pose`; returns its id.
    pub fn add_state(&mut self, pose: [f64; 2], status: StateStatus) -> StateId {
        let id = self.poses.len() as StateId;
        let p = Vector2::new(pose[0], pose[1]);
        self.poses.push(p);
        self.visited.push(false);
        if self.params.seen_floor.enabled {
            self.seen_gain.push(1.0);
        }
        self.index.insert(id, p);
        self.obs.push_state();
        for t in &mut self.trans {
            t.push_column();
        }
        if status == StateStatus::Visited {
            self.mark_visited(id);
        }
        id
    }

    /// Makes `to` a successor of `s` in `heading` with the prior counts, plus `extra`
    /// counts on the edge.
    pub fn link(&mut self, s: StateId, heading: usize, to: StateId, extra: f64) {
        let (pn, ps, b_min, b_max) = (
            self.params.prior_neighbour,
            self.params.prior_self,
            self.params.b_min,
            self.params.b_max,
        );
        let t = &mut self.trans[heading];
        t.link(s, to, pn, ps);
        if extra != 0.0 {
            t.add(s, to, extra, b_min, b_max);
        }
    }

    /// Adds `count` to `a[o, s]`.
    pub fn observe(&mut self, s: StateId, o: u32, count: f64) {
        self.obs.learn(o, s, count);
    }

    /// Puts the belief on `s` and the pose at its pose (a known start, no motion
    /// pending).
    pub fn place_at(&mut self, s: StateId) {
        self.belief = Belief::point(s);
        self.pose = self.poses[s as usize];
        self.pose_var = 0.0;
        self.lost = None;
        self.odometry_refuted = false;
        self.lost_heading = None;
        self.last_action = None;
    }

    /// Declares the action executed since the last step (for replaying a log, or a
    /// benchmark that starts mid-motion).
    pub fn set_last_action(&mut self, a: Action) {
        self.last_action = Some(a);
    }

    pub(crate) fn mark_visited(&mut self, s: StateId) {
        if !self.visited[s as usize] {
            self.visited[s as usize] = true;
            self.visited_ids.push(s);
        }
    }

    /// Moves a state (its pose is learnt on its first visit).
    pub(crate) fn relocate_state(&mut self, s: StateId, to: Vector2<f64>) {
        let from = self.poses[s as usize];
        self.index.relocate(s, from, to);
        self.poses[s as usize] = to;
    }

    pub(crate) fn sigma_p(&self) -> f64 {
        self.params.influence_radius / 2.0
    }

    pub(crate) fn nearest_state(&self, p: Vector2<f64>, r: f64) -> Option<(StateId, f64)> {
        self.index.nearest(p, r, |id| self.poses[id as usize])
    }

    // ----- the step --------------------------------------------------------------------

    fn validate_input(&self, input: &StepInput) -> Result<(), StepError> {
        let bad = |field, value: String, reason| StepError::InvalidInput {
            field,
            value,
            reason,
        };
        if input.observation > MAX_OBSERVATION_ID {
            return Err(bad(
                "observation",
                input.observation.to_string(),
                "observation id out of range",
            ));
        }
        let (len, n) = (input.free_distance.len(), self.params.n_headings as usize);
        if len == 0 || !len.is_multiple_of(n) || (len / n).is_multiple_of(2) {
            return Err(bad(
                "free_distance",
                format!("{len} values"),
                "must hold an odd number of values per heading",
            ));
        }
        if let Some(d) = input.free_distance.iter().find(|d| d.is_nan() || **d < 0.0) {
            return Err(bad(
                "free_distance",
                d.to_string(),
                "must be >= 0 and not NaN (use +inf for no return)",
            ));
        }
        if !(input.sensor_range.is_finite() && input.sensor_range > 0.0) {
            return Err(bad(
                "sensor_range",
                input.sensor_range.to_string(),
                "must be finite and > 0",
            ));
        }
        if !input.heading_offset.is_finite() {
            return Err(bad(
                "heading_offset",
                input.heading_offset.to_string(),
                "must be finite",
            ));
        }
        if let Some(e) = input.heading_error
            && !(e.is_finite() && e.abs() <= std::f64::consts::PI)
        {
            return Err(bad(
                "heading_error",
                e.to_string(),
                "must be finite and within [-pi, pi]",
            ));
        }
        for v in input.odometry_delta {
            if !v.is_finite() || v.abs() > 1e4 {
                return Err(bad(
                    "odometry_delta",
                    format!("{:?}", input.odometry_delta),
                    "must be finite and below 10 km",
                ));
            }
        }
        Ok(())
    }

    /// One step: infer state and pose, learn, grow, plan. A bad input is rejected with
    /// an error naming the field, and the model is left untouched.
    pub fn update(&mut self, input: &StepInput) -> Result<Decision, StepError> {
        // A rejected input leaves the model exactly as it was (the caller counts it).
        self.validate_input(input)?;
        self.stats.steps += 1;
        if self.params.seen_floor.enabled {
            // Every step, lost or not: the seen floor's frame is the odometry's.
            self.odom += nalgebra::Rotation2::new(input.heading_offset)
                * Vector2::new(input.odometry_delta[0], input.odometry_delta[1]);
        }
        let o = input.observation;
        self.obs.ensure_obs(o);
        let delta = Vector2::new(input.odometry_delta[0], input.odometry_delta[1]);
        self.check_scan(input, delta);
        if self.poses.is_empty() {
            return Ok(self.first_step(o, delta, input));
        }

        let predicted = self.pose + delta;
        // The odometry's error is a random walk: its variance grows with the distance.
        self.pose_var += self.params.odometry_noise.powi(2) * delta.norm();
        let prev = std::mem::take(&mut self.belief);
        let heading = self.last_action.and_then(Action::heading);
        let moved = heading.is_some() && input.motion != MotionOutcome::Blocked;

        // 2. prior, 3. joint posterior.
        let prior = if self.lost.is_some() {
            self.relocalisation_prior(&prev, if moved { heading } else { None })
        } else {
            self.tracking_prior(&prev, if moved { heading } else { None }, predicted)
        };
        let use_pose = self.lost.is_none();
        // Lost, perception searched the view at any heading and measured how far the
        // robot was turned (a kidnapping turns it by any angle): the lidar is weighed
        // at the candidate states in the frame turned by that much, or a wall seen a
        // sector off would count against the very place the view was matched at.
        let turned;
        let lidar_input = match input.heading_error {
            Some(err) if !use_pose => {
                turned = turned_free(input.free_distance, err);
                &StepInput {
                    free_distance: &turned,
                    ..*input
                }
            }
            _ => input,
        };
        let (mut post, l_obs) = self.posterior(&prior, o, predicted, use_pose, lidar_input);
        let surprise = -l_obs.max(1e-300).ln();

        // 6. surprise and kidnapping.
        if self.lost.is_none() && self.kidnapped(o, surprise, predicted, &post, input) {
            let global = self.relocalisation_prior(&Belief::default(), None);
            post = self.posterior(&global, o, predicted, false, input).0;
        }
        if self.lost.is_some()
            && let Some(e) = input.heading_error
        {
            self.lost_heading = Some(wrap_angle(input.heading_offset + e));
        }
        if self.lost.is_some() {
            let (belief, dead_reckoning) = self.relocalisation_step(post, heading, predicted);
            self.belief = belief;
            if !dead_reckoning {
                // Lost, or relocalised in this very step: no learning, no growth.
                return Ok(self.decide(o, surprise, 0));
            }
            // Relocalisation failed and the agent trusts its odometry again, at the state
            // under it: what the lidar sees here that the map contradicts is the map's
            // error, not a kidnapping. Learn the view and grow (growth weighs the lidar
            // against the map's passages) now, or the same contradiction finds the agent
            // lost again at the next step, and again after every timeout.
            let (am, _) = self.belief.argmax().unwrap_or((0, 0.0));
            let here = self.belief.clone();
            self.learn_observation(o, &here);
            self.mark_visited(am);
            let created = self.grow(am, input);
            return Ok(self.decide(o, surprise, created));
        }

        let mut created = self.place(&mut post, predicted);
        self.learn_step(o, &prev, &post, heading, input.motion, delta.norm());
        let (am, conf) = post.argmax().unwrap_or((0, 0.0));
        self.correct_heading(input, conf);
        self.mark_visited(am);
        self.belief = post;

        // 6. growth, 7. plan.
        created += self.grow(am, input);
        self.see_floor(input);
        Ok(self.decide(o, surprise, created))
    }

    /// The first step: the robot is at the origin of its own frame.
    fn first_step(&mut self, o: u32, delta: Vector2<f64>, input: &StepInput) -> Decision {
        let s = self.add_state([delta.x, delta.y], StateStatus::Visited);
        self.pose = delta;
        self.belief = Belief::point(s);
        self.obs.learn(o, s, self.params.eta_a);
        let created = self.grow(s, input);
        self.see_floor(input);
        self.decide(o, 0.0, created)
    }

    /// Paints this step's free distances into the seen floor (raw odometry frame) and
    /// measures, for every imagined state near the robot, the edge of the seen floor
    /// around its place ([`aifnav_config::SeenFloorParams`]).
    fn see_floor(&mut self, input: &StepInput) {
        let t = self.params.seen_floor;
        if !t.enabled {
            return;
        }
        let range = input.sensor_range;
        let (origin, yaw) = (self.odom, input.heading_offset);
        self.seen.observe(
            origin,
            yaw,
            input.free_distance,
            range,
            self.params.robot_radius,
            t.wall_depth,
        );
        let r = t.edge_radius;
        let reach = range.min(t.reach) + r + 1.0;
        let mut near = std::mem::take(&mut self.seen_scratch);
        near.clear();
        self.index.for_each_near(self.pose, reach, |e| {
            if !self.visited[e as usize] {
                near.push(e);
            }
        });
        // A state's place in the grid's frame: its offset from the believed pose, turned
        // from the agent's frame into the odometry's.
        let rot = nalgebra::Rotation2::new(yaw);
        let here = self.pose;
        let centres: Vec<Vector2<f64>> = near
            .iter()
            .map(|&e| origin + rot * (self.poses[e as usize] - here))
            .collect();
        let counts = self.seen.edge_counts(&centres, r);
        for (&e, n) in near.iter().zip(counts) {
            self.seen_gain[e as usize] = (t.min_share
                + (1.0 - t.min_share) * (f64::from(n) / t.full_edge_cells).min(1.0))
                as f32;
        }
        self.seen_scratch = near;
    }

    /// Compares this step's scan with the previous step's, the odometry's displacement
    /// apart ([`crate::core::consistency`]), and keeps this one for the next step.
    fn check_scan(&mut self, input: &StepInput, delta: Vector2<f64>) {
        let cur = LastScan {
            free: input.free_distance.to_vec(),
            offset: input.heading_offset,
            range: input.sensor_range,
        };
        self.scan_check = match &self.last_scan {
            Some(prev) => {
                let rr = self.params.robot_radius;
                consistency::compare(
                    &prev.frame(),
                    &cur.frame(),
                    nalgebra::Rotation2::new(input.heading_offset) * delta,
                    rr,
                    rr + consistency::TOLERANCE_PAST_RADIUS,
                )
            }
            None => Consistency::default(),
        };
        self.last_scan = Some(cur);
    }

    /// The last step's scan-to-scan check: the previous step's lidar returns and this
    /// step's, each looked at from the other's pose (the odometry's displacement apart),
    /// and how many of them the other sees free floor well past.
    pub fn scan_consistency(&self) -> Consistency {
        self.scan_check
    }

    /// The heading correction: at a known place (the view matched a stored one and the
    /// belief is confident; never while lost, which does not come here), the heading
    /// offset moves `heading_gain` of the way towards the offset the match measured (the
    /// offset the observation was computed with plus the error the match found).
    fn correct_heading(&mut self, input: &StepInput, confidence: f64) {
        if let Some(err) = input.heading_error
            && confidence >= self.params.conf_threshold
        {
            let measured = input.heading_offset + err;
            let gap = wrap_angle(measured - self.heading_offset);
            self.heading_offset = wrap_angle(self.heading_offset + self.params.heading_gain * gap);
        }
    }

    /// Whether this step shows the robot was moved without its knowledge; if so the agent
    /// is now lost (relocalising).
    fn kidnapped(
        &mut self,
        o: u32,
        surprise: f64,
        predicted: Vector2<f64>,
        post: &Belief,
        input: &StepInput,
    ) -> bool {
        let excess = surprise - (self.obs.n_obs() as f64).ln();
        let contradicted = excess > self.params.surprise_threshold;
        let far = contradicted && self.far_explanation(o, predicted, surprise);
        // The lidar as a second modality: the expected number of headings in which it
        // contradicts the map at the states the posterior holds. The posterior weighs the
        // odometry pose and the lidar itself against the transition prediction: when the
        // move did not arrive where the transition model predicted (a stale or misplaced
        // edge) and a state under the odometry pose agrees with the lidar, the robot is
        // where it believes, and the transition model's error is learnt as such. Judged on
        // the prior alone, that prediction would call the robot lost, a lost step learns
        // nothing, and the same move would be chosen and "lost" again forever. When no
        // state near the pose agrees with the lidar the posterior keeps the contradiction.
        let lidar: f64 = post
            .entries()
            .iter()
            .filter(|e| e.1 >= 0.05)
            .map(|&(s, p)| p * f64::from(self.lidar_contradictions(s, predicted, input)))
            .sum();
        // Kidnapped: the lidar alone contradicts the map in enough headings, or the
        // observation is explained far away (better than here) and the lidar disagrees
        // somewhere too. A view that no state explains, near or far, is a new view (a new
        // place, a moved box, a place seen from a little off): the position stays and the
        // view is learnt. Calling it lost would stop learning with nowhere to relocalise
        // to (exploring, two new views in a row are the rule), until the timeout.
        let lidar_lost = lidar >= f64::from(self.params.lidar_contradictions_lost) - 1e-9;
        let obs_lost = contradicted && far && lidar >= 0.5;
        // The transition itself surprising (SPEC §6): this step's lidar cannot have been
        // measured where the odometry says the robot went from the previous step's. It
        // needs no map, so it holds where the map is young or fits anywhere (a robot
        // carried from a place it has just grown into a look-alike aisle: a new view
        // that no state explains, and a map around the believed state too sparse for
        // the lidar to contradict).
        let scan_lost = self.scan_check.says_moved_elsewhere();
        let lost_now = lidar_lost || obs_lost || scan_lost;
        if lost_now {
            self.odometry_refuted = scan_lost;
            self.lost_heading = None;
            self.stats.times_lost += 1;
            self.lost = Some(LostState {
                steps: 0,
                consistent: 0,
                last_argmax: None,
            });
        }
        lost_now
    }

    /// One step while lost: relocalised once one state holds the confidence threshold
    /// for `relocalise_steps` consistent steps; after `relocalise_timeout` steps dead
    /// reckoning is trusted again. Returns the belief to keep, and whether the agent fell
    /// back on dead reckoning in this step.
    fn relocalisation_step(
        &mut self,
        mut post: Belief,
        heading: Option<usize>,
        predicted: Vector2<f64>,
    ) -> (Belief, bool) {
        let Some(mut lost) = self.lost else {
            return (post, false);
        };
        let mut dead_reckoning = false;
        lost.steps += 1;
        let (am, conf) = post.argmax().unwrap_or((0, 0.0));
        let consistent = match (lost.last_argmax, heading) {
            (Some(p), _) if p == am => true,
            (Some(p), Some(k)) => self.trans[k].prob(p, am) >= 0.1,
            (Some(_), None) => false,
            (None, _) => true,
        };
        lost.consistent = match (conf >= self.params.conf_threshold, consistent) {
            (true, true) => lost.consistent + 1,
            (true, false) => 1,
            _ => 0,
        };
        lost.last_argmax = Some(am);
        if lost.consistent >= self.params.relocalise_steps {
            self.lost = None;
            let refuted = std::mem::take(&mut self.odometry_refuted);
            let lost_heading = self.lost_heading.take();
            if refuted
                || (self.poses[am as usize] - predicted).norm() > self.params.influence_radius
            {
                // Re-anchored on a state the odometry does not reach: the robot is
                // somewhere within its position model, and faces the way the last view
                // match of the lost episode measured (lost, perception searches a view at
                // any heading: a robot carried elsewhere was turned too, by any angle).
                // The frame turns by all of it, not by the tracking gain: the error is a
                // jump, not a drift.
                self.pose = self.poses[am as usize];
                self.pose_var = self.sigma_p().powi(2);
                // (Only with the heading correction on: with it off, perception keeps
                // the odometry's frame, which the agent's must then stay.)
                if let Some(h) = lost_heading
                    && self.params.heading_gain > 0.0
                {
                    self.heading_offset = h;
                }
            } else {
                // A false alarm: the state covers the odometry pose, which stays.
                self.pose = predicted;
            }
            self.stats.relocalisations += 1;
        } else if lost.steps >= self.params.relocalise_timeout {
            // Relocalisation failed (the agent may be somewhere it only imagined, or
            // nowhere it knows): trust dead reckoning again, at the state under the
            // odometry pose or at a new one.
            self.lost = None;
            self.odometry_refuted = false;
            self.lost_heading = None;
            self.pose = predicted;
            dead_reckoning = true;
            let r = self.params.influence_radius;
            post = match self.nearest_state(predicted, r) {
                Some((s, _)) => Belief::point(s),
                None => {
                    Belief::point(self.add_state([predicted.x, predicted.y], StateStatus::Visited))
                }
            };
        } else {
            self.lost = Some(lost);
            self.pose = predicted;
        }
        (post, dead_reckoning)
    }

    /// Places the robot after inference: a new visited state where no state covers the
    /// predicted pose, the measured pose of an imagined state on its first visit, or the
    /// pose corrected towards a visited state. Returns the states created.
    ///
    /// The believed pose follows the odometry (`predicted`) except for the pose
    /// correction, which weighs the odometry (variance `pose_var`, grown with the distance
    /// driven) against the believed state's position model (`N(μ_s, σ_p²)`, a visited
    /// state's measured place) as the product of the two Gaussians: the gain
    /// `κ = Q(s) · pose_var / (pose_var + σ_p²)`. Control stops a goal anywhere within its
    /// settle radius of the state, and a state covers `influence_radius`: the state's
    /// centre is not where the robot is, so pulling the pose onto it (`κ = Q(s)`) would
    /// put the believed pose, and with it the places growth proposes from the lidar
    /// measured at the true pose, up to that far from the truth, step after step. An
    /// imagined state's pose is only a prediction and never corrects the pose.
    fn place(&mut self, post: &mut Belief, predicted: Vector2<f64>) -> u32 {
        let (am, conf) = post.argmax().unwrap_or((0, 0.0));
        let r = self.params.influence_radius;
        if (self.poses[am as usize] - predicted).norm() > r
            && self.nearest_state(predicted, r).is_none()
        {
            // A place no state covers: the robot is somewhere new (e.g. stopped between
            // states). Add a visited state where it is.
            let s = self.add_state([predicted.x, predicted.y], StateStatus::Visited);
            *post = Belief::point(s);
            self.pose = predicted;
            return 1;
        }
        if conf < self.params.conf_threshold {
            self.pose = predicted;
        } else if !self.visited[am as usize] {
            // First visit of an imagined state: its pose was a prediction from the
            // lidar; now it is measured (learning A_p). The state moves to where the
            // robot actually arrived, so the map stays true to the world, and the
            // believed pose stays on the odometry (a robot that stopped short of the
            // predicted place is not there).
            self.relocate_state(am, predicted);
            self.pose = predicted;
        } else {
            // 4. pose correction: the product of the odometry's Gaussian and the state's.
            let var_p = self.sigma_p().powi(2);
            let kappa = conf * self.pose_var / (self.pose_var + var_p);
            let mu = self.poses[am as usize];
            self.pose = predicted + (mu - predicted) * kappa;
            self.pose_var *= 1.0 - kappa;
        }
        0
    }

    /// Learning (step 5). A motion reported reached that left the agent where it was
    /// (the target lay within control's tolerance, or the report is wrong) did not make
    /// the transition: it counts as blocked, so the same decision cannot repeat forever.
    /// That holds only when the robot did not get far (`moved`, the odometry's length of
    /// the move, under half the state spacing). A robot that drove a move's length and
    /// arrived where control aimed, while the belief stayed on the state it left, shows
    /// that the belief did not follow, not that the way is blocked: learning "blocked"
    /// then erases the edge the robot just drove (and the only way back to the imagined
    /// places behind it), so the move teaches the transition model nothing.
    fn learn_step(
        &mut self,
        o: u32,
        prev: &Belief,
        post: &Belief,
        heading: Option<usize>,
        motion: MotionOutcome,
        moved: f64,
    ) {
        self.learn_observation(o, post);
        if let Some(k) = heading {
            let stayed = prev.argmax().map(|p| p.0) == post.argmax().map(|p| p.0);
            let outcome = match motion {
                MotionOutcome::Reached if stayed && moved < self.params.spacing() / 2.0 => {
                    MotionOutcome::Blocked
                }
                MotionOutcome::Reached if stayed => MotionOutcome::None,
                m => m,
            };
            self.learn_transition(prev, post, k, outcome);
        }
    }

    /// Prior while tracking: the transition prediction (or the previous belief when the
    /// robot did not move), plus a small floor on the states near the predicted pose.
    fn tracking_prior(
        &self,
        prev: &Belief,
        heading: Option<usize>,
        predicted: Vector2<f64>,
    ) -> Belief {
        let mut w = match heading {
            Some(k) => self.predict_sparse(prev.entries(), k),
            None => prev.entries().to_vec(),
        };
        let r = 2.0 * self.params.influence_radius;
        self.index.for_each_near(predicted, r, |s| {
            if (self.poses[s as usize] - predicted).norm() <= r {
                w.push((s, SPATIAL_PRIOR_FLOOR));
            }
        });
        Belief::from_weights(w)
    }

    /// Prior while lost (SPEC §6, global relocalisation): uniform over the visited
    /// states, the places a view can relocalise the robot at; once a step has found one
    /// state at the confidence threshold, the transition prediction of that belief
    /// (the next step confirms it or not) mixed with `RELOCALISE_MIXING` of the uniform
    /// prior. Not the prediction of an unsure belief: from where the agent does not know
    /// it is, the map's transitions predict nothing, and carried from step to step they
    /// pile the belief onto imagined states (a new view, the rule while lost, is best
    /// explained by a place never seen), against which the view of a known place that
    /// comes next cannot win. No visited state yet: uniform over all.
    fn relocalisation_prior(&self, prev: &Belief, heading: Option<usize>) -> Belief {
        let confirming = self.lost.is_some_and(|l| l.consistent > 0);
        if prev.is_empty() || !confirming || self.visited_ids.is_empty() {
            if self.visited_ids.is_empty() {
                let n_all = self.n_states().max(1) as f64;
                return Belief::from_weights(
                    (0..self.n_states() as u32)
                        .map(|s| (s, 1.0 / n_all))
                        .collect(),
                );
            }
            let n = self.visited_ids.len() as f64;
            return Belief::from_weights(self.visited_ids.iter().map(|&s| (s, 1.0 / n)).collect());
        }
        let mut w = match heading {
            Some(k) if prev.len() * 8 > self.n_states() => {
                let mut x = vec![0.0; self.n_states()];
                prev.entries().iter().for_each(|&(s, p)| x[s as usize] = p);
                crate::core::transition_model::dense_predict(&self.trans[k], &x)
                    .into_iter()
                    .enumerate()
                    .filter(|e| e.1 > 0.0)
                    .map(|(s, p)| (s as u32, p * (1.0 - RELOCALISE_MIXING)))
                    .collect()
            }
            Some(k) => self
                .predict_sparse(prev.entries(), k)
                .into_iter()
                .map(|(s, p)| (s, p * (1.0 - RELOCALISE_MIXING)))
                .collect(),
            None => prev
                .entries()
                .iter()
                .map(|&(s, p)| (s, p * (1.0 - RELOCALISE_MIXING)))
                .collect::<Vec<_>>(),
        };
        let n_visited = self.visited_ids.len().max(1) as f64;
        w.extend(
            self.visited_ids
                .iter()
                .map(|&s| (s, RELOCALISE_MIXING / n_visited)),
        );
        Belief::from_weights(w)
    }

    /// `Σ_s P(· | s, heading) q(s)` as unmerged weights.
    pub(crate) fn predict_sparse(&self, q: &[(u32, f64)], k: usize) -> Vec<(u32, f64)> {
        self.trans[k].predict_sparse(q)
    }

    /// Brings the successor cache up to date: a record for every new state and for every
    /// state whose transition columns changed since the last refresh.
    pub(crate) fn refresh_successors(&mut self) {
        let n = self.n_states();
        if self.successors.len() > n {
            self.successors.clear();
        }
        let fresh_from = self.successors.len();
        for s in fresh_from..n {
            self.successors.refresh(s as StateId, &self.trans);
        }
        let mut touched = std::mem::take(&mut self.touched);
        for k in 0..self.trans.len() {
            self.trans[k].take_touched(&mut touched);
            for &s in &touched {
                if (s as usize) < fresh_from {
                    self.successors.refresh(s, &self.trans);
                }
            }
        }
        touched.clear();
        self.touched = touched;
    }

    /// Whether the successor cache holds what the transition columns give now.
    fn successors_fresh(&self) -> bool {
        self.successors.len() == self.n_states() && self.trans.iter().all(|t| t.untouched())
    }

    /// What the planner reads of the model (the successor cache only when fresh).
    pub(crate) fn plan_view(&self) -> PlanView<'_> {
        PlanView {
            params: &self.params,
            seed: self.seed,
            steps: self.stats.steps,
            poses: &self.poses,
            visited: &self.visited,
            obs: &self.obs,
            trans: &self.trans,
            successors: self.successors_fresh().then_some(&self.successors),
            belief: &self.belief,
            lost: self.lost.is_some(),
            goal: self.goal,
            seen_gain: &self.seen_gain,
            free_here: self.last_scan.as_ref().map(|l| l.free.as_slice()),
            last_action: self.last_action,
        }
    }

    /// Joint posterior `Q(s) ∝ P(o|s) P(p̂|s) prior(s)` and the predictive probability of
    /// the observation `Σ_s P(o|s) prior(s)`.
    fn posterior(
        &self,
        prior: &Belief,
        o: u32,
        predicted: Vector2<f64>,
        use_pose: bool,
        input: &StepInput,
    ) -> (Belief, f64) {
        let inv2s2 = 1.0 / (2.0 * self.sigma_p().powi(2));
        // Relocalising: the odometry may be wrong (a kidnapping) or right (a false
        // alarm); its pose weighs in with the odds of the latter, over the odometry's own
        // uncertainty.
        let lost_inv2s2 = 1.0 / (2.0 * (self.sigma_p().powi(2) + self.pose_var));
        let kidnap = self.params.kidnap_prior;
        let cost = self.params.lidar_contradiction_cost;
        let mut l_obs = 0.0;
        // (state, P(o|s)·P(p̂|s), prior): the lidar factor comes in between.
        let mut terms = Vec::with_capacity(prior.len());
        for &(s, pr) in prior.entries() {
            let lo = self.obs.likelihood(o, s);
            l_obs += lo * pr;
            let d2 = (self.poses[s as usize] - predicted).norm_squared();
            let lp = if use_pose {
                (-d2 * inv2s2).exp()
            } else if self.odometry_refuted {
                1.0
            } else {
                (-d2 * lost_inv2s2).exp() + kidnap
            };
            terms.push((s, lo * lp, pr));
        }
        // Tracking: the robot is at the predicted pose. Relocalising: that pose is not
        // trusted; each state is tried as where the robot is, the most likely
        // `LOST_LIDAR_CHECKS` of them (the others get the worst case).
        let mut checks =
            LidarBudget::new((!use_pose && cost > 0.0).then(|| terms.iter().map(|e| e.1 * e.2)));
        let worst = (-cost * self.trans.len() as f64).exp();
        let mut w = Vec::with_capacity(terms.len());
        for (s, lolp, pr) in terms {
            let ll = if cost <= 0.0 {
                1.0
            } else if checks.admits(lolp * pr) {
                let at = if use_pose {
                    predicted
                } else {
                    self.poses[s as usize]
                };
                (-cost * f64::from(self.lidar_contradictions(s, at, input))).exp()
            } else {
                worst
            };
            w.push((s, lolp * ll * pr));
        }
        let mut post = Belief::from_sorted_unchecked(w);
        post.normalise();
        if post.is_empty() {
            // Everything underflowed: fall back on the observation alone.
            post = Belief::from_weights(
                prior
                    .entries()
                    .iter()
                    .map(|&(s, pr)| (s, self.obs.likelihood(o, s) * pr.max(1e-300)))
                    .collect(),
            );
        }
        post.prune(POSTERIOR_EPS);
        (post, l_obs)
    }

    /// Is the observation explained much better by a visited state far from the
    /// predicted pose than by the prediction?
    fn far_explanation(&self, o: u32, predicted: Vector2<f64>, surprise: f64) -> bool {
        let d_far = 2.0 * self.params.influence_radius;
        self.obs.states_with(o).iter().any(|&s| {
            (self.poses[s as usize] - predicted).norm() > d_far
                && self.obs.likelihood(o, s).ln() + surprise > self.params.surprise_threshold
        })
    }

    fn learn_observation(&mut self, o: u32, post: &Belief) {
        let eta = self.params.eta_a;
        let here = post.argmax().map(|e| e.0);
        for &(s, q) in post.entries() {
            // An imagined state learns only once the robot is believed to be there: a view
            // taken elsewhere says nothing of what it looks like, and counting it would
            // spend the curiosity that should take the robot there.
            if q >= LEARN_EPS && (self.visited[s as usize] || Some(s) == here) {
                self.obs.learn(o, s, eta * q);
            }
        }
    }

    /// Transition learning for the executed move (SPEC §5, possible / impossible).
    fn learn_transition(&mut self, prev: &Belief, post: &Belief, k: usize, outcome: MotionOutcome) {
        let n = self.params.n_headings as usize;
        let rk = (k + n / 2) % n;
        let lr = self.params.learning_rates;
        let (b_min, b_max) = (self.params.b_min, self.params.b_max);
        let (pn, ps) = (self.params.prior_neighbour, self.params.prior_self);
        match outcome {
            MotionOutcome::Reached => {
                for &(s, qs) in prev.entries() {
                    if qs < LEARN_EPS {
                        continue;
                    }
                    for &(to, qt) in post.entries() {
                        if to == s || qt < LEARN_EPS {
                            continue;
                        }
                        let known = self.trans[k].prob(s, to) > 0.0;
                        let in_heading = self
                            .headings
                            .of(self.poses[to as usize] - self.poses[s as usize])
                            == Some(k);
                        if !(known || in_heading && qt >= 0.5 && qs >= 0.5) {
                            continue;
                        }
                        let w = qs * qt;
                        self.trans[k].link(s, to, pn, ps);
                        self.trans[k].add(s, to, lr.forward.possible * w, b_min, b_max);
                        self.trans[rk].link(to, s, pn, ps);
                        self.trans[rk].add(to, s, lr.reverse.possible * w, b_min, b_max);
                    }
                }
            }
            MotionOutcome::Blocked => {
                for &(s, qs) in prev.entries() {
                    if qs < LEARN_EPS {
                        continue;
                    }
                    let mut targets: Vec<(u32, f64)> = Vec::new();
                    self.trans[k].for_each_successor(s, |to, p| {
                        if to != s {
                            targets.push((to, p));
                        }
                    });
                    let z: f64 = targets.iter().map(|t| t.1).sum();
                    if z <= 0.0 {
                        continue;
                    }
                    for (to, p) in targets {
                        let w = qs * p / z;
                        self.trans[k].add(s, to, lr.forward.impossible * w, b_min, b_max);
                        self.trans[k].add(s, s, -lr.forward.impossible * w, b_min, b_max);
                        self.trans[rk].link(to, s, pn, ps);
                        self.trans[rk].add(to, s, lr.reverse.impossible * w, b_min, b_max);
                        self.trans[rk].add(to, to, -lr.reverse.impossible * w, b_min, b_max);
                    }
                }
            }
            MotionOutcome::None => {}
        }
    }

    /// Checks the goal, plans, and builds the decision.
    fn decide(&mut self, o: u32, surprise: f64, created: u32) -> Decision {
        let (state, confidence) = self.belief.argmax().unwrap_or((0, 0.0));
        let mut reached = false;
        if let Some(goal) = self.goal
            && self.lost.is_none()
        {
            let obs_ok = goal.observation.is_none_or(|g| g == o);
            let pose_ok = goal
                .pose
                .is_none_or(|[x, y, r]| (self.pose - Vector2::new(x, y)).norm() <= r);
            if obs_ok && pose_ok {
                reached = true;
                if !self.goal_reached {
                    self.stats.goals_reached += 1;
                }
                self.goal_reached = true;
            }
        }
        let mode = self.mode();
        // Every step, planned or not, so the changed columns never pile up (a robot
        // staying at its goal learns without planning).
        self.refresh_successors();
        let action = if reached && self.params.on_goal_reached == OnGoalReached::Stay {
            Action::Stay
        } else {
            if reached {
                self.clear_goal();
            }
            let (a, children) = crate::core::planner::plan(&self.plan_view());
            self.last_plan = children;
            a
        };
        let exploration = crate::core::planner::exploration_status(&self.plan_view());
        // Exploring with no goal, STAY earns nothing: the tree chose it because no path
        // within its horizon was worth more than 0, and staying changes nothing it plans
        // with, so it would stay for good. Yet the verdict found an imagined state worth
        // its expected free energy by the cheapest way there (`G < 0`, the map-wide
        // search the tree's discounted horizon does not see to the end): the agent takes
        // that way's first move. Once that way is blocked, its collision cost rises until
        // the state is not worth it and the verdict says complete.
        let action = match (action, exploration.way) {
            // Explore: not lost, and no goal.
            (Action::Stay, Some(k)) if mode == Mode::Explore && !exploration.complete => {
                Action::Heading(k as u16)
            }
            (a, _) => a,
        };
        let target_state = self.target_of(action, state);
        self.last_action = Some(action);
        let tp = self.target_pose(action, mode, state, confidence, target_state);
        Decision {
            action,
            target_state,
            target_pose: [tp.x, tp.y],
            tolerance: self.sigma_p(),
            mode,
            goal_reached: reached,
            state,
            confidence,
            pose: [self.pose.x, self.pose.y],
            heading_offset: self.heading_offset,
            surprise,
            new_states: created,
            exploration,
        }
    }

    /// Where control is sent: the target state's place; while lost, a move relative to
    /// where the robot is, as the odometry measures it (the map's places are not where
    /// the agent believes it is): one state spacing along the heading, or, once a state
    /// holds the confidence threshold, the target's offset from that state.
    fn target_pose(
        &self,
        action: Action,
        mode: Mode,
        state: StateId,
        confidence: f64,
        target_state: StateId,
    ) -> Vector2<f64> {
        let tp = self.poses[target_state as usize];
        match action {
            Action::Heading(k) if mode == Mode::Lost => {
                if confidence >= self.params.conf_threshold && target_state != state {
                    // The map's offset turned into the robot's frame by the turn this
                    // step's view match measured (a kidnapping turns the robot too).
                    let turn = nalgebra::Rotation2::new(
                        self.lost_heading
                            .map_or(0.0, |h| wrap_angle(h - self.heading_offset)),
                    );
                    self.pose + turn * (tp - self.poses[state as usize])
                } else {
                    self.pose + self.headings.unit(k as usize) * self.params.spacing()
                }
            }
            Action::Stay if mode == Mode::Lost => self.pose,
            _ => tp,
        }
    }

    /// The state an action leads to with the highest probability (not the state itself,
    /// unless nothing else is possible).
    fn target_of(&self, action: Action, state: StateId) -> StateId {
        let Some(k) = action.heading() else {
            return state;
        };
        let mut best: Option<(u32, f64)> = None;
        let next = Belief::from_weights(self.predict_sparse(self.belief.entries(), k));
        for &(to, p) in next.entries() {
            if to != state && best.is_none_or(|b| p > b.1 || (p == b.1 && to < b.0)) {
                best = Some((to, p));
            }
        }
        best.map(|b| b.0).unwrap_or(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The warehouse robot's spacing: states 2 m apart, covering 1.8 m.
    fn params() -> ModelParams {
        ModelParams {
            influence_radius: 1.8,
            robot_radius: 0.2,
            node_lookahead: 5,
            ..ModelParams::default()
        }
    }

    /// A visited state A at the origin seen as view 0, the agent on it, and `b` at 2 m
    /// in heading 0 (imagined, or visited with view 1); the last action went towards `b`.
    fn two_states(b_visited: bool) -> (Model, StateId, StateId) {
        let mut m = Model::new(params(), 1).unwrap();
        let a = m.add_state([0.0, 0.0], StateStatus::Visited);
        m.observe(a, 0, 5.0);
        let status = if b_visited {
            StateStatus::Visited
        } else {
            StateStatus::Imagined
        };
        let b = m.add_state([2.0, 0.0], status);
        if b_visited {
            m.observe(b, 1, 5.0);
        }
        m.link(a, 0, b, 0.0);
        m.place_at(a);
        m.set_last_action(Action::Heading(0));
        (m, a, b)
    }

    fn arrive(m: &mut Model, observation: u32, delta: [f64; 2]) -> Decision {
        let n = (m.params.n_headings * m.params.bearings_per_heading) as usize;
        let free = vec![10.0; n];
        m.update(&StepInput {
            observation,
            free_distance: &free,
            sensor_range: 12.0,
            odometry_delta: delta,
            heading_offset: 0.0,
            heading_error: None,
            motion: MotionOutcome::Reached,
        })
        .unwrap()
    }

    /// A step that sees view 0 and the free distances `free` (12 m lidar), after moving
    /// `delta` with no motion outcome to report.
    fn still_input(free: &[f64], delta: [f64; 2]) -> StepInput<'_> {
        StepInput {
            observation: 0,
            free_distance: free,
            sensor_range: 12.0,
            odometry_delta: delta,
            heading_offset: 0.0,
            heading_error: None,
            motion: MotionOutcome::None,
        }
    }

    /// The heading correction: a view match at a confidently known place moves the heading
    /// offset `heading_gain` of the way towards what it measured; an unmatched view, an
    /// unsure belief or a lost agent leave it; a restored snapshot keeps it.
    #[test]
    fn a_known_view_corrects_the_heading_offset_half_way() {
        let n = (params().n_headings * params().bearings_per_heading) as usize;
        let free = vec![10.0; n];
        // Each step stays on A (as if the agent had chosen to stay).
        let step = |m: &mut Model, offset: f64, error: Option<f64>| {
            m.set_last_action(Action::Stay);
            m.update(&StepInput {
                heading_offset: offset,
                heading_error: error,
                ..still_input(&free, [0.0, 0.0])
            })
            .unwrap()
        };
        let (mut m, _, _) = two_states(false);
        m.params.heading_gain = 0.5;
        let d = step(&mut m, 0.0, None);
        assert_eq!(d.heading_offset, 0.0, "no measurement, no correction");
        // The view of A matched, 0.1 rad off: half of it is taken.
        let d = step(&mut m, 0.0, Some(0.1));
        assert!(d.confidence >= m.params.conf_threshold);
        assert!(
            (d.heading_offset - 0.05).abs() < 1e-12,
            "{}",
            d.heading_offset
        );
        // Perception computed this one with the new offset and still measures 0.05: the
        // offset moves half of the remaining way, to 0.075.
        let d = step(&mut m, 0.05, Some(0.05));
        assert!(
            (d.heading_offset - 0.075).abs() < 1e-12,
            "{}",
            d.heading_offset
        );
        // Across ±π the offset takes the short way round.
        m.heading_offset = 3.1;
        let d = step(&mut m, 3.1, Some(0.1));
        assert!(
            (d.heading_offset - (3.15 - std::f64::consts::TAU)).abs() < 1e-9,
            "{}",
            d.heading_offset
        );
        let restored = Model::restore(&m.snapshot()).unwrap();
        assert_eq!(restored.heading_offset, m.heading_offset);
        // A gain of 0 (the default) turns it off.
        let (mut off, _, _) = two_states(false);
        assert_eq!(off.params.heading_gain, 0.0);
        assert_eq!(step(&mut off, 0.0, Some(0.1)).heading_offset, 0.0);
        // An unsure belief does not correct.
        let (mut unsure, _, _) = two_states(false);
        unsure.params.heading_gain = 0.5;
        let input = StepInput {
            heading_error: Some(0.1),
            ..still_input(&free, [0.0, 0.0])
        };
        unsure.correct_heading(&input, unsure.params.conf_threshold - 0.01);
        assert_eq!(unsure.heading_offset, 0.0);
        unsure.correct_heading(&input, unsure.params.conf_threshold);
        assert!((unsure.heading_offset - 0.05).abs() < 1e-12);
        // Nor does a lost agent.
        let (mut lost, a, _) = two_states(false);
        lost.params.heading_gain = 0.5;
        make_lost(&mut lost, a);
        let d = step(&mut lost, 0.0, Some(0.1));
        assert_eq!(d.heading_offset, 0.0);
        // Bad values are refused, naming the field, and change nothing.
        let before = m.snapshot();
        for (offset, error) in [
            (f64::NAN, None),
            (0.0, Some(f64::INFINITY)),
            (0.0, Some(4.0)),
        ] {
            let e = m
                .update(&StepInput {
                    heading_offset: offset,
                    heading_error: error,
                    ..still_input(&free, [0.0, 0.0])
                })
                .unwrap_err();
            assert!(e.to_string().contains("heading_"), "{e}");
        }
        assert_eq!(m.snapshot(), before);
    }

    /// Puts the robot on `s` and makes the agent lost, with no belief and no last action
    /// (the state just after a kidnapping was detected).
    fn make_lost(m: &mut Model, s: StateId) {
        m.place_at(s);
        m.lost = Some(LostState {
            steps: 0,
            consistent: 0,
            last_argmax: None,
        });
        m.belief = Belief::default();
        m.last_action = None;
    }

    /// Drives `m` (one visited state, placed) through `steps` steps of random lidar and
    /// views, one move in five blocked: it grows, learns from blocked moves and free
    /// ones, is lost and relocalises. `after(m, step)` runs after each step; returns the
    /// blocked moves.
    fn random_run(m: &mut Model, steps: usize, mut after: impl FnMut(&mut Model, usize)) -> usize {
        let n = (m.params.n_headings * m.params.bearings_per_heading) as usize;
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut motion = MotionOutcome::None;
        let mut delta = [0.0, 0.0];
        let mut blocked = 0;
        for step in 0..steps {
            // Open floor but for a few random returns: too few (under 24 between two
            // steps) for the scan-to-scan check to decide on, as random returns would
            // otherwise make every step a kidnapping.
            let free: Vec<f64> = (0..n)
                .map(|_| {
                    if next() % 100 < 12 {
                        0.4 + (next() % 1000) as f64 / 1000.0 * 8.0
                    } else {
                        12.0
                    }
                })
                .collect();
            let d = m
                .update(&StepInput {
                    observation: (next() % 40) as u32,
                    free_distance: &free,
                    sensor_range: 12.0,
                    odometry_delta: delta,
                    heading_offset: 0.0,
                    heading_error: None,
                    motion,
                })
                .unwrap();
            after(m, step);
            let p = m.pose();
            if next() % 5 == 0 {
                motion = MotionOutcome::Blocked;
                delta = [0.0, 0.0];
                blocked += 1;
            } else {
                motion = MotionOutcome::Reached;
                delta = [d.target_pose[0] - p[0], d.target_pose[1] - p[1]];
            }
        }
        blocked
    }

    /// A model with one visited state, placed on it (the start of [`random_run`]).
    fn one_state_model() -> Model {
        let mut m = Model::new(params(), 7).unwrap();
        let a = m.add_state([0.0, 0.0], StateStatus::Visited);
        m.observe(a, 0, 5.0);
        m.place_at(a);
        m
    }

    /// The planner's successor cache against the transition columns over a run that
    /// grows, learns from blocked moves and from free ones, relocalises and restores: after
    /// every step (and after `recompute_derived`) the refreshed cache is the columns bit
    /// for bit, and the plan is lent the cache only when it is fresh.
    #[test]
    fn the_successor_cache_is_the_transition_columns_after_every_step() {
        let mut m = one_state_model();
        let blocked = random_run(&mut m, 300, |m, step| {
            // Whatever the step changed after its plan is still to refresh.
            assert_eq!(
                m.plan_view().successors.is_some(),
                m.trans.iter().all(|t| t.untouched()) && m.successors.len() == m.n_states()
            );
            m.refresh_successors();
            assert!(m.plan_view().successors.is_some());
            m.successors
                .check(&m.trans, m.n_states())
                .unwrap_or_else(|e| panic!("step {step}: {e}"));
            if step % 50 == 49 {
                m.recompute_derived();
                m.refresh_successors();
                m.successors.check(&m.trans, m.n_states()).unwrap();
            }
        });
        assert!(m.n_states() > 50, "the map grew: {} states", m.n_states());
        assert!(blocked > 20);
        assert!(m.stats.times_lost >= 1 && m.stats.relocalisations >= 1);
        // A restored snapshot rebuilds its cache whole at its first refresh (its first
        // plan).
        let mut r = Model::restore(&m.snapshot()).unwrap();
        assert!(r.plan_view().successors.is_none());
        r.refresh_successors();
        r.successors.check(&r.trans, r.n_states()).unwrap();
    }

    /// A restored snapshot is the model bit for bit, after a run that grows (columns
    /// outgrowing their slots included), learns, is lost and relocalises: its snapshot is
    /// the same bytes (the column sums as the model kept them), and so is every snapshot
    /// of the next 30 steps.
    #[test]
    fn a_restored_model_is_the_model_bit_for_bit_and_goes_on_alike() {
        let mut m = one_state_model();
        random_run(&mut m, 400, |_, _| {});
        assert!(m.n_states() > 50, "{} states", m.n_states());
        assert!(m.stats.times_lost >= 1 && m.stats.relocalisations >= 1);
        let bytes = m.snapshot();
        let mut r = Model::restore(&bytes).unwrap();
        assert!(r.snapshot() == bytes);
        let mut after = Vec::new();
        random_run(&mut m, 30, |m, _| after.push(m.snapshot()));
        random_run(&mut r, 30, |r, step| {
            assert!(
                r.snapshot() == after[step],
                "step {step}: the restored model parted"
            );
        });
    }

    /// A false alarm while the odometry is right: two far-apart visited states look the
    /// same (view 0), the robot stands on A, and the agent is made lost. The odometry pose
    /// still weighs in (at the odds of a false alarm), so it relocalises on A, not on the
    /// look-alike B, and keeps its pose; with the pose ignored while lost the belief
    /// would stay split between the two and never reach the confidence threshold.
    #[test]
    fn a_false_alarm_relocalises_where_the_odometry_is_among_look_alikes() {
        let mut m = Model::new(params(), 1).unwrap();
        let a = m.add_state([0.0, 0.0], StateStatus::Visited);
        let b = m.add_state([20.0, 0.0], StateStatus::Visited);
        m.observe(a, 0, 5.0);
        m.observe(b, 0, 5.0);
        make_lost(&mut m, a);
        let free = scan_with(&m, &[]);
        let input = still_input(&free, [0.05, 0.0]);
        let mut last = None;
        for _ in 0..m.params.relocalise_steps {
            last = Some(m.update(&input).unwrap());
        }
        let d = last.unwrap();
        assert!(
            !m.is_lost(),
            "relocalised after two consistent steps: {d:?}"
        );
        assert_eq!(d.state, a, "{d:?}");
        assert!(
            (d.pose[0] - 0.1).abs() < 1e-9 && d.pose[1].abs() < 1e-9,
            "a false alarm keeps the odometry pose: {:?}",
            d.pose
        );
        assert_eq!(m.stats().relocalisations, 1);
    }

    /// On a map larger than the lost step's lidar budget, the budget goes to the likely
    /// states first. Two far states T and L look alike (view 0); the lidar contradicts L
    /// (its map holds walls where the scan sees free space) and agrees with T. Before
    /// them, in state order, come more than the budget of other places, equally unlikely.
    /// The agent relocalises on T; had the ties used up the budget before T and L were
    /// reached (both charged the worst case), it could not tell them apart.
    #[test]
    fn a_lost_step_on_a_large_map_checks_the_lidar_at_the_likely_states() {
        use crate::core::transition_model::VERDICT_BLOCKED;
        let mut m = Model::new(params(), 1).unwrap();
        let fillers = LOST_LIDAR_CHECKS + 200;
        for i in 0..fillers {
            let s = m.add_state(
                [-50.0 - 2.0 * (i % 40) as f64, 2.0 * (i / 40) as f64],
                StateStatus::Visited,
            );
            m.observe(s, 1 + i as u32, 5.0);
        }
        let t = m.add_state([60.0, 0.0], StateStatus::Visited);
        let l = m.add_state([90.0, 0.0], StateStatus::Visited);
        m.observe(t, 0, 5.0);
        m.observe(l, 0, 5.0);
        make_lost(&mut m, 0);
        let free = scan_with(&m, &[]);
        let input = still_input(&free, [0.0, 0.0]);
        let mut last = None;
        for _ in 0..m.params.relocalise_steps {
            for k in 0..3 {
                m.trans[k].set_verdict(l, VERDICT_BLOCKED);
            }
            last = Some(m.update(&input).unwrap());
        }
        let d = last.unwrap();
        assert!(m.n_states() > LOST_LIDAR_CHECKS + 2);
        assert!(!m.is_lost(), "relocalised: {d:?}");
        assert_eq!(d.state, t, "{d:?}");
    }

    /// Free distances (bearing `i` at `i · 6°`): 10 m everywhere except `blocked`.
    fn scan_with(m: &Model, blocked: &[(usize, f64)]) -> Vec<f64> {
        let n = (m.params.n_headings * m.params.bearings_per_heading) as usize;
        let mut free = vec![10.0; n];
        for &(i, d) in blocked {
            free[i] = d;
        }
        free
    }

    /// A state in the next aisle, behind a wall the lidar sees, does not cover the
    /// places of this one: growth proposes the place 2 m ahead although that state lies
    /// within the influence radius of it. In the open the same state covers the place
    /// and nothing is created.
    #[test]
    fn growth_is_not_stopped_by_a_state_behind_a_wall() {
        let grown = |wall: bool| {
            let mut m = Model::new(params(), 1).unwrap();
            let s = m.add_state([0.0, 0.0], StateStatus::Visited);
            // 1.2 m from the place 2 m ahead in heading 0, at a bearing of 31°.
            m.add_state([2.0, 1.2], StateStatus::Visited);
            m.place_at(s);
            // The wall: bearings 24°–42° see 0.5 m.
            let blocked: Vec<(usize, f64)> = if wall {
                (4..=7).map(|i| (i, 0.5)).collect()
            } else {
                Vec::new()
            };
            let free = scan_with(&m, &blocked);
            m.grow(s, &still_input(&free, [0.0, 0.0]));
            (0..m.n_states() as StateId)
                .filter(|&t| (m.poses[t as usize] - Vector2::new(2.0, 0.0)).norm() < 0.1)
                .count()
        };
        assert_eq!(grown(true), 1, "the place ahead is proposed");
        assert_eq!(grown(false), 0, "covered by the state in sight");
    }

    /// A state the robot sees, across a shelf from the place it would cover, does not
    /// cover it: the robot at the end of two aisles proposes the place 2 m down this one
    /// although the state in the next aisle lies within the influence radius of it and is
    /// in sight. Without the shelf the same state covers the place.
    #[test]
    fn growth_is_not_stopped_by_a_state_across_a_shelf() {
        let grown = |shelf: bool| {
            let mut m = Model::new(params(), 1).unwrap();
            let s = m.add_state([0.0, 0.0], StateStatus::Visited);
            // In the next aisle, 1.2 m from the place 2 m ahead, seen at a bearing of 31°.
            m.add_state([2.0, 1.2], StateStatus::Visited);
            m.place_at(s);
            // The shelf between the aisles, along y = 0.6 from x = 1.5 on: the bearings of
            // 12° and 18° (6° apart) end on it.
            let blocked: Vec<(usize, f64)> = if shelf {
                (2..=3)
                    .map(|i| (i, 0.6 / (i as f64 * 6f64).to_radians().sin()))
                    .collect()
            } else {
                Vec::new()
            };
            let free = scan_with(&m, &blocked);
            m.grow(s, &still_input(&free, [0.0, 0.0]));
            (0..m.n_states() as StateId)
                .filter(|&t| (m.poses[t as usize] - Vector2::new(2.0, 0.0)).norm() < 0.1)
                .count()
        };
        assert_eq!(grown(true), 1, "the place down this aisle is proposed");
        assert_eq!(grown(false), 0, "covered through open floor");
    }

    /// A wall the lidar sees in a heading's sector is held against that heading's edge
    /// only when the wall stands between the robot and the edge's target: an edge filed
    /// under heading 11 whose target lies straight ahead (in heading 0, free) keeps its
    /// probability; once the lidar sees the way to the target blocked too, it drops.
    #[test]
    fn growth_blames_an_edge_only_for_a_wall_short_of_its_target() {
        let after = |wall_ahead: bool| {
            let mut m = Model::new(params(), 1).unwrap();
            let s = m.add_state([0.0, 0.0], StateStatus::Visited);
            let t = m.add_state([2.0, 0.0], StateStatus::Visited);
            // Learnt as the reverse of a move whose heading did not match the geometry.
            m.link(s, 11, t, 5.0);
            m.place_at(s);
            let before = m.trans[11].prob(s, t);
            // Heading 11's sector (bearings 45°–15° right of +x, 6° apart) ends at 0.5 m;
            // ahead is free unless `wall_ahead`.
            let mut blocked: Vec<(usize, f64)> = (52..=58).map(|i| (i, 0.5)).collect();
            if wall_ahead {
                blocked.extend([(59, 0.5), (0, 0.5), (1, 0.5)]);
            }
            let free = scan_with(&m, &blocked);
            m.grow(s, &still_input(&free, [0.0, 0.0]));
            (before, m.trans[11].prob(s, t))
        };
        let (before, kept) = after(false);
        assert_eq!(kept, before, "no wall between the robot and the target");
        let (before, dropped) = after(true);
        assert!(dropped < before - 0.1, "{before} -> {dropped}");
    }

    /// A move the transition model predicted, that the odometry pose, the view and the
    /// lidar all reject, is the transition model's error, not a kidnapping. The robot is
    /// sent from A towards B, control reports it reached without the robot moving (B lay
    /// within its tolerance), and the lidar sees walls at 1 m all round: B's five
    /// passages all end behind them (A's one passage, to B, too). Judged on the
    /// transition prediction (B, with the walls contradicting its passages) the agent
    /// would call itself lost, learn nothing, and be sent to B again at the next step,
    /// forever (measured in a warehouse run before this was fixed). The posterior, which
    /// weighs the pose and the lidar, holds A: the agent is not lost, and the move that got
    /// nowhere is learnt as blocked.
    #[test]
    fn a_move_the_pose_and_the_lidar_reject_is_learnt_not_a_kidnapping() {
        let (mut m, a, b) = two_states(true);
        m.link(a, 0, b, 5.0);
        for (k, to) in [
            (0, [4.0, 0.0]),
            (2, [3.7, 1.0]),
            (3, [2.0, 2.0]),
            (9, [2.0, -2.0]),
        ] {
            let t = m.add_state(to, StateStatus::Visited);
            m.observe(t, 2 + k as u32, 5.0);
            m.link(b, k, t, 5.0);
        }
        let t = m.add_state([3.7, -1.0], StateStatus::Visited);
        m.link(b, 10, t, 5.0);
        let prior = Belief::from_weights(m.predict_sparse(m.belief.entries(), 0));
        assert!(
            prior.argmax().unwrap().0 == b,
            "the move predicts B: {prior:?}"
        );
        let before = m.trans[0].prob(a, b);
        let n = (m.params.n_headings * m.params.bearings_per_heading) as usize;
        let walls = vec![1.0; n];
        let d = m
            .update(&StepInput {
                observation: 0,
                free_distance: &walls,
                sensor_range: 12.0,
                odometry_delta: [0.02, 0.0],
                heading_offset: 0.0,
                heading_error: None,
                motion: MotionOutcome::Reached,
            })
            .unwrap();
        assert_ne!(d.mode, Mode::Lost, "a stale edge called a kidnapping");
        assert_eq!(d.state, a);
        let after = m.trans[0].prob(a, b);
        assert!(
            after < before - 0.1,
            "A → B learnt as blocked: {before} -> {after}"
        );
    }

    /// A move reported reached after the robot drove a move's length, with the belief
    /// still on the state it left, teaches the transition nothing: the belief did not
    /// follow the robot. Only a move that got nowhere counts as blocked.
    #[test]
    fn a_move_the_belief_did_not_follow_is_not_learnt_as_blocked() {
        let edge_after = |moved: f64| {
            let (mut m, a, b) = two_states(true);
            let before = m.trans[0].prob(a, b);
            let here = Belief::from_weights(vec![(a, 1.0)]);
            m.learn_step(0, &here, &here, Some(0), MotionOutcome::Reached, moved);
            (before, m.trans[0].prob(a, b))
        };
        let (before, after) = edge_after(2.0);
        assert_eq!(after, before, "drove 2 m: no evidence either way");
        let (before, after) = edge_after(0.1);
        assert!(
            after < before - 0.1,
            "got nowhere: blocked ({before} -> {after})"
        );
    }

    /// Places are as large as the space around the robot: in a 0.9 m aisle that ends
    /// 1.7 m ahead (its last half metre open to the side) growth proposes a place short of
    /// the end wall, from which the side opening is seen; at the profile's 2 m spacing the
    /// next place would lie behind the end wall. In the open the profile's spacing holds: nothing
    /// nearer than 2 m is proposed.
    #[test]
    fn growth_scales_places_to_the_space_around_the_robot() {
        let grown = |aisle: bool| {
            let mut m = Model::new(params(), 1).unwrap();
            let s = m.add_state([0.0, 0.0], StateStatus::Visited);
            m.place_at(s);
            let n = (m.params.n_headings * m.params.bearings_per_heading) as usize;
            let free: Vec<f64> = (0..n)
                .map(|i| {
                    if !aisle {
                        return 10.0;
                    }
                    let (y, x) = (i as f64 * std::f64::consts::TAU / n as f64).sin_cos();
                    // Side walls at y = ±0.45, the end wall at x = 1.7 (the aisle goes
                    // on 3 m behind), the side opening above 1.2 <= x <= 1.7.
                    let side = if y.abs() > 1e-9 {
                        0.45 / y.abs()
                    } else {
                        f64::INFINITY
                    };
                    let end = if x > 1e-9 {
                        1.7 / x
                    } else if x < -1e-9 {
                        3.0 / -x
                    } else {
                        f64::INFINITY
                    };
                    let at_side = side * x;
                    if side < end && !(y > 0.0 && (1.2..=1.7).contains(&at_side)) {
                        side
                    } else if side < end {
                        5.0
                    } else {
                        end
                    }
                })
                .collect();
            m.grow(s, &still_input(&free, [0.0, 0.0]));
            (1..m.n_states() as StateId)
                .map(|t| m.poses[t as usize].norm())
                .collect::<Vec<_>>()
        };
        // A place down the aisle, short of its end wall.
        let aisle = grown(true);
        assert!(aisle.iter().any(|&d| d < 1.5), "{aisle:?}");
        let open = grown(false);
        assert!(
            !open.is_empty() && open.iter().all(|&d| d > 1.9),
            "{open:?}"
        );
    }

    /// A view taken elsewhere is not learnt by an imagined state (its curiosity stays for
    /// when the robot gets there); the state the robot is believed at learns it, imagined
    /// or not.
    #[test]
    fn an_imagined_state_learns_a_view_only_where_the_robot_is() {
        let (mut m, a, b) = two_states(false);
        let before = m.obs.total(a);
        m.learn_observation(3, &Belief::from_weights(vec![(a, 0.9), (b, 0.1)]));
        assert!(m.obs.total(a) > before);
        assert_eq!(m.obs.total(b), 0.0, "imagined b learnt a view taken at a");
        m.learn_observation(3, &Belief::from_weights(vec![(a, 0.2), (b, 0.8)]));
        assert!(m.obs.total(b) > 0.0, "the believed state learns");
    }

    /// A view that no state explains, near or far, on arrival at a visited state is a new
    /// view of the place: learnt there, not a kidnapping (with nowhere to relocalise to,
    /// being lost would only stop learning until the timeout), even twice in a row and
    /// with the lidar disagreeing a little (one heading).
    #[test]
    fn a_new_view_twice_in_a_row_is_learnt_not_a_kidnapping() {
        use crate::core::transition_model::VERDICT_BLOCKED;
        let (mut m, a, b) = two_states(true);
        // Well-known views, so a new one is surprising (excess over the threshold).
        m.observe(a, 0, 45.0);
        m.observe(b, 1, 45.0);
        // Both states hold a wall in heading 3 that the lidar (free everywhere) sees past:
        // one contradiction per state. Growth clears the verdict once it sees it free, so
        // it is set again before each step.
        let wall = |m: &mut Model| {
            m.trans[3].set_verdict(a, VERDICT_BLOCKED);
            m.trans[3].set_verdict(b, VERDICT_BLOCKED);
        };
        wall(&mut m);
        let d = arrive(&mut m, 7, [2.0, 0.0]);
        assert_eq!(d.mode, Mode::Explore, "{d:?}");
        assert!(
            d.surprise - 8f64.ln() > m.params.surprise_threshold,
            "{d:?}"
        );
        m.set_last_action(Action::Stay);
        wall(&mut m);
        let d = arrive(&mut m, 8, [0.0, 0.0]);
        assert!(
            d.surprise - 9f64.ln() > m.params.surprise_threshold,
            "{d:?}"
        );
        assert_eq!(d.mode, Mode::Explore, "{d:?}");
        assert_eq!(d.state, b);
        assert!(m.observation_likelihood(8, b) > m.observation_likelihood(8, a));
    }

    /// The free distances a robot at `at` measures in a 6 × 3 m room centred on the
    /// origin (walls at |x| = 3, |y| = 1.5), `n` bearings, 3.5 m lidar.
    fn in_room(at: [f64; 2], n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                let (dx, dy) = (a.cos(), a.sin());
                let tx = if dx.abs() > 1e-9 {
                    ((3.0f64.copysign(dx)) - at[0]) / dx
                } else {
                    f64::INFINITY
                };
                let ty = if dy.abs() > 1e-9 {
                    ((1.5f64.copysign(dy)) - at[1]) / dy
                } else {
                    f64::INFINITY
                };
                tx.min(ty).min(3.5)
            })
            .collect()
    }

    /// A kidnapping the map cannot show: the agent has seen only a few new views in a
    /// room (every one new, no state to contradict), then the lidar reads a place the
    /// odometry cannot have reached from the last one. The scan-to-scan check calls it
    /// lost, learning stops (no state is added), and while lost it moves along a heading
    /// the lidar sees open, to a place relative to where it is. The same scans with the
    /// odometry that fits them are a walk, not a kidnapping.
    #[test]
    fn a_scan_the_odometry_cannot_explain_is_a_kidnapping_and_the_lost_agent_moves() {
        let p = ModelParams {
            robot_radius: 0.2,
            ..ModelParams::default()
        };
        let n = p.n_bearings();
        let step = |m: &mut Model, o: u32, at: [f64; 2], delta: [f64; 2]| {
            let free = in_room(at, n);
            m.update(&StepInput {
                observation: o,
                free_distance: &free,
                sensor_range: 3.5,
                odometry_delta: delta,
                heading_offset: 0.0,
                heading_error: None,
                motion: MotionOutcome::Reached,
            })
            .unwrap()
        };
        // A walk along the room: every step consistent.
        let walk = [[-2.0, 0.0], [-1.2, 0.3], [-0.4, 0.0], [0.4, -0.3]];
        let mut m = Model::new(p.clone(), 7).unwrap();
        let mut last = walk[0];
        for (o, &at) in walk.iter().enumerate() {
            let d = step(&mut m, o as u32, at, [at[0] - last[0], at[1] - last[1]]);
            last = at;
            assert_ne!(d.mode, Mode::Lost, "step {o}: {:?}", m.scan_consistency());
            assert!(
                m.scan_consistency().share() < 0.1,
                "{:?}",
                m.scan_consistency()
            );
        }
        assert!(
            m.scan_consistency().checked >= 24,
            "{:?}",
            m.scan_consistency()
        );
        // Carried to the far corner of the room while the odometry says it moved 0.8 m
        // on: a new view, and scans that disagree.
        let states = m.n_states();
        let d = step(&mut m, 9, [2.4, 1.0], [0.8, 0.0]);
        let c = m.scan_consistency();
        assert!(c.says_moved_elsewhere(), "{c:?}");
        assert_eq!(d.mode, Mode::Lost, "{c:?}");
        assert_eq!(m.n_states(), states, "a state was added while lost");
        // Lost and unsure: a move along a heading the lidar sees open for a whole
        // spacing, to the robot's own pose plus one spacing (not to a state's place).
        let free = in_room([2.4, 1.0], n);
        let k = d.action.heading().expect("lost, the agent moves");
        let per = n / p.n_headings as usize;
        assert!(free[k * per] >= p.spacing(), "heading {k}: {free:?}");
        let off = Vector2::new(d.target_pose[0] - d.pose[0], d.target_pose[1] - d.pose[1]);
        assert!((off.norm() - p.spacing()).abs() < 1e-9, "{d:?}");
        // The same last scan with the odometry that fits it: no kidnapping.
        let mut m = Model::new(p, 7).unwrap();
        let mut last = walk[0];
        for (o, &at) in walk.iter().chain([[2.4, 1.0]].iter()).enumerate() {
            let d = step(&mut m, o as u32, at, [at[0] - last[0], at[1] - last[1]]);
            last = at;
            assert_ne!(d.mode, Mode::Lost, "{:?}", m.scan_consistency());
        }
    }

    #[test]
    fn a_short_arrival_at_an_imagined_state_keeps_the_odometry_pose_and_measures_the_state() {
        // Control reports reached 0.5 m short of the imagined state (within its settle
        // radius); the start state is still within the influence radius of that place.
        let (mut m, _, b) = two_states(false);
        let d = arrive(&mut m, 1, [1.5, 0.0]);
        assert_eq!(d.state, b);
        assert!(d.confidence >= 0.8, "{d:?}");
        let err = (d.pose[0] - 1.5).hypot(d.pose[1]);
        assert!(
            err < 0.05,
            "believed pose {:?}, odometry at (1.5, 0)",
            d.pose
        );
        let s = m.state_pose(b);
        assert!(
            (s[0] - 1.5).hypot(s[1]) < 0.05,
            "first visit measures the state where the robot is: {s:?}"
        );
        assert_eq!(m.state_status(b), StateStatus::Visited);
    }

    #[test]
    fn a_short_arrival_at_a_visited_state_is_not_snapped_onto_its_centre() {
        let (mut m, _, b) = two_states(true);
        let d = arrive(&mut m, 1, [1.6, 0.0]);
        assert_eq!(d.state, b);
        assert!(d.confidence >= 0.8, "{d:?}");
        // 1.6 m driven at 0.1 m/√m: the odometry is far more precise than the state's
        // 0.9 m position model, so the pose moves by a few centimetres at most.
        assert!(
            (d.pose[0] - 1.6).abs() < 0.1 && d.pose[1].abs() < 1e-9,
            "believed pose {:?}, odometry at (1.6, 0)",
            d.pose
        );
        assert_eq!(
            m.state_pose(b),
            [2.0, 0.0],
            "a visited state keeps its place"
        );
    }

    #[test]
    fn accumulated_drift_is_pulled_back_onto_a_visited_state() {
        let (mut m, _, b) = two_states(true);
        // As after a long drive: the odometry has drifted (σ = 2 m).
        m.pose_var = 4.0;
        let d = arrive(&mut m, 1, [1.6, 0.0]);
        assert_eq!(d.state, b);
        assert!(d.pose[0] > 1.85 && d.pose[0] <= 2.0, "{:?}", d.pose);
        assert!(
            m.pose_var < 1.0,
            "the correction shrinks the variance: {}",
            m.pose_var
        );
    }

    /// A corridor of `n` known places that all look the same (one view learnt at each, so
    /// nothing new to see or to tell apart there), each move along it with a 10 % risk
    /// of being blocked, and an imagined place at its end; the agent at the first place.
    /// The imagined place lies beyond the tree's horizon (14 steps).
    fn corridor_to_an_imagined_place(n: usize) -> (Model, StateId) {
        let mut m = Model::new(ModelParams::default(), 5).unwrap();
        let mut prev = m.add_state([0.0, 0.0], StateStatus::Visited);
        m.observe(prev, 0, 500.0);
        let first = prev;
        for i in 1..=n {
            let status = if i == n {
                StateStatus::Imagined
            } else {
                StateStatus::Visited
            };
            let s = m.add_state([i as f64 * 0.65, 0.0], status);
            if i < n {
                m.observe(s, 0, 500.0);
            }
            // Edge 9, self-loop 1: P(blocked) = 0.1.
            m.link(prev, 0, s, 8.0);
            m.link(s, 6, prev, 8.0);
            prev = s;
        }
        m.place_at(first);
        (m, first)
    }

    #[test]
    fn an_agent_the_tree_would_park_takes_the_way_the_verdict_found() {
        let (mut m, _) = corridor_to_an_imagined_place(31);
        let (tree_choice, children) = crate::core::planner::plan(&m.plan_view());
        assert_eq!(
            tree_choice,
            Action::Stay,
            "the corridor is too long for the tree: {children:?}"
        );
        let d = m.decide(0, 0.0, 0);
        assert!(
            !d.exploration.complete && d.exploration.best_g < 0.0,
            "{:?}",
            d.exploration
        );
        assert_eq!(d.exploration.way, Some(0), "{:?}", d.exploration);
        assert_eq!(d.action, Action::Heading(0));
        assert_eq!(d.target_state, 1);

        // A corridor so long that the place is not worth the risk of the way: complete,
        // and the agent stays.
        let (mut m, _) = corridor_to_an_imagined_place(60);
        let d = m.decide(0, 0.0, 0);
        assert!(d.exploration.complete, "{:?}", d.exploration);
        assert_eq!(d.action, Action::Stay);

        // With a goal the fallback does not apply: the goal decides.
        let (mut m, first) = corridor_to_an_imagined_place(31);
        m.set_goal(Goal {
            observation: None,
            pose: Some([0.0, 0.0, 0.5]),
        })
        .unwrap();
        m.place_at(first);
        let d = m.decide(0, 0.0, 0);
        assert_eq!(d.action, Action::Stay, "{:?}", d.exploration);
    }
}
