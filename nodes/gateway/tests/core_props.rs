//! Property tests of the translation core: random and malformed ROS messages (and stack
//! messages bound for ROS) never panic; each is either translated into a message that
//! passes the stack's own validation, or rejected with a typed error that the counters
//! record. Random bytes never panic the CDR decoder either.

use aifnav_gateway::core::RejectionCounters;
use aifnav_gateway::core::belief::{PoseConfig, translate_belief};
use aifnav_gateway::core::cmd_vel::{CmdVelConfig, RosCmdVel, translate_cmd_vel};
use aifnav_gateway::core::markers::{
    EdgeView, MapView, MarkerConfig, StateStatus, StateView, map_markers,
};
use aifnav_gateway::core::nav2::{Nav2Config, navigate_goal};
use aifnav_gateway::core::odom::{OdomConfig, translate_odom};
use aifnav_gateway::core::panorama::{CameraRig, RigConfig};
use aifnav_gateway::core::scan::{ScanConfig, translate_scan};
use aifnav_gateway::ros::cdr::{from_payload, to_payload};
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::Quaternion;
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_messages::{Belief, CmdVel, Goal, StampChain};
use proptest::prelude::*;

/// Floats that are often sensible and sometimes anything (NaN, ±inf, huge, subnormal).
fn f32s(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => lo..hi,
        1 => any::<f32>(),
        1 => prop::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0]),
    ]
}

fn f64s(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => lo..hi,
        1 => any::<f64>(),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0]),
    ]
}

fn header() -> impl Strategy<Value = Header> {
    (
        prop_oneof![4 => 0i32..2_000_000_000, 1 => any::<i32>()],
        prop_oneof![4 => 0u32..1_000_000_000, 1 => any::<u32>()],
        prop::sample::select(vec!["base_scan", "odom", "", "camera", "ü/x"]),
    )
        .prop_map(|(sec, nanosec, frame)| Header {
            stamp: Time { sec, nanosec },
            frame_id: frame.into(),
        })
}

fn laser_scan() -> impl Strategy<Value = LaserScan> {
    (
        header(),
        f32s(-7.0, 7.0),
        f32s(-7.0, 7.0),
        f32s(-0.1, 0.1),
        f32s(0.0, 1.0),
        f32s(0.0, 10.0),
        prop::collection::vec(f32s(-1.0, 12.0), 0..2100),
        any::<bool>(),
    )
        .prop_map(
            |(header, angle_min, span, inc, range_min, range_max, ranges, consistent)| {
                let intensities = vec![0.0; ranges.len() % 3];
                // Half the scans end where their beams do, so that many translate.
                let span = if consistent {
                    inc * ranges.len().saturating_sub(1) as f32
                } else {
                    span
                };
                LaserScan {
                    header,
                    angle_min,
                    angle_max: angle_min + span,
                    angle_increment: inc,
                    time_increment: 0.0,
                    scan_time: 0.1,
                    range_min,
                    range_max,
                    ranges,
                    intensities,
                }
            },
        )
}

fn odometry() -> impl Strategy<Value = Odometry> {
    (
        header(),
        prop::collection::vec(f64s(-10.0, 10.0), 4),
        prop::collection::vec(f64s(-1.0, 1.0), 4),
        any::<bool>(),
    )
        .prop_map(|(header, xy, q, normalise)| {
            let mut o = Odometry {
                header,
                child_frame_id: "base_link".into(),
                ..Odometry::default()
            };
            o.pose.pose.position.x = xy[0];
            o.pose.pose.position.y = xy[1];
            o.twist.twist.linear.x = xy[2];
            o.twist.twist.angular.z = xy[3];
            let mut quat = Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            };
            let n = quat.norm_squared().sqrt();
            if normalise && n.is_finite() && n > 1e-9 {
                quat = Quaternion {
                    x: quat.x / n,
                    y: quat.y / n,
                    z: quat.z / n,
                    w: quat.w / n,
                };
            }
            o.pose.pose.orientation = quat;
            o
        })
}

fn image() -> impl Strategy<Value = Image> {
    (
        header(),
        0u32..12,
        0u32..12,
        prop::sample::select(vec!["rgb8", "bgr8", "mono8", "yuv422", "RGB8", ""]),
        0u32..48,
        0usize..600,
    )
        .prop_map(|(header, width, height, enc, step, len)| Image {
            header,
            height,
            width,
            encoding: enc.into(),
            is_bigendian: 0,
            step,
            data: (0..len).map(|i| i as u8).collect(),
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn scans_are_translated_or_rejected(ros in laser_scan()) {
        let mut counters = RejectionCounters::default();
        match translate_scan(&ros, &ScanConfig::default(), 7) {
            Ok((scan, _)) => {
                prop_assert!(scan.validate().is_ok());
                prop_assert_eq!(scan.ranges().len(), ros.ranges.len());
                prop_assert_eq!(scan.stamps.ingest_ns, 7);
            }
            Err(e) => {
                prop_assert!(counters.record(&e));
                prop_assert!(!counters.record(&e));
                prop_assert_eq!(counters.count(e.kind()), 2);
                prop_assert!(!e.to_string().is_empty());
            }
        }
    }

    #[test]
    fn odometry_is_translated_or_rejected(ros in odometry()) {
        match translate_odom(&ros, &OdomConfig::default(), 7) {
            Ok(odom) => {
                prop_assert!(odom.validate().is_ok());
                let n = ros.pose.pose.orientation.norm_squared().sqrt();
                prop_assert!((n - 1.0).abs() <= 1e-3);
            }
            Err(e) => prop_assert!(!e.field().path.is_empty()),
        }
    }

    #[test]
    fn images_are_joined_or_rejected(a in image(), b in image(), two in any::<bool>(), yaw in f64s(-4.0, 4.0)) {
        let cfg = RigConfig {
            mount_yaws: if two { vec![0.5, 0.5 + std::f64::consts::PI] } else { vec![0.5] },
            image_size: None,
            frame_id: None,
        };
        let rig = CameraRig::new(&cfg).unwrap();
        let images: Vec<&Image> = if two { vec![&a, &b] } else { vec![&a] };
        match rig.join(&images, yaw, 1) {
            Ok((header, pixels)) => {
                prop_assert!(header.validate_payload(pixels.len()).is_ok());
                prop_assert_eq!(header.height, a.height);
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn goals_get_unit_quaternions(seq in 0u64..3, x in f64s(-50.0, 50.0), y in f64s(-50.0, 50.0), yaw in f64s(-10.0, 10.0), action in 0u32..70) {
        let goal = Goal { seq, x, y, yaw, tolerance: 0.2, action, ..Goal::default() };
        if let Ok(g) = navigate_goal(&goal, &Nav2Config::default(), 5) {
            prop_assert!((g.pose.pose.orientation.norm_squared() - 1.0).abs() < 1e-9);
            prop_assert!(goal.validate().is_ok());
        }
    }

    #[test]
    fn commands_and_beliefs_never_carry_non_finite_values(lin in f64s(-1.0, 1.0), ang in f64s(-2.0, 2.0), p in f32s(0.0, 1.0), bx in f64s(-5.0, 5.0)) {
        let cfg = CmdVelConfig { stamped: true, ..CmdVelConfig::default() };
        if let Ok(RosCmdVel::Stamped(t)) = translate_cmd_vel(&CmdVel::new(StampChain::default(), lin, ang), &cfg, 1) {
            prop_assert!(t.twist.linear.x.is_finite() && t.twist.angular.z.is_finite());
        }
        let mut b = Belief { x: bx, state_count: 3, ..Belief::default() };
        b.set_top([(1, p)]);
        if let Ok(m) = translate_belief(&b, &PoseConfig::default()) {
            prop_assert!(m.pose.covariance.iter().all(|v| v.is_finite()));
            prop_assert!(m.pose.pose.position.x.is_finite());
        }
    }

    #[test]
    fn map_views_are_drawn_or_rejected(
        states in prop::collection::vec((0u32..20, f64s(-9.0, 9.0), f64s(-9.0, 9.0), any::<bool>(), prop::option::of(0u32..5)), 0..15),
        edges in prop::collection::vec((0u32..22, 0u32..22, f64s(-0.2, 1.2)), 0..20),
        believed in prop::option::of(0u32..22),
    ) {
        let view = MapView {
            states: states.iter().map(|&(id, x, y, imagined, observation)| StateView {
                id, x, y,
                status: if imagined { StateStatus::Imagined } else { StateStatus::Visited },
                observation,
            }).collect(),
            edges: edges.iter().map(|&(from, to, probability)| EdgeView { from, to, probability }).collect(),
            believed,
        };
        if let Ok(m) = map_markers(&view, &MarkerConfig::default(), 1) {
            prop_assert_eq!(m.markers.len(), 1 + view.states.len() + view.edges.len() + usize::from(believed.is_some()));
            prop_assert!(to_payload(&m).is_ok());
        }
    }

    #[test]
    fn random_bytes_never_panic_the_decoder(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let mut payload = vec![0, 1, 0, 0];
        payload.extend_from_slice(&bytes);
        let _ = from_payload::<LaserScan>(&payload);
        let _ = from_payload::<Image>(&payload);
        let _ = from_payload::<Odometry>(&payload);
        let _ = from_payload::<LaserScan>(&bytes);
    }

    #[test]
    fn truncated_payloads_are_decode_errors(ros in laser_scan(), cut in 0usize..64) {
        let full = to_payload(&ros).unwrap();
        let cut = cut.min(full.len().saturating_sub(1));
        let short = &full[..full.len() - 1 - cut];
        prop_assert!(from_payload::<LaserScan>(short).is_err());
    }
}
