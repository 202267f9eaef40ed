//! The robot's side of the translation: the simulator's messages as a robot's ROS 2
//! drivers publish them, and what ROS sends a robot as the stack's messages. The exact
//! inverse of the gateway's translation (`aifnav_gateway::core`), so a message that goes
//! out here and through the gateway arrives with the same values: the stamps are the
//! simulator's (`sensor_ns` → `header.stamp`), a scan keeps its beams, a panorama its
//! pixels (flipped into a camera's left-to-right = clockwise order, which the gateway flips
//! back).

use aifnav_config::RobotProfile;
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::{Quaternion, Twist};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::nav2_msgs::NavigateToPoseGoal;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_messages::{CmdVel, Goal, Odom, PanoramaHeader, PixelEncoding, Scan, StampChain};

/// The frames the robot's messages carry (from the profile's `[topics]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    /// Odometry's frame (`topics.odom_frame`).
    pub odom: String,
    /// The robot base (`topics.base_frame`), odometry's child frame.
    pub base: String,
    /// The lidar's frame.
    pub scan: String,
    /// The camera's frame.
    pub camera: String,
}

impl Frames {
    /// The lidar frame of the simulated robot.
    pub const SCAN: &'static str = "base_scan";
    /// The camera frame of the simulated robot.
    pub const CAMERA: &'static str = "camera_link";

    /// The profile's frames.
    pub fn from_profile(profile: &RobotProfile) -> Self {
        Self {
            odom: profile.topics.odom_frame.clone(),
            base: profile.topics.base_frame.clone(),
            scan: Self::SCAN.into(),
            camera: Self::CAMERA.into(),
        }
    }
}

fn header(stamps: &StampChain, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos(stamps.sensor_ns),
        frame_id: frame.to_owned(),
    }
}

/// A scan as a `LaserScan`: the same beams, counter-clockwise from `angle_min`.
pub fn laser_scan(scan: &Scan, frame: &str, scan_time_s: f32) -> LaserScan {
    let n = (scan.beam_count as usize).min(Scan::MAX_BEAMS);
    let last =
        f64::from(scan.angle_min) + f64::from(scan.angle_increment) * n.saturating_sub(1) as f64;
    LaserScan {
        header: header(&scan.stamps, frame),
        angle_min: scan.angle_min,
        angle_max: last as f32,
        angle_increment: scan.angle_increment,
        time_increment: 0.0,
        scan_time: scan_time_s,
        range_min: scan.range_min,
        range_max: scan.range_max,
        ranges: scan.ranges[..n].to_vec(),
        intensities: Vec::new(),
    }
}

/// Odometry as `nav_msgs/Odometry` in `frames.odom`, child `frames.base`.
pub fn odometry(odom: &Odom, frames: &Frames) -> Odometry {
    let mut o = Odometry {
        header: header(&odom.stamps, &frames.odom),
        child_frame_id: frames.base.clone(),
        ..Odometry::default()
    };
    o.pose.pose.position.x = odom.x;
    o.pose.pose.position.y = odom.y;
    o.pose.pose.orientation = Quaternion::from_yaw(odom.yaw);
    o.twist.twist.linear.x = odom.linear;
    o.twist.twist.angular.z = odom.angular;
    o
}

/// Why a panorama cannot become an image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The header's encoding code is not one the stack defines.
    #[error("panorama encoding {0} is unknown")]
    Encoding(u32),
    /// The payload does not hold `width × height` pixels.
    #[error("panorama payload of {got} bytes for {width} x {height} x {channels}")]
    Payload {
        /// Bytes there.
        got: usize,
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Bytes a pixel.
        channels: usize,
    },
}

/// A panorama as a 360° camera's `Image` (`rgb8` or `mono8`): each row reversed, as a
/// camera's columns run clockwise (left to right) where the panorama's run
/// counter-clockwise; its rightmost column is the panorama's column 0, which looks at
/// `camera.mount_yaw` (the gateway's `RigConfig::panoramic`).
pub fn panorama_image(h: &PanoramaHeader, pixels: &[u8], frame: &str) -> Result<Image, ImageError> {
    let (encoding, channels) = match h.encoding {
        x if x == PixelEncoding::Rgb8 as u32 => ("rgb8", 3),
        x if x == PixelEncoding::Mono8 as u32 => ("mono8", 1),
        x => return Err(ImageError::Encoding(x)),
    };
    let row = h.width as usize * channels;
    if row == 0 || pixels.len() != row * h.height as usize {
        return Err(ImageError::Payload {
            got: pixels.len(),
            width: h.width,
            height: h.height,
            channels,
        });
    }
    let mut data = Vec::with_capacity(pixels.len());
    for r in pixels.chunks_exact(row) {
        for px in r.chunks_exact(channels).rev() {
            data.extend_from_slice(px);
        }
    }
    Ok(Image {
        header: header(&h.stamps, frame),
        height: h.height,
        width: h.width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: row as u32,
        data,
    })
}

/// A velocity command from ROS as the stack's [`CmdVel`] (the forward and yaw rates; a
/// base takes nothing else), ingested at `now_ns`. `None` for a non-finite one, which
/// never reaches the wheels.
pub fn cmd_vel(twist: &Twist, now_ns: u64) -> Option<CmdVel> {
    let c = CmdVel::new(
        StampChain {
            ingest_ns: now_ns,
            ..StampChain::default()
        },
        twist.linear.x,
        twist.angular.z,
    );
    c.validate().ok().map(|()| c)
}

/// Why a `NavigateToPose` goal is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalError {
    /// The pose is in another frame than odometry's.
    #[error("goal frame {got:?}: this server drives in {want:?}")]
    Frame {
        /// The goal's frame.
        got: String,
        /// Odometry's frame.
        want: String,
    },
    /// A position or orientation component is not finite.
    #[error("goal pose is not finite")]
    NotFinite,
    /// The orientation is not a unit quaternion.
    #[error("goal orientation is not a unit quaternion (|q|² = {0})")]
    NotUnit(f64),
}

/// Largest `| |q|² - 1 |` of a goal's orientation.
pub const QUATERNION_TOLERANCE: f64 = 1e-3;

/// A `NavigateToPose` goal as the stack's [`Goal`] number `seq` for the built-in
/// controller: the position and heading, reached within `tolerance` metres.
pub fn stack_goal(
    g: &NavigateToPoseGoal,
    odom_frame: &str,
    seq: u64,
    tolerance: f64,
) -> Result<Goal, GoalError> {
    let h = &g.pose.header;
    if h.frame_id != odom_frame {
        return Err(GoalError::Frame {
            got: h.frame_id.clone(),
            want: odom_frame.to_owned(),
        });
    }
    let p = &g.pose.pose;
    let q = &p.orientation;
    if ![p.position.x, p.position.y, q.x, q.y, q.z, q.w]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(GoalError::NotFinite);
    }
    let n = q.norm_squared();
    if (n - 1.0).abs() > QUATERNION_TOLERANCE {
        return Err(GoalError::NotUnit(n));
    }
    Ok(Goal {
        stamps: StampChain::default(),
        seq,
        x: p.position.x,
        y: p.position.y,
        yaw: q.yaw(),
        tolerance,
        target_state: 0,
        action: 0,
    })
}

#[cfg(test)]
mod tests {
    use aifnav_gateway::GatewayCore;
    use aifnav_gateway::ros::msg::geometry_msgs::{Pose, PoseStamped};

    use super::*;

    fn profile() -> RobotProfile {
        let text = RobotProfile::builtin_toml("turtlebot3_waffle")
            .unwrap()
            .replace("panoramic = false", "panoramic = true");
        RobotProfile::from_toml_str(&text, "waffle360.toml").unwrap()
    }

    #[test]
    fn scans_and_odometry_come_back_through_the_gateway_unchanged() {
        let p = profile();
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let frames = Frames::from_profile(&p);
        let mut scan = Scan {
            stamps: StampChain {
                sensor_ns: 12_345_000_000,
                ..StampChain::default()
            },
            angle_min: -3.1,
            angle_increment: 0.0174,
            range_min: 0.12,
            range_max: 12.0,
            beam_count: 360,
            ..Scan::default()
        };
        for (i, r) in scan.ranges[..360].iter_mut().enumerate() {
            *r = 0.5 + i as f32 * 0.01;
        }
        let mut back = Scan::default();
        core.on_scan(&laser_scan(&scan, &frames.scan, 0.05), 7, &mut back)
            .unwrap();
        assert_eq!(back.ranges, scan.ranges);
        assert_eq!(back.stamps.sensor_ns, scan.stamps.sensor_ns);
        assert_eq!(
            (back.angle_min, back.angle_increment, back.beam_count),
            (scan.angle_min, scan.angle_increment, 360)
        );
        let odom = Odom::new(scan.stamps, 1.5, -0.25, 2.0, 0.2, -0.3);
        let (o, _) = core.on_odom(&odometry(&odom, &frames), 8).unwrap();
        assert_eq!((o.x, o.y, o.linear, o.angular), (1.5, -0.25, 0.2, -0.3));
        assert!((o.yaw - 2.0).abs() < 1e-12);
        assert_eq!(o.stamps.sensor_ns, scan.stamps.sensor_ns);
    }

    #[test]
    fn a_panorama_comes_back_through_the_gateway_with_its_pixels_and_heading() {
        let p = profile();
        let (w, h) = (p.camera.width, p.camera.height);
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let frames = Frames::from_profile(&p);
        let pixels: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        let yaw = 0.7;
        let header = PanoramaHeader {
            stamps: StampChain {
                sensor_ns: 5_000_000_000,
                ..StampChain::default()
            },
            heading: yaw + p.camera.mount_yaw,
            width: w,
            height: h,
            encoding: PixelEncoding::Rgb8 as u32,
            _reserved: 0,
        };
        let img = panorama_image(&header, &pixels, &frames.camera).unwrap();
        assert_eq!((img.encoding.as_str(), img.step), ("rgb8", w * 3));
        assert_eq!(
            &img.data[..3],
            &pixels[(w as usize - 1) * 3..w as usize * 3]
        );
        let odom = Odom::new(header.stamps, 0.0, 0.0, yaw, 0.0, 0.0);
        core.on_odom(&odometry(&odom, &frames), 1).unwrap();
        let capture = core
            .on_image(0, img, 2)
            .unwrap()
            .expect("the start capture");
        assert!((capture.header().heading - header.heading).abs() < 1e-9);
        let mut out = vec![0u8; capture.len()];
        core.write_capture(&capture, &mut out[..]).unwrap();
        assert_eq!(out, pixels);
        let bad = panorama_image(&header, &pixels[1..], "c").unwrap_err();
        assert!(matches!(bad, ImageError::Payload { .. }), "{bad}");
    }

    #[test]
    fn commands_and_goals_are_checked() {
        let mut t = Twist::default();
        t.linear.x = 0.2;
        t.angular.z = -0.4;
        let c = cmd_vel(&t, 9).unwrap();
        assert_eq!((c.linear, c.angular, c.stamps.ingest_ns), (0.2, -0.4, 9));
        t.angular.z = f64::NAN;
        assert_eq!(cmd_vel(&t, 9), None);
        let mut g = NavigateToPoseGoal {
            pose: PoseStamped {
                header: Header {
                    stamp: Time::default(),
                    frame_id: "odom".into(),
                },
                pose: Pose::default(),
            },
            behavior_tree: String::new(),
        };
        g.pose.pose.position.x = 1.0;
        g.pose.pose.position.y = -2.0;
        g.pose.pose.orientation = Quaternion::from_yaw(0.5);
        let s = stack_goal(&g, "odom", 3, 0.15).unwrap();
        s.validate().unwrap();
        assert_eq!((s.seq, s.x, s.y, s.tolerance), (3, 1.0, -2.0, 0.15));
        assert!((s.yaw - 0.5).abs() < 1e-12);
        assert!(matches!(
            stack_goal(&g, "map", 3, 0.15),
            Err(GoalError::Frame { .. })
        ));
        g.pose.pose.orientation.w = 2.0;
        assert!(matches!(
            stack_goal(&g, "odom", 3, 0.15),
            Err(GoalError::NotUnit(_))
        ));
        g.pose.pose.position.x = f64::INFINITY;
        assert_eq!(stack_goal(&g, "odom", 3, 0.15), Err(GoalError::NotFinite));
    }
}
