//! Simulator core: odometry frame and drift, teleport, coverage, scenario events,
//! reproducibility, parameters.

mod common;

use aifnav_sim::{
    BoxObstacle, CmdVel, Event, OdometryParams, Pose2, ScheduledEvent, SimError, SimParams,
    Simulator, Trigger, VisitedTrigger, World, wrap_angle,
};
use common::{exact_params, room_world};
use std::f64::consts::FRAC_PI_2;

fn close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
    (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap_angle(a.yaw - b.yaw).abs() < tol
}

/// Drives a fixed curvy pattern for `secs` seconds.
fn drive(sim: &mut Simulator, secs: f64) {
    let n = (secs * 10.0) as usize;
    for k in 0..n {
        let w = if (k / 20) % 2 == 0 { 0.6 } else { -0.4 };
        sim.step(CmdVel::new(0.4, w), 0.1);
    }
}

#[test]
fn odometry_starts_at_zero_in_its_own_frame() {
    let start = Pose2::new(3.0, 2.0, 1.0);
    let mut sim = Simulator::new(room_world(8.0, 6.0, start), exact_params(), 0).unwrap();
    let o = sim.odometry();
    assert_eq!(o.pose, Pose2::default());
    assert_eq!(sim.ground_truth(), start);
    assert_eq!(sim.odom_origin(), start);
    drive(&mut sim, 6.0);
    // perfect odometry: odom = start⁻¹ ⊕ ground truth
    let o = sim.odometry();
    let expect = start.between(&sim.ground_truth());
    assert!(close(&o.pose, &expect, 1e-9), "{:?} vs {expect:?}", o.pose);
    assert!(o.pose.x.hypot(o.pose.y) > 0.5);
    assert!(o.linear > 0.3 && o.linear <= 0.5, "{}", o.linear);
    assert_eq!(o.stamp_ns, 6_000_000_000);
}

#[test]
fn teleport_moves_ground_truth_but_not_odometry() {
    let start = Pose2::new(2.0, 2.0, 0.0);
    let mut sim = Simulator::new(room_world(8.0, 6.0, start), exact_params(), 0).unwrap();
    drive(&mut sim, 3.0);
    let odom_before = sim.odometry().pose;
    let gt_before = sim.ground_truth();
    let target = Pose2::new(6.0, 4.5, -2.0);
    sim.apply(&Event::Teleport { pose: target }).unwrap();
    assert_eq!(sim.ground_truth(), target);
    assert_ne!(sim.ground_truth(), gt_before);
    assert_eq!(sim.odometry().pose, odom_before, "odometry is not told");
    assert_eq!(sim.ground_truth_velocity(), (0.0, 0.0));
    // afterwards odometry integrates the motion from the new place onto its old pose
    sim.step(CmdVel::new(0.0, 0.5), 1.0);
    let turned = sim.odometry().pose.yaw - odom_before.yaw;
    let gt_turned = sim.ground_truth().yaw - target.yaw;
    assert!((wrap_angle(turned - gt_turned)).abs() < 1e-9);
    assert!((sim.odometry().pose.x - odom_before.x).abs() < 1e-9);
    // and the odometry frame no longer explains the ground truth
    let predicted = sim.odom_origin().compose(&sim.odometry().pose);
    assert!(predicted.distance(&sim.ground_truth()) > 1.0);
}

#[test]
fn odometry_drifts_reproducibly_and_independently_of_the_lidar() {
    let p = SimParams {
        odometry: OdometryParams {
            trans_noise: 0.05,
            rot_noise: 0.05,
            rot_noise_per_m: 0.05,
        },
        ..Default::default()
    };
    let w = room_world(10.0, 10.0, Pose2::new(5.0, 5.0, 0.0));
    let run = |seed: u64, scans: bool| {
        let mut sim = Simulator::new(w.clone(), p.clone(), seed).unwrap();
        for k in 0..200 {
            let wz = if (k / 20) % 2 == 0 { 0.6 } else { -0.4 };
            sim.step(CmdVel::new(0.3, wz), 0.1);
            if scans {
                sim.scan();
            }
        }
        let err = sim.odom_origin().compose(&sim.odometry().pose);
        (
            sim.odometry().pose,
            err.distance(&sim.ground_truth()),
            sim.ground_truth(),
        )
    };
    let (a, err_a, gt_a) = run(5, false);
    let (b, _, gt_b) = run(5, true);
    let (c, _, gt_c) = run(6, false);
    assert_eq!(a, b, "reading the lidar does not change the drift");
    assert_ne!(a, c, "another seed, another drift");
    assert_eq!(gt_a, gt_b);
    assert_eq!(gt_a, gt_c, "drift does not move the robot");
    assert!(err_a > 1e-3, "odometry drifts: {err_a}");
    assert!(err_a < 1.5, "but not absurdly: {err_a}");
}

#[test]
fn odometry_drift_statistics() {
    // straight 1 m, many seeds: along-track std ≈ trans_noise, heading std ≈ rot_noise_per_m
    let mut p = exact_params();
    p.odometry = OdometryParams {
        trans_noise: 0.04,
        rot_noise: 0.0,
        rot_noise_per_m: 0.02,
    };
    p.robot.max_linear_accel = 1000.0;
    let w = room_world(6.0, 4.0, Pose2::new(1.0, 2.0, 0.0));
    let (mut ex, mut ey) = (Vec::new(), Vec::new());
    for seed in 0..300 {
        let mut sim = Simulator::new(w.clone(), p.clone(), seed).unwrap();
        sim.step(CmdVel::new(0.5, 0.0), 2.0);
        let o = sim.odometry().pose;
        let truth = sim.ground_truth().x - 1.0;
        assert!((truth - 1.0).abs() < 1e-6);
        ex.push(o.x.hypot(o.y) - truth);
        ey.push(o.yaw);
    }
    let std = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (sx, sy) = (std(&ex), std(&ey));
    assert!((sx - 0.04).abs() < 0.008, "{sx}");
    assert!((sy - 0.02).abs() < 0.004, "{sy}");
}

#[test]
fn coverage_grows_and_stays_within_the_reachable_area() {
    let w = World::builtin("warehouse").unwrap();
    let mut sim = Simulator::new(w, exact_params(), 0).unwrap();
    let reach = sim.coverage().reachable_m2;
    // the reachable floor is most of the free floor (not the slivers near walls)
    let free = sim.grid().area(aifnav_sim::CellState::Free);
    assert!(reach <= free && reach > 0.9 * free, "{reach} of {free}");
    assert_eq!(sim.coverage().seen_m2, 0.0);
    let mut last = 0.0;
    let mut grew = 0;
    // drive east along the loading area, then up the cross aisle
    for k in 0..60 {
        let cmd = CmdVel::new(0.5, 0.0);
        if k == 30 {
            sim.apply(&Event::Teleport {
                pose: Pose2::new(10.0, 3.0, FRAC_PI_2),
            })
            .unwrap();
        }
        sim.step(cmd, 0.5);
        sim.scan();
        let c = sim.coverage();
        assert!(c.seen_m2 >= last);
        assert!(c.seen_m2 <= c.reachable_m2 + 1e-9);
        assert!(c.fraction() <= 1.0);
        if c.seen_m2 > last {
            grew += 1;
        }
        last = c.seen_m2;
    }
    assert!(grew > 10, "coverage grew {grew} times");
    let f = sim.coverage().fraction();
    assert!(f > 0.2 && f < 1.0, "{f}");
    sim.reset_coverage();
    assert_eq!(sim.coverage().seen_m2, 0.0);
}

#[test]
fn coverage_of_an_empty_room() {
    // 4 x 3 m room: everything is reachable floor; one scan from the middle sees it all
    let mut sim = Simulator::new(
        room_world(4.0, 3.0, Pose2::new(2.0, 1.5, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    let c = sim.coverage();
    // all but the four corners, which a disc cannot reach into
    assert!(
        c.reachable_m2 <= 12.0 && c.reachable_m2 > 11.95,
        "{}",
        c.reachable_m2
    );
    sim.scan();
    let c = sim.coverage();
    assert!(c.fraction() > 0.95, "{}", c.fraction());
}

#[test]
fn floor_behind_a_gap_narrower_than_the_robot_is_not_reachable() {
    use aifnav_sim::core::map::CellState;
    // 8 x 3 m, a wall at x = 4 with a 0.3 m gap (the robot is 0.4 m wide)
    let mut g = common::room(8.0, 3.0, 0.0);
    for iy in 0..g.height() {
        let y = (iy as f64 - 4.0 + 0.5) * 0.05;
        if !(1.35..1.65).contains(&y) {
            g.set(4 + 80, iy, CellState::Occupied);
            g.set(4 + 81, iy, CellState::Occupied);
        }
    }
    let mut sim = Simulator::new(
        World::from_grid("gap", g, Pose2::new(2.0, 1.5, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    let c = sim.coverage();
    assert!(
        c.reachable_m2 > 11.5 && c.reachable_m2 < 12.5,
        "{}",
        c.reachable_m2
    );
    // the lidar sees through the gap, but that floor does not count
    sim.scan();
    assert!(sim.coverage().seen_m2 <= sim.coverage().reachable_m2);
    assert!(!sim.coverage_tracker().reachable_mask()[sim.grid().index(4 + 120, 4 + 30)]);
    assert!(sim.coverage_tracker().reachable_mask()[sim.grid().index(4 + 40, 4 + 30)]);
}

#[test]
fn scheduled_events_fire_on_time() {
    let mut sim = Simulator::new(
        room_world(10.0, 4.0, Pose2::new(1.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    sim.schedule(
        Trigger::Time(1.0),
        Event::AddBox {
            id: "wall".into(),
            obstacle: BoxObstacle::axis_aligned(3.0, 0.0, 3.4, 4.0),
        },
    );
    sim.schedule_all([
        ScheduledEvent {
            at: Trigger::Step(800),
            event: Event::RemoveBox { id: "wall".into() },
        },
        ScheduledEvent {
            at: Trigger::Time(2.0),
            event: Event::MoveBox {
                id: "nope".into(),
                pose: Pose2::default(),
            },
        },
        ScheduledEvent {
            at: Trigger::Time(7.0),
            event: Event::Teleport {
                pose: Pose2::new(9.95, 2.0, 0.0),
            },
        },
    ]);
    sim.step(CmdVel::STOP, 0.99);
    assert_eq!(sim.boxes().count(), 0);
    sim.step(CmdVel::STOP, 0.01);
    assert_eq!(
        sim.boxes().count(),
        0,
        "fires at the start of the next step"
    );
    sim.step(CmdVel::STOP, 0.01);
    assert_eq!(sim.boxes().count(), 1);
    assert_eq!(sim.event_log()[0].step, 100);
    assert!((sim.event_log()[0].time - 1.0).abs() < 1e-9);
    // drive into the box (reached after about 3.9 s)
    sim.step(CmdVel::new(0.5, 0.0), 5.0);
    assert!(sim.ground_truth().x < 3.0 - 0.2 + 1e-9);
    assert!(sim.ground_truth().x > 3.0 - 0.2 - 0.01);
    assert_eq!(sim.collisions(), 1);
    sim.step(CmdVel::new(0.5, 0.0), 5.0);
    assert!(sim.ground_truth().x > 4.0, "removed at step 800");
    let log = sim.event_log();
    assert_eq!(log.len(), 4);
    assert_eq!(
        log[1].result,
        Err(SimError::UnknownBox { id: "nope".into() })
    );
    assert_eq!(log[1].step, 200);
    assert!(matches!(
        log[2].result,
        Err(SimError::PoseBlocked {
            what: "teleport",
            ..
        })
    ));
    assert_eq!(log[2].step, 700);
    assert!(log[3].result.is_ok());
    assert_eq!(log[3].step, 800);
    assert!(sim.pending_events().is_empty());
}

/// A 10 × 4 m room, the robot at `(x, 2)` facing east, and a pallet that appears at
/// (4, 2) once the robot has been within 0.3 m of it and is 1.5 m away.
fn pallet_at_a_visited_place(x: f64) -> Simulator {
    let mut sim = Simulator::new(
        room_world(10.0, 4.0, Pose2::new(x, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    sim.schedule(
        Trigger::Visited(VisitedTrigger {
            x: 4.0,
            y: 2.0,
            radius: 0.3,
            away: 1.5,
        }),
        Event::AddBox {
            id: "pallet".into(),
            obstacle: BoxObstacle::axis_aligned(3.8, 1.8, 4.2, 2.2),
        },
    );
    sim
}

/// Drives east at 0.5 m/s for 10 s and checks that the pallet of
/// [`pallet_at_a_visited_place`] appears once, when the robot is 1.5 m past the place.
fn assert_fires_driving_east_at_5_5(sim: &mut Simulator) {
    let mut fired_at = None;
    for _ in 0..200 {
        sim.step(CmdVel::new(0.5, 0.0), 0.05);
        if fired_at.is_none() && sim.boxes().count() == 1 {
            fired_at = Some(sim.ground_truth().x);
        }
    }
    let x = fired_at.expect("never fired");
    assert!((5.5..5.6).contains(&x), "fired at x = {x}");
}

/// A `visited` trigger fires once the robot has slowed at the place and is `away` from
/// it, whatever the time: never while it has not slowed there (driving through does not
/// count), never while it is still near.
#[test]
fn a_visited_trigger_fires_once_the_robot_has_been_there_and_left() {
    let mut sim = pallet_at_a_visited_place(1.0);
    // Waiting far from the place: nothing, however long.
    sim.step(CmdVel::STOP, 20.0);
    assert_eq!(sim.boxes().count(), 0);
    // Driving east through the place (x = 4) and on, without stopping: nothing.
    for _ in 0..240 {
        sim.step(CmdVel::new(0.5, 0.0), 0.05);
    }
    assert!(sim.ground_truth().x > 5.6, "x = {}", sim.ground_truth().x);
    assert_eq!(sim.boxes().count(), 0);
    // Back to the place, stop there, then drive east again: it fires 1.5 m past it.
    while sim.ground_truth().x > 4.1 {
        sim.step(CmdVel::new(-0.5, 0.0), 0.05);
    }
    sim.step(CmdVel::STOP, 2.0);
    assert_eq!(sim.boxes().count(), 0, "fired while still at the place");
    assert_fires_driving_east_at_5_5(&mut sim);
    assert_eq!(sim.event_log().len(), 1);
}

/// An agent's robot never stops on a place (the next goal is there before it does): it
/// slows on it. Slowing through the place below [`VisitedTrigger::SLOW`] arms the
/// trigger, as reaching it does; it fires `away` from it.
#[test]
fn a_visited_trigger_arms_where_the_robot_slows_without_stopping() {
    let mut sim = pallet_at_a_visited_place(3.0);
    let slow = 0.8 * VisitedTrigger::SLOW;
    while sim.ground_truth().x < 4.1 {
        sim.step(CmdVel::new(slow, 0.0), 0.05);
    }
    assert!(sim.ground_truth_velocity().0 > 0.0, "the robot kept moving");
    assert_fires_driving_east_at_5_5(&mut sim);
}

#[test]
fn events_and_params_deserialize() {
    let evs: Vec<ScheduledEvent> = serde_yaml_ng::from_str(
        "- at: {time: 5.0}\n  event: {type: add_box, id: b, obstacle: {pose: {x: 1, y: 2, yaw: 0}, size_x: 0.5, size_y: 0.5}}\n\
         - at: {step: 10}\n  event: {type: teleport, pose: {x: 1, y: 1, yaw: 3.1}}\n",
    )
    .unwrap();
    assert_eq!(evs.len(), 2);
    assert_eq!(evs[0].at, Trigger::Time(5.0));
    assert_eq!(evs[1].at, Trigger::Step(10));
    let text = serde_yaml_ng::to_string(&evs).unwrap();
    assert_eq!(
        serde_yaml_ng::from_str::<Vec<ScheduledEvent>>(&text).unwrap(),
        evs
    );
    for bad in ["{time: 1, step: 2}", "{}", "{time: -1}", "{when: 3}"] {
        assert!(serde_yaml_ng::from_str::<Trigger>(bad).is_err(), "{bad}");
    }
    assert!(matches!(&evs[0].event, Event::AddBox { obstacle, .. } if obstacle.height == 1.0));
    let p: SimParams =
        serde_yaml_ng::from_str("rate_hz: 50\nlidar: {beams: 720}\nrobot: {radius: 0.3}\n")
            .unwrap();
    assert_eq!(p.lidar.beams, 720);
    // Unset lidar fields take the robot profile's defaults (the one set of lidar defaults).
    assert_eq!(p.lidar.range_max, 3.5);
    assert_eq!(p.robot.radius, 0.3);
    assert_eq!(p.panorama, Default::default());
    assert!(
        serde_yaml_ng::from_str::<SimParams>("lidar: {beam: 720}\n").is_err(),
        "typos rejected"
    );
}

#[test]
fn params_are_validated_by_name() {
    let w = room_world(6.0, 4.0, Pose2::new(2.0, 2.0, 0.0));
    type Edit = Box<dyn Fn(&mut SimParams)>;
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|p| p.rate_hz = 0.0), "rate_hz"),
        (Box::new(|p| p.robot.radius = -0.1), "robot.radius"),
        (
            Box::new(|p| p.robot.max_linear = f64::NAN),
            "robot.max_linear",
        ),
        (Box::new(|p| p.lidar.beams = 0), "lidar.beams"),
        (
            Box::new(|p| p.odometry.trans_noise = -1.0),
            "odometry.trans_noise",
        ),
        (Box::new(|p| p.panorama.width = 0), "panorama.width"),
        (
            Box::new(|p| p.panorama.render.camera_height = 3.0),
            "sim.render.camera_height",
        ),
    ];
    for (f, field) in cases {
        let mut p = SimParams::default();
        f(&mut p);
        match Simulator::new(w.clone(), p, 0) {
            Err(SimError::InvalidParam { field: got, .. }) => assert_eq!(got, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn runs_are_reproducible_from_the_seed() {
    let run = || {
        let mut sim =
            Simulator::new(World::builtin("house").unwrap(), SimParams::default(), 42).unwrap();
        let mut out = Vec::new();
        for k in 0..50 {
            sim.step(CmdVel::new(0.4, if k % 10 < 5 { 0.5 } else { -0.5 }), 0.1);
            out.push((sim.scan().ranges, sim.odometry().pose, sim.ground_truth()));
        }
        (out, sim.panorama().data, sim.coverage())
    };
    assert_eq!(run(), run());
}
