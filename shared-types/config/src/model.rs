//! Parameters of the generative model (the inference core). Every number the method tunes
//! is a field here, with the default of the reference design; a robot profile overrides
//! them in its `[model]` table.

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// Learning rates of one row of the transition-learning table (forward or reverse).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateRow {
    /// The robot reached the target.
    pub possible: f64,
    /// Control reported the move blocked (negative).
    pub impossible: f64,
    /// The lidar shows the way free.
    pub predicted_possible: f64,
    /// The lidar shows the way blocked (negative).
    pub predicted_impossible: f64,
}

/// The transition learning-rate table (the paper's Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningRates {
    pub forward: RateRow,
    pub reverse: RateRow,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            forward: RateRow {
                possible: 7.0,
                impossible: -7.0,
                predicted_possible: 5.0,
                predicted_impossible: -5.0,
            },
            reverse: RateRow {
                possible: 5.0,
                impossible: -5.0,
                predicted_possible: 3.0,
                predicted_impossible: -3.0,
            },
        }
    }
}

/// What the agent does once its goal is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnGoalReached {
    /// Stay where it is (STAY) until the goal is cleared or changed.
    #[default]
    Stay,
    /// Clear the goal and go back to exploring.
    Explore,
}

/// The floor the lidar has seen, and what it makes an imagined place worth. The model
/// paints a coarse grid (unknown, free, occupied cells) from every step's free distances in
/// the raw odometry frame, and scales an imagined state's novelty by the edge of the seen
/// floor near its place (free cells beside unknown ones): a place on floor already seen all
/// round shows nothing new of the map when the robot gets there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeenFloorParams {
    /// Keep the seen floor and weigh imagined places by it. Off (the default), every
    /// imagined place is worth its full Dirichlet novelty, as in the paper. On, the agent
    /// drives much less to see 90 % of a building with the 3.5 m lidar, but two runs of
    /// the shipped benchmark fail and the hallucinating-lidar scenario and the pose-goal
    /// test no longer pass (`bench/RESULTS.md`, *A value of a place that knows whether
    /// its floor has been seen*), so it stays off until they do.
    pub enabled: bool,
    /// Side of a grid cell, metres.
    pub cell: f64,
    /// Radius around an imagined place within which edge cells count, metres.
    pub edge_radius: f64,
    /// Imagined states are re-measured each step within `min(sensor range, reach) +
    /// edge_radius + 1` metres of the robot (farther ones keep their last share).
    pub reach: f64,
    /// Share of its novelty an imagined place with no edge cell near it keeps, in `[0, 1]`.
    pub min_share: f64,
    /// Edge cells near a place at which it is worth its full novelty.
    pub full_edge_cells: f64,
    /// Depth of the occupied band painted beyond a bearing short of the sensor range, metres.
    pub wall_depth: f64,
    /// The exploration verdict weighs imagined places by the same share (else at their
    /// full novelty, so every reachable imagined place is visited before "complete").
    pub verdict_scaled: bool,
}

impl Default for SeenFloorParams {
    fn default() -> Self {
        Self {
            enabled: false,
            cell: 0.25,
            edge_radius: 3.0,
            reach: 6.0,
            min_share: 0.1,
            full_edge_cells: 8.0,
            wall_depth: 0.4,
            verdict_scaled: true,
        }
    }
}

impl SeenFloorParams {
    /// Checks every field; the error names it as `model.seen_floor.<field>`.
    fn validate(&self) -> Result<(), ConfigError> {
        use super::check;
        check::range_f64("model.seen_floor.cell", self.cell, 0.05, 2.0)?;
        check::positive("model.seen_floor.edge_radius", self.edge_radius)?;
        check::range_f64("model.seen_floor.edge_radius", self.edge_radius, 0.0, 20.0)?;
        check::positive("model.seen_floor.reach", self.reach)?;
        check::range_f64("model.seen_floor.reach", self.reach, 0.0, 100.0)?;
        check::range_f64("model.seen_floor.min_share", self.min_share, 0.0, 1.0)?;
        check::positive("model.seen_floor.full_edge_cells", self.full_edge_cells)?;
        check::range_f64("model.seen_floor.wall_depth", self.wall_depth, 0.0, 5.0)?;
        Ok(())
    }
}

/// Parameters of the generative model, with the defaults of SPEC §11.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelParams {
    /// Headings (actions besides STAY); even, at least 4.
    pub n_headings: u32,
    /// Merge radius of a state, metres.
    pub influence_radius: f64,
    /// Margin against walls, metres.
    pub robot_radius: f64,
    /// How many states ahead the lidar may create or update.
    pub node_lookahead: u32,
    /// Imagined states created around a state in one step.
    pub max_new_per_step: u32,
    /// Transition learning rates.
    pub learning_rates: LearningRates,
    /// Observation learning rate.
    pub eta_a: f64,
    /// Total prior concentration of a state's observation column.
    pub alpha0: f64,
    /// Floor of every transition count.
    pub b_min: f64,
    /// Cap on the total count of a transition column: a column that would exceed it is
    /// scaled down, so no edge becomes so certain that evidence against it cannot turn
    /// it within a few steps (the model stays plastic).
    pub b_max: f64,
    /// Prior count of a fresh edge towards its neighbour.
    pub prior_neighbour: f64,
    /// Prior count of a fresh edge's self-loop (blocked).
    pub prior_self: f64,
    /// State confidence for pose correction and relocalisation.
    pub conf_threshold: f64,
    /// Observation surprise threshold, nats.
    pub surprise_threshold: f64,
    /// Consistent confident steps before a lost agent resumes.
    pub relocalise_steps: u32,
    /// Steps after which a lost agent that could not relocalise trusts its dead
    /// reckoning again (it resumes at the state under its odometry pose, or a new one).
    pub relocalise_timeout: u32,
    /// Tree depth of the planner.
    pub lookahead: u32,
    /// MCTS simulations per decision.
    pub num_simulations: u32,
    /// UCB exploration constant (on normalised values).
    pub c_ucb: f64,
    /// Discount of the path value.
    pub gamma: f64,
    /// Weight of the goal preference.
    pub utility_weight: f64,
    /// Probability the preference assigns to the preferred observation.
    pub goal_preference: f64,
    /// Penalty for a planned step into a state already on the path (nats).
    pub revisit_penalty: f64,
    /// Temperature of the collision probability of growth, metres.
    pub collision_tau: f64,
    /// Information gain of adding a state in unmapped space, nats.
    pub expansion_gain: f64,
    /// Low percentile of a sector's ranges used as its free distance (perception uses
    /// it only for a point robot, `robot_radius = 0`; otherwise the corridor clearance of
    /// a disc of `robot_radius`).
    pub sector_percentile: f64,
    /// Bearings per heading the lidar's free distance is measured along (odd): growth
    /// places a heading's candidates along the freest bearing of its sector, so a
    /// doorway at an angle between two headings is still entered.
    pub bearings_per_heading: u32,
    /// What happens once a goal is reached.
    pub on_goal_reached: OnGoalReached,
    /// Headings in which the lidar must contradict the map at the predicted state (a
    /// wall where the map knows a passage, or a passage where it knows a wall) for the
    /// agent to conclude it is not where it thinks (kidnapped).
    pub lidar_contradictions_lost: u32,
    /// Log-likelihood cost of each heading in which the lidar contradicts a state's
    /// map (the lidar as a second observation modality), nats.
    pub lidar_contradiction_cost: f64,
    /// Standard deviation of the odometry's position error, metres per √metre driven
    /// (random walk; heading drift included). The believed pose's variance grows with it
    /// between states, and the pose correction weighs the odometry against a state's
    /// position model by these variances (SPEC §3 step 4).
    pub odometry_noise: f64,
    /// Prior probability that the robot was moved without its odometry knowing (a
    /// kidnapping), against an alarm the map or the view raised wrongly. While lost, a
    /// state's pose likelihood is `N(pose_s; odometry, σ²) + kidnap_prior`: the states
    /// around the odometry pose keep the odds `1 / kidnap_prior` in their favour, so
    /// relocalising far away needs views that only the far place explains (SPEC §6).
    pub kidnap_prior: f64,
    /// Gain of the heading correction, in `[0, 1]`; 0 (the default) turns it off. Each step
    /// at a known place
    /// (the view matched a stored one, the belief confident, not lost) moves the agent's
    /// heading offset (odometry yaw minus the agent's yaw) this share of the way towards
    /// what the match measured: the column shift between the view and the stored one is
    /// the heading error accumulated since it was stored. Without it the odometry's
    /// heading drift turns the map (SPEC §9: the panorama is rotated by the *believed* yaw).
    /// Off by default until the goal tests pass with it (0.5 is what was measured).
    pub heading_gain: f64,
    /// The floor the lidar has seen (`[model.seen_floor]`). Last, so that a snapshot of
    /// an older format, whose parameters end before it, still decodes (the field then
    /// takes its default).
    pub seen_floor: SeenFloorParams,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self {
            n_headings: 12,
            influence_radius: 0.5,
            robot_radius: 0.15,
            node_lookahead: 8,
            max_new_per_step: 6,
            learning_rates: LearningRates::default(),
            eta_a: 5.0,
            alpha0: 0.1,
            b_min: 0.05,
            b_max: 20.0,
            prior_neighbour: 1.0,
            prior_self: 1.0,
            conf_threshold: 0.8,
            surprise_threshold: 3.0,
            relocalise_steps: 2,
            relocalise_timeout: 12,
            lookahead: 14,
            num_simulations: 200,
            c_ucb: 5.0,
            gamma: 0.95,
            utility_weight: 2.0,
            goal_preference: 0.9,
            revisit_penalty: 0.5,
            collision_tau: 0.1,
            expansion_gain: std::f64::consts::LN_2,
            sector_percentile: 0.1,
            bearings_per_heading: 5,
            on_goal_reached: OnGoalReached::Stay,
            lidar_contradictions_lost: 3,
            lidar_contradiction_cost: std::f64::consts::LN_10,
            odometry_noise: 0.1,
            kidnap_prior: 0.01,
            heading_gain: 0.0,
            seen_floor: SeenFloorParams::default(),
        }
    }
}

impl ModelParams {
    /// Distance between neighbouring states: `influence_radius + robot_radius`.
    pub fn spacing(&self) -> f64 {
        self.influence_radius + self.robot_radius
    }

    /// Free distances per observation: `n_headings · bearings_per_heading`.
    pub fn n_bearings(&self) -> usize {
        (self.n_headings * self.bearings_per_heading) as usize
    }

    /// Checks every field; the error names the field (as `model.<field>`) and the value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use super::check;
        let n = self.n_headings;
        if !(4..=64).contains(&n) || !n.is_multiple_of(2) {
            return Err(ConfigError::invalid(
                "model.n_headings",
                n,
                "must be even and between 4 and 64",
            ));
        }
        check::positive("model.influence_radius", self.influence_radius)?;
        check::non_negative("model.robot_radius", self.robot_radius)?;
        check::range_u32("model.node_lookahead", self.node_lookahead, 1, 64)?;
        check::range_u32("model.max_new_per_step", self.max_new_per_step, 0, 64)?;
        for (row, r) in [
            ("forward", &self.learning_rates.forward),
            ("reverse", &self.learning_rates.reverse),
        ] {
            let f = |name: &str| format!("model.learning_rates.{row}.{name}");
            check::non_negative_owned(f("possible"), r.possible)?;
            check::non_positive_owned(f("impossible"), r.impossible)?;
            check::non_negative_owned(f("predicted_possible"), r.predicted_possible)?;
            check::non_positive_owned(f("predicted_impossible"), r.predicted_impossible)?;
        }
        check::positive("model.eta_a", self.eta_a)?;
        check::positive("model.alpha0", self.alpha0)?;
        check::positive("model.b_min", self.b_min)?;
        if !(self.b_max.is_finite()
            && self.b_max > 4.0 * self.b_min.max(self.prior_neighbour + self.prior_self))
        {
            return Err(ConfigError::invalid(
                "model.b_max",
                self.b_max,
                "must be finite and well above b_min and the prior counts",
            ));
        }
        check::positive("model.prior_neighbour", self.prior_neighbour)?;
        check::positive("model.prior_self", self.prior_self)?;
        check::open_unit("model.conf_threshold", self.conf_threshold)?;
        if !(0.0..=1.0).contains(&self.heading_gain) {
            return Err(ConfigError::invalid(
                "model.heading_gain",
                self.heading_gain,
                "must be within [0, 1]",
            ));
        }
        check::positive("model.surprise_threshold", self.surprise_threshold)?;
        check::range_u32("model.relocalise_steps", self.relocalise_steps, 1, 100)?;
        check::range_u32(
            "model.relocalise_timeout",
            self.relocalise_timeout,
            1,
            100_000,
        )?;
        check::range_u32("model.lookahead", self.lookahead, 1, 64)?;
        check::range_u32("model.num_simulations", self.num_simulations, 1, 1_000_000)?;
        check::non_negative("model.c_ucb", self.c_ucb)?;
        check::open_unit("model.gamma", self.gamma)?;
        check::non_negative("model.utility_weight", self.utility_weight)?;
        check::open_unit("model.goal_preference", self.goal_preference)?;
        check::non_negative("model.revisit_penalty", self.revisit_penalty)?;
        check::positive("model.collision_tau", self.collision_tau)?;
        check::positive("model.expansion_gain", self.expansion_gain)?;
        check::open_unit("model.sector_percentile", self.sector_percentile)?;
        let m = self.bearings_per_heading;
        if m == 0 || m.is_multiple_of(2) || n * m > 64 {
            return Err(ConfigError::invalid(
                "model.bearings_per_heading",
                m,
                "must be odd and n_headings * bearings_per_heading at most 64",
            ));
        }
        check::non_negative("model.odometry_noise", self.odometry_noise)?;
        check::open_unit("model.kidnap_prior", self.kidnap_prior)?;
        check::non_negative(
            "model.lidar_contradiction_cost",
            self.lidar_contradiction_cost,
        )?;
        check::range_u32(
            "model.lidar_contradictions_lost",
            self.lidar_contradictions_lost,
            1,
            self.n_headings,
        )?;
        self.seen_floor.validate()?;
        Ok(())
    }
}
