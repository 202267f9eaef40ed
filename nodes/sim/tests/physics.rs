//! Robot motion, limits and collisions.

mod common;

use aifnav_sim::core::map::CellState;
use aifnav_sim::{BoxObstacle, CmdVel, Event, Pose2, SimError, SimParams, Simulator, World};
use common::{exact_params, room, room_world};

const R: f64 = 0.2;

#[test]
fn cannot_pass_a_wall_and_counts_the_collision() {
    // wall at x = 10
    let mut sim = Simulator::new(
        room_world(10.0, 6.0, Pose2::new(8.0, 3.0, 0.0)),
        exact_params(),
        1,
    )
    .unwrap();
    let mut max_x: f64 = 0.0;
    for _ in 0..1000 {
        sim.step(CmdVel::new(0.5, 0.0), 0.01);
        let p = sim.ground_truth();
        assert!(sim.is_free(&p), "footprint overlaps the wall at {p:?}");
        max_x = max_x.max(p.x);
    }
    assert!(max_x <= 10.0 - R + 1e-9, "went through: {max_x}");
    let p = sim.ground_truth();
    assert!(p.x > 10.0 - R - 0.005, "stopped short at {}", p.x);
    assert!((p.y - 3.0).abs() < 1e-9 && p.yaw.abs() < 1e-12);
    assert_eq!(sim.collisions(), 1, "pushing for 6 s is one collision");
    assert!(sim.blocked_steps() > 100);
    assert!(sim.in_contact());
    assert!(sim.ground_truth_velocity().0.abs() < 0.02);

    // back off, come again: a second collision
    for _ in 0..100 {
        sim.step(CmdVel::new(-0.2, 0.0), 0.01);
    }
    assert!(!sim.in_contact());
    for _ in 0..300 {
        sim.step(CmdVel::new(0.5, 0.0), 0.01);
    }
    assert_eq!(sim.collisions(), 2);
    assert!(sim.ground_truth().x <= 10.0 - R + 1e-9);
}

#[test]
fn diagonal_approach_and_turning_in_place_at_a_wall() {
    let mut sim = Simulator::new(
        room_world(4.0, 4.0, Pose2::new(2.0, 2.0, 0.6)),
        exact_params(),
        1,
    )
    .unwrap();
    for _ in 0..1000 {
        sim.step(CmdVel::new(0.5, 0.0), 0.01);
        let p = sim.ground_truth();
        assert!(p.x <= 4.0 - R + 1e-9 && p.y <= 4.0 - R + 1e-9, "{p:?}");
    }
    assert!(sim.collisions() >= 1);
    // a disc can turn in place while touching
    let before = sim.ground_truth();
    sim.step(CmdVel::new(0.0, 1.0), 1.0);
    let after = sim.ground_truth();
    assert!((after.x - before.x).abs() < 1e-12 && (after.y - before.y).abs() < 1e-12);
    assert!((after.yaw - before.yaw).abs() > 0.5);
}

#[test]
fn unknown_cells_block_like_walls() {
    let mut g = room(6.0, 4.0, 0.0);
    // unknown patch from x = 4 (cells are 0.05 m, interior starts at cell 4)
    for iy in 0..g.height() {
        for ix in (4 + 80)..(4 + 100) {
            g.set(ix, iy, CellState::Unknown);
        }
    }
    let mut sim = Simulator::new(
        World::from_grid("u", g, Pose2::new(2.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 8.0);
    assert!(sim.ground_truth().x <= 4.0 - R + 1e-9);
    assert_eq!(sim.collisions(), 1);
    // the lidar sees the unknown patch as an obstacle
    let s = sim.scan_noiseless();
    assert!((s.ranges[0] as f64 - R).abs() < 0.01, "{}", s.ranges[0]);
}

#[test]
fn speed_and_acceleration_limits() {
    let mut p = exact_params();
    p.robot.max_linear = 0.5;
    p.robot.max_linear_accel = 1.0;
    p.robot.max_angular = 1.0;
    p.robot.max_angular_accel = 2.0;
    let mut sim = Simulator::new(room_world(20.0, 6.0, Pose2::new(1.0, 3.0, 0.0)), p, 0).unwrap();
    sim.step(CmdVel::new(5.0, 0.0), 0.1);
    let (v, _) = sim.ground_truth_velocity();
    assert!((v - 0.1).abs() < 1e-9, "accelerates at 1 m/s²: {v}");
    sim.step(CmdVel::new(5.0, 0.0), 1.0);
    assert!((sim.ground_truth_velocity().0 - 0.5).abs() < 1e-9);
    // 0.5 s to reach 0.5 m/s (0.125 m), then 0.6 s at 0.5 m/s (0.3 m), from x = 1
    assert!(
        (sim.ground_truth().x - 1.425).abs() < 0.01,
        "{}",
        sim.ground_truth().x
    );
    sim.step(CmdVel::new(0.0, 0.0), 0.2);
    assert!(
        (sim.ground_truth_velocity().0 - 0.3).abs() < 1e-9,
        "decelerates"
    );
    sim.step(CmdVel::new(0.0, -9.0), 2.0);
    assert!((sim.ground_truth_velocity().1 + 1.0).abs() < 1e-9);
    // reverse is limited to max_reverse
    sim.step(CmdVel::new(-3.0, 0.0), 2.0);
    assert!((sim.ground_truth_velocity().0 + 0.2).abs() < 1e-9);
}

#[test]
fn large_steps_do_not_tunnel_through_thin_walls() {
    let mut g = room(10.0, 4.0, 0.0);
    // a one-cell wall at x = 5.0 .. 5.05
    for iy in 0..g.height() {
        g.set(4 + 100, iy, CellState::Occupied);
    }
    let mut p = exact_params();
    p.rate_hz = 5.0;
    p.robot.max_linear = 3.0;
    p.robot.max_linear_accel = 100.0;
    let mut sim =
        Simulator::new(World::from_grid("t", g, Pose2::new(3.0, 2.0, 0.0)), p, 0).unwrap();
    for _ in 0..50 {
        sim.step(CmdVel::new(3.0, 0.0), 0.2);
        assert!(
            sim.ground_truth().x <= 5.0 - R + 1e-9,
            "{:?}",
            sim.ground_truth()
        );
    }
}

#[test]
fn boxes_block_and_can_be_moved_or_removed() {
    let mut sim = Simulator::new(
        room_world(10.0, 4.0, Pose2::new(1.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    // a rotated box across the way
    let b = BoxObstacle::new(4.0, 2.0, 0.3, 0.4, 3.0);
    sim.apply(&Event::AddBox {
        id: "crate".into(),
        obstacle: b,
    })
    .unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 10.0);
    let x = sim.ground_truth().x;
    assert!(x < 4.0 - R && x > 3.0, "stopped by the box at {x}");
    assert!(!b.overlaps_circle(x, 2.0, R));
    assert_eq!(sim.collisions(), 1);
    // move it further along
    sim.apply(&Event::MoveBox {
        id: "crate".into(),
        pose: Pose2::new(7.0, 2.0, 0.0),
    })
    .unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 10.0);
    let x = sim.ground_truth().x;
    assert!((x - (7.0 - 0.2 - R)).abs() < 0.01, "{x}");
    assert_eq!(sim.collisions(), 2);
    // remove it: drive to the end wall
    sim.apply(&Event::RemoveBox { id: "crate".into() }).unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 10.0);
    assert!((sim.ground_truth().x - (10.0 - R)).abs() < 0.01);
    // errors name the box
    assert_eq!(
        sim.apply(&Event::RemoveBox { id: "crate".into() }),
        Err(SimError::UnknownBox { id: "crate".into() })
    );
    sim.apply(&Event::AddBox {
        id: "a".into(),
        obstacle: BoxObstacle::axis_aligned(1.0, 1.0, 2.0, 2.0),
    })
    .unwrap();
    assert_eq!(
        sim.apply(&Event::AddBox {
            id: "a".into(),
            obstacle: BoxObstacle::axis_aligned(1.0, 1.0, 2.0, 2.0)
        }),
        Err(SimError::DuplicateBox { id: "a".into() })
    );
    let bad = BoxObstacle::new(1.0, 1.0, 0.0, -1.0, 1.0);
    assert!(matches!(
        sim.apply(&Event::AddBox {
            id: "b".into(),
            obstacle: bad
        }),
        Err(SimError::InvalidBox {
            field: "size_x",
            ..
        })
    ));
}

#[test]
fn a_box_dropped_onto_the_robot_does_not_trap_it() {
    let mut sim = Simulator::new(
        room_world(6.0, 4.0, Pose2::new(2.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    sim.apply(&Event::AddBox {
        id: "b".into(),
        obstacle: BoxObstacle::axis_aligned(1.5, 1.5, 2.1, 2.5),
    })
    .unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 2.0);
    assert!(sim.ground_truth().x > 2.5);
    assert!(sim.is_free(&sim.ground_truth()));
}

#[test]
fn start_and_teleport_must_be_free() {
    let w = room_world(6.0, 4.0, Pose2::new(0.1, 2.0, 0.0));
    assert!(matches!(
        Simulator::new(w, SimParams::default(), 0),
        Err(SimError::PoseBlocked { what: "start", .. })
    ));
    let mut sim = Simulator::new(
        room_world(6.0, 4.0, Pose2::new(2.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    let e = sim
        .apply(&Event::Teleport {
            pose: Pose2::new(5.9, 2.0, 0.0),
        })
        .unwrap_err();
    assert!(e.to_string().contains("5.900"), "{e}");
    assert!(matches!(
        sim.apply(&Event::Teleport {
            pose: Pose2::new(f64::NAN, 2.0, 0.0)
        }),
        Err(SimError::PoseNotFinite { .. })
    ));
    assert_eq!(sim.ground_truth(), Pose2::new(2.0, 2.0, 0.0));
}

#[test]
fn bad_commands_are_rejected_and_counted() {
    let mut sim = Simulator::new(
        room_world(6.0, 4.0, Pose2::new(2.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    sim.step(CmdVel::new(0.5, 0.0), 0.5);
    assert_eq!(sim.step(CmdVel::new(f64::NAN, 0.0), 0.5), 50);
    assert!(
        sim.ground_truth_velocity().0 < 0.5,
        "NaN command treated as stop"
    );
    assert_eq!(sim.step(CmdVel::new(0.1, 0.0), -1.0), 0);
    assert_eq!(sim.step(CmdVel::new(0.1, 0.0), f64::INFINITY), 0);
    assert_eq!(sim.rejected_inputs(), 3);
    assert!(sim.ground_truth().is_finite());
    // remainders carry over
    let t0 = sim.steps();
    assert_eq!(sim.step(CmdVel::STOP, 0.015), 1);
    assert_eq!(sim.step(CmdVel::STOP, 0.015), 2);
    assert_eq!(sim.steps() - t0, 3);
}
