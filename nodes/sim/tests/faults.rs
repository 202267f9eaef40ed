//! The fault events of scenarios: a hallucinating lidar (`lidar_fault`) and a systematic
//! odometry error (`odometry_fault`), their time windows, determinism and validation.

mod common;

use aifnav_sim::{
    CmdVel, Event, Pose2, ScheduledEvent, Sector, SimError, Simulator, Trigger, wrap_angle,
};
use common::{exact_params, room_world};

/// A robot in the middle of an 8 × 6 m room: every beam hits a wall well inside range.
fn sim(seed: u64) -> Simulator {
    let mut p = exact_params();
    p.lidar.range_max = 12.0;
    Simulator::new(room_world(8.0, 6.0, Pose2::new(4.0, 3.0, 0.0)), p, seed).unwrap()
}

fn beams_at_max(sim: &mut Simulator) -> Vec<usize> {
    let s = sim.scan();
    s.ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| **r == s.range_max)
        .map(|(i, _)| i)
        .collect()
}

#[test]
fn a_lidar_fault_reads_max_range_through_walls_in_its_sector_for_its_duration() {
    let mut s = sim(1);
    assert!(beams_at_max(&mut s).is_empty(), "the room is closed");
    let n = s.scan().ranges.len();
    s.apply(&Event::LidarFault {
        sector: Some(Sector {
            from: -0.5,
            to: 0.5,
        }),
        fraction: 1.0,
        duration: Some(2.0),
    })
    .unwrap();
    assert!(s.lidar_fault_active());
    let hit = beams_at_max(&mut s);
    let inc = std::f64::consts::TAU / n as f64;
    // Exactly the beams with bearings in [-0.5, 0.5] rad (wrapping through 0).
    let expect: Vec<usize> = (0..n)
        .filter(|&i| wrap_angle(inc * i as f64).abs() <= 0.5 + 1e-9)
        .collect();
    assert_eq!(hit, expect);
    // The noise-free scan and the coverage tell the truth.
    assert!(s.scan_noiseless().ranges.iter().all(|r| *r < 5.0));
    // It ends after its duration.
    s.step(CmdVel::STOP, 1.9);
    assert_eq!(beams_at_max(&mut s), expect);
    s.step(CmdVel::STOP, 0.2);
    assert!(!s.lidar_fault_active());
    assert!(beams_at_max(&mut s).is_empty());
}

#[test]
fn a_partial_lidar_fault_is_reproducible_and_leaves_the_noise_alone() {
    let fault = Event::LidarFault {
        sector: None,
        fraction: 0.3,
        duration: None,
    };
    let run = |seed: u64, with_fault: bool| {
        let mut s = sim(seed);
        if with_fault {
            s.schedule(Trigger::Time(0.0), fault.clone());
        }
        (0..20)
            .map(|_| {
                s.step(CmdVel::new(0.1, 0.2), 0.1);
                s.scan().ranges
            })
            .collect::<Vec<_>>()
    };
    let a = run(3, true);
    assert_eq!(a, run(3, true), "same seed, same phantom beams");
    assert_ne!(a, run(4, true));
    let total: usize = a.iter().map(|r| r.len()).sum();
    let phantom: usize = a
        .iter()
        .map(|r| r.iter().filter(|v| **v == 12.0).count())
        .sum();
    let share = phantom as f64 / total as f64;
    assert!((0.25..0.35).contains(&share), "{share}");
    // Every beam that is not a phantom reads what it reads without the fault.
    let clean = run(3, false);
    for (f, c) in a.iter().zip(&clean) {
        for (x, y) in f.iter().zip(c) {
            assert!(*x == 12.0 || x == y, "{x} vs {y}");
        }
    }
}

#[test]
fn an_odometry_fault_bends_and_scales_the_odometry_only_in_its_window() {
    let mut s = sim(1);
    s.schedule(
        Trigger::Time(1.0),
        Event::OdometryFault {
            scale: 1.1,
            turn_scale: 1.0,
            heading_bias_per_m: 0.2,
            duration: Some(2.0),
        },
    );
    // 0.3 m/s straight ahead for 4 s: 1.2 m driven, 0.6 m of it inside the window.
    for _ in 0..40 {
        s.step(CmdVel::new(0.3, 0.0), 0.1);
        // Fired at the start of the step that begins at 1 s; over for the step that
        // begins at 3 s.
        let inside = s.time() > 1.0 + 1e-9 && s.time() < 3.0 - 1e-9;
        assert_eq!(s.odometry_fault().is_some(), inside, "t = {}", s.time());
    }
    let truth = s.ground_truth();
    let odom = s.odom_origin().compose(&s.odometry().pose);
    let driven = truth.x - 4.0;
    assert!((driven - 1.2).abs() < 0.05, "{driven}");
    // The heading error is the bias over the distance inside the window.
    let yaw_err = wrap_angle(odom.yaw - truth.yaw);
    assert!((yaw_err - 0.2 * 0.6).abs() < 0.02, "{yaw_err}");
    // The odometry is 10 % long inside the window, and then off the straight line.
    let err = (odom.x - truth.x).hypot(odom.y - truth.y);
    assert!(err > 0.06 + 0.03, "{err}");
    let mut clean = sim(1);
    for _ in 0..40 {
        clean.step(CmdVel::new(0.3, 0.0), 0.1);
    }
    let c = clean.odom_origin().compose(&clean.odometry().pose);
    assert!(
        (c.x - clean.ground_truth().x).abs() < 1e-9,
        "exact odometry without the fault"
    );
}

#[test]
fn fault_events_with_bad_fields_are_refused_with_field_and_value() {
    let mut s = sim(1);
    let bad = [
        (
            Event::LidarFault {
                sector: None,
                fraction: 0.0,
                duration: None,
            },
            "lidar_fault.fraction = 0",
        ),
        (
            Event::LidarFault {
                sector: Some(Sector {
                    from: f64::NAN,
                    to: 1.0,
                }),
                fraction: 1.0,
                duration: None,
            },
            "lidar_fault.sector.from = NaN",
        ),
        (
            Event::LidarFault {
                sector: None,
                fraction: 1.0,
                duration: Some(-1.0),
            },
            "lidar_fault.duration = -1",
        ),
        (
            Event::OdometryFault {
                scale: f64::INFINITY,
                turn_scale: 1.0,
                heading_bias_per_m: 0.0,
                duration: None,
            },
            "odometry_fault.scale = inf",
        ),
        (
            Event::OdometryFault {
                scale: 1.0,
                turn_scale: 1.0,
                heading_bias_per_m: 2.0,
                duration: None,
            },
            "odometry_fault.heading_bias_per_m = 2",
        ),
    ];
    for (e, needle) in bad {
        let err = s.apply(&e).unwrap_err();
        assert!(matches!(err, SimError::InvalidParam { .. }), "{err}");
        assert!(
            err.to_string().contains(needle),
            "{err} (expected {needle})"
        );
    }
    assert!(!s.lidar_fault_active() && s.odometry_fault().is_none());
    // A scheduled bad event is logged as rejected, the run goes on.
    s.schedule_all([ScheduledEvent {
        at: Trigger::Step(0),
        event: Event::LidarFault {
            sector: None,
            fraction: 2.0,
            duration: None,
        },
    }]);
    s.step(CmdVel::STOP, 0.1);
    assert!(s.event_log()[0].result.is_err());
}

#[test]
fn sectors_wrap_and_a_full_turn_is_every_bearing() {
    let s = Sector { from: 3.0, to: 3.5 };
    assert!(s.contains(3.2) && s.contains(3.2 - std::f64::consts::TAU));
    assert!(!s.contains(0.0));
    let w = Sector {
        from: -0.2,
        to: 0.2,
    };
    assert!(w.contains(0.1) && w.contains(6.2) && !w.contains(1.0));
    assert!(Sector { from: 0.0, to: 7.0 }.contains(4.0));
}
