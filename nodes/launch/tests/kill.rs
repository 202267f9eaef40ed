//! The robot's memory survives SIGKILL: a lock-step `aifnav explore` (four OS processes
//! over iceoryx2) whose perception, inference, control and simulator are killed at
//! seeded random moments, again and again (the simulator journals every tick, so many
//! of its kills land inside a journal write); the supervisor restarts them, perception
//! and inference resume from their journals, the simulator from its resume point, and
//! control takes the current goal again.
//!
//! After every kill, once the restarted node is back and the run goes on, the test checks
//! - every observation id the model holds is a view of perception's journal (the model's
//!   `observation_count`, ids `0..count`, is at most the number of journaled views,
//!   themselves contiguous from 0 and unique: the loader refuses anything else);
//! - no published state count is ever lower than an earlier one (every published belief
//!   comes from a journaled step);
//! - every observation that announced a new view named an id never seen before (a
//!   perception that forgot its views would hand out 0, 1, 2, … again);
//! - the world goes on (the simulator's `sim_status`, every sample the test sees, across
//!   each restart): simulated time and distance driven never go down, and the robot
//!   never moves farther between two samples than it drove between them (a simulator
//!   that started the world over would put it back at its start pose with distance 0).
//!
//! At the end the output files hold one continuous run: `trajectory.csv` from the start
//! pose at t = 0, its rows one physics step apart in time and at most one step's drive
//! apart in space, as many as `sim_summary.json`'s ticks make; `coverage.csv`'s distance
//! never goes down, and the summary's distance is at least the last one seen on the bus.
//!
//! `kills_resume_with_the_same_views_and_states` does a few kills;
//! `a_hundred_kills` (ignored: minutes) does 100.

mod common;
use common::aifnav_exe;
use std::path::Path;
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_launch::supervisor::{ExploreConfig, VIEWS_FILE, run};
use aifnav_messages::{Belief, Observation, ServiceNames, SimStatus, Topic};
use aifnav_perception::store::ViewStore;
use aifnav_perception::{MatcherConfig, ViewMemory};
use aifnav_transport::Bus;

/// PIDs of the processes whose command line contains all of `needles` (nodes: not a
/// compaction's child).
fn pids_matching(needles: &[&str]) -> Vec<i32> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // A zombie has finished.
        if stat
            .rfind(')')
            .is_some_and(|i| stat[i + 1..].trim_start().starts_with('Z'))
        {
            continue;
        }
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        // Inference's compaction child shares its node's command line; it is not a node.
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        if comm.trim() == aifnav_inference::persist::COMPACTION_PROCESS {
            continue;
        }
        if needles.iter().all(|n| cmd.contains(n)) {
            out.push(pid);
        }
    }
    out
}

/// xorshift64*: the kill schedule from a seed.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Views in perception's journal (read without touching the file; a record being
/// written is a torn tail and not counted).
fn journaled_views(path: &Path, profile: &RobotProfile) -> usize {
    let p = &profile.perception;
    let mut m = ViewMemory::new(
        MatcherConfig::default(),
        p.panorama_width as usize,
        p.panorama_height as usize,
    )
    .unwrap();
    if !path.exists() {
        return 0;
    }
    ViewStore::read(path, &mut m).unwrap_or_else(|e| panic!("view journal refused: {e}"));
    m.len()
}

/// What the test saw on the bus.
#[derive(Default)]
struct Watch {
    max_step: u64,
    last_states: u32,
    max_obs_count: u32,
    state_drops: Vec<String>,
    seen_ids: std::collections::BTreeSet<u32>,
    reused_new_ids: Vec<u32>,
    max_obs_id: Option<u32>,
    /// The last `sim_status` seen.
    last_status: Option<SimStatus>,
    /// Where the world did not go on from one `sim_status` to the next.
    world_jumps: Vec<String>,
    statuses: u64,
}

impl Watch {
    /// Checks that the world goes on from the last status to `s`.
    fn on_status(&mut self, s: SimStatus) {
        self.statuses += 1;
        if let Some(p) = self.last_status {
            let moved = (s.x - p.x).hypot(s.y - p.y);
            if s.sim_time < p.sim_time
                || s.distance < p.distance
                || moved > s.distance - p.distance + 1e-6
            {
                self.world_jumps.push(format!(
                    "t {:.3} → {:.3} s, distance {:.4} → {:.4} m, pose ({:.3}, {:.3}) → ({:.3}, {:.3}): moved {moved:.4} m",
                    p.sim_time, s.sim_time, p.distance, s.distance, p.x, p.y, s.x, s.y
                ));
            }
        }
        self.last_status = Some(s);
    }
}

struct Stack {
    beliefs: aifnav_transport::Sub<Belief>,
    observations: aifnav_transport::Sub<Observation>,
    status: aifnav_transport::Sub<SimStatus>,
    watch: Watch,
}

impl Stack {
    fn poll(&mut self) {
        while let Ok(Some(s)) = self.status.next() {
            self.watch.on_status(s);
        }
        while let Ok(Some(o)) = self.observations.next() {
            if o.is_new() && self.watch.seen_ids.contains(&o.observation_id) {
                self.watch.reused_new_ids.push(o.observation_id);
            }
            self.watch.seen_ids.insert(o.observation_id);
            self.watch.max_obs_id = self.watch.max_obs_id.max(Some(o.observation_id));
        }
        while let Ok(Some(b)) = self.beliefs.next() {
            if b.state_count < self.watch.last_states {
                self.watch.state_drops.push(format!(
                    "step {}: {} states after {}",
                    b.step, b.state_count, self.watch.last_states
                ));
            }
            self.watch.last_states = b.state_count;
            self.watch.max_step = self.watch.max_step.max(b.step);
            self.watch.max_obs_count = self.watch.max_obs_count.max(b.observation_count);
        }
    }

    /// Polls until `f` holds or `timeout` passes; whether it held.
    fn until(&mut self, timeout: Duration, mut f: impl FnMut(&Watch) -> bool) -> bool {
        let end = Instant::now() + timeout;
        loop {
            self.poll();
            if f(&self.watch) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

fn kill_run(tag: &str, seed: u64, kills: usize, world: &str, max_steps: u64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_path_buf();
    let prefix = format!("aifnav_kill_{tag}_{}/", std::process::id());
    let robot = "turtlebot3_lds";
    let profile = RobotProfile::resolve(robot).unwrap();
    let cfg = ExploreConfig {
        world: world.into(),
        robot: robot.into(),
        start: None,
        max_distance: 10_000.0,
        max_steps: Some(max_steps),
        stop_coverage: None,
        stop_on_complete: false,
        seed: 4,
        out: out.clone(),
        realtime: false,
        timeout: Duration::from_secs(60 + 20 * kills as u64 + max_steps),
        prefix: Some(prefix.clone()),
        progress: false,
        sim_args: Vec::new(),
        exe: Some(aifnav_exe()),
        planner: Default::default(),
        hold: false,
    };
    let bus = Bus::new(ServiceNames::new(&prefix).unwrap(), "kill_test").unwrap();
    let mut stack = Stack {
        beliefs: bus.subscriber::<Belief>(Topic::Belief).unwrap(),
        observations: bus.subscriber::<Observation>(Topic::Observation).unwrap(),
        status: bus.subscriber::<SimStatus>(Topic::SimStatus).unwrap(),
        watch: Watch::default(),
    };
    let started = Instant::now();
    let runner = std::thread::spawn(move || run(&cfg));
    let views_path = out.join(VIEWS_FILE);
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut done = 0;
    let mut log = Vec::new();
    let mut per_node = std::collections::BTreeMap::new();
    while done < kills {
        // The next kill: a few steps on, at a random moment within the step.
        let at = stack.watch.max_step + 2 + rng.below(6);
        if !stack.until(Duration::from_secs(60), |w| w.max_step >= at) {
            break; // the run has ended (or stalled: the asserts below say which)
        }
        std::thread::sleep(Duration::from_micros(rng.below(40_000)));
        let node = NODES[rng.below(NODES.len() as u64) as usize];
        let needle = format!(" node {node} ");
        let pids = pids_matching(&[&needle, &prefix]);
        assert_eq!(pids.len(), 1, "{node} processes: {pids:?}");
        let (step, states) = (stack.watch.max_step, stack.watch.last_states);
        // SAFETY: kill(2) on a process this test's stack started.
        assert_eq!(unsafe { libc::kill(pids[0], libc::SIGKILL) }, 0);
        done += 1;
        *per_node.entry(node).or_insert(0) += 1;
        log.push(format!(
            "kill {done}: {node} at step {step} ({states} states)"
        ));
        // Resumed: the killed process is gone, a new one runs, and the run goes on two
        // steps past what had been published by then.
        let end = Instant::now() + Duration::from_secs(60);
        let fresh = loop {
            stack.poll();
            let alive = pids_matching(&[&needle, &prefix]);
            if let [p] = alive[..]
                && p != pids[0]
            {
                break Some(p);
            }
            if Instant::now() >= end {
                break None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        assert!(fresh.is_some(), "{node} was not restarted after {log:?}");
        let s0 = stack.watch.max_step;
        let resumed = stack.until(Duration::from_secs(60), |w| w.max_step >= s0 + 2);
        assert!(resumed, "the stack did not resume after {log:?}");
        // The model's ids are views of perception's journal: what was published before
        // the journal is read names views in it.
        stack.poll();
        let views = journaled_views(&views_path, &profile);
        let w = &stack.watch;
        assert!(
            w.max_obs_count as usize <= views,
            "after {log:?}: the model knows {} observation ids, perception's journal {views} views",
            w.max_obs_count
        );
        assert!(
            w.max_obs_id.is_none_or(|m| (m as usize) < views),
            "after {log:?}: observation id {:?} published, {views} views journaled",
            w.max_obs_id
        );
        assert!(
            w.state_drops.is_empty(),
            "after {log:?}: {:?}",
            w.state_drops
        );
        assert!(
            w.reused_new_ids.is_empty(),
            "after {log:?}: new views got ids already in use: {:?}",
            w.reused_new_ids
        );
        assert!(w.last_states >= states, "after {log:?}");
        assert!(
            w.world_jumps.is_empty(),
            "after {log:?}: the world did not go on: {:?}",
            w.world_jumps
        );
    }
    let s = runner.join().unwrap().unwrap();
    stack.poll();
    assert!(
        done >= kills.min(3),
        "only {done} kills before the run ended: {log:?}"
    );
    assert_eq!(s.restarts as usize, done, "{s:?} {log:?}");
    assert_eq!(s.state_count_drops, 0, "{s:?} {log:?}");
    assert!(
        stack.watch.reused_new_ids.is_empty(),
        "{:?}",
        stack.watch.reused_new_ids
    );
    // The final model (checkpoint + journal) and the final views agree.
    let views = journaled_views(&views_path, &profile);
    let (node, _) = aifnav_inference::persist::read(&out.join("model.ckpt"))
        .unwrap()
        .expect("a checkpoint");
    let m = node.model();
    assert!(
        m.n_observations() as usize <= views,
        "{} observation ids, {views} views",
        m.n_observations()
    );
    for st in 0..m.n_states() as u32 {
        if let Some(o) = m.state_observation(st) {
            assert!(
                (o as usize) < views,
                "state {st} observes {o}, {views} views"
            );
        }
    }
    // It is a real map, not the wreck of forgotten ids.
    assert!(
        views >= 5 && m.n_states() >= 10,
        "{views} views, {} states",
        m.n_states()
    );
    let sim_restarts = per_node.get("sim").copied().unwrap_or(0);
    check_sim_outputs(&out, &profile, &stack.watch);
    eprintln!(
        "{done} kills ({per_node:?}) in {:.1} s, {} steps, {} states, {views} views, {} sim_status samples checked: {log:?}",
        started.elapsed().as_secs_f64(),
        s.steps,
        m.n_states(),
        stack.watch.statuses
    );
    assert!(
        sim_restarts > 0 || kills < 6,
        "the simulator was never killed: {log:?}"
    );
}

/// The nodes the test kills.
const NODES: [&str; 4] = ["perception", "inference", "control", "sim"];

/// The simulator's output files hold one continuous run (see the module docs).
fn check_sim_outputs(out: &Path, profile: &RobotProfile, w: &Watch) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sim_summary.json")).unwrap())
            .unwrap();
    let traj =
        aifnav_launch::supervisor::read_csv_pairs(&out.join("trajectory.csv"), "t", "x").unwrap();
    let traj_y =
        aifnav_launch::supervisor::read_csv_pairs(&out.join("trajectory.csv"), "t", "y").unwrap();
    let start = summary["start"].as_array().unwrap();
    let (sx, sy) = (start[0].as_f64().unwrap(), start[1].as_f64().unwrap());
    assert_eq!(traj[0].0, 0.0);
    assert!((traj[0].1 - sx).abs() < 1e-4 && (traj_y[0].1 - sy).abs() < 1e-4);
    let (params, substeps) = aifnav_sim::SimParams::from_profile(profile, false);
    let dt = 1.0 / params.rate_hz;
    // One row a control tick (10 Hz or more), or one a physics step.
    let per_tick = if profile.control.rate_hz < aifnav_sim::MIN_TRAJECTORY_HZ {
        substeps as usize
    } else {
        1
    };
    let row_dt = dt * (substeps as usize / per_tick) as f64;
    let step_m = profile.base.max_linear * row_dt * 1.01 + 1e-4;
    for (i, ((a, b), (ya, yb))) in traj
        .iter()
        .zip(&traj[1..])
        .zip(traj_y.iter().zip(&traj_y[1..]))
        .enumerate()
    {
        assert!(
            (b.0 - a.0 - row_dt).abs() < 1e-5,
            "trajectory rows {i} and {}: t {} then {}",
            i + 1,
            a.0,
            b.0
        );
        let d = (b.1 - a.1).hypot(yb.1 - ya.1);
        assert!(
            d <= step_m,
            "trajectory rows {i} and {}: the robot jumped {d:.4} m (at most {step_m:.4} in a row)",
            i + 1
        );
    }
    let ticks = summary["ticks"].as_u64().unwrap() as usize;
    assert_eq!(
        traj.len(),
        1 + ticks * per_tick,
        "trajectory rows, {ticks} ticks"
    );
    let cov = aifnav_launch::supervisor::read_csv_pairs(
        &out.join("coverage.csv"),
        "distance_m",
        "covered_m2",
    )
    .unwrap();
    for (a, b) in cov.iter().zip(&cov[1..]) {
        assert!(
            b.0 >= a.0 && b.1 >= a.1,
            "coverage.csv went down: {a:?} then {b:?}"
        );
    }
    let distance = summary["distance_m"].as_f64().unwrap();
    let last = w.last_status.expect("sim_status seen");
    assert!(
        distance >= last.distance - 1e-9 && cov.last().unwrap().0 >= last.distance - 1e-4,
        "the summary's distance {distance}, the last seen {}",
        last.distance
    );
}

#[test]
fn kills_resume_with_the_same_views_and_states() {
    kill_run("fast", 11, 6, "mini_warehouse", 120);
}

/// The hundred kills (several minutes).
#[test]
#[ignore]
fn a_hundred_kills() {
    kill_run("hundred", 12, 100, "warehouse", 1500);
}
