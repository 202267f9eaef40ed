//! Kidnapping (SPEC §6): an agent that has explored a rooms world is teleported without
//! notice to a far room it has visited. It must notice (mode `Lost`) within
//! [`DETECT_WITHIN`] steps, add no state and learn nothing while lost, and relocalise
//! (not lost, believed state at the true room) within [`RELOCALISE_WITHIN`] steps of
//! the teleport, and stay localised afterwards.

use std::collections::BTreeSet;

use aifnav_experiments::rooms::{Layout, RoomsEnv};
use aifnav_experiments::tolman::maze_params;
use aifnav_inference::Mode;
use aifnav_tests::{Agent, Learnt, StepRecord, open_grid, room_pose, run_steps, trace};

const DETECT_WITHIN: usize = 3;
const RELOCALISE_WITHIN: usize = 10;
/// Steps after relocalisation during which the agent must stay localised.
const STAY_LOCALISED: usize = 5;
const EXPLORE_STEPS: usize = 60;
const SEED: u64 = 5;

type Cell = (usize, usize);

fn manhattan(a: Cell, b: Cell) -> usize {
    a.0.abs_diff(b.0) + a.1.abs_diff(b.1)
}

/// An agent that explored the 7×7 grid (no goal) for [`EXPLORE_STEPS`] steps, and the
/// rooms it visited.
fn explored_grid() -> (Agent, BTreeSet<Cell>) {
    let layout = open_grid(7);
    let mut agent = Agent::new(
        &layout,
        aifnav_experiments::rooms::Condition::None,
        maze_params(),
        SEED,
    );
    let records = run_steps(&mut agent, EXPLORE_STEPS);
    let visited: BTreeSet<Cell> = records.iter().map(|r| r.position).collect();
    assert!(
        visited.len() >= 40,
        "exploration must visit most of the 49 rooms, visited {}\n{}",
        visited.len(),
        trace(&records)
    );
    assert!(
        records.iter().all(|r| r.decision.mode == Mode::Explore),
        "never lost while exploring undisturbed\n{}",
        trace(&records)
    );
    (agent, visited)
}

/// What happened after one kidnapping.
#[derive(Debug)]
struct Kidnap {
    from: Cell,
    to: Cell,
    /// Index (0 = the first step after the teleport) of the first step reporting Lost.
    detected: Option<usize>,
    /// Index of the first step after detection that is not lost with the believed state
    /// at the true room.
    relocalised: Option<usize>,
    /// Violations of "no growth, no learning while lost" and of staying localised.
    violations: Vec<String>,
    records: Vec<StepRecord>,
    /// True when the first [`DETECT_WITHIN`] steps looked exactly as the unkidnapped
    /// agent expected them (same colour, same free distances, same move outcomes): no
    /// agent could notice then.
    indistinguishable: bool,
}

impl Kidnap {
    fn failures(&self) -> Vec<String> {
        let mut f = self.violations.clone();
        let noticed = self.detected.is_some_and(|d| d < DETECT_WITHIN);
        if !noticed && !self.indistinguishable {
            f.push(format!(
                "kidnapping not noticed within {DETECT_WITHIN} steps (first Lost at step {:?})",
                self.detected
            ));
        }
        match self.relocalised {
            Some(r) if r < RELOCALISE_WITHIN => {}
            r => f.push(format!(
                "not relocalised within {RELOCALISE_WITHIN} steps (at step {r:?})"
            )),
        }
        f
    }

    fn report(&self) -> String {
        format!(
            "kidnapped from {:?} to {:?}: detected at {:?}, relocalised at {:?}\n  {}\n{}",
            self.from,
            self.to,
            self.detected,
            self.relocalised,
            self.failures().join("\n  "),
            trace(&self.records)
        )
    }
}

fn kidnap(explored: &Agent, to: Cell) -> Kidnap {
    let mut a = explored.clone();
    let layout: Layout = a.env.layout.clone();
    let start = layout.start();
    let from = a.env.position;
    // Where the agent would be, had it not been kidnapped.
    let mut phantom = RoomsEnv::new(layout.clone(), a.env.condition);
    phantom.teleport(from);
    let mut phantom_ok = true;
    a.env.teleport(to);

    let mut out = Kidnap {
        from,
        to,
        detected: None,
        relocalised: None,
        violations: Vec::new(),
        records: Vec::new(),
        indistinguishable: false,
    };
    let mut lost_start: Option<Learnt> = None;
    let mut steps_after_reloc = 0;
    for i in 0..RELOCALISE_WITHIN + STAY_LOCALISED {
        if i < DETECT_WITHIN {
            phantom_ok &= phantom.observation() == a.env.observation()
                && phantom.free_distances() == a.env.free_distances();
        }
        let pre = Learnt::of(&a.model);
        let rec = a.step();
        if let (true, Some(k)) = (i < DETECT_WITHIN, rec.decision.action.heading()) {
            let r = phantom.try_move(k);
            phantom_ok &= Some(r.reached) == rec.moved;
        }
        let lost = rec.decision.mode == Mode::Lost;
        if lost != a.model.is_lost() {
            out.violations.push(format!(
                "step {i}: decision.mode {:?} but is_lost() = {}",
                rec.decision.mode,
                a.model.is_lost()
            ));
        }
        if lost {
            out.detected.get_or_insert(i);
            if out.relocalised.is_some() {
                out.violations
                    .push(format!("step {i}: lost again after relocalising"));
            }
            let base = lost_start.get_or_insert(pre);
            let now = Learnt::of(&a.model);
            if &now != base {
                out.violations.push(format!(
                    "step {i}: the model changed while lost:\n{}",
                    base.diff(&now)
                ));
            }
        } else if out.detected.is_some() {
            let truth = room_pose(start, rec.position);
            let sp = a.model.state_pose(rec.decision.state);
            let err = (sp[0] - truth[0]).hypot(sp[1] - truth[1]);
            let pose_err = (rec.decision.pose[0] - truth[0]).hypot(rec.decision.pose[1] - truth[1]);
            let ok = err <= 0.5 && pose_err <= 0.5;
            match out.relocalised {
                None if ok => out.relocalised = Some(i),
                None => {}
                Some(_) if !ok => out.violations.push(format!(
                    "step {i}: lost track again after relocalising (state {} at {sp:?}, \
                     believed pose {:?}, true pose {truth:?})",
                    rec.decision.state, rec.decision.pose
                )),
                Some(_) => {}
            }
        }
        out.records.push(rec);
        if out.relocalised.is_some() {
            steps_after_reloc += 1;
            if steps_after_reloc > STAY_LOCALISED {
                break;
            }
        }
    }
    out.indistinguishable = phantom_ok;
    out
}

/// The main scenario: kidnapped to the visited room farthest from where it is.
#[test]
fn kidnapped_to_a_far_room_notices_freezes_and_relocalises() {
    let (agent, visited) = explored_grid();
    let from = agent.env.position;
    let to = *visited
        .iter()
        .max_by_key(|&&c| (manhattan(c, from), std::cmp::Reverse(c)))
        .unwrap();
    assert!(manhattan(from, to) >= 5, "{from:?} -> {to:?} is not far");
    let k = kidnap(&agent, to);
    assert!(!k.indistinguishable, "{}", k.report());
    assert!(k.failures().is_empty(), "{}", k.report());
    // While lost it grew nothing.
    let lost: Vec<&StepRecord> = k
        .records
        .iter()
        .filter(|r| r.decision.mode == Mode::Lost)
        .collect();
    assert!(
        lost.iter().all(|r| r.decision.new_states == 0),
        "{}",
        k.report()
    );
    assert_eq!(
        agent.model.stats().times_lost,
        0,
        "lost before the kidnapping"
    );
    assert!(k.records.len() > k.relocalised.unwrap());
}

/// Every visited room at least 4 doors away from where the agent is.
#[test]
fn every_far_kidnapping_is_noticed_and_recovered() {
    let (agent, visited) = explored_grid();
    let from = agent.env.position;
    let targets: Vec<Cell> = visited
        .iter()
        .copied()
        .filter(|&c| manhattan(c, from) >= 4)
        .collect();
    assert!(targets.len() >= 10, "{targets:?}");
    let mut failures = Vec::new();
    for &to in &targets {
        let k = kidnap(&agent, to);
        if !k.failures().is_empty() {
            failures.push(k.report());
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} kidnappings from {from:?} failed:\n\n{}",
        failures.len(),
        targets.len(),
        failures.join("\n\n")
    );
}
