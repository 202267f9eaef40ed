//! The Tolman & Honzik (1930) detour experiment on the rooms environment (SPEC §10).
//!
//! Each agent starts with an empty model and a preference for the red floor of the
//! goal. It runs the conditions `none`, `block_a`, `block_b` in sequence, `runs` runs
//! each, learning carried over. A run starts at `S` and ends when the agent reaches `G`
//! or after `max_steps` steps (`failed`); every `kidnap_every` steps the agent is put
//! back at the start without notice. The route of a run is the label of the route rooms
//! it crossed last on its final uninterrupted walk to the goal (since the start or the
//! last kidnapping).
//!
//! In `block_b` the layout forces the last route (only Route 3 reaches the goal), so the
//! route counts alone cannot show Tolman & Honzik's "insight". [`Insight`] records it: the
//! route of the first walk from the start after the agent first met block B (tried to
//! enter the closed room B). Route 2 again means it had not learnt that B also closes
//! Route 2; Route 3 directly is the insight.

use aifnav_config::{ModelParams, SeenFloorParams};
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

/// Per agent, the first route taken from the start after first meeting block B.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Insight {
    pub route1: u32,
    pub route2: u32,
    pub route3: u32,
    /// Agents that met block B but never walked from the start again within the runs.
    pub undecided: u32,
    /// Agents that never tried to enter room B.
    pub never_met_block_b: u32,
}

impl Insight {
    fn add(&mut self, first_after_b: Option<Option<u8>>) {
        match first_after_b {
            None => self.never_met_block_b += 1,
            Some(None) => self.undecided += 1,
            Some(Some(1)) => self.route1 += 1,
            Some(Some(2)) => self.route2 += 1,
            Some(Some(_)) => self.route3 += 1,
        }
    }

    /// Agents that met block B and then chose a route.
    pub fn decided(&self) -> u32 {
        self.route1 + self.route2 + self.route3
    }

    /// Share of the agents that met block B which chose Route 3 directly.
    pub fn route3_share(&self) -> f64 {
        let met = self.decided() + self.undecided;
        self.route3 as f64 / met.max(1) as f64
    }
}

/// The result of the protocol.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TolmanResult {
    pub conditions: Conditions,
    /// `block_b`: the first route from the start after first meeting block B.
    pub insight: Insight,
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
        // The rooms' "lidar" sees along rows of doors, not a room's floor, and what a room
        // holds (its colour, the observation) is known only by entering it: the seen
        // floor's premise, that a place whose floor the lidar saw shows nothing new, does
        // not hold in these worlds. The paper's agent, without it.
        seen_floor: SeenFloorParams {
            enabled: false,
            ..SeenFloorParams::default()
        },
        ..ModelParams::default()
    }
}

/// What one agent did: the route of each run, per condition.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRecord {
    pub runs: Vec<(Condition, Route, usize)>,
    /// `None`: never met block B; `Some(None)`: met it, never left the start again;
    /// `Some(Some(r))`: the first route room entered from the start afterwards.
    pub first_route_after_block_b: Option<Option<u8>>,
}

/// Follows one agent in `block_b`: when it first meets block B, then the first route room
/// it enters on a walk that begins at the start.
#[derive(Debug, Clone, Copy, Default)]
struct InsightTracker {
    met: bool,
    /// At the start since meeting B, no route room entered yet.
    from_start: bool,
    first: Option<u8>,
}

impl InsightTracker {
    /// After each move attempt (or teleport) in `block_b`.
    fn observe(&mut self, met_block_b: bool, room: Room) {
        if self.first.is_some() {
            return;
        }
        if met_block_b {
            self.met = true;
        }
        if !self.met {
            return;
        }
        match room {
            Room::Start => self.from_start = true,
            Room::Route(r) if self.from_start => self.first = Some(r),
            _ => {}
        }
    }

    fn result(&self) -> Option<Option<u8>> {
        self.met.then_some(self.first)
    }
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
    let mut insight = InsightTracker::default();
    let mut motion = MotionOutcome::None;
    let mut delta = [0.0, 0.0];
    for cond in Condition::ALL {
        let mut env = RoomsEnv::new(layout.clone(), cond);
        for _ in 0..cfg.runs {
            // Back at the start, without notice.
            env.teleport(layout.start());
            if cond == Condition::BlockB {
                insight.observe(false, env.room());
            }
            let mut label: Option<u8> = None;
            let mut outcome = Route::Failed;
            let mut steps = 0;
            for t in 0..cfg.max_steps {
                if t > 0 && cfg.kidnap_every > 0 && t % cfg.kidnap_every == 0 {
                    env.teleport(layout.start());
                    label = None;
                    if cond == Condition::BlockB {
                        insight.observe(false, env.room());
                    }
                }
                steps = t + 1;
                let free = env.free_distances();
                let decision = model
                    .update(&StepInput {
                        observation: env.observation(),
                        free_distance: &free,
                        sensor_range: SENSOR_RANGE,
                        odometry_delta: delta,
                        heading_offset: 0.0,
                        heading_error: None,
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
                        let target = env.layout.neighbour(env.position, k as usize);
                        let r = env.try_move(k as usize);
                        if cond == Condition::BlockB {
                            let met_b =
                                !r.reached && target.is_some_and(|n| env.layout.blocked(n, cond));
                            insight.observe(met_b, env.room());
                        }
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
    AgentRecord {
        runs,
        first_route_after_block_b: insight.result(),
    }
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
        result.insight.add(rec.first_route_after_block_b);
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
    let i = &result.insight;
    s += &format!(
        "insight   first route after meeting block B: route 1 {}, route 2 {}, route 3 {} \
         ({:.0}% route 3 directly), undecided {}, never met B {}\n",
        i.route1,
        i.route2,
        i.route3,
        100.0 * i.route3_share(),
        i.undecided,
        i.never_met_block_b
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insight_is_the_first_route_from_the_start_after_meeting_b() {
        let mut t = InsightTracker::default();
        // Before B is met nothing counts, route rooms included.
        t.observe(false, Room::Start);
        t.observe(false, Room::Route(2));
        assert_eq!(t.result(), None);
        // B met; walking back through route 2 rooms is not yet a choice.
        t.observe(true, Room::Plain);
        t.observe(false, Room::Route(2));
        assert_eq!(t.result(), Some(None));
        // From the start, the first route room decides, and later ones do not.
        t.observe(false, Room::Start);
        t.observe(false, Room::Plain);
        t.observe(false, Room::Route(2));
        t.observe(false, Room::Start);
        t.observe(false, Room::Route(3));
        assert_eq!(t.result(), Some(Some(2)));
    }

    #[test]
    fn insight_counts_each_verdict() {
        let mut i = Insight::default();
        for v in [
            None,
            Some(None),
            Some(Some(1)),
            Some(Some(2)),
            Some(Some(3)),
        ] {
            i.add(v);
        }
        assert_eq!((i.route1, i.route2, i.route3), (1, 1, 1));
        assert_eq!((i.undecided, i.never_met_block_b), (1, 1));
        assert!((i.route3_share() - 0.25).abs() < 1e-12);
    }
}
