//! Invariants of the inference core under random inputs (proptest, fixed seed): after
//! every step the belief is a distribution and every transition column sums to one;
//! invalid inputs are rejected with `StepError::InvalidInput` naming the field and
//! change nothing.

use aifnav_config::ModelParams;
use aifnav_inference::{
    Action, Goal, MAX_OBSERVATION_ID, Model, MotionOutcome, StepError, StepInput,
};
use aifnav_tests::Learnt;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x00a1_f0a7),
        failure_persistence: None,
        max_shrink_iters: 256,
        ..Config::default()
    }
}

/// One step's input, owned.
#[derive(Debug, Clone)]
struct Step {
    observation: u32,
    free: Vec<f64>,
    sensor_range: f64,
    delta: [f64; 2],
    motion: MotionOutcome,
    /// Applied before the step: 0 nothing, 1 observation goal, 2 pose goal, 3 clear.
    goal: u8,
}

impl Step {
    fn input(&self) -> StepInput<'_> {
        StepInput {
            observation: self.observation,
            free_distance: &self.free,
            sensor_range: self.sensor_range,
            odometry_delta: self.delta,
            heading_offset: 0.0,
            heading_error: None,
            motion: self.motion,
        }
    }
}

fn free_distance() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => 0.0..0.4f64,
        4 => 0.4..6.0f64,
        1 => 6.0..50.0f64,
        1 => Just(0.0),
        2 => Just(f64::INFINITY),
    ]
}

fn delta() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => Just(0.0),
        2 => prop_oneof![Just(0.65), Just(-0.65), Just(1.0), Just(-1.0)],
        4 => -1.5..1.5f64,
        1 => -60.0..60.0f64,
    ]
}

fn motion() -> impl Strategy<Value = MotionOutcome> {
    prop_oneof![
        Just(MotionOutcome::None),
        Just(MotionOutcome::Reached),
        Just(MotionOutcome::Blocked),
    ]
}

fn step(n_headings: usize) -> impl Strategy<Value = Step> {
    (
        prop_oneof![6 => 0u32..6, 1 => 6u32..40],
        proptest::collection::vec(free_distance(), n_headings),
        prop_oneof![Just(3.5), Just(5.0), Just(12.0), 0.5..30.0f64],
        (delta(), delta()),
        motion(),
        prop_oneof![12 => Just(0u8), 1 => Just(1u8), 1 => Just(2u8), 1 => Just(3u8)],
    )
        .prop_map(
            |(observation, free, sensor_range, (dx, dy), motion, goal)| Step {
                observation,
                free,
                sensor_range,
                delta: [dx, dy],
                motion,
                goal,
            },
        )
}

/// A model (4, 6, 8 or 12 headings) and a sequence of steps for it.
fn scenario(max_steps: usize) -> impl Strategy<Value = (ModelParams, u64, Vec<Step>)> {
    prop_oneof![Just(4u32), Just(6), Just(8), Just(12)].prop_flat_map(move |n| {
        let params = ModelParams {
            n_headings: n,
            num_simulations: 64,
            ..ModelParams::default()
        };
        (
            Just(params),
            any::<u64>(),
            proptest::collection::vec(step(n as usize), 1..max_steps),
        )
    })
}

fn apply_goal(m: &mut Model, s: &Step) {
    match s.goal {
        1 => m.set_goal(Goal::observation(s.observation % 3)).unwrap(),
        2 => m.set_goal(Goal::pose(s.delta[0], s.delta[1], 0.5)).unwrap(),
        3 => m.clear_goal(),
        _ => {}
    }
}

/// The invariants after a step; returns a description of the first violation.
fn check_invariants(m: &Model) -> Result<(), String> {
    let n = m.n_states();
    let b = m.belief().entries();
    if b.is_empty() {
        return Err("empty belief".into());
    }
    let total: f64 = b.iter().map(|e| e.1).sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(format!("belief sums to {total}"));
    }
    for &(s, p) in b {
        if !p.is_finite() || p < 0.0 || s as usize >= n {
            return Err(format!("belief entry ({s}, {p}) with {n} states"));
        }
    }
    if b.windows(2).any(|w| w[0].0 >= w[1].0) {
        return Err("belief entries not sorted / repeated".into());
    }
    let nh = m.params().n_headings as usize;
    let mut sums = vec![0.0f64; nh];
    let mut bad = None;
    for s in 0..n as u32 {
        sums.iter_mut().for_each(|x| *x = 0.0);
        m.for_each_edge(s, |k, to, p| {
            if bad.is_none()
                && (!p.is_finite() || !(0.0..=1.0 + 1e-12).contains(&p) || to as usize >= n)
            {
                bad = Some(format!("edge {s} -k{k}-> {to} has probability {p}"));
            }
            if bad.is_none()
                && m.transition_prob(s, Action::Heading(k as u16), to)
                    .to_bits()
                    != p.to_bits()
            {
                bad = Some(format!(
                    "transition_prob({s}, {k}, {to}) disagrees with for_each_edge {p}"
                ));
            }
            if k < nh {
                sums[k] += p;
            } else if bad.is_none() {
                bad = Some(format!("edge of state {s} in heading {k} >= {nh}"));
            }
        });
        if let Some(e) = bad {
            return Err(e);
        }
        for (k, &sum) in sums.iter().enumerate() {
            if !sum.is_finite() || (sum - 1.0).abs() > 1e-9 {
                return Err(format!("column (state {s}, heading {k}) sums to {sum}"));
            }
        }
        let ps = m.state_pose(s);
        if !ps[0].is_finite() || !ps[1].is_finite() {
            return Err(format!("state {s} pose {ps:?}"));
        }
    }
    let p = m.pose();
    if !p[0].is_finite() || !p[1].is_finite() {
        return Err(format!("believed pose {p:?}"));
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(96))]

    #[test]
    fn belief_and_transition_columns_stay_distributions((params, seed, steps) in scenario(40)) {
        let nh = params.n_headings as usize;
        let mut m = Model::new(params, seed).unwrap();
        for (i, s) in steps.iter().enumerate() {
            apply_goal(&mut m, s);
            let d = m.update(&s.input()).map_err(|e| TestCaseError::fail(format!("step {i}: {e}")))?;
            if let Err(e) = check_invariants(&m) {
                return Err(TestCaseError::fail(format!("after step {i} ({s:?}): {e}")));
            }
            let n = m.n_states() as u32;
            prop_assert!(d.state < n && d.target_state < n, "step {}: {:?}", i, d);
            prop_assert!(d.confidence.is_finite() && (0.0..=1.0 + 1e-12).contains(&d.confidence), "{:?}", d);
            prop_assert!(d.surprise.is_finite() && d.surprise >= 0.0, "{:?}", d);
            prop_assert!(d.tolerance.is_finite() && d.tolerance > 0.0, "{:?}", d);
            prop_assert!(d.pose.iter().chain(&d.target_pose).all(|v| v.is_finite()), "{:?}", d);
            if let Action::Heading(k) = d.action {
                prop_assert!((k as usize) < nh, "{:?}", d);
            }
            prop_assert_eq!(d.mode, m.mode());
        }
    }
}

/// An invalid variant of a valid step, and the field it must be reported under.
#[derive(Debug, Clone)]
enum Bad {
    NanFree(usize),
    NegativeFree(usize),
    ShortFree,
    LongFree,
    EmptyFree,
    NanRange,
    InfRange,
    ZeroRange,
    NanDelta(usize),
    InfDelta(usize),
    HugeDelta,
    Observation(u32),
}

fn bad() -> impl Strategy<Value = Bad> {
    prop_oneof![
        3 => (0usize..64).prop_map(Bad::NanFree),
        1 => (0usize..64).prop_map(Bad::NegativeFree),
        1 => Just(Bad::ShortFree),
        1 => Just(Bad::LongFree),
        1 => Just(Bad::EmptyFree),
        1 => Just(Bad::NanRange),
        1 => Just(Bad::InfRange),
        1 => Just(Bad::ZeroRange),
        1 => (0usize..2).prop_map(Bad::NanDelta),
        1 => (0usize..2).prop_map(Bad::InfDelta),
        1 => Just(Bad::HugeDelta),
        1 => (MAX_OBSERVATION_ID + 1..=u32::MAX).prop_map(Bad::Observation),
    ]
}

/// Makes `s` invalid as `bad` says; returns the field the error must name.
fn corrupt(s: &mut Step, bad: &Bad) -> &'static str {
    let n = s.free.len();
    match *bad {
        Bad::NanFree(i) => {
            s.free[i % n] = f64::NAN;
            "free_distance"
        }
        Bad::NegativeFree(i) => {
            s.free[i % n] = -0.5;
            "free_distance"
        }
        Bad::ShortFree => {
            s.free.pop();
            "free_distance"
        }
        Bad::LongFree => {
            s.free.push(1.0);
            "free_distance"
        }
        Bad::EmptyFree => {
            s.free.clear();
            "free_distance"
        }
        Bad::NanRange => {
            s.sensor_range = f64::NAN;
            "sensor_range"
        }
        Bad::InfRange => {
            s.sensor_range = f64::INFINITY;
            "sensor_range"
        }
        Bad::ZeroRange => {
            s.sensor_range = 0.0;
            "sensor_range"
        }
        Bad::NanDelta(i) => {
            s.delta[i] = f64::NAN;
            "odometry_delta"
        }
        Bad::InfDelta(i) => {
            s.delta[i] = f64::NEG_INFINITY;
            "odometry_delta"
        }
        Bad::HugeDelta => {
            s.delta[0] = 1e9;
            "odometry_delta"
        }
        Bad::Observation(o) => {
            s.observation = o;
            "observation"
        }
    }
}

/// A model after the valid prefix of a scenario.
fn model_after(params: ModelParams, seed: u64, steps: &[Step]) -> Model {
    let mut m = Model::new(params, seed).unwrap();
    for s in steps {
        apply_goal(&mut m, s);
        m.update(&s.input()).unwrap();
    }
    m
}

proptest! {
    #![proptest_config(config(64))]

    /// The error names the field, and the model behaves exactly as if the bad input
    /// had never been given: same learnt counts, belief, pose, and the same next
    /// decision on a valid input.
    #[test]
    fn invalid_input_is_rejected_and_changes_nothing(
        (params, seed, steps) in scenario(15),
        bad in bad(),
        at_start in any::<bool>(),
    ) {
        let prefix = if at_start { &steps[..0] } else { &steps[..steps.len() - 1] };
        let mut m = model_after(params, seed, prefix);
        let reference = m.clone();
        let mut s = steps.last().unwrap().clone();
        let valid = s.clone();
        let field = corrupt(&mut s, &bad);
        match m.update(&s.input()) {
            Err(StepError::InvalidInput { field: f, value, reason }) => {
                prop_assert_eq!(f, field, "{:?} reported as {} = {} ({})", bad, f, value, reason);
                let e = StepError::InvalidInput { field: f, value, reason };
                prop_assert!(e.to_string().contains(field), "message {} does not name {}", e, field);
            }
            Ok(d) => return Err(TestCaseError::fail(format!("{bad:?} accepted: {d:?}"))),
        }
        prop_assert_eq!(Learnt::of(&m), Learnt::of(&reference));
        prop_assert_eq!(m.belief(), reference.belief());
        prop_assert_eq!(m.pose(), reference.pose());
        prop_assert_eq!(m.mode(), reference.mode());
        prop_assert_eq!(m.stats().steps, reference.stats().steps);
        let mut r = reference;
        let d1 = m.update(&valid.input()).unwrap();
        let d2 = r.update(&valid.input()).unwrap();
        prop_assert_eq!(d1, d2);
        prop_assert_eq!(Learnt::of(&m), Learnt::of(&r));
    }

    /// As the brief requires: a rejected step leaves the snapshot bytes unchanged.
    #[test]
    fn invalid_input_leaves_the_snapshot_bytes_unchanged(
        (params, seed, steps) in scenario(10),
        bad in bad(),
    ) {
        let mut m = model_after(params, seed, &steps[..steps.len() - 1]);
        let before = m.snapshot();
        let mut s = steps.last().unwrap().clone();
        corrupt(&mut s, &bad);
        prop_assert!(m.update(&s.input()).is_err());
        let after = m.snapshot();
        prop_assert!(
            before == after,
            "snapshot changed by a rejected {:?} ({} bytes -> {} bytes)",
            bad, before.len(), after.len()
        );
    }
}
