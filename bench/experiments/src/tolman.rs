//! The Tolman & Honzik (1930) detour experiment on the rooms environment (SPEC §10).
//!
//! Each agent starts with an empty model and a preference for the red floor of the
//! goal. It runs the conditions `none`, `block_a`, `block_b` in sequence, `runs` runs
//! each, learning carried over. A run starts at `S` and ends when the agent reaches `G`
//! or after `max_steps` steps (`failed`); every `kidnap_every` steps the agent is put
//! back at the start without notice. The route of a run is the label of the route rooms
//! it crossed last on its final uninterrupted walk to the goal (since the start or the
//! last kidnapping).

use aifnav_config::ModelParams;
use aifnav_inference::{Action, Goal, Model, MotionOutcome, StepInput};
use serde::Serialize;

/// The Tolman maze of the paper (`configs/mazes/tolman.txt`).
pub const TOLMAN_LAYOUT: &str = include_str!("../../../configs/mazes/tolman.txt");

use crate::rooms::{Condition, Layout, RED, Room, RoomsEnv};

/// The route a run took.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    Route(u8),
    /// Reached the goal without crossing any route room.
    Other,
    Failed,
}

/// Route frequencies of one condition.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RouteCounts {
    pub route1: u32,
    pub route2: u32,
    pub route3: u32,
    pub failed: u32,
    #[serde(skip_serializing_if = "is_zero")]
    pub other: u32,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

impl RouteCounts {
    fn add(&mut self, r: Route) {
        match r {
            Route::Route(1) => self.route1 += 1,
            Route::Route(2) => self.route2 += 1,
            Route::Route(3) => self.route3 += 1,
            Route::Route(_) | Route::Other => self.other += 1,
            Route::Failed => self.failed += 1,
        }
    }
    pub fn total(&self) -> u32 {
        self.route1 + self.route2 + self.route3 + self.failed + self.other
    }
    /// The most chosen route (1, 2 or 3), if any run succeeded.
    pub fn dominant(&self) -> Option<u8> {
        let v = [(1, self.route1), (2, self.route2), (3, self.route3)];
        let best = v.iter().max_by_key(|e| (e.1, std::cmp::Reverse(e.0)))?;
        (best.1 > 0).then_some(best.0)
    }
}

/// Route frequencies per condition (the JSON output's `conditions`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Conditions {
    pub none: RouteCounts,
    pub block_a: RouteCounts,
    pub block_b: RouteCounts,
}

impl Conditions {
    pub fn get(&self, c: Condition) -> &RouteCounts {
        match c {
            Condition::None => &self.none,
            Condition::BlockA => &self.block_a,
            Condition::BlockB => &self.block_b,
        }
    }
    fn get_mut(&mut self, c: Condition) -> &mut RouteCounts {
        match c {
            Condition::None => &mut self.none,
            Condition::BlockA => &mut self.block_a,
            Condition::BlockB => &mut self.block_b,
        }
    }
}

/// The result of the protocol.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TolmanResult {
    pub conditions: Conditions,
}

/// Protocol settings.
#[derive(Debug, Clone)]
pub struct TolmanConfig {
    pub agents: usize,
    pub runs: usize,
    pub kidnap_every: usize,
    pub max_steps: usize,
    pub seed: u64,
    pub params: ModelParams,
    /// Worker threads (agents are independent; results do not depend on this).
    pub threads: usize,
    /// Print every step to stderr.
    pub trace: bool,
}

impl Default for TolmanConfig {
    fn default() -> Self {
        Self {
            agents: 10,
            runs: 12,
            kidnap_every: 20,
            max_steps: 200,
            seed: 1,
            params: maze_params(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            trace: false,
        }
    }
}

/// Model parameters for the rooms maze: 4 headings (the doors), one room per state
/// (spacing 1), the paper's utility weight 2 and lookahead 14.
pub fn maze_params() -> ModelParams {
    ModelParams {
        n_headings: 4,
        influence_radius: 0.8,
        robot_radius: 0.2,
        utility_weight: 2.0,
        lookahead: 14,
        num_simulations: 200,
        // The rooms "lidar" is exact: one contradicted door or wall means kidnapped.
        lidar_contradictions_lost: 1,
        ..ModelParams::default()
    }
}

/// What one agent did: the route of each run, per condition.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRecord {
    pub runs: Vec<(Condition, Route, usize)>,
}

/// Sensor range of the rooms "lidar", rooms.
const SENSOR_RANGE: f64 = 10.0;

/// Runs one agent through the three conditions.
pub fn run_agent(layout: &Layout, cfg: &TolmanConfig, agent: usize) -> AgentRecord {
    let seed = cfg.seed.wrapping_mul(1_000_003).wrapping_add(agent as u64);
    let mut model = Model::new(cfg.params.clone(), seed).expect("maze parameters are valid");
    model
        .set_goal(Goal::observation(RED))
        .expect("an observation goal is valid");
    let mut runs = Vec::new();
    let mut motion = MotionOutcome::None;
    let mut delta = [0.0, 0.0];
    for cond in Condition::ALL {
        let mut env = RoomsEnv::new(layout.clone(), cond);
        for _ in 0..cfg.runs {
            // Back at the start, without notice.
            env.teleport(layout.start());
            let mut label: Option<u8> = None;
            let mut outcome = Route::Failed;
            let mut steps = 0;
            for t in 0..cfg.max_steps {
                if t > 0 && cfg.kidnap_every > 0 && t % cfg.kidnap_every == 0 {
                    env.teleport(layout.start());
                    label = None;
                }
                steps = t + 1;
                let free = env.free_distances();
                let decision = model
                    .update(&StepInput {
                        observation: env.observation(),
                        free_distance: &free,
                        sensor_range: SENSOR_RANGE,
                        odometry_delta: delta,
                        motion,
                    })
                    .expect("the rooms environment produces valid inputs");
                if cfg.trace {
                    eprintln!(
                        "agent {agent} {cond} t={t} at {:?} obs {} -> state {} ({:.2}) pose {:?} mode {:?} S={:.1} states {} action {:?} target {}",
                        env.position,
                        env.observation(),
                        decision.state,
                        decision.confidence,
                        decision.pose,
                        decision.mode,
                        decision.surprise,
                        model.n_states(),
                        decision.action,
                        decision.target_state
                    );
                    for c in model.last_plan() {
                        eprintln!(
                            "    {:?} visits {} value {:.2} reward {:.2}",
                            c.action, c.visits, c.value, c.reward
                        );
                    }
                }
                if env.room() == Room::Goal {
                    outcome = label.map_or(Route::Other, Route::Route);
                    break;
                }
                (motion, delta) = match decision.action {
                    Action::Heading(k) => {
                        let r = env.try_move(k as usize);
                        let m = if r.reached {
                            MotionOutcome::Reached
                        } else {
                            MotionOutcome::Blocked
                        };
                        (m, r.delta)
                    }
                    Action::Stay => (MotionOutcome::None, [0.0, 0.0]),
                };
                if let Room::Route(r) = env.room() {
                    label = Some(r);
                }
            }
            runs.push((cond, outcome, steps));
            // The goal stays set: the next run seeks it again.
            model
                .set_goal(Goal::observation(RED))
                .expect("an observation goal is valid");
        }
    }
    AgentRecord { runs }
}

/// Runs the whole protocol.
pub fn run(layout: &Layout, cfg: &TolmanConfig) -> (TolmanResult, Vec<AgentRecord>) {
    let threads = cfg.threads.clamp(1, cfg.agents.max(1));
    let mut records: Vec<Option<AgentRecord>> = vec![None; cfg.agents];
    std::thread::scope(|scope| {
        let chunks: Vec<_> = records
            .chunks_mut(cfg.agents.div_ceil(threads).max(1))
            .collect();
        let mut first = 0;
        for chunk in chunks {
            let start = first;
            first += chunk.len();
            scope.spawn(move || {
                for (i, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(run_agent(layout, cfg, start + i));
                }
            });
        }
    });
    let records: Vec<AgentRecord> = records
        .into_iter()
        .map(|r| r.expect("every agent ran"))
        .collect();
    let mut result = TolmanResult::default();
    for rec in &records {
        for &(cond, route, _) in &rec.runs {
            result.conditions.get_mut(cond).add(route);
        }
    }
    (result, records)
}

/// The result as a table.
pub fn table(result: &TolmanResult) -> String {
    let mut s = format!(
        "{:<10} {:>8} {:>8} {:>8} {:>8}  dominant\n",
        "condition", "route 1", "route 2", "route 3", "failed"
    );
    for cond in Condition::ALL {
        let c = result.conditions.get(cond);
        let pct = |n: u32| 100.0 * n as f64 / c.total().max(1) as f64;
        s += &format!(
            "{:<10} {:>7.0}% {:>7.0}% {:>7.0}% {:>7.0}%  {}\n",
            cond.name(),
            pct(c.route1),
            pct(c.route2),
            pct(c.route3),
            pct(c.failed),
            c.dominant()
                .map_or("-".to_string(), |r| format!("route {r}")),
        );
    }
    s
}
