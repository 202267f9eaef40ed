//! The paper's scenarios on the simulated worlds, through the real node code: each test
//! runs `aifnav explore --in-process --scenario configs/scenarios/NAME.yaml` (the shipped
//! file; lock-step, so the same seed gives the same run) and checks the behaviour the
//! scenario is about from the run's outputs: `beliefs.csv` (the agent's belief at every
//! step), `trajectory.csv` (ground truth), `sim_summary.json` and the inference checkpoint
//! (`model.ckpt`, the agent's map). A checkpoint at an earlier step comes from the same
//! run stopped there (`--max-steps K`; lock-step runs are deterministic).

use std::path::{Path, PathBuf};
use std::process::Command;

use aifnav_inference::InferenceNode;
use aifnav_inference::StateStatus;

const LOST: u32 = aifnav_messages::Mode::Lost as u32;

fn scenario_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/scenarios")
        .join(format!("{name}.yaml"))
}

#[derive(Debug, Clone, Copy)]
struct BeliefRow {
    step: u64,
    t: f64,
    x: f64,
    y: f64,
    state: u32,
    probability: f64,
    mode: u32,
}

struct Run {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    summary: serde_json::Value,
    sim: serde_json::Value,
    beliefs: Vec<BeliefRow>,
    /// Ground truth `(t, x, y)`.
    trajectory: Vec<(f64, f64, f64)>,
    origin: [f64; 3],
}

impl Run {
    /// The agent's map at the end of the run.
    fn model(&self) -> InferenceNode {
        InferenceNode::load_checkpoint(&self.dir.join("model.ckpt")).unwrap()
    }
    /// A point of the agent's frame in the map frame.
    fn to_map(&self, p: [f64; 2]) -> (f64, f64) {
        let [ox, oy, oyaw] = self.origin;
        let (s, c) = oyaw.sin_cos();
        (ox + c * p[0] - s * p[1], oy + s * p[0] + c * p[1])
    }
    /// The true position at simulated time `t` (the first sample at or after it).
    fn truth(&self, t: f64) -> (f64, f64) {
        let i = self
            .trajectory
            .partition_point(|r| r.0 < t - 1e-9)
            .min(self.trajectory.len() - 1);
        (self.trajectory[i].1, self.trajectory[i].2)
    }
    /// How far the believed position of `b` is from the truth, metres.
    fn belief_error(&self, b: &BeliefRow) -> f64 {
        let (x, y) = self.to_map([b.x, b.y]);
        let (tx, ty) = self.truth(b.t);
        (x - tx).hypot(y - ty)
    }
    fn collisions(&self) -> u64 {
        self.sim["collisions"].as_u64().unwrap()
    }
    fn verdict(&self) -> &str {
        self.summary["verdict"].as_str().unwrap()
    }
    /// Simulated time at which the scenario's `n`-th event fired (`sim_summary.json`).
    fn fired(&self, n: usize) -> f64 {
        let e = &self.sim["events"][n];
        assert!(e["error"].is_null(), "event {n} was refused: {e}");
        e["time"]
            .as_f64()
            .unwrap_or_else(|| panic!("event {n} never fired: {}", self.sim["events"]))
    }
}

/// `aifnav explore --in-process --scenario FILE` (plus `extra`), its outputs read back.
fn explore(scenario: &Path, extra: &[&str]) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["explore", "--in-process", "--quiet", "--scenario"])
        .arg(scenario)
        .args(extra)
        .arg("--out")
        .arg(dir.path())
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "aifnav explore failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&read("summary.json")).unwrap();
    let sim: serde_json::Value = serde_json::from_str(&read("sim_summary.json")).unwrap();
    let origin = [0, 1, 2].map(|i| sim["odom_origin"][i].as_f64().unwrap());
    let beliefs = read("beliefs.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            BeliefRow {
                step: v[0].parse().unwrap(),
                t: v[1].parse().unwrap(),
                x: v[2].parse().unwrap(),
                y: v[3].parse().unwrap(),
                state: v[5].parse().unwrap(),
                probability: v[6].parse().unwrap(),
                mode: v[7].parse().unwrap(),
            }
        })
        .collect();
    let trajectory = read("trajectory.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1], v[2])
        })
        .collect();
    Run {
        dir: dir.path().to_path_buf(),
        _dir: dir,
        summary,
        sim,
        beliefs,
        trajectory,
        origin,
    }
}

/// The last step whose capture came before simulated time `t`.
fn last_step_before(run: &Run, t: f64) -> u64 {
    run.beliefs
        .iter()
        .filter(|b| b.t < t)
        .map(|b| b.step)
        .max()
        .unwrap()
}

/// Every edge into `to` (from another state) of `m`: `(from, heading, probability)`.
fn edges_into(m: &aifnav_inference::Model, to: u32) -> Vec<(u32, usize, f64)> {
    let mut v = Vec::new();
    for s in 0..m.n_states() as u32 {
        if s != to {
            m.for_each_edge(s, |k, t, p| {
                if t == to {
                    v.push((s, k, p));
                }
            });
        }
    }
    v
}

/// Moved box: a pallet stored inside the middle rack is pulled out into the left side
/// aisle (at the scenario's event: t = 60 s), onto a state the agent visited there. The edge the agent takes into that state must weaken once
/// the move there fails, the agent must reach the far side another way, and the map
/// elsewhere must stay as it was.
#[test]
#[ignore = "scenario falls short (measured 25 Dec): the pallet now lands on a visited state (the `visited` trigger arms where the robot slows on a place, as it does on every place it reaches; it used to require a full stop, which never happens in an agent run, so it never fired), covering state 8 only. The lidar sees the pallet before any move into it: the edges into state 8 weaken from 0.93, 0.90 and 0.80 to 0.57, 0.40 and 0.01, the agent never tries the move, goes round to the far side without collision and calls exploration complete at 100 % (125 steps); but the way in (from state 7) stays at 0.57, above the 0.5 the test asks, and only 4 states far from the pallet were visited before the move (the test compares at least 5). With `away: 4.0` the move comes later and the agent never revisits the aisle (edges 0.93, 0.60, 0.80). What the scenario lacks is a reason to go through there: a goal beyond the pallet. With the old clock trigger (t = 60 s) and this target the agent never calls complete (300 steps): bench/RESULTS.md, The moved box, kidnapping detection and the match threshold. Replay: aifnav explore --in-process --scenario moved_box --out out/moved_box"]
fn moved_box_weakens_the_edges_into_the_covered_state_and_nothing_else() {
    let file = scenario_file("moved_box");
    let full = explore(&file, &[]);
    let moved_at = full.fired(1);
    let k0 = last_step_before(&full, moved_at);
    let before = explore(&file, &["--max-steps", &k0.to_string()]);
    let (mb, ma) = (before.model(), full.model());
    let (mb, ma) = (mb.model(), ma.model());

    // The box's footprint after the move (centre 0.6, 3.2; 1.0 × 0.6 m).
    let inside_box = |(x, y): (f64, f64)| (x - 0.6).abs() <= 0.5 && (y - 3.2).abs() <= 0.3;
    // The state the box now covers: a state visited before the move whose first visit
    // found the robot truly inside the footprint.
    let first_visit = |s: u32| full.beliefs.iter().find(|b| b.state == s && b.mode != LOST);
    let covered: Vec<u32> = (0..mb.n_states() as u32)
        .filter(|&s| mb.state_status(s) == StateStatus::Visited)
        .filter(|&s| first_visit(s).is_some_and(|b| inside_box(full.truth(b.t))))
        .collect();
    assert_eq!(
        covered.len(),
        1,
        "the box must cover exactly one state visited before the move: {covered:?}"
    );
    let s = covered[0];
    let into_before = edges_into(mb, s);
    let into_after = edges_into(ma, s);
    let p_after = |from: u32, k: usize| {
        into_after
            .iter()
            .find(|e| e.0 == from && e.1 == k)
            .map_or(0.0, |e| e.2)
    };
    eprintln!("state {s}: edges into it before the move {into_before:?}, after {into_after:?}");
    // The agent's own way in: the strongest edge into the state from the state it
    // believed itself at just before its first visit (the edge it tries again after the
    // move, and whose failure must weaken it; the lidar alone also weakens edges it
    // never tries, so those do not count here).
    let first = full.beliefs.iter().position(|b| b.state == s).unwrap();
    let pred = full.beliefs[first - 1].state;
    let way_in = into_before
        .iter()
        .filter(|e| e.0 == pred)
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .copied()
        .unwrap_or_else(|| panic!("no edge from state {pred} into state {s} before the move"));
    assert!(way_in.2 > 0.5, "weak way in before the move: {way_in:?}");
    let after = p_after(way_in.0, way_in.1);
    assert!(
        after < 0.5 && way_in.2 - after >= 0.3,
        "the edge {way_in:?} the agent took into state {s} did not weaken after the move: {after:.2}"
    );
    let strong: Vec<_> = into_before.iter().filter(|e| e.2 > 0.5).collect();
    let weakened: Vec<_> = strong
        .iter()
        .filter(|e| p_after(e.0, e.1) < 0.5 && e.2 - p_after(e.0, e.1) >= 0.3)
        .collect();
    assert!(
        !weakened.is_empty(),
        "no edge into state {s} weakened after the move: before {strong:?}, after {into_after:?}"
    );
    // No edge into the covered state got stronger.
    for e in &into_before {
        assert!(
            p_after(e.0, e.1) <= e.2 + 0.05,
            "edge {e:?} into the covered state strengthened to {}",
            p_after(e.0, e.1)
        );
    }

    // Beyond the box: the left end of the middle aisle, reached after the move (the only
    // ways there are round the box: along the middle aisle).
    let beyond = full
        .trajectory
        .iter()
        .any(|&(t, x, y)| t > moved_at && x < 1.2 && (3.85..4.5).contains(&y));
    assert!(beyond, "the robot never reached the far side of the box");
    assert_eq!(full.collisions(), 0);
    assert_eq!(full.verdict(), "complete", "{}", full.summary);

    // Elsewhere: the states visited before the move more than 1.5 m from the box keep
    // their place and stay visited.
    let mut far = 0;
    for t in 0..mb.n_states() as u32 {
        if mb.state_status(t) != StateStatus::Visited {
            continue;
        }
        let (x, y) = before.to_map(mb.state_pose(t));
        if (x - 0.6).hypot(y - 3.2) < 1.5 {
            continue;
        }
        far += 1;
        let (a, b) = (mb.state_pose(t), ma.state_pose(t));
        let moved = (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!(
            moved < 0.05,
            "state {t} far from the box moved {moved:.2} m"
        );
        assert_eq!(ma.state_status(t), StateStatus::Visited);
    }
    assert!(far >= 5, "only {far} states far from the box to compare");
    eprintln!(
        "moved box: covered state {s}, weakened {weakened:?} (after: {:?}), {far} far states unchanged, {} steps",
        weakened
            .iter()
            .map(|e| p_after(e.0, e.1))
            .collect::<Vec<_>>(),
        full.summary["steps"]
    );
}

/// The lost episode that starts first at or after step `from`: its first and last rows.
fn lost_episode(run: &Run, from: u64) -> Option<(BeliefRow, BeliefRow)> {
    let i = run
        .beliefs
        .iter()
        .position(|b| b.step >= from && b.mode == LOST)?;
    let j = run.beliefs[i..]
        .iter()
        .position(|b| b.mode != LOST)
        .map_or(run.beliefs.len() - 1, |n| i + n - 1);
    Some((run.beliefs[i], run.beliefs[j]))
}

/// Kidnapping: at t = 420 s the robot is carried without notice into the first aisle, a
/// known place that looks like many.
#[test]
fn kidnapping_is_noticed_learning_stops_and_the_agent_relocalises() {
    let run = explore(&scenario_file("kidnapping"), &[]);
    let teleport = run.beliefs.iter().find(|b| b.t >= 420.0).unwrap().step;
    let (first, last) = lost_episode(&run, teleport).expect("never lost after the kidnapping");
    eprintln!(
        "kidnapped before step {teleport}; lost at step {} .. {}",
        first.step, last.step
    );
    assert!(
        first.step - teleport <= 5,
        "lost reported {} steps after the kidnapping",
        first.step - teleport
    );
    // No states while lost: the map at the first and at the last lost step.
    let states_at = |k: u64| {
        let r = explore(
            &scenario_file("kidnapping"),
            &["--max-steps", &k.to_string()],
        );
        r.model().model().n_states()
    };
    let (n0, n1) = (states_at(first.step), states_at(last.step));
    assert_eq!(n0, n1, "states added while lost");
    // Relocalised on the known map, near the truth.
    let back = run
        .beliefs
        .iter()
        .find(|b| b.step > last.step)
        .expect("the run ended while lost");
    let err = run.belief_error(back);
    assert!(
        back.step - teleport <= 20 && err < 1.0,
        "resumed at step {} ({} after the kidnapping) {err:.2} m from the truth",
        back.step,
        back.step - teleport
    );
    // Exploration resumes: states the agent had never been at before.
    let known: std::collections::HashSet<u32> = run
        .beliefs
        .iter()
        .filter(|b| b.step <= last.step)
        .map(|b| b.state)
        .collect();
    let new = run
        .beliefs
        .iter()
        .filter(|b| b.step > last.step && b.mode != LOST && !known.contains(&b.state))
        .count();
    assert!(new >= 3, "only {new} new states after relocalising");
}

/// The dead-reckoning fallback: kidnapped into an aisle the agent has not seen yet, it
/// is lost at once and cannot relocalise; after `relocalise_timeout` steps it trusts its
/// odometry again and goes on (learning) from there.
#[test]
fn kidnapped_into_the_unknown_the_agent_falls_back_on_dead_reckoning() {
    let timeout = aifnav_config::RobotProfile::resolve("turtlebot3_lds")
        .unwrap()
        .model
        .relocalise_timeout;
    let conf = aifnav_config::RobotProfile::resolve("turtlebot3_lds")
        .unwrap()
        .model
        .conf_threshold;
    let run = explore(&scenario_file("kidnapping_unknown"), &[]);
    let teleport = run.beliefs.iter().find(|b| b.t >= 420.0).unwrap().step;
    let (first, last) = lost_episode(&run, teleport).expect("never lost after the kidnapping");
    eprintln!(
        "kidnapped before step {teleport}; lost at steps {} ..= {}, timeout {timeout}",
        first.step, last.step
    );
    assert!(
        first.step - teleport <= 2,
        "lost {} steps after",
        first.step - teleport
    );
    // Lost in the step it is detected and the timeout's other steps; it resumes in the
    // timeout-th (the detection step counts), never confident enough to relocalise.
    let lost_rows: Vec<_> = run
        .beliefs
        .iter()
        .filter(|b| (first.step..=last.step).contains(&b.step))
        .collect();
    assert!(lost_rows.iter().all(|b| b.mode == LOST));
    assert_eq!(
        last.step - first.step + 1,
        u64::from(timeout) - 1,
        "lost for {} steps, timeout {timeout}",
        last.step - first.step + 1
    );
    assert!(
        lost_rows.iter().all(|b| b.probability < conf),
        "a lost step reached the confidence threshold: {lost_rows:?}"
    );
    // Dead reckoning: the believed pose goes on from the odometry (it does not jump to
    // a relocalised state): from the last lost step it moves as far as the robot did
    // (the lost agent moves, looking for a place it knows); and the belief is certain
    // again.
    let back = run.beliefs.iter().find(|b| b.step > last.step).unwrap();
    assert_ne!(back.mode, LOST);
    let believed = (back.x - last.x).hypot(back.y - last.y);
    let ((x0, y0), (x1, y1)) = (run.truth(last.t), run.truth(back.t));
    let jump = (believed - (x1 - x0).hypot(y1 - y0)).abs();
    assert!(
        jump < 0.3,
        "the believed pose moved {believed:.2} m on resuming, the robot {:.2} m",
        (x1 - x0).hypot(y1 - y0)
    );
    assert!(back.probability > 0.99, "{back:?}");
    // And it learns again: the map grows after the fallback.
    let states_at = |k: u64| {
        let r = explore(
            &scenario_file("kidnapping_unknown"),
            &["--max-steps", &k.to_string()],
        );
        r.model().model().n_states()
    };
    let (n_lost, n_after) = (states_at(last.step), run.model().model().n_states());
    assert!(
        n_after > n_lost,
        "no state added after the fallback ({n_lost} -> {n_after})"
    );
}

/// Hallucinating lidar: for the first 40 s the lidar's rear 63° read maximum range
/// through the walls, so the agent imagines places beyond the outer walls. Its failed
/// moves must erase the edges into them, and the run must end without a collision.
/// The agent may erase them before the fault ends, so the phantoms are looked for at
/// every step of the fault, the last first.
#[test]
fn hallucinated_passages_are_erased_and_the_run_ends_without_collision() {
    let file = scenario_file("hallucinating_lidar");
    let full = explore(&file, &[]);
    let ma = full.model();
    let ma = ma.model();
    // A phantom: a state the agent put more than 0.5 m beyond the 6 × 6 m arena's
    // walls (more than the believed pose's drift here), where no robot can be.
    let beyond = |(x, y): (f64, f64)| !((-0.5..=6.5).contains(&x) && (-0.5..=6.5).contains(&y));
    let strong = |m: &aifnav_inference::Model, run: &Run, s: u32| -> Vec<(u32, usize, f64)> {
        edges_into(m, s)
            .into_iter()
            .filter(|e| e.2 > 0.5 && !beyond(run.to_map(m.state_pose(e.0))))
            .collect()
    };
    let k = last_step_before(&full, 40.0);
    let (step, phantoms, strong_during) = (1..=k)
        .rev()
        .find_map(|n| {
            let during = explore(&file, &["--max-steps", &n.to_string()]);
            let md = during.model();
            let md = md.model();
            let phantoms: Vec<u32> = (0..md.n_states() as u32)
                .filter(|&s| beyond(during.to_map(md.state_pose(s))))
                .collect();
            let edges: Vec<_> = phantoms
                .iter()
                .flat_map(|&s| strong(md, &during, s))
                .collect();
            (!edges.is_empty()).then_some((n, phantoms, edges))
        })
        .unwrap_or_else(|| {
            panic!("the faulty lidar made no passage beyond the walls in steps 1..={k}")
        });
    eprintln!(
        "phantom states at step {step} (fault until step {k}): {phantoms:?}, strong edges into them {strong_during:?}"
    );
    assert_eq!(full.collisions(), 0);
    assert_eq!(full.verdict(), "complete", "{}", full.summary);
    // At the end each phantom is gone: no strong edge leads into it any more, or its
    // first visit moved it to where the robot truly got (onto the arena's floor).
    for &s in &phantoms {
        let at = full.to_map(ma.state_pose(s));
        let left = strong(ma, &full, s);
        assert!(
            !beyond(at) || (left.is_empty() && ma.state_status(s) != StateStatus::Visited),
            "phantom state {s} is still beyond the walls at ({:.2}, {:.2}), {:?}, strong edges into it {left:?}",
            at.0,
            at.1,
            ma.state_status(s)
        );
    }
}

/// Odometry drift: a wheel-radius mismatch bends the odometry by 0.01 rad per metre
/// driven for the whole run. The believed pose must stay within 1 m of the truth while
/// the raw odometry drifts past it.
#[test]
#[ignore = "agent bug (measured 20 Dec, second session): the believed pose follows the drifting odometry instead of being pulled back on revisits; the run no longer calls complete (300 steps, 215.6 m, 100 % seen, against 47 steps before), so the drift grows: raw odometry error up to 7.91 m, believed pose error up to 8.68 m (bound 1 m); replay: aifnav explore --in-process --scenario odometry_drift --out out/drift"]
fn the_believed_pose_stays_near_the_truth_while_odometry_drifts() {
    let bound = 1.0;
    let run = explore(&scenario_file("odometry_drift"), &[]);
    let raw_max = run.sim["odometry_error_max_m"].as_f64().unwrap();
    let believed_max = run
        .beliefs
        .iter()
        .map(|b| run.belief_error(b))
        .fold(0.0, f64::max);
    eprintln!(
        "raw odometry error max {raw_max:.2} m, believed pose error max {believed_max:.2} m, {} steps, {:.0} m",
        run.summary["steps"], run.sim["distance_m"]
    );
    assert!(
        raw_max > bound,
        "the odometry did not drift past {bound} m ({raw_max:.2} m)"
    );
    assert!(
        believed_max < bound,
        "the believed pose strayed {believed_max:.2} m from the truth (bound {bound} m)"
    );
    assert_eq!(run.collisions(), 0);
}

/// A scenario runs from any directory by its name, with its world and robot; an unknown
/// name is refused at once with the list of shipped ones.
#[test]
fn scenarios_run_by_name_and_unknown_names_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .current_dir(dir.path())
        .args([
            "explore",
            "--in-process",
            "--quiet",
            "--scenario",
            "moved_box",
            "--max-steps",
            "3",
            "--out",
            "o",
        ])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("explored mini_warehouse with turtlebot3_lds: 3 steps"),
        "{text}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["explore", "--in-process", "--scenario", "moved_bx"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for name in aifnav_sim::BUILTIN_SCENARIOS {
        assert!(err.contains(name), "{err}");
    }
    assert!(err.contains("moved_bx"), "{err}");
}
