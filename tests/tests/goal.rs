//! Goals (SPEC §8): after exploring, the agent is given a goal in explored space — the
//! view of a room it saw earlier, a pose, or both — and must walk there (ground truth:
//! the environment's room) and report `goal_reached`, within a step bound.

use std::collections::BTreeSet;

use aifnav_experiments::rooms::{Condition, RED};
use aifnav_experiments::tolman::maze_params;
use aifnav_inference::{Action, Goal, Mode};
use aifnav_tests::{Agent, StepRecord, open_grid, room_pose, run_steps, trace};

type Cell = (usize, usize);

const SEED: u64 = 3;
/// The bound on the walk to the goal: twice the shortest path plus this slack.
const SLACK: usize = 4;

fn manhattan(a: Cell, b: Cell) -> usize {
    a.0.abs_diff(b.0) + a.1.abs_diff(b.1)
}

/// An agent that explored the 7×7 grid without a goal until it had seen the whole grid
/// and stands at least `min_dist` doors from `far_from`.
fn explore(min_dist: usize, far_from: Cell) -> (Agent, Vec<StepRecord>, BTreeSet<Cell>) {
    let layout = open_grid(7);
    let mut agent = Agent::new(&layout, Condition::None, maze_params(), SEED);
    let mut records = run_steps(&mut agent, 49);
    loop {
        let visited: BTreeSet<Cell> = records.iter().map(|r| r.position).collect();
        if visited.len() >= 45 && manhattan(agent.env.position, far_from) >= min_dist {
            return (agent, records, visited);
        }
        assert!(
            records.len() < 400,
            "exploration did not cover the grid or never went far from {far_from:?}\n{}",
            trace(&records)
        );
        records.push(agent.step());
    }
}

/// Steps the agent towards its goal until it reports `goal_reached`; returns the records
/// (the last one reports it) or panics after `bound` steps.
fn walk_to_goal(agent: &mut Agent, bound: usize, what: &str) -> Vec<StepRecord> {
    let mut records = Vec::new();
    for _ in 0..bound {
        let r = agent.step();
        let done = r.decision.goal_reached;
        records.push(r);
        if done {
            return records;
        }
    }
    panic!(
        "{what}: goal not reported reached within {bound} steps\n{}",
        trace(&records)
    );
}

/// After the goal is reached the agent stays (the default `on_goal_reached = stay`) and
/// keeps reporting it.
fn assert_stays(agent: &mut Agent, at: Cell, what: &str) {
    let records = run_steps(agent, 3);
    for r in &records {
        assert_eq!(r.position, at, "{what}: left the goal\n{}", trace(&records));
        assert!(
            r.decision.goal_reached && r.decision.action == Action::Stay,
            "{what}: must stay at the reached goal\n{}",
            trace(&records)
        );
    }
}

#[test]
fn observation_goal_leads_back_to_a_room_seen_earlier() {
    let layout = open_grid(7);
    let goal_room = layout.goal();
    let (mut agent, explored, visited) = explore(6, goal_room);
    // The view of the red room, remembered from exploration.
    let seen = explored
        .iter()
        .find(|r| r.position == goal_room)
        .expect("the red room was visited while exploring");
    let o = seen.observation;
    assert_eq!(o, RED);
    assert!(visited.contains(&goal_room));
    // Distinct: no other room shows it.
    assert!(
        (0..7)
            .flat_map(|r| (0..7).map(move |c| (r, c)))
            .all(|c| c == goal_room || layout.colour(c) != o)
    );
    assert!(explored.iter().all(|r| !r.decision.goal_reached));

    let dist = manhattan(agent.env.position, goal_room);
    agent.model.set_goal(Goal::observation(o)).unwrap();
    assert_eq!(agent.model.mode(), Mode::Goal);
    let what = format!("observation {o} goal from {:?}", agent.env.position);
    let records = walk_to_goal(&mut agent, 2 * dist + SLACK, &what);
    let last = records.last().unwrap();
    assert_eq!(
        last.position,
        goal_room,
        "goal_reached reported away from the goal\n{}",
        trace(&records)
    );
    assert!(
        records[..records.len() - 1]
            .iter()
            .all(|r| r.position != goal_room && r.decision.mode == Mode::Goal),
        "{}",
        trace(&records)
    );
    assert_eq!(agent.model.stats().goals_reached, 1);
    assert_stays(&mut agent, goal_room, "observation goal");
}

/// The visited room farthest from where the agent is (ties: the first in row order).
fn farthest(visited: &BTreeSet<Cell>, from: Cell, keep: impl Fn(Cell) -> bool) -> Cell {
    *visited
        .iter()
        .filter(|&&c| keep(c))
        .max_by_key(|&&c| (manhattan(c, from), std::cmp::Reverse(c)))
        .unwrap()
}

#[test]
fn pose_goal_leads_to_that_room() {
    let layout = open_grid(7);
    // Explore until away from the north-east corner, then ask for the farthest room.
    let (mut agent, _, visited) = explore(6, (0, 6));
    let from = agent.env.position;
    let target = farthest(&visited, from, |_| true);
    let dist = manhattan(from, target);
    assert!(dist >= 6);
    let [x, y] = room_pose(layout.start(), target);
    agent.model.set_goal(Goal::pose(x, y, 0.3)).unwrap();
    let what = format!("pose {target:?} goal from {from:?}");
    let records = walk_to_goal(&mut agent, 2 * dist + SLACK, &what);
    let last = records.last().unwrap();
    assert_eq!(last.position, target, "{}", trace(&records));
    let p = last.decision.pose;
    assert!((p[0] - x).hypot(p[1] - y) <= 0.3, "{}", trace(&records));
    assert!(
        records[..records.len() - 1]
            .iter()
            .all(|r| r.position != target),
        "{}",
        trace(&records)
    );
    assert_stays(&mut agent, target, "pose goal");
}

#[test]
fn observation_and_pose_goal_picks_the_right_lookalike() {
    let layout = open_grid(7);
    let (mut agent, explored, visited) = explore(6, (6, 0));
    let from = agent.env.position;
    // A far room whose colour is shared with other rooms: the pose must disambiguate.
    let target = farthest(&visited, from, |c| {
        let o = layout.colour(c);
        o != RED
            && visited
                .iter()
                .filter(|&&d| d != c && layout.colour(d) == o)
                .count()
                >= 2
    });
    let o = explored
        .iter()
        .find(|r| r.position == target)
        .unwrap()
        .observation;
    let dist = manhattan(from, target);
    assert!(dist >= 5, "{from:?} -> {target:?}");
    let [x, y] = room_pose(layout.start(), target);
    agent
        .model
        .set_goal(Goal {
            observation: Some(o),
            pose: Some([x, y, 0.3]),
        })
        .unwrap();
    let what = format!("observation {o} + pose {target:?} goal from {from:?}");
    let records = walk_to_goal(&mut agent, 2 * dist + SLACK, &what);
    let last = records.last().unwrap();
    assert_eq!(last.position, target, "{}", trace(&records));
    // Passing through a lookalike room elsewhere is not reaching the goal.
    assert!(
        records[..records.len() - 1]
            .iter()
            .all(|r| !r.decision.goal_reached),
        "{}",
        trace(&records)
    );
    assert_stays(&mut agent, target, "observation + pose goal");
}
