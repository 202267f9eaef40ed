//! Shared helpers of the aifnav integration tests: an agent (the inference core)
//! closed in a loop with the discrete rooms environment.
//!
//! The loop is the one of the Tolman protocol: each step the agent receives the room's
//! colour, the free distances of the four headings, and the outcome and dead-reckoned
//! displacement of the move it decided at the previous step; the move it decides now is
//! executed in the environment right away.

#![forbid(unsafe_code)]

use aifnav_config::ModelParams;
use aifnav_experiments::rooms::{Condition, Layout, RoomsEnv};
use aifnav_inference::{Action, Decision, Model, MotionOutcome, StepInput};

/// Sensor range of the rooms "lidar", rooms (as in the Tolman protocol).
pub const SENSOR_RANGE: f64 = 10.0;

/// An agent in a rooms environment.
#[derive(Debug, Clone)]
pub struct Agent {
    pub model: Model,
    pub env: RoomsEnv,
    /// Outcome of the last executed move, reported at the next step.
    pub motion: MotionOutcome,
    /// Dead-reckoned displacement of the last executed move.
    pub delta: [f64; 2],
    /// The step count.
    pub t: usize,
}

/// One step as it happened.
#[derive(Debug, Clone)]
pub struct StepRecord {
    pub t: usize,
    /// Where the agent really was when it observed.
    pub position: (usize, usize),
    pub observation: u32,
    pub decision: Decision,
    /// Whether the decided move reached its room (None for STAY).
    pub moved: Option<bool>,
    pub n_states: usize,
}

impl std::fmt::Display for StepRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let d = &self.decision;
        write!(
            f,
            "t={} at {:?} obs {} -> state {} ({:.2}) pose [{:.2}, {:.2}] mode {:?} S={:.2} \
             goal_reached {} action {:?} moved {:?} states {}",
            self.t,
            self.position,
            self.observation,
            d.state,
            d.confidence,
            d.pose[0],
            d.pose[1],
            d.mode,
            d.surprise,
            d.goal_reached,
            d.action,
            self.moved,
            self.n_states
        )
    }
}

/// The pose of a room in the agent's odometry frame when it started in `start` (x east,
/// y north, one room = 1).
pub fn room_pose(start: (usize, usize), cell: (usize, usize)) -> [f64; 2] {
    [
        cell.1 as f64 - start.1 as f64,
        start.0 as f64 - cell.0 as f64,
    ]
}

/// Renders a trace for assertion messages.
pub fn trace(records: &[StepRecord]) -> String {
    records
        .iter()
        .map(|r| r.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

impl Agent {
    pub fn new(layout: &Layout, condition: Condition, params: ModelParams, seed: u64) -> Self {
        Self {
            model: Model::new(params, seed).expect("valid parameters"),
            env: RoomsEnv::new(layout.clone(), condition),
            motion: MotionOutcome::None,
            delta: [0.0, 0.0],
            t: 0,
        }
    }

    /// Observes, updates the model, and executes the decided move. (The model has no
    /// way to be told that another action was executed, so the agent is never driven
    /// by overriding its decision: it is steered with goals instead.)
    pub fn step(&mut self) -> StepRecord {
        let free = self.env.free_distances();
        let position = self.env.position;
        let observation = self.env.observation();
        let decision = self
            .model
            .update(&StepInput {
                observation,
                free_distance: &free,
                sensor_range: SENSOR_RANGE,
                odometry_delta: self.delta,
                heading_offset: 0.0,
                heading_error: None,
                motion: self.motion,
            })
            .expect("the rooms environment produces valid inputs");
        let moved = self.execute(decision.action);
        let rec = StepRecord {
            t: self.t,
            position,
            observation,
            decision,
            moved,
            n_states: self.model.n_states(),
        };
        self.t += 1;
        rec
    }

    /// Executes `action` in the environment and remembers its outcome for the next step.
    pub fn execute(&mut self, action: Action) -> Option<bool> {
        match action {
            Action::Heading(k) => {
                let r = self.env.try_move(k as usize);
                self.motion = if r.reached {
                    MotionOutcome::Reached
                } else {
                    MotionOutcome::Blocked
                };
                self.delta = r.delta;
                Some(r.reached)
            }
            Action::Stay => {
                self.motion = MotionOutcome::None;
                self.delta = [0.0, 0.0];
                None
            }
        }
    }
}

/// A square open grid of `n × n` rooms, start in the north-west corner, the (red) goal in
/// the south-east one.
pub fn open_grid(n: usize) -> Layout {
    let mut text = String::new();
    for r in 0..n {
        for c in 0..n {
            text.push(match (r, c) {
                (0, 0) => 'S',
                _ if r == n - 1 && c == n - 1 => 'G',
                _ => '.',
            });
        }
        text.push('\n');
    }
    Layout::parse(&text).expect("a valid grid")
}

/// Runs the agent for `steps` steps and returns the records.
pub fn run_steps(agent: &mut Agent, steps: usize) -> Vec<StepRecord> {
    (0..steps).map(|_| agent.step()).collect()
}

/// Everything the model has learnt, as exact bits: `P(o | s)` for every known
/// observation and state, and every stored transition `P(to | s, k)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Learnt {
    pub n_states: usize,
    pub n_observations: u32,
    /// `(o, s, P(o|s) bits)`.
    pub observation: Vec<(u32, u32, u64)>,
    /// `(s, heading, to, P(to|s,heading) bits)`.
    pub transitions: Vec<(u32, usize, u32, u64)>,
}

impl Learnt {
    pub fn of(model: &Model) -> Self {
        let n = model.n_states() as u32;
        let n_obs = model.n_observations();
        let mut observation = Vec::with_capacity((n * n_obs) as usize);
        let mut transitions = Vec::new();
        for s in 0..n {
            for o in 0..n_obs {
                observation.push((o, s, model.observation_likelihood(o, s).to_bits()));
            }
            model.for_each_edge(s, |k, to, p| transitions.push((s, k, to, p.to_bits())));
        }
        Self {
            n_states: n as usize,
            n_observations: n_obs,
            observation,
            transitions,
        }
    }

    /// A description of the first differences with `other` (empty if equal).
    pub fn diff(&self, other: &Learnt) -> String {
        let mut out = Vec::new();
        if self.n_states != other.n_states {
            out.push(format!("n_states {} -> {}", self.n_states, other.n_states));
        }
        if self.n_observations != other.n_observations {
            out.push(format!(
                "n_observations {} -> {}",
                self.n_observations, other.n_observations
            ));
        }
        for (a, b) in self.observation.iter().zip(&other.observation) {
            if a != b {
                out.push(format!(
                    "P(o={} | s={}) {} -> {}",
                    a.0,
                    a.1,
                    f64::from_bits(a.2),
                    f64::from_bits(b.2)
                ));
            }
        }
        let ta: std::collections::BTreeMap<_, _> = self
            .transitions
            .iter()
            .map(|t| ((t.0, t.1, t.2), t.3))
            .collect();
        let tb: std::collections::BTreeMap<_, _> = other
            .transitions
            .iter()
            .map(|t| ((t.0, t.1, t.2), t.3))
            .collect();
        for (key, a) in &ta {
            match tb.get(key) {
                Some(b) if b == a => {}
                b => out.push(format!(
                    "P({} | s={}, k={}) {} -> {:?}",
                    key.2,
                    key.0,
                    key.1,
                    f64::from_bits(*a),
                    b.map(|b| f64::from_bits(*b))
                )),
            }
        }
        for key in tb.keys().filter(|k| !ta.contains_key(k)) {
            out.push(format!("new edge s={} k={} -> {}", key.0, key.1, key.2));
        }
        out.truncate(20);
        out.join("\n")
    }
}

/// The state whose pose is nearest to `pose`, if one lies within `r` (a linear scan:
/// tests only).
pub fn state_near(model: &Model, pose: [f64; 2], r: f64) -> Option<aifnav_inference::StateId> {
    (0..model.n_states() as u32)
        .map(|s| {
            let p = model.state_pose(s);
            (s, (p[0] - pose[0]).hypot(p[1] - pose[1]))
        })
        .filter(|e| e.1 <= r)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|e| e.0)
}
