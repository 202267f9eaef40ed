//! `FrontierNode` through the stack's messages: odometry and scans integrated as they
//! arrive, one goal per observation (or per motion result), STAY and `Mode::Complete` at
//! the end; bad messages refused and counted.

mod common;

use aifnav_config::RobotProfile;
use aifnav_frontier::core::{Cell, FrontierParams};
use aifnav_frontier::{FrontierNode, NodeError, StepTrigger};
use aifnav_messages::{
    Belief, Goal, Mode, MotionOutcome, MotionResult, Observation, Odom, OdomFrame, Scan, StampChain,
};
use aifnav_sim::core::coverage::cspace;
use aifnav_sim::{CellState, Coverage, OccupancyGrid, Pose2, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn stamps(t_ns: u64) -> StampChain {
    StampChain {
        sensor_ns: t_ns,
        ingest_ns: 1,
        ..StampChain::default()
    }
}

fn profile() -> RobotProfile {
    let mut p = RobotProfile::builtin("turtlebot3_lds").unwrap();
    // The simulator puts the lidar at the base centre.
    p.lidar.mount_x = 0.0;
    p
}

fn observation(t_ns: u64) -> Observation {
    Observation::new(
        stamps(t_ns),
        0,
        false,
        0.5,
        &[1.0; 12],
        (0.0, 0.0, 0.0),
        12.0,
    )
    .unwrap()
}

fn scan_along_x(t_ns: u64, range: f32) -> Scan {
    // One return straight ahead; every other beam reads 0 (below range_min: no reading).
    let mut r = vec![0.0f32; 360];
    r[0] = range;
    Scan::full_circle(stamps(t_ns), 0.12, 3.5, &r).unwrap()
}

/// An L-shaped pair of rooms.
fn rooms() -> World {
    let res = 0.05;
    let mut g = OccupancyGrid::new(160, 120, res, Pose2::default(), CellState::Occupied).unwrap();
    for iy in 0..120 {
        for ix in 0..160 {
            let (x, y) = g.cell_center(ix, iy);
            let a = x > 0.5 && x < 4.0 && y > 0.5 && y < 3.0;
            let b = x > 4.0 && x < 7.5 && y > 0.5 && y < 5.5;
            let door = x > 3.9 && x < 4.1 && y > 1.2 && y < 2.2;
            if (a && x < 3.9) || (b && x > 4.1) || door {
                g.set(ix, iy, CellState::Free);
            }
        }
    }
    World::from_grid("rooms", g, Pose2::new(1.2, 1.5, -0.4))
}

#[test]
fn explores_through_messages_and_reports_complete() {
    let world = rooms();
    let profile = profile();
    let lidar = common::lidar(&profile);
    let cs = cspace(&world.grid, profile.base.radius);
    let mut coverage = Coverage::new(
        &world.grid,
        world.start.x,
        world.start.y,
        profile.base.radius,
    );
    let mut node = FrontierNode::new(
        &profile,
        FrontierParams::default(),
        StepTrigger::Observation,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut sim_scan = aifnav_sim::Scan::default();
    let start = world.start;
    let mut truth = start;
    let mut t = 0u64;
    let mut sense = |truth: &Pose2, t: u64, node: &mut FrontierNode, coverage: &mut Coverage| {
        let o = start.between(truth);
        node.on_odom(&Odom::new(stamps(t), o.x, o.y, o.yaw, 0.0, 0.0))
            .unwrap();
        lidar.scan_into(
            &world.grid,
            &[],
            truth,
            Some(&mut rng),
            |i| coverage.mark(i),
            &mut sim_scan,
        );
        let msg = Scan::from_ranges(
            stamps(t),
            0.0,
            sim_scan.angle_increment,
            sim_scan.range_min,
            sim_scan.range_max,
            &sim_scan.ranges,
        )
        .unwrap();
        let (_, step) = node.on_scan(&msg, 7).unwrap();
        assert!(
            step.is_none(),
            "scans do not step with the observation trigger"
        );
    };
    sense(&truth, t, &mut node, &mut coverage);
    let mut complete = None;
    for _ in 0..100 {
        t += 100_000_000;
        let (goal, belief): (Goal, Belief) =
            node.on_observation(&observation(t), 42).unwrap().unwrap();
        goal.validate().unwrap();
        belief.validate().unwrap();
        assert_eq!(
            goal.stamps.decision_ns, 42,
            "the injected clock stamps the decision"
        );
        assert_eq!(goal.stamps.sensor_ns, t);
        if belief.mode().unwrap() == Mode::Complete {
            assert!(goal.is_stay());
            complete = Some(goal.seq);
            break;
        }
        assert_eq!(belief.mode().unwrap(), Mode::Explore);
        assert!(!goal.is_stay(), "a map and a frontier: a move");
        let here = start.between(&truth);
        let ahead = (goal.x - here.x).hypot(goal.y - here.y);
        assert!(
            ahead <= FrontierParams::default().waypoint_spacing + 1e-9,
            "{ahead}"
        );
        let (wx, wy) = start.transform_point(goal.x, goal.y);
        assert!(common::segment_free(
            &world.grid,
            &cs,
            (truth.x, truth.y),
            (wx, wy)
        ));
        let a = truth;
        for k in 1..=3 {
            let s = f64::from(k) / 3.0;
            truth = Pose2::new(
                a.x + s * (wx - a.x),
                a.y + s * (wy - a.y),
                start.yaw + goal.yaw,
            );
            t += 10_000_000;
            sense(&truth, t, &mut node, &mut coverage);
        }
        let done = MotionResult::for_goal(
            &goal,
            MotionOutcome::Reached,
            (goal.x, goal.y, goal.yaw),
            ahead,
            43,
        );
        assert!(node.on_motion_result(&done, 43).unwrap().is_none());
    }
    let c = coverage.stats().fraction();
    println!(
        "rooms via messages: complete at goal {complete:?}, coverage {:.1} %",
        100.0 * c
    );
    assert!(complete.is_some(), "not complete after 100 steps");
    assert!(c >= 0.95, "coverage {c}");
    assert_eq!(node.stats().rejected, 0);
}

#[test]
fn bad_messages_are_refused_and_counted() {
    let mut node = FrontierNode::new(
        &profile(),
        FrontierParams::default(),
        StepTrigger::Observation,
    )
    .unwrap();
    // Before anything: a step holds still.
    let (goal, belief) = node.on_observation(&observation(0), 1).unwrap().unwrap();
    assert!(goal.is_stay() && goal.validate().is_ok());
    assert_eq!(belief.mode().unwrap(), Mode::Explore);
    // A scan before any odometry has no pose.
    let (used, _) = node.on_scan(&scan_along_x(0, 1.02), 1).unwrap();
    assert_eq!(used, aifnav_frontier::adapter::ScanUse::NoPose);
    let mut bad = Odom::new(stamps(0), f64::NAN, 0.0, 0.0, 0.0, 0.0);
    let e = node.on_odom(&bad).unwrap_err();
    assert!(e.to_string().contains("Odom.x = NaN"), "{e}");
    bad.x = 0.0;
    bad.frame = OdomFrame::GroundTruth.code();
    assert!(matches!(node.on_odom(&bad), Err(NodeError::GroundTruth(2))));
    let mut obs = observation(0);
    obs.n_headings = 3;
    assert!(node.on_observation(&obs, 1).is_err());
    let mut scan = scan_along_x(0, 1.02);
    scan.ranges[3] = f32::NAN;
    assert!(
        node.on_scan(&scan, 1)
            .unwrap_err()
            .to_string()
            .contains("Scan.ranges[3]")
    );
    assert_eq!(node.stats().rejected, 4);
    // Odometry far from the scan's stamp is not used for it.
    node.on_odom(&Odom::new(stamps(0), 0.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    let (used, _) = node.on_scan(&scan_along_x(5_000_000_000, 1.02), 1).unwrap();
    assert_eq!(used, aifnav_frontier::adapter::ScanUse::NoPose);
    assert_eq!(node.stats().scans_without_pose, 2);
}

#[test]
fn a_scan_between_two_odometry_messages_is_placed_in_between() {
    let mut node = FrontierNode::new(
        &profile(),
        FrontierParams::default(),
        StepTrigger::Observation,
    )
    .unwrap();
    node.on_odom(&Odom::new(stamps(0), 0.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    node.on_odom(&Odom::new(stamps(100_000_000), 1.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    let (used, _) = node.on_scan(&scan_along_x(50_000_000, 1.02), 1).unwrap();
    assert_eq!(used, aifnav_frontier::adapter::ScanUse::Integrated(1));
    // Sensor at x = 0.5: the return lands at 1.52.
    let g = node.explorer().grid();
    assert_eq!(g.cell_at_point(1.53, 0.01), Cell::Occupied);
    assert_eq!(g.cell_at_point(1.3, 0.01), Cell::Free);
}

#[test]
fn with_the_motion_result_trigger_results_step_and_observations_do_not() {
    let mut node = FrontierNode::new(
        &profile(),
        FrontierParams::default(),
        StepTrigger::MotionResult,
    )
    .unwrap();
    node.on_odom(&Odom::new(stamps(0), 0.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    let (_, first) = node.on_scan(&scan_along_x(0, 3.0), 1).unwrap();
    let (goal, _) = first.expect("the first scan starts the run");
    assert_eq!(goal.seq, 1);
    let (_, again) = node.on_scan(&scan_along_x(0, 3.0), 1).unwrap();
    assert!(again.is_none());
    assert!(node.on_observation(&observation(0), 1).unwrap().is_none());
    let stale = MotionResult {
        seq: 9,
        ..MotionResult::for_goal(&goal, MotionOutcome::Reached, (0.0, 0.0, 0.0), 0.0, 2)
    };
    assert!(node.on_motion_result(&stale, 2).unwrap().is_none());
    let done = MotionResult::for_goal(&goal, MotionOutcome::Blocked, (0.0, 0.0, 0.0), 0.0, 3);
    let (next, _) = node.on_motion_result(&done, 3).unwrap().expect("a step");
    assert_eq!(next.seq, 2);
    assert_eq!(next.stamps.decision_ns, 3);
}
