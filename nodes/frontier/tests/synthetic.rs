//! The explorer core in a closed loop on small synthetic worlds that single out one
//! behaviour each: going through a door, a gap too narrow for the robot, a door the lidar
//! sees through but the robot cannot pass (set aside, retried, then given up), and two
//! equally near frontiers (no oscillation).

mod common;

use aifnav_frontier::core::FrontierParams;
use aifnav_sim::{CellState, OccupancyGrid, Pose2, World};

/// A world of `w × h` metres, solid except for the free rectangles `(x0, y0, x1, y1)`.
fn world(name: &str, w: f64, h: f64, free: &[(f64, f64, f64, f64)], start: (f64, f64)) -> World {
    let res = 0.05;
    let (nw, nh) = ((w / res).round() as usize, (h / res).round() as usize);
    let mut g = OccupancyGrid::new(nw, nh, res, Pose2::default(), CellState::Occupied).unwrap();
    for iy in 0..nh {
        for ix in 0..nw {
            let (x, y) = g.cell_center(ix, iy);
            if free
                .iter()
                .any(|r| x > r.0 && x < r.2 && y > r.1 && y < r.3)
            {
                g.set(ix, iy, CellState::Free);
            }
        }
    }
    World::from_grid(name, g, Pose2::new(start.0, start.1, 0.3))
}

/// Two 4.5 × 4.5 m rooms side by side, joined by an opening `gap` metres wide.
fn two_rooms(name: &str, gap: f64) -> World {
    let (y0, y1) = (2.75 - gap / 2.0, 2.75 + gap / 2.0);
    world(
        name,
        11.0,
        5.5,
        &[
            (0.5, 0.5, 5.0, 5.0),
            (5.2, 0.5, 10.5, 5.0),
            (4.9, y0, 5.3, y1),
        ],
        (1.5, 1.5),
    )
}

#[test]
fn explores_through_a_door() {
    let w = two_rooms("door", 0.8);
    let r = common::run(&w, "turtlebot3_lds", FrontierParams::default(), 300, 1);
    println!("{}", r.line());
    assert!(r.complete, "{}", r.line());
    assert!(r.coverage >= 0.97, "{}", r.line());
    assert_eq!(r.blocked_segments, 0, "{}", r.line());
    assert_eq!(r.alternations, 0, "{}", r.line());
    assert_eq!(r.final_counts.reachable, 0);
}

#[test]
fn a_gap_too_narrow_for_the_robot_is_not_entered_and_does_not_stop_completion() {
    // 0.3 m: the lidar sees through, the 0.44 m robot does not fit.
    let w = two_rooms("slot", 0.3);
    let r = common::run(&w, "turtlebot3_lds", FrontierParams::default(), 300, 2);
    println!("{}", r.line());
    assert!(r.complete, "{}", r.line());
    // The true reachable floor is the first room: all of it seen.
    assert!(r.coverage >= 0.97, "{}", r.line());
    assert_eq!(
        r.blocked_segments,
        0,
        "planned through the slot: {}",
        r.line()
    );
    // What the lidar saw of the second room is left as frontiers it cannot get to.
    let left = r.final_counts.unreachable + r.final_counts.set_aside + r.final_counts.too_small;
    assert!(left >= 1, "{}", r.line());
}

#[test]
fn a_door_the_robot_cannot_pass_is_set_aside_retried_and_then_given_up() {
    let w = two_rooms("glass", 0.8);
    // A glass pane in the door: invisible to the lidar, it stops the robot.
    let glass = (4.85, 2.2, 5.35, 3.3);
    let params = FrontierParams::default();
    let r = common::run_with(&w, "turtlebot3_lds", params.clone(), 400, 3, &[glass]);
    println!("{}", r.line());
    assert!(r.complete, "{}", r.line());
    // Not given up at the first failure: every goal beyond is tried up to max_attempts.
    assert!(
        r.phantom_blocks >= params.max_attempts,
        "{} blocks: {}",
        r.phantom_blocks,
        r.line()
    );
    assert!(r.retries >= 1, "{}", r.line());
    assert!(r.final_counts.set_aside >= 1, "{}", r.line());
    assert_eq!(r.blocked_segments, 0, "{}", r.line());
    // The first room is explored all the same: half of the floor.
    assert!(r.coverage >= 0.45, "{}", r.line());
}

#[test]
fn two_equally_near_frontiers_do_not_make_it_oscillate() {
    // A 20 m corridor, the robot in the middle: both ends are frontiers at the same cost.
    let w = world("corridor", 21.0, 2.2, &[(0.5, 0.5, 20.5, 1.7)], (10.5, 1.1));
    let r = common::run(&w, "turtlebot3_lds", FrontierParams::default(), 300, 4);
    println!("{}", r.line());
    assert!(r.complete, "{}", r.line());
    assert!(r.coverage >= 0.97, "{}", r.line());
    assert_eq!(r.alternations, 0, "{}", r.line());
    // One end, then the other: about 6.5 + 13 m (each end seen from 3.5 m). An explorer
    // that turned back before seeing the first end would drive much more.
    assert!(r.distance < 26.0, "{}", r.line());
}
