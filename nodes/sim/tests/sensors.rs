//! Lidar and panorama.

mod common;

use aifnav_sim::core::lidar::{HitTarget, Ray, cast};
use aifnav_sim::{BoxObstacle, Event, LidarParams, Pose2, SimParams, Simulator, World};
use common::{exact_params, room, room_world};
use rand::{Rng, SeedableRng};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Distance from (x, y) along `a` to the boundary of the box [0, w] × [0, h].
fn to_room_wall(x: f64, y: f64, a: f64, w: f64, h: f64) -> f64 {
    let (dx, dy) = (a.cos(), a.sin());
    let mut t = f64::INFINITY;
    if dx > 1e-12 {
        t = t.min((w - x) / dx);
    }
    if dx < -1e-12 {
        t = t.min(-x / dx);
    }
    if dy > 1e-12 {
        t = t.min((h - y) / dy);
    }
    if dy < -1e-12 {
        t = t.min(-y / dy);
    }
    t
}

#[test]
fn lidar_range_is_the_geometric_distance() {
    let (w, h) = (8.0, 5.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let res = 0.05;
    for _ in 0..20 {
        let pose = Pose2::new(
            rng.random_range(0.3..w - 0.3),
            rng.random_range(0.3..h - 0.3),
            rng.random_range(-PI..PI),
        );
        let sim = Simulator::new(room_world(w, h, pose), exact_params(), 0).unwrap();
        let s = sim.scan_noiseless();
        assert_eq!(s.ranges.len(), 360);
        for (i, &r) in s.ranges.iter().enumerate() {
            let a = pose.yaw + s.angle_min as f64 + i as f64 * TAU / 360.0;
            let d = to_room_wall(pose.x, pose.y, a, w, h);
            if d > 12.0 {
                assert!(r.is_infinite() && r > 0.0);
            } else {
                // the walls lie exactly on cell edges: the caster is exact up to rounding
                assert!((r as f64 - d).abs() < 1e-4, "beam {i}: {r} vs {d}");
                assert!((r as f64 - d).abs() < res);
            }
        }
    }
}

#[test]
fn lidar_in_a_rotated_map() {
    // a room rotated by 0.4 rad about the map origin; the pose is given in the map frame
    let (w, h, yaw) = (6.0, 4.0, 0.4);
    let g = room(w, h, yaw);
    let local = Pose2::new(2.0, 1.5, 0.3);
    let frame = Pose2::new(0.0, 0.0, yaw);
    let pose = frame.compose(&local);
    let sim = Simulator::new(World::from_grid("rot", g, pose), exact_params(), 0).unwrap();
    let s = sim.scan_noiseless();
    for (i, &r) in s.ranges.iter().enumerate() {
        let a = local.yaw + i as f64 * TAU / 360.0;
        let d = to_room_wall(local.x, local.y, a, w, h);
        assert!((r as f64 - d).abs() < 0.05, "beam {i}: {r} vs {d}");
    }
}

#[test]
fn lidar_sees_boxes_and_respects_range_limits() {
    let mut sim = Simulator::new(
        room_world(30.0, 4.0, Pose2::new(1.0, 2.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    // nothing ahead within 12 m -> +inf; the wall behind at 1 m
    let s = sim.scan_noiseless();
    assert_eq!(s.ranges[0], f32::INFINITY);
    assert!((s.ranges[180] - 1.0).abs() < 1e-5);
    assert!((s.ranges[90] - 2.0).abs() < 1e-5);
    // a box 3 m ahead (its face at x = 4), rotated boxes too
    sim.apply(&Event::AddBox {
        id: "b".into(),
        obstacle: BoxObstacle::axis_aligned(4.0, 1.0, 5.0, 3.0),
    })
    .unwrap();
    let s = sim.scan_noiseless();
    assert!((s.ranges[0] - 3.0).abs() < 1e-5, "{}", s.ranges[0]);
    // beam at 20°: hits the box face x = 4 at y = 2 + 3 tan 20° = 3.09 > 3 -> the top face
    // is missed, the wall at y = 4 is hit at 2 / sin 20°
    let a = 20f64.to_radians();
    assert!(
        (s.ranges[20] as f64 - (2.0 / a.sin())).abs() < 1e-4,
        "{}",
        s.ranges[20]
    );
    assert!((s.ranges[15] as f64 - 3.0 / 15f64.to_radians().cos()).abs() < 1e-4);
    // direct hit query
    let hit = cast(
        sim.grid(),
        &[BoxObstacle::new(3.0, 2.0, PI / 4.0, 1.0, 1.0)],
        &Ray::new(1.0, 2.0, 1.0, 0.0),
        12.0,
        |_| {},
    )
    .unwrap();
    assert!(matches!(hit.target, HitTarget::Box { index: 0, .. }));
    assert!((hit.distance - (2.0 - 0.5 * 2f64.sqrt())).abs() < 1e-9);
    // closer than range_min -> 0.0 (below range_min: invalid, ignored downstream)
    let mut p = exact_params();
    p.lidar.range_min = 0.5;
    let sim = Simulator::new(room_world(6.0, 4.0, Pose2::new(0.25, 2.0, 0.0)), p, 0).unwrap();
    let s = sim.scan_noiseless();
    assert_eq!(s.ranges[180], 0.0);
    assert_eq!(s.range_min, 0.5);
}

#[test]
fn lidar_noise_is_gaussian_and_seeded() {
    let mut p = SimParams::default();
    p.lidar.range_max = 12.0;
    p.lidar.noise_std = 0.05;
    p.lidar.beams = 720;
    let w = room_world(8.0, 6.0, Pose2::new(4.0, 3.0, 0.0));
    let mut a = Simulator::new(w.clone(), p.clone(), 11).unwrap();
    let mut b = Simulator::new(w.clone(), p.clone(), 11).unwrap();
    let mut c = Simulator::new(w, p, 12).unwrap();
    let truth = a.scan_noiseless();
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
    for _ in 0..20 {
        let sa = a.scan();
        assert_eq!(sa, b.scan(), "same seed, same scans");
        assert_ne!(sa.ranges, c.scan().ranges);
        for (m, t) in sa.ranges.iter().zip(&truth.ranges) {
            let e = (*m - *t) as f64;
            sum += e;
            sq += e * e;
            n += 1.0;
        }
    }
    let mean = sum / n;
    let std = (sq / n - mean * mean).sqrt();
    assert!(mean.abs() < 0.005, "mean {mean}");
    assert!((std - 0.05).abs() < 0.005, "std {std}");
}

#[test]
fn lidar_params_are_validated() {
    for (p, field) in [
        (
            LidarParams {
                beams: 0,
                ..Default::default()
            },
            "lidar.beams",
        ),
        (
            LidarParams {
                beams: 5000,
                ..Default::default()
            },
            "lidar.beams",
        ),
        (
            LidarParams {
                range_max: 0.1,
                ..Default::default()
            },
            "lidar.range_max",
        ),
        (
            LidarParams {
                noise_std: f64::NAN,
                ..Default::default()
            },
            "lidar.noise_std",
        ),
    ] {
        let e = p.validate().unwrap_err();
        assert!(e.to_string().starts_with(field), "{e}");
    }
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn panorama_is_deterministic_and_place_dependent() {
    let w = World::builtin("warehouse").unwrap();
    let mut sim = Simulator::new(w, SimParams::default(), 0).unwrap();
    let p1 = sim.panorama();
    assert_eq!((p1.width, p1.height), (256, 64));
    assert_eq!(p1.data.len(), 256 * 64 * 3);
    assert_eq!(p1.to_image().dimensions(), (256, 64));
    // same pose -> identical, even after time passes
    sim.step(aifnav_sim::CmdVel::STOP, 1.0);
    assert_eq!(sim.panorama().data, p1.data);
    let other = Simulator::new(
        World::builtin("warehouse").unwrap(),
        SimParams::default(),
        99,
    )
    .unwrap();
    assert_eq!(other.panorama().data, p1.data, "independent of the seed");
    // far away -> different
    sim.apply(&Event::Teleport {
        pose: Pose2::new(10.0, 12.3, 0.0),
    })
    .unwrap();
    let p2 = sim.panorama();
    let d = mean_abs_diff(&p1.data, &p2.data);
    assert!(d > 15.0, "far-apart panoramas differ: {d}");
}

#[test]
fn repeated_aisles_look_more_alike_than_different_places() {
    let w = World::builtin("warehouse").unwrap();
    let render = |x: f64, y: f64| {
        let sim = Simulator::new(
            w.clone().with_start(Pose2::new(x, y, 0.0)),
            SimParams::default(),
            0,
        )
        .unwrap();
        sim.panorama().data
    };
    // the middle of aisle 1 and of aisle 2 (same x, next aisle), and the loading area
    let a1 = render(5.4, 5.05);
    let a2 = render(5.4, 7.35);
    let dock = render(5.4, 1.0);
    let office = render(17.8, 1.4);
    let alike = mean_abs_diff(&a1, &a2);
    assert!(alike < mean_abs_diff(&a1, &dock), "{alike}");
    assert!(alike < mean_abs_diff(&a1, &office));
}

#[test]
fn column_zero_looks_along_the_heading_and_columns_turn_ccw() {
    let mut sim = Simulator::new(
        room_world(10.0, 10.0, Pose2::new(5.0, 5.0, 0.7)),
        exact_params(),
        0,
    )
    .unwrap();
    let base = sim.panorama();
    // a tall box 1 m ahead of the robot fills the middle of column 0
    let ahead = Pose2::new(5.0, 5.0, 0.7).compose(&Pose2::new(1.2, 0.0, 0.0));
    sim.apply(&Event::AddBox {
        id: "b".into(),
        obstacle: BoxObstacle::new(ahead.x, ahead.y, 0.7, 0.4, 0.4).with_height(2.0),
    })
    .unwrap();
    let with_box = sim.panorama();
    let w = with_box.width;
    let changed: Vec<u32> = (0..w)
        .filter(|&c| with_box.pixel(c, 32) != base.pixel(c, 32))
        .collect();
    assert!(changed.contains(&0), "{changed:?}");
    assert!(changed.iter().all(|&c| c < 12 || c > w - 12), "{changed:?}");
    // rotating the robot CCW by k columns shifts the image k columns towards column 0
    let mut sim = Simulator::new(
        room_world(10.0, 10.0, Pose2::new(3.0, 4.0, 0.0)),
        exact_params(),
        0,
    )
    .unwrap();
    let a = sim.panorama();
    let k = 16u32;
    sim.apply(&Event::Teleport {
        pose: Pose2::new(3.0, 4.0, TAU * k as f64 / w as f64),
    })
    .unwrap();
    let b = sim.panorama();
    let mut same = 0;
    for c in 0..w {
        if (0..a.height).all(|r| b.pixel(c, r) == a.pixel((c + k) % w, r)) {
            same += 1;
        }
    }
    assert!(same >= w - 2, "{same} of {w} columns match after the shift");
}

#[test]
fn walls_get_smaller_with_distance() {
    // wall rows = rows that differ from a render with no wall within range
    let mut params = exact_params();
    params.panorama.render.max_range = 10.0;
    let sim = Simulator::new(
        room_world(5.0, 10.0, Pose2::new(1.0, 5.0, 0.0)),
        params.clone(),
        0,
    )
    .unwrap();
    let p = sim.panorama();
    let open = Simulator::new(
        room_world(30.0, 30.0, Pose2::new(15.0, 15.0, 0.0)),
        params,
        0,
    )
    .unwrap()
    .panorama();
    assert!((0..open.height).all(|r| open.pixel(0, r) == open.pixel(100, r)));
    let wall_rows = |c: u32| {
        (0..p.height)
            .filter(|&r| p.pixel(c, r) != open.pixel(c, r))
            .count()
    };
    // 90° vertical FOV on 64 rows: row r sees height 0.5 + d (32 - r - 0.5) / 32; walls
    // span heights 0..2.5. At 1 m: rows 0..=47 (the top is cut off); at 4 m: rows 16..=35.
    let near = wall_rows(p.width / 2); // the wall behind, 1 m
    let far = wall_rows(0); // the wall ahead, 4 m
    assert_eq!(near, 48);
    assert_eq!(far, 20);
}

#[test]
#[ignore = "writes PNGs to $AIFNAV_PANO_DIR for a visual check"]
fn dump_panoramas() {
    let dir = std::env::var("AIFNAV_PANO_DIR").unwrap_or_else(|_| "/tmp".into());
    for (name, x, y, yaw) in [
        ("warehouse", 5.4, 5.05, 0.0),
        ("warehouse", 1.0, 1.2, 0.0),
        ("house", 6.0, 4.8, 0.0),
        ("tolman", 5.0, 3.5, FRAC_PI_2),
        ("mini_warehouse", 3.0, 0.75, FRAC_PI_2),
    ] {
        let w = World::builtin(name)
            .unwrap()
            .with_start(Pose2::new(x, y, yaw));
        let mut sim = Simulator::new(w, SimParams::default(), 0).unwrap();
        if name == "mini_warehouse" {
            sim.apply(&Event::AddBox {
                id: "box".into(),
                obstacle: BoxObstacle::new(3.0, 1.2, 0.3, 0.6, 0.4).with_height(0.8),
            })
            .unwrap();
        }
        sim.panorama()
            .to_image()
            .save(format!("{dir}/pano_{name}_{x}_{y}.png"))
            .unwrap();
    }
}
