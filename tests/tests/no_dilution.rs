//! No dilution (SPEC §2): a learnt edge keeps its probability, exactly, however many
//! unrelated states are added to the map afterwards (the prototype's dense prior made an
//! edge learnt to 0.8 fall below 0.3 at 1000 states).

use aifnav_config::ModelParams;
use aifnav_experiments::rooms::{Condition, Layout, RED};
use aifnav_experiments::tolman::maze_params;
use aifnav_inference::{Action, Goal, Model, StateStatus};
use aifnav_tests::{Agent, Learnt, room_pose, state_near, trace};

const EXTRA: usize = 10_000;

/// Adds a 100 × 100 grid of states far away (offset by `origin`), each linked to its
/// east and north neighbours (and back), with some learnt counts (transitions, and
/// observations among the ids already known, so `n_observations` does not change).
fn add_far_grid(m: &mut Model, origin: [f64; 2], spacing: f64) -> Vec<u32> {
    let n_obs = m.n_observations();
    let n_headings = m.params().n_headings as usize;
    let (east, north) = (0, n_headings / 4);
    let (west, south) = (n_headings / 2, 3 * n_headings / 4);
    let side = 100;
    let ids: Vec<u32> = (0..side * side)
        .map(|i| {
            let (r, c) = (i / side, i % side);
            let status = if i % 3 == 0 {
                StateStatus::Visited
            } else {
                StateStatus::Imagined
            };
            m.add_state(
                [
                    origin[0] + c as f64 * spacing,
                    origin[1] + r as f64 * spacing,
                ],
                status,
            )
        })
        .collect();
    for r in 0..side {
        for c in 0..side {
            let s = ids[r * side + c];
            if c + 1 < side {
                let t = ids[r * side + c + 1];
                m.link(s, east, t, (c % 5) as f64);
                m.link(t, west, s, 0.0);
            }
            if r + 1 < side {
                let t = ids[(r + 1) * side + c];
                m.link(s, north, t, 1.0);
                m.link(t, south, s, 0.5);
            }
            if (r + c) % 7 == 0 {
                m.observe(s, (r * c) as u32 % n_obs, 2.0);
            }
        }
    }
    ids
}

/// What `l` holds about the states below `n`.
fn old_part(l: &Learnt, n: usize) -> Learnt {
    Learnt {
        n_states: n,
        n_observations: l.n_observations,
        observation: l
            .observation
            .iter()
            .filter(|o| (o.1 as usize) < n)
            .copied()
            .collect(),
        transitions: l
            .transitions
            .iter()
            .filter(|t| (t.0 as usize) < n)
            .copied()
            .collect(),
    }
}

#[test]
fn builder_edge_is_unchanged_by_ten_thousand_states() {
    let params = ModelParams::default(); // 12 headings
    let mut m = Model::new(params, 1).unwrap();
    let a = m.add_state([0.0, 0.0], StateStatus::Visited);
    let b = m.add_state([0.65, 0.0], StateStatus::Visited);
    let c = m.add_state([0.0, 0.65], StateStatus::Imagined);
    m.link(a, 0, b, 7.0); // prior 1 + 7 against the self prior 1: 8/9
    m.link(b, 6, a, 5.0);
    m.link(a, 3, c, 0.0);
    m.observe(a, 0, 5.0);
    m.observe(b, 1, 5.0);
    m.place_at(a);
    let p = m.transition_prob(a, Action::Heading(0), b);
    assert!(p >= 0.8, "{p}");
    assert!((p - 8.0 / 9.0).abs() < 1e-12, "{p}");
    let before = Learnt::of(&m);

    let ids = add_far_grid(&mut m, [1000.0, 1000.0], 0.65);
    assert_eq!(m.n_states(), 3 + EXTRA);
    assert_eq!(ids.len(), EXTRA);

    let after = Learnt::of(&m);
    assert_eq!(
        m.transition_prob(a, Action::Heading(0), b).to_bits(),
        p.to_bits(),
        "the learnt edge changed"
    );
    assert_eq!(after.n_observations, before.n_observations);
    // Every column and observation likelihood of the original states, bit for bit.
    assert_eq!(old_part(&before, 3), old_part(&after, 3));
    // The new states' columns are proper distributions and never point back at the old.
    for &s in ids.iter().step_by(97) {
        let mut sums = [0.0; 12];
        m.for_each_edge(s, |k, to, q| {
            assert!(
                to as usize >= 3,
                "state {s} links to an original state {to}"
            );
            sums[k] += q;
        });
        for (k, sum) in sums.iter().enumerate() {
            assert!((sum - 1.0).abs() < 1e-9, "state {s} heading {k}: {sum}");
        }
    }
}

#[test]
fn builder_edge_is_unchanged_when_a_neighbour_gains_links() {
    let mut m = Model::new(ModelParams::default(), 1).unwrap();
    let a = m.add_state([0.0, 0.0], StateStatus::Visited);
    let b = m.add_state([0.65, 0.0], StateStatus::Visited);
    m.link(a, 0, b, 7.0);
    let p = m.transition_prob(a, Action::Heading(0), b);
    // New states around b, linked from b in other headings and to b: a's column is not
    // touched.
    for k in 1..12 {
        let ang = k as f64 * std::f64::consts::TAU / 12.0;
        let s = m.add_state(
            [0.65 + 0.65 * ang.cos(), 0.65 * ang.sin()],
            StateStatus::Imagined,
        );
        m.link(b, k, s, 3.0);
        m.link(s, (k + 6) % 12, b, 3.0);
    }
    assert_eq!(
        m.transition_prob(a, Action::Heading(0), b).to_bits(),
        p.to_bits()
    );
}

#[test]
fn walked_edge_is_unchanged_by_ten_thousand_states() {
    // Learn an edge by walking: a corridor S . . . G, end to end and back, twice.
    let layout = Layout::parse("S...G\n").unwrap();
    let mut agent = Agent::new(&layout, Condition::None, maze_params(), 2);
    let mut log = Vec::new();
    for _ in 0..2 {
        for goal in [Goal::observation(RED), Goal::pose(0.0, 0.0, 0.3)] {
            agent.model.set_goal(goal).unwrap();
            loop {
                let r = agent.step();
                let done = r.decision.goal_reached;
                log.push(r);
                if done {
                    break;
                }
                assert!(log.len() < 100, "{}", trace(&log));
            }
        }
    }
    let start = layout.start();
    let m = &mut agent.model;
    let s1 = state_near(m, room_pose(start, (0, 1)), 0.5).unwrap();
    let s2 = state_near(m, room_pose(start, (0, 2)), 0.5).unwrap();
    let p = m.transition_prob(s1, Action::Heading(0), s2);
    assert!(p >= 0.8, "walked edge only {p}\n{}", trace(&log));
    let n0 = m.n_states();
    let before = Learnt::of(m);

    add_far_grid(m, [5000.0, -5000.0], 1.0);
    assert_eq!(m.n_states(), n0 + EXTRA);
    assert_eq!(
        m.transition_prob(s1, Action::Heading(0), s2).to_bits(),
        p.to_bits()
    );
    let after = Learnt::of(m);
    assert_eq!(old_part(&before, n0), old_part(&after, n0));
}
