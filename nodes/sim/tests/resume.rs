//! The simulator's resume point (`--resume`, [`aifnav_sim::resume`]): a simulator that
//! stops dead (its process killed: nothing flushed, nothing finished) and is started
//! again on its resume point continues the same world, bit for bit: the same scans,
//! odometry and ground truth tick by tick, and output files byte-identical to those of a
//! run that never stopped; damaged or foreign resume points are refused.

use std::path::{Path, PathBuf};

use aifnav_config::RobotProfile;
use aifnav_messages::ServiceNames;
use aifnav_runtime::journal::Journal;
use aifnav_sim::resume::{self, CompactPolicy, Identity, TICK_JOURNAL, journal_path};
use aifnav_sim::{
    BoxObstacle, CmdVel, Event, Mode, NodeConfig, Pose2, ScheduledEvent, SimCore, Trigger, World,
};

/// A run with every kind of state a scenario can change: boxes added and moved, a
/// refused event, a lidar fault (its own random stream), an odometry fault and a
/// teleport.
fn config(dir: &Path, resume: bool, seed: u64) -> NodeConfig {
    let profile = RobotProfile::builtin("turtlebot3_lds").unwrap();
    let world = World::builtin("mini_warehouse").unwrap();
    let start = world.start;
    let mut cfg = NodeConfig::new(
        ServiceNames::new("aifnav_resume_test/").unwrap(),
        world,
        profile,
        false,
        seed,
        Mode::LockStep,
    )
    .unwrap();
    let at = |t: f64, event: Event| ScheduledEvent {
        at: Trigger::Time(t),
        event,
    };
    let box_at = |x: f64, y: f64| BoxObstacle {
        pose: Pose2::new(x, y, 0.3),
        size_x: 0.3,
        size_y: 0.2,
        height: 0.5,
    };
    cfg.scenario = vec![
        at(
            0.5,
            Event::AddBox {
                id: "b".into(),
                obstacle: box_at(start.x + 1.2, start.y + 0.4),
            },
        ),
        at(
            1.0,
            Event::LidarFault {
                sector: None,
                fraction: 0.3,
                duration: Some(3.0),
            },
        ),
        at(
            1.5,
            Event::RemoveBox {
                id: "nobody".into(),
            },
        ),
        ScheduledEvent {
            at: Trigger::Step(40),
            event: Event::OdometryFault {
                scale: 1.05,
                turn_scale: 0.97,
                heading_bias_per_m: 0.02,
                duration: Some(4.0),
            },
        },
        at(
            3.0,
            Event::MoveBox {
                id: "b".into(),
                pose: Pose2::new(start.x + 1.0, start.y - 0.5, 1.0),
            },
        ),
        at(6.0, Event::Teleport { pose: start }),
        at(99.0, Event::RemoveBox { id: "b".into() }),
    ];
    cfg.out_dir = Some(dir.to_path_buf());
    if resume {
        cfg.resume = Some(dir.join("sim.ckpt"));
    }
    cfg
}

/// The command of tick `k`: a drive with turns (collisions included) and stops.
fn command(k: u64) -> CmdVel {
    if k % 25 < 4 {
        return CmdVel::STOP;
    }
    let t = k as f64 * 0.1;
    CmdVel::new(0.2 + 0.05 * (t * 0.7).sin(), 0.8 * (t * 0.45).sin())
}

/// What one tick published: scan ranges, odometry, ground truth, distance, coverage.
type Tick = (Vec<u32>, [u64; 5], [u64; 5]);

fn sense(core: &mut SimCore) -> Tick {
    let m = core.sense(0).unwrap();
    let ranges = m.scan.ranges().iter().map(|r| r.to_bits()).collect();
    let o = &m.odom;
    let s = &m.status;
    (
        ranges,
        [o.x, o.y, o.yaw, o.linear, o.angular].map(f64::to_bits),
        [s.x, s.y, s.yaw, s.distance, s.covered_m2].map(f64::to_bits),
    )
}

/// Drives `core` from its tick to `to` as the process does (sense, integrate, journal),
/// every tick's messages pushed to `out`; a capture every 7 ticks.
fn drive(core: &mut SimCore, to: u64, out: &mut Vec<Tick>) {
    while core.ticks() < to {
        out.push(sense(core));
        if core.ticks() % 7 == 3 {
            core.make_durable().unwrap();
            core.count_capture();
        }
        let k = core.ticks();
        core.integrate(command(k));
        core.persist_tick().unwrap();
    }
}

/// A process killed: nothing flushed or written on the way out.
fn kill(core: SimCore) {
    std::mem::forget(core);
}

fn outputs(dir: &Path) -> (String, String, serde_json::Value) {
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap();
    let mut summary: serde_json::Value =
        serde_json::from_str(&read(aifnav_sim::SUMMARY_FILE)).unwrap();
    summary["stop_reason"] = serde_json::Value::Null;
    (
        read(aifnav_sim::TRAJECTORY_FILE),
        read(aifnav_sim::COVERAGE_FILE),
        summary,
    )
}

const TICKS: u64 = 170;

/// The run that never stopped (without a resume point: keeping one changes nothing).
fn reference(dir: &Path) -> Vec<Tick> {
    let cfg = config(dir, false, 5);
    let mut core = SimCore::new(&cfg).unwrap();
    let mut ticks = Vec::new();
    drive(&mut core, TICKS, &mut ticks);
    ticks.push(sense(&mut core));
    core.finish(cfg.seed).unwrap();
    ticks
}

#[test]
fn a_killed_simulator_resumes_the_same_world_bit_for_bit() {
    let refdir = tempfile::tempdir().unwrap();
    let want = reference(refdir.path());
    let want_files = outputs(refdir.path());
    // Events fired on both sides of the kills.
    assert!(want_files.2["events"].as_array().unwrap().len() >= 5);
    assert!(want_files.2["collisions"].as_u64().is_some());
    for (kills, policy) in [
        (vec![1, 37, 38, 52, 53, 90, 121], resume::DEFAULT_COMPACTION),
        // Snapshots every 16 ticks: kills on both sides of compactions.
        (
            vec![16, 17, 50, 64, 150],
            CompactPolicy {
                every: 16,
                bytes: 1 << 30,
            },
        ),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = config(dir.path(), true, 5);
        cfg.resume_policy = policy;
        let mut got = Vec::new();
        for (i, &k) in kills.iter().enumerate() {
            let mut core = SimCore::new(&cfg).unwrap();
            if i > 0 {
                assert_eq!(core.resumed().map(|s| s.ticks), Some(core.ticks()));
            }
            drive(&mut core, k, &mut got);
            // Killed after sensing tick k (its coverage row written, not flushed): the
            // resumed simulator senses it again.
            got.push(sense(&mut core));
            kill(core);
            got.pop();
        }
        let mut core = SimCore::new(&cfg).unwrap();
        assert_eq!(core.ticks(), *kills.last().unwrap());
        drive(&mut core, TICKS, &mut got);
        got.push(sense(&mut core));
        core.finish(cfg.seed).unwrap();
        assert_eq!(got.len(), want.len());
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(a == b, "tick {k} differs after kills at {kills:?}");
        }
        let files = outputs(dir.path());
        assert!(files.0 == want_files.0, "trajectory.csv differs");
        assert!(files.1 == want_files.1, "coverage.csv differs");
        assert_eq!(files.2, want_files.2, "sim_summary.json differs");
    }
}

/// The journal cut at every byte of its last record (a kill inside its write): the
/// tick before is resumed, the torn end reported with the file and offset.
#[test]
fn a_torn_journal_record_is_dropped_and_the_tick_before_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, 5);
    let mut core = SimCore::new(&cfg).unwrap();
    drive(&mut core, 30, &mut Vec::new());
    kill(core);
    let snap = dir.path().join("sim.ckpt");
    let jpath = journal_path(&snap);
    let full = std::fs::read(&jpath).unwrap();
    let c = Journal::read(&jpath, TICK_JOURNAL).unwrap();
    assert_eq!(c.records.len(), 30);
    let last = *c.offsets.last().unwrap();
    let id = Identity::of(&cfg);
    let cells = cfg.world.grid.len();
    for cut in last + 1..full.len() as u64 {
        std::fs::write(&jpath, &full[..cut as usize]).unwrap();
        let l = resume::load(&snap, &id, cells).unwrap().unwrap();
        assert_eq!(l.records.len(), 29, "cut at {cut}");
        let d = l.dropped.expect("the torn end reported");
        assert_eq!(d.offset, last);
        assert!(d.to_string().contains("sim.ckpt.journal"), "{d}");
    }
    // A flipped byte inside a record: it and everything after it dropped.
    let mut bad = full.clone();
    bad[c.offsets[12] as usize + 9] ^= 0x10;
    std::fs::write(&jpath, &bad).unwrap();
    let l = resume::load(&snap, &id, cells).unwrap().unwrap();
    assert_eq!(l.records.len(), 12);
    assert_eq!(l.dropped.unwrap().offset, c.offsets[12]);
    // Resumed from there: tick 12.
    let core = SimCore::new(&cfg).unwrap();
    assert_eq!(core.ticks(), 12);
}

fn refused(cfg: &NodeConfig) -> String {
    match SimCore::new(cfg) {
        Ok(_) => panic!("the resume point should have been refused"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn damaged_and_foreign_resume_points_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, 5);
    let mut core = SimCore::new(&cfg).unwrap();
    drive(&mut core, 20, &mut Vec::new());
    kill(core);
    let snap: PathBuf = dir.path().join("sim.ckpt");
    let good = std::fs::read(&snap).unwrap();

    // Another seed, another world, another robot: refused, naming the field.
    let e = refused(&config(dir.path(), true, 6));
    assert!(
        e.contains("belongs to another run") && e.contains("seed is 5, this run's is 6"),
        "{e}"
    );
    let mut other = config(dir.path(), true, 5);
    other.world = World::builtin("house").unwrap();
    let e = refused(&other);
    assert!(
        e.contains("its world is mini_warehouse, this run's is house"),
        "{e}"
    );
    let mut other = config(dir.path(), true, 5);
    other.scenario.pop();
    assert!(refused(&other).contains("its scenario is"));

    // A damaged snapshot (a flipped bit, a cut file): refused, nothing loaded.
    for bytes in [
        {
            let mut b = good.clone();
            b[good.len() / 2] ^= 4;
            b
        },
        good[..good.len() - 3].to_vec(),
        good[..10].to_vec(),
    ] {
        std::fs::write(&snap, &bytes).unwrap();
        let e = refused(&cfg);
        assert!(
            e.contains("sim.ckpt") && e.contains("damaged, not loaded"),
            "{e}"
        );
    }
    std::fs::write(&snap, &good).unwrap();

    // Output files that are not this run's (shorter than the snapshot's positions).
    let traj = dir.path().join(aifnav_sim::TRAJECTORY_FILE);
    let t = std::fs::read(&traj).unwrap();
    std::fs::write(&traj, &t[..5]).unwrap();
    let e = refused(&cfg);
    assert!(e.contains("not this run's files"), "{e}");
    std::fs::write(&traj, &t).unwrap();

    // A journal of a later epoch than its snapshot, a journal without its snapshot.
    let jpath = journal_path(&snap);
    let j = std::fs::read(&jpath).unwrap();
    Journal::create(&jpath, TICK_JOURNAL, 99).unwrap();
    assert!(refused(&cfg).contains("follows snapshot epoch 99"));
    std::fs::write(&jpath, &j).unwrap();
    std::fs::remove_file(&snap).unwrap();
    assert!(refused(&cfg).contains("exists but its snapshot"));

    // Output files shorter than the newest records (a power cut that lost their end):
    // resumed at the newest tick whose rows are all there, the files cut after it.
    std::fs::write(&snap, &good).unwrap();
    let rows = |t: &[u8]| t.iter().filter(|&&c| c == b'\n').count();
    std::fs::write(&traj, &t[..t.len() / 2]).unwrap();
    let core = SimCore::new(&cfg).unwrap();
    let k = core.ticks();
    assert!(k > 0 && k < 20, "resumed at tick {k}");
    // The header, the start's row and one row a tick, none torn.
    let now = std::fs::read(&traj).unwrap();
    assert!(t.starts_with(&now) && now.ends_with(b"\n"));
    assert_eq!(rows(&now), 1 + 1 + k as usize);
}

/// A crash inside a compaction (the new snapshot written, the old journal still there):
/// the old journal is ignored, the snapshot holds everything.
#[test]
fn a_crash_inside_a_compaction_resumes_from_the_new_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path(), true, 5);
    cfg.resume_policy = CompactPolicy {
        every: 10,
        bytes: 1 << 30,
    };
    let mut core = SimCore::new(&cfg).unwrap();
    drive(&mut core, 19, &mut Vec::new());
    let jpath = journal_path(cfg.resume.as_ref().unwrap());
    let old = std::fs::read(&jpath).unwrap();
    drive(&mut core, 20, &mut Vec::new());
    kill(core);
    std::fs::write(&jpath, &old).unwrap();
    let l = resume::load(
        cfg.resume.as_ref().unwrap(),
        &Identity::of(&cfg),
        cfg.world.grid.len(),
    )
    .unwrap()
    .unwrap();
    assert!(l.stale_journal && l.records.is_empty());
    assert_eq!(l.snapshot.0.ticks, 20);
    assert_eq!(SimCore::new(&cfg).unwrap().ticks(), 20);
}
