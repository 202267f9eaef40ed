//! Behaviour of the local planner, closed-loop with a unicycle and a ray-cast lidar.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use aifnav_config::LidarParams;
use aifnav_config::RobotProfile;
use aifnav_control::core::planner::{
    AbortReason, BlockedReason, LocalPlanner, STAY_DWELL_S, Status,
};
use aifnav_messages::{Goal, Scan, wrap_angle};
use common::{World, integrate};

const DT: f64 = 0.05;

fn profile() -> RobotProfile {
    RobotProfile::builtin("turtlebot3_waffle").unwrap()
}

fn goal(seq: u64, x: f64, y: f64, tolerance: f64) -> Goal {
    Goal {
        seq,
        x,
        y,
        tolerance,
        action: 0,
        ..Goal::default()
    }
}

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// One closed-loop run: every tick the lidar sees the world, the planner answers, the
/// unicycle integrates the command.
struct Run {
    poses: Vec<(f64, f64, f64)>,
    cmds: Vec<(f64, f64)>,
    statuses: Vec<Status>,
    end: Status,
    end_time: f64,
    min_clearance: f64,
}

fn run(
    p: &RobotProfile,
    lidar: &LidarParams,
    world: &World,
    start: (f64, f64, f64),
    g: Goal,
    max_time: f64,
) -> Run {
    let mut planner = LocalPlanner::new(&p.control, &p.base, lidar);
    planner.set_goal(g).unwrap();
    let mut pose = start;
    let mut r = Run {
        poses: vec![],
        cmds: vec![],
        statuses: vec![],
        end: Status::Driving,
        end_time: f64::NAN,
        min_clearance: f64::INFINITY,
    };
    let steps = (max_time / DT).ceil() as usize;
    for k in 0..steps {
        let t = k as f64 * DT;
        let scan = world.scan(pose, lidar, 360, ns(t));
        let out = planner.update(pose, &scan, t);
        r.poses.push(pose);
        r.cmds.push(out.cmd);
        r.statuses.push(out.status);
        r.min_clearance = r.min_clearance.min(world.clearance(pose.0, pose.1));
        if out.status.is_final() {
            r.end = out.status;
            r.end_time = t;
            assert_eq!(out.cmd, (0.0, 0.0), "an ending motion commands a stop");
            assert_eq!(out.pose, pose);
            return r;
        }
        pose = integrate(pose, out.cmd, DT);
    }
    r
}

fn dist(p: (f64, f64, f64), x: f64, y: f64) -> f64 {
    (p.0 - x).hypot(p.1 - y)
}

fn assert_limits(p: &RobotProfile, r: &Run) {
    let b = &p.base;
    let mut prev = (0.0f64, 0.0f64);
    for &(v, w) in &r.cmds {
        assert!(v.is_finite() && w.is_finite());
        assert!((-1e-12..=b.max_linear + 1e-12).contains(&v), "linear {v}");
        assert!(w.abs() <= b.max_angular + 1e-12, "angular {w}");
        // Speeding up respects the acceleration limits.
        if v > prev.0 {
            assert!(
                v - prev.0 <= b.max_linear_accel * DT + 1e-9,
                "{prev:?} -> {v}"
            );
        }
        if w.abs() > prev.1.abs() && w * prev.1 >= 0.0 {
            assert!(w.abs() - prev.1.abs() <= b.max_angular_accel * DT + 1e-9);
        }
        prev = (v, w);
    }
}

#[test]
fn reaches_a_goal_in_free_space() {
    let p = profile();
    let g = goal(1, 1.5, 0.8, 0.3);
    let r = run(&p, &p.lidar, &World::empty(), (0.0, 0.0, 0.3), g, 30.0);
    assert_eq!(r.end, Status::Reached);
    let last = *r.poses.last().unwrap();
    // Settle radius max(goal_tolerance 0.15, sigma / 2 = 0.15).
    assert!(dist(last, 1.5, 0.8) <= 0.15 + 1e-9, "{last:?}");
    assert!(r.end_time < 15.0, "took {} s", r.end_time);
    assert!(
        r.cmds
            .iter()
            .any(|c| (c.0 - p.base.max_linear).abs() < 1e-9),
        "cruises at top speed"
    );
    assert_limits(&p, &r);
}

#[test]
fn turns_in_place_first_for_a_goal_behind() {
    let p = profile();
    let g = goal(1, -1.5, 0.1, 0.3);
    let r = run(&p, &p.lidar, &World::empty(), (0.0, 0.0, 0.0), g, 30.0);
    assert_eq!(r.end, Status::Reached);
    let tip = p.control.turn_in_place_deg.to_radians();
    let mut turned = false;
    for (pose, cmd) in r.poses.iter().zip(&r.cmds) {
        let bearing = wrap_angle((0.1 - pose.1).atan2(-1.5 - pose.0) - pose.2);
        if bearing.abs() > tip {
            assert_eq!(
                cmd.0, 0.0,
                "drives forward with a heading error of {bearing}"
            );
            turned |= cmd.1.abs() > 0.0;
        }
    }
    assert!(turned);
    // The first commands rotate on the spot.
    assert_eq!(r.cmds[0].0, 0.0);
    assert!(r.cmds[0].1.abs() > 0.0);
    assert!(
        r.poses[20].0.abs() < 1e-9,
        "no forward motion during the turn"
    );
    assert_limits(&p, &r);
}

#[test]
fn stops_before_a_wall_and_reports_blocked() {
    let p = profile();
    let world = World::empty().wall(1.0, -5.0, 1.0, 5.0);
    let g = goal(1, 2.0, 0.0, 0.3);
    let r = run(
        &p,
        &p.lidar,
        &world,
        (0.0, 0.0, 0.0),
        g,
        p.control.motion_timeout_s,
    );
    assert!(
        matches!(r.end, Status::Blocked { .. }),
        "ended {:?} at {}",
        r.end,
        r.end_time
    );
    // Well within the time budget: approach (~4 s) plus at most the blocked timeout.
    assert!(
        r.end_time <= 4.0 + p.control.blocked_timeout_s,
        "{}",
        r.end_time
    );
    // Never inside the safety distance, but it did come close.
    let stop = p.base.radius + p.control.safety_distance;
    assert!(
        r.min_clearance >= stop - 0.02,
        "clearance {}",
        r.min_clearance
    );
    let last = *r.poses.last().unwrap();
    assert!(world.clearance(last.0, last.1) < stop + 0.3, "{last:?}");
    assert_limits(&p, &r);
}

#[test]
fn an_obstructed_goal_direction_without_detour_blocks_quickly() {
    let p = profile();
    // A wall right in front: the robot closes the last centimetres, stops and reports
    // Obstructed well before the no-progress timeout.
    let world = World::empty().wall(0.4, -5.0, 0.4, 5.0);
    let g = goal(1, 1.5, 0.0, 0.3);
    let r = run(&p, &p.lidar, &world, (0.0, 0.0, 0.0), g, 10.0);
    assert_eq!(
        r.end,
        Status::Blocked {
            reason: BlockedReason::Obstructed
        }
    );
    assert!(
        r.end_time < p.control.blocked_timeout_s - 1.0,
        "{}",
        r.end_time
    );
    assert!(r.min_clearance >= p.base.radius + p.control.safety_distance - 0.02);
}

#[test]
fn goes_around_a_small_obstacle() {
    let p = profile();
    let world = World::empty().disc(1.0, 0.0, 0.15);
    let g = goal(1, 2.2, 0.0, 0.3);
    let r = run(&p, &p.lidar, &world, (0.0, 0.0, 0.0), g, 40.0);
    assert_eq!(r.end, Status::Reached, "at {:?}", r.poses.last());
    assert!(
        r.min_clearance > p.base.radius,
        "touched: {}",
        r.min_clearance
    );
    assert!(r.poses.iter().any(|q| q.1.abs() > 0.2), "went around");
    assert_limits(&p, &r);
}

#[test]
fn goes_around_the_end_of_a_wider_obstacle() {
    let p = profile();
    // A 1 m wide board across the way: the detour around its end needs ~70° off the goal
    // bearing once the robot is beside it.
    let world = World::empty().wall(1.0, -0.5, 1.0, 0.5);
    let r = run(
        &p,
        &p.lidar,
        &world,
        (0.0, 0.0, 0.0),
        goal(1, 2.0, 0.0, 0.3),
        40.0,
    );
    assert_eq!(r.end, Status::Reached, "at {:?}", r.poses.last());
    assert!(
        r.min_clearance > p.base.radius + p.control.safety_distance,
        "{}",
        r.min_clearance
    );
    assert_limits(&p, &r);
}

#[test]
fn obstacles_are_seen_in_the_robot_frame_of_a_rotated_offset_lidar() {
    let p = profile();
    let lidar = LidarParams {
        mount_x: 0.1,
        mount_yaw: FRAC_PI_2,
        ..p.lidar.clone()
    };
    let world = World::empty().disc(1.0, 0.0, 0.15);
    let r = run(
        &p,
        &lidar,
        &world,
        (0.0, 0.0, 0.0),
        goal(1, 2.2, 0.0, 0.3),
        40.0,
    );
    assert_eq!(r.end, Status::Reached);
    assert!(
        r.min_clearance > p.base.radius,
        "touched: {}",
        r.min_clearance
    );

    // A lidar mounted backwards: a wall ahead of the robot blocks heading 0, not π.
    let back = LidarParams {
        mount_yaw: PI,
        mount_x: -0.064,
        ..p.lidar.clone()
    };
    let mut planner = LocalPlanner::new(&p.control, &p.base, &back);
    let scan = World::empty()
        .wall(0.8, -2.0, 0.8, 2.0)
        .scan((0.0, 0.0, 0.0), &back, 360, 0);
    let ahead = planner.free_distance(&scan, 0.0).unwrap();
    let stop = p.base.radius + p.control.safety_distance;
    assert!((ahead - (0.8 - stop)).abs() < 0.02, "{ahead}");
    assert!(planner.free_distance(&scan, PI).unwrap() > 1.0);
}

#[test]
fn stay_goal_is_reached_after_a_dwell() {
    let p = profile();
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    let stay = Goal {
        seq: 4,
        action: Goal::STAY,
        ..Goal::default()
    };
    planner.set_goal(stay).unwrap();
    let scan = World::empty().scan((1.0, 1.0, 0.0), &p.lidar, 360, 0);
    let t0 = 100.0;
    let mut k = 0;
    loop {
        let t = t0 + k as f64 * DT;
        let out = planner.update((1.0, 1.0, 0.5), &scan, t);
        assert_eq!(out.cmd, (0.0, 0.0));
        if t - t0 < STAY_DWELL_S - 1e-9 {
            assert_eq!(out.status, Status::Driving, "at {t}");
        } else {
            assert_eq!(out.status, Status::Reached);
            assert_eq!(out.pose, (1.0, 1.0, 0.5));
            break;
        }
        k += 1;
    }
    assert_eq!(
        planner.update((1.0, 1.0, 0.5), &scan, 200.0).status,
        Status::Idle
    );
}

/// `scan` with every `every`-th range replaced by NaN (bypassing validation).
fn with_nans(scan: &Scan, every: usize) -> Scan {
    let mut s = *scan;
    let mut r = scan.ranges().to_vec();
    for v in r.iter_mut().step_by(every) {
        *v = f32::NAN;
    }
    s.set_ranges(&r).unwrap();
    s
}

#[test]
fn nan_ranges_are_ignored() {
    let p = profile();
    let world = World::empty().wall(0.4, -5.0, 0.4, 5.0);
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    // Half the beams NaN: the others still show the wall just ahead.
    let scan = with_nans(&world.scan((0.0, 0.0, 0.0), &p.lidar, 360, 0), 2);
    assert!(scan.validate().is_err());
    let ahead = planner.free_distance(&scan, 0.0).unwrap();
    assert!(ahead < 0.2, "{ahead}");
    // An all-NaN scan shows nothing (no return) and does not panic.
    let all_nan = with_nans(&scan, 1);
    assert_eq!(planner.free_distance(&all_nan, 0.0).unwrap(), 1.5);
    planner.set_goal(goal(1, 1.0, 0.0, 0.3)).unwrap();
    let out = planner.update((0.0, 0.0, 0.0), &all_nan, 0.0);
    assert_eq!(out.status, Status::Driving);
    assert!(out.cmd.0.is_finite() && out.cmd.1.is_finite());

    // Closed loop in free space with NaN beams everywhere: reaches the goal.
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    planner.set_goal(goal(2, 1.2, -0.5, 0.3)).unwrap();
    let mut pose = (0.0, 0.0, 0.0);
    let mut reached = false;
    for k in 0..400 {
        let t = k as f64 * DT;
        let scan = with_nans(&World::empty().scan(pose, &p.lidar, 360, ns(t)), 3);
        let out = planner.update(pose, &scan, t);
        if out.status == Status::Reached {
            reached = true;
            break;
        }
        assert_eq!(out.status, Status::Driving);
        pose = integrate(pose, out.cmd, DT);
    }
    assert!(reached);
}

#[test]
fn an_empty_scan_stops_and_blocks_after_the_timeout() {
    let p = profile();
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    planner.set_goal(goal(1, 1.0, 0.0, 0.3)).unwrap();
    let empty = Scan::default();
    let timeout = p.control.blocked_timeout_s;
    for k in 0.. {
        let t = k as f64 * DT;
        let out = planner.update((0.0, 0.0, 0.0), &empty, t);
        assert_eq!(out.cmd, (0.0, 0.0));
        if out.status.is_final() {
            assert_eq!(
                out.status,
                Status::Blocked {
                    reason: BlockedReason::NoScan
                }
            );
            assert!((t - timeout).abs() <= DT + 1e-9, "{t}");
            break;
        }
        assert!(t < timeout + 1.0);
    }
    // Broken geometry is unusable too.
    let mut bad = World::empty().scan((0.0, 0.0, 0.0), &p.lidar, 360, 0);
    bad.angle_increment = f32::NAN;
    planner.set_goal(goal(2, 1.0, 0.0, 0.3)).unwrap();
    let out = planner.update((0.0, 0.0, 0.0), &bad, 0.0);
    assert_eq!((out.cmd, out.status), ((0.0, 0.0), Status::Driving));
    assert_eq!(out.clearance_ahead, None);
}

#[test]
fn non_finite_odometry_stops_and_aborts() {
    let p = profile();
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    planner.set_goal(goal(1, 1.0, 0.0, 0.3)).unwrap();
    let scan = World::empty().scan((0.0, 0.0, 0.0), &p.lidar, 360, 0);
    let out = planner.update((0.1, 0.0, 0.0), &scan, 0.0);
    assert_eq!(out.status, Status::Driving);
    let out = planner.update((f64::NAN, 0.0, 0.0), &scan, 0.05);
    assert_eq!(out.cmd, (0.0, 0.0));
    assert_eq!(
        out.status,
        Status::Aborted {
            reason: AbortReason::InvalidOdometry
        }
    );
    assert_eq!(out.pose, (0.1, 0.0, 0.0), "reports the last finite pose");
    assert!(planner.goal().is_none());
    // Without a goal, garbage in is still harmless.
    let out = planner.update((f64::INFINITY, f64::NAN, 0.0), &scan, f64::NAN);
    assert_eq!((out.cmd, out.status), ((0.0, 0.0), Status::Idle));
}

#[test]
fn a_long_motion_is_aborted_after_the_motion_timeout() {
    let mut p = profile();
    p.control.motion_timeout_s = 3.0;
    p.control.blocked_timeout_s = 3.0;
    let r = run(
        &p,
        &p.lidar,
        &World::empty(),
        (0.0, 0.0, 0.0),
        goal(1, 20.0, 0.0, 0.3),
        10.0,
    );
    assert_eq!(
        r.end,
        Status::Aborted {
            reason: AbortReason::Timeout
        }
    );
    assert!((r.end_time - 3.0).abs() <= DT + 1e-9, "{}", r.end_time);
}

#[test]
fn stopping_short_within_the_goal_tolerance_counts_as_reached() {
    let p = profile();
    // The target is 5 cm from a wall: the robot can get no closer than its stop radius,
    // 0.22 m short, outside the settle radius (0.2) but within the tolerance (0.4).
    let world = World::empty().wall(1.0, -5.0, 1.0, 5.0);
    let r = run(
        &p,
        &p.lidar,
        &world,
        (0.0, 0.0, 0.0),
        goal(1, 0.95, 0.0, 0.4),
        30.0,
    );
    assert_eq!(r.end, Status::Reached);
    let last = *r.poses.last().unwrap();
    assert!(
        dist(last, 0.95, 0.0) > 0.2 && dist(last, 0.95, 0.0) <= 0.4,
        "{last:?}"
    );
}

#[test]
fn time_running_backwards_and_invalid_goals_are_harmless() {
    let p = profile();
    let mut planner = LocalPlanner::new(&p.control, &p.base, &p.lidar);
    assert!(planner.set_goal(Goal::default()).is_err(), "seq 0");
    assert!(
        planner
            .set_goal(Goal {
                x: f64::NAN,
                ..goal(1, 0.0, 0.0, 0.3)
            })
            .is_err()
    );
    assert!(planner.goal().is_none());
    planner.set_goal(goal(1, 1.0, 0.0, 0.3)).unwrap();
    let scan = World::empty().scan((0.0, 0.0, 0.0), &p.lidar, 360, 0);
    for t in [10.0, 10.05, 3.0, 3.05, 3.1, f64::NAN, 3.15] {
        let out = planner.update((0.0, 0.0, 0.0), &scan, t);
        assert_eq!(out.status, Status::Driving, "t = {t}");
        assert!(out.cmd.0.is_finite() && out.cmd.1.is_finite());
    }
}

/// A small deterministic generator (no dependency needed).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

#[test]
fn never_touches_anything_in_random_clutter_and_always_ends() {
    for name in RobotProfile::builtin_names() {
        let mut p = RobotProfile::builtin(name).unwrap();
        p.control.motion_timeout_s = 30.0;
        let dt = 1.0 / p.control.rate_hz;
        assert!(
            (dt - DT).abs() < 1e-12,
            "the harness ticks at the control rate"
        );
        let mut rng = Lcg(7);
        let mut outcomes = [0usize; 3];
        for case in 0..150 {
            let a = rng.range(-PI, PI);
            let dist = rng.range(1.0, 2.0);
            let (gx, gy) = (dist * a.cos(), dist * a.sin());
            // Dense clutter: 16 discs in 4 x 4 m.
            let mut world = World::empty();
            while world.discs.len() < 16 {
                let (cx, cy, r) = (
                    rng.range(-2.0, 2.0),
                    rng.range(-2.0, 2.0),
                    rng.range(0.05, 0.3),
                );
                // Keep the start and the target themselves free.
                if cx.hypot(cy) - r > p.base.radius + 0.2 && (cx - gx).hypot(cy - gy) - r > 0.3 {
                    world = world.disc(cx, cy, r);
                }
            }
            let start = (0.0, 0.0, rng.range(-PI, PI));
            let r = run(&p, &p.lidar, &world, start, goal(1, gx, gy, 0.3), 31.0);
            assert!(r.end.is_final(), "{name} case {case}: no outcome");
            assert!(
                r.min_clearance > p.base.radius,
                "{name} case {case}: touched an obstacle ({})",
                r.min_clearance
            );
            assert_limits(&p, &r);
            match r.end {
                Status::Reached => outcomes[0] += 1,
                Status::Blocked { .. } => outcomes[1] += 1,
                _ => outcomes[2] += 1,
            }
        }
        eprintln!("{name}: reached / blocked / aborted {outcomes:?}");
        // Most targets are reachable even in dense clutter; nothing times out.
        assert!(
            outcomes[0] >= 120 && outcomes[2] == 0,
            "{name}: {outcomes:?}"
        );
    }
}
