//! A door that closes and opens again (SPEC §5, moved obstacle): in a corridor of rooms
//! `S . . A . . G` the agent learns the edge from the room west of `A` into `A` by
//! walking through it several times (P ≥ 0.8). Then `A` is closed — the lidar cannot see
//! it, only trying the door shows it — and the agent, sent to the red room beyond, tries
//! and fails: the edge must fall below 0.2 after a few failures, and the agent must stop
//! ramming the door. Then the door opens again and the edge must recover above 0.5 once
//! the agent goes through it again.
//!
//! Driving the agent: with the default utility weight (2) the agent never retries a door
//! it has learnt closed (observed: with the goal beyond the reopened door it shuttles
//! between the two rooms west of the door and never tries it again; nothing else rebuilds
//! the edge, since the lidar's predicted-possible evidence is applied only when the
//! lidar's verdict changes, and it always showed the door open). So the recovery test
//! gives the agent a strong preference for the red room (utility weight 100), which makes
//! the planner retry the door; the agent still decides every move itself and the
//! environment reports what really happened. No input is hand-made.

use aifnav_config::ModelParams;
use aifnav_experiments::rooms::{Condition, Layout, RED};
use aifnav_experiments::tolman::maze_params;
use aifnav_inference::{Action, Goal};
use aifnav_tests::{Agent, StepRecord, room_pose, state_near, trace};

const CORRIDOR: &str = "S..A..G\n";
/// The room west of the door, the door room, and the start.
const BEFORE: (usize, usize) = (0, 2);
const DOOR: (usize, usize) = (0, 3);
const EAST: Action = Action::Heading(0);
const WEST: Action = Action::Heading(2);

fn layout() -> Layout {
    Layout::parse(CORRIDOR).unwrap()
}

/// `P(door | before, east)` and `P(before | door, west)`.
fn door_edges(agent: &Agent) -> (f64, f64) {
    let start = agent.env.layout.start();
    let m = &agent.model;
    let s = state_near(m, room_pose(start, BEFORE), 0.5).expect("a state west of the door");
    let d = state_near(m, room_pose(start, DOOR), 0.5).expect("a state at the door");
    (m.transition_prob(s, EAST, d), m.transition_prob(d, WEST, s))
}

/// Steps with `goal` until it is reported reached or `bound` steps have passed.
fn pursue(agent: &mut Agent, goal: Goal, bound: usize, log: &mut Vec<StepRecord>) -> bool {
    agent.model.set_goal(goal).unwrap();
    for _ in 0..bound {
        let r = agent.step();
        let done = r.decision.goal_reached;
        log.push(r);
        if done {
            return true;
        }
    }
    false
}

fn home() -> Goal {
    Goal::pose(0.0, 0.0, 0.3)
}

/// Walks the corridor end to end `trips` times (to the red room and back).
fn learn_the_door(agent: &mut Agent, trips: usize, log: &mut Vec<StepRecord>) {
    for _ in 0..trips {
        assert!(
            pursue(agent, Goal::observation(RED), 20, log),
            "{}",
            trace(log)
        );
        assert!(pursue(agent, home(), 20, log), "{}", trace(log));
    }
    let (e, r) = door_edges(agent);
    assert!(e >= 0.8, "learnt edge only {e}\n{}", trace(log));
    assert!(r >= 0.8, "learnt reverse edge only {r}\n{}", trace(log));
}

/// Is the agent's believed state the room it is really in?
fn localised(agent: &Agent, r: &StepRecord) -> bool {
    let truth = room_pose(agent.env.layout.start(), r.position);
    let p = agent.model.state_pose(r.decision.state);
    (p[0] - truth[0]).hypot(p[1] - truth[1]) <= 0.5
}

#[test]
fn closed_door_is_unlearnt_after_a_few_failures() {
    let mut agent = Agent::new(&layout(), Condition::None, maze_params(), 1);
    let mut log = Vec::new();
    learn_the_door(&mut agent, 3, &mut log);
    let (_, reverse_before) = door_edges(&agent);

    agent.env.condition = Condition::BlockA;
    agent.model.set_goal(Goal::observation(RED)).unwrap();
    let mut closed = Vec::new();
    let mut failures = 0;
    let mut failures_when_low = None;
    for _ in 0..40 {
        let r = agent.step();
        assert!(
            localised(&agent, &r),
            "lost track at the closed door\n{}",
            trace(&closed)
        );
        if r.moved == Some(false) {
            assert_eq!(r.position, BEFORE, "only the door is closed");
            assert_eq!(r.decision.action, EAST);
            failures += 1;
        }
        closed.push(r);
        let (e, _) = door_edges(&agent);
        if e < 0.2 && failures_when_low.is_none() {
            failures_when_low = Some(failures);
        }
    }
    let (edge, reverse) = door_edges(&agent);
    let n = failures_when_low.unwrap_or_else(|| {
        panic!(
            "edge still {edge} after {failures} failures\n{}",
            trace(&closed)
        )
    });
    assert!(
        (1..=6).contains(&n),
        "edge below 0.2 only after {n} failures\n{}",
        trace(&closed)
    );
    assert!(edge < 0.2, "edge back to {edge}\n{}", trace(&closed));
    assert!(
        reverse < reverse_before,
        "the reverse edge must weaken too ({reverse_before} -> {reverse})"
    );
    // And it stops ramming the door: at most two more tries in the remaining steps.
    assert!(
        failures <= n + 2,
        "{failures} failed tries, {n} already made the edge unlikely\n{}",
        trace(&closed)
    );
}

#[test]
fn reopened_door_is_learnt_again() {
    let params = ModelParams {
        utility_weight: 100.0,
        ..maze_params()
    };
    let mut agent = Agent::new(&layout(), Condition::None, params, 1);
    let mut log = Vec::new();
    learn_the_door(&mut agent, 3, &mut log);

    // Closed: fail until the edge is unlikely.
    agent.env.condition = Condition::BlockA;
    agent.model.set_goal(Goal::observation(RED)).unwrap();
    let mut failures = 0;
    while door_edges(&agent).0 >= 0.2 {
        let r = agent.step();
        failures += usize::from(r.moved == Some(false));
        log.push(r);
        assert!(failures <= 10 && log.len() < 200, "{}", trace(&log));
    }
    let low = door_edges(&agent).0;

    // Open again: the agent goes through, back and forth.
    agent.env.condition = Condition::None;
    let mut crossings = 0;
    let mut reopened = Vec::new();
    for trip in 0..4 {
        let ok = pursue(&mut agent, Goal::observation(RED), 30, &mut reopened)
            && pursue(&mut agent, home(), 30, &mut reopened);
        assert!(ok, "trip {trip} after reopening\n{}", trace(&reopened));
        crossings += 2;
        if door_edges(&agent).0 > 0.5 {
            break;
        }
    }
    let (edge, reverse) = door_edges(&agent);
    assert!(
        edge > 0.5,
        "edge {low} -> {edge} after {crossings} crossings of the reopened door\n{}",
        trace(&reopened)
    );
    assert!(reverse > 0.5, "reverse edge {reverse}");
    assert!(crossings <= 8);
}
