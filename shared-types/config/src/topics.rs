//! `[topics]`: the ROS 2 names the gateway uses, remappable per robot, and their DDS QoS
//! (`[topics.qos]`).

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// ROS 2 topic, action and frame names (defaults follow ROS 2 / Nav2 conventions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosTopics {
    /// `sensor_msgs/LaserScan` input.
    pub scan: String,
    /// `nav_msgs/Odometry` input.
    pub odom: String,
    /// `geometry_msgs/Twist` output (built-in controller).
    pub cmd_vel: String,
    /// `sensor_msgs/Image` input: the 360° camera's equirectangular image.
    pub camera: String,
    /// `sensor_msgs/Image` inputs of a camera rig, one per entry of `camera.mount_yaws`
    /// (same order), all with `qos.camera`; empty (the default): the one 360° camera on
    /// `camera`.
    pub cameras: Vec<String>,
    /// Nav2 `nav2_msgs/action/NavigateToPose` action name.
    pub navigate_to_pose: String,
    /// How ROS 2 services (and so actions) map onto DDS: the peers' RMW decides.
    pub service_mapping: RosServiceMapping,
    /// `visualization_msgs/MarkerArray` output: the cognitive map for RViz.
    pub markers: String,
    /// `geometry_msgs/PoseStamped` output: the believed pose.
    pub pose: String,
    /// `geometry_msgs/PoseStamped` input: goals for the agent (RViz's "2D Goal Pose"), in
    /// `odom_frame`, passed to inference through the goal service.
    pub goal_pose: String,
    /// `sensor_msgs/Image` input: goal pictures (a 360° equirectangular picture of the
    /// place to go, `rgb8`, `bgr8` or `mono8`, facing any way), passed to perception,
    /// which matches it to a stored view and asks inference for that view.
    pub goal_image: String,
    /// Distance within which a goal from `goal_pose` counts as reached, metres
    /// (`0 < goal_radius <= 1000`, as the goal service takes; the CLI's default radius).
    pub goal_radius: f64,
    /// TF frame of the odometry (poses of `odom`, goals sent to Nav2, markers).
    pub odom_frame: String,
    /// TF frame of the robot base.
    pub base_frame: String,
    /// Publish `geometry_msgs/TwistStamped` on `cmd_vel` (frame `base_frame`) instead of
    /// `Twist`, as Jazzy's Nav2 and ros2_control's diff-drive controller expect.
    pub cmd_vel_stamped: bool,
    /// `[topics.qos]`: the DDS QoS of each topic.
    pub qos: TopicsQos,
}

impl Default for RosTopics {
    fn default() -> Self {
        Self {
            scan: "/scan".into(),
            odom: "/odom".into(),
            cmd_vel: "/cmd_vel".into(),
            camera: "/camera/image_raw".into(),
            cameras: Vec::new(),
            navigate_to_pose: "navigate_to_pose".into(),
            service_mapping: RosServiceMapping::Enhanced,
            markers: "/aifnav/map_markers".into(),
            pose: "/aifnav/pose".into(),
            goal_pose: "/aifnav/goal_pose".into(),
            goal_image: "/aifnav/goal_image".into(),
            goal_radius: 0.75,
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            cmd_vel_stamped: false,
            qos: TopicsQos::default(),
        }
    }
}

/// The DDS mapping of ROS 2 services and actions (`[topics] service_mapping`), which must
/// be the peers' RMW's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RosServiceMapping {
    /// rmw_fastrtps (ROS 2's default RMW).
    Enhanced,
    /// rmw_cyclonedds.
    Cyclone,
    /// The basic mapping of the DDS-RPC specification (rarely used).
    Basic,
}

/// DDS reliability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QosReliability {
    /// Samples may be lost; nothing is re-sent (sensor streams).
    BestEffort,
    /// Lost samples are re-sent.
    Reliable,
}

/// DDS durability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QosDurability {
    /// Only what is published while a reader exists reaches it.
    Volatile,
    /// A late reader gets the last `depth` samples ("latched").
    TransientLocal,
}

/// The QoS of one topic. A topic whose QoS a profile sets must give all three fields
/// (no field falls back to another topic's default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicQos {
    /// `best_effort` or `reliable`.
    pub reliability: QosReliability,
    /// `volatile` or `transient_local`.
    pub durability: QosDurability,
    /// History depth (keep last), `1..=1000`.
    pub depth: u32,
}

impl TopicQos {
    /// Best-effort, volatile: a sensor stream (ROS 2's sensor-data profile).
    pub const fn sensor(depth: u32) -> Self {
        Self {
            reliability: QosReliability::BestEffort,
            durability: QosDurability::Volatile,
            depth,
        }
    }

    /// Reliable, volatile (ROS 2's default).
    pub const fn reliable(depth: u32) -> Self {
        Self {
            reliability: QosReliability::Reliable,
            durability: QosDurability::Volatile,
            depth,
        }
    }

    /// Reliable, transient-local: a late reader still gets the last sample.
    pub const fn latched(depth: u32) -> Self {
        Self {
            reliability: QosReliability::Reliable,
            durability: QosDurability::TransientLocal,
            depth,
        }
    }

    /// Largest accepted `depth`.
    pub const MAX_DEPTH: u32 = 1000;

    fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if (1..=Self::MAX_DEPTH).contains(&self.depth) {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                format!("{field}.depth"),
                self.depth,
                format!("must be between 1 and {}", Self::MAX_DEPTH),
            ))
        }
    }
}

/// `[topics.qos]`: the QoS the gateway gives each topic. Readers of the robot's sensors
/// are best-effort, which also matches reliable drivers; commands are reliable; the map
/// markers are latched so RViz started later still shows the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsQos {
    /// `scan` (read).
    pub scan: TopicQos,
    /// `odom` (read).
    pub odom: TopicQos,
    /// `camera` (read).
    pub camera: TopicQos,
    /// `cmd_vel` (written).
    pub cmd_vel: TopicQos,
    /// `markers` (written).
    pub markers: TopicQos,
    /// `pose` (written).
    pub pose: TopicQos,
    /// `goal_pose` (read).
    pub goal_pose: TopicQos,
    /// `goal_image` (read).
    pub goal_image: TopicQos,
}

impl Default for TopicsQos {
    fn default() -> Self {
        Self {
            scan: TopicQos::sensor(5),
            odom: TopicQos::sensor(10),
            camera: TopicQos::sensor(2),
            cmd_vel: TopicQos::reliable(10),
            markers: TopicQos::latched(1),
            pose: TopicQos::reliable(10),
            goal_pose: TopicQos::reliable(10),
            // Reliable like goal_pose; a short queue, each sample a whole picture.
            goal_image: TopicQos::reliable(2),
        }
    }
}

impl TopicsQos {
    /// Checks every depth.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (field, q) in [
            ("topics.qos.scan", &self.scan),
            ("topics.qos.odom", &self.odom),
            ("topics.qos.camera", &self.camera),
            ("topics.qos.cmd_vel", &self.cmd_vel),
            ("topics.qos.markers", &self.markers),
            ("topics.qos.pose", &self.pose),
            ("topics.qos.goal_pose", &self.goal_pose),
            ("topics.qos.goal_image", &self.goal_image),
        ] {
            q.validate(field)?;
        }
        Ok(())
    }
}

/// A ROS 2 topic/action name: tokens of `A-Z a-z 0-9 _` separated by `/`, optionally
/// starting with `/` or `~/`, no token starting with a digit, no empty token, no trailing `/`.
fn ros_name(field: &str, name: &str) -> Result<(), ConfigError> {
    let body = name
        .strip_prefix("~/")
        .or_else(|| name.strip_prefix('/'))
        .unwrap_or(name);
    let reason = if body.is_empty() {
        Some("must not be empty")
    } else if body.split('/').any(str::is_empty) {
        Some("must not contain an empty segment ('//' or a trailing '/')")
    } else if body
        .chars()
        .any(|c| !(c.is_ascii_alphanumeric() || c == '_' || c == '/'))
    {
        Some("may only contain A-Z a-z 0-9 _ and /")
    } else if body
        .split('/')
        .any(|t| t.starts_with(|c: char| c.is_ascii_digit()))
    {
        Some("no segment may start with a digit")
    } else {
        None
    };
    match reason {
        Some(r) => Err(ConfigError::invalid(field, format!("{name:?}"), r)),
        None => Ok(()),
    }
}

/// A TF frame id: like a relative ROS name (tf2 rejects a leading `/`).
fn frame_id(field: &str, name: &str) -> Result<(), ConfigError> {
    if name.starts_with('/') {
        return Err(ConfigError::invalid(
            field,
            format!("{name:?}"),
            "a frame id must not start with '/'",
        ));
    }
    ros_name(field, name)
}

impl RosTopics {
    /// Checks every name.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (field, name) in [
            ("topics.scan", &self.scan),
            ("topics.odom", &self.odom),
            ("topics.cmd_vel", &self.cmd_vel),
            ("topics.camera", &self.camera),
            ("topics.navigate_to_pose", &self.navigate_to_pose),
            ("topics.markers", &self.markers),
            ("topics.pose", &self.pose),
            ("topics.goal_pose", &self.goal_pose),
            ("topics.goal_image", &self.goal_image),
        ] {
            ros_name(field, name)?;
        }
        for (i, name) in self.cameras.iter().enumerate() {
            let field = format!("topics.cameras[{i}]");
            ros_name(&field, name)?;
            if self.cameras[..i].contains(name) {
                return Err(ConfigError::invalid(
                    field,
                    format!("{name:?}"),
                    "each camera needs a topic of its own",
                ));
            }
        }
        // The goal service's own bounds (`GoalRequest::MAX_RADIUS`).
        crate::check::positive("topics.goal_radius", self.goal_radius)?;
        if self.goal_radius > 1_000.0 {
            return Err(ConfigError::invalid(
                "topics.goal_radius",
                self.goal_radius,
                "must be at most 1000 m",
            ));
        }
        frame_id("topics.odom_frame", &self.odom_frame)?;
        frame_id("topics.base_frame", &self.base_frame)?;
        self.qos.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        RosTopics::default().validate().unwrap();
        for ok in ["/scan", "scan", "~/scan", "/robot1/scan", "/a_b/c2"] {
            ros_name("t", ok).unwrap();
        }
        for bad in [
            "", "/", "//scan", "/scan/", "/my scan", "/1scan", "/a/2b", "/sc-an",
        ] {
            assert!(ros_name("t", bad).is_err(), "{bad:?}");
        }
        let d = RosTopics::default;
        for (bad, starts) in [
            (
                RosTopics {
                    cmd_vel: "/cmd vel".into(),
                    ..d()
                },
                "topics.cmd_vel = \"/cmd vel\"".to_owned(),
            ),
            (
                RosTopics {
                    base_frame: "/base_link".into(),
                    ..d()
                },
                "topics.base_frame".into(),
            ),
            (
                RosTopics {
                    goal_pose: "/aifnav/goal pose".into(),
                    ..d()
                },
                "topics.goal_pose = ".into(),
            ),
            (
                RosTopics {
                    goal_image: "/aifnav/goal-image".into(),
                    ..d()
                },
                "topics.goal_image = \"/aifnav/goal-image\": may only contain".into(),
            ),
        ]
        .into_iter()
        .chain(
            [
                (0.0, "must be > 0"),
                (-1.0, "must be > 0"),
                (f64::NAN, "must be a finite number"),
                (1e4, "must be at most 1000 m"),
            ]
            .map(|(radius, reason)| {
                (
                    RosTopics {
                        goal_radius: radius,
                        ..d()
                    },
                    format!("topics.goal_radius = {radius}: {reason}"),
                )
            }),
        ) {
            let e = bad.validate().unwrap_err();
            assert!(e.to_string().starts_with(&starts), "{e} / {starts}");
        }
    }

    #[derive(Debug, Deserialize)]
    struct Wrapper {
        topics: RosTopics,
    }

    #[test]
    fn qos_defaults_and_overrides() {
        let q = TopicsQos::default();
        assert_eq!(q.scan.reliability, QosReliability::BestEffort);
        assert_eq!(q.camera.reliability, QosReliability::BestEffort);
        assert_eq!(q.cmd_vel.reliability, QosReliability::Reliable);
        assert_eq!(q.markers.durability, QosDurability::TransientLocal);
        assert_eq!(q.goal_pose, TopicQos::reliable(10));
        assert_eq!(q.goal_image, TopicQos::reliable(2));
        assert_eq!(RosTopics::default().goal_image, "/aifnav/goal_image");
        assert_eq!(
            RosTopics::default().service_mapping,
            RosServiceMapping::Enhanced
        );
        let t: Wrapper = toml::from_str("[topics]\nservice_mapping = \"cyclone\"\n").unwrap();
        assert_eq!(t.topics.service_mapping, RosServiceMapping::Cyclone);
        let e = toml::from_str::<Wrapper>("[topics]\nservice_mapping = \"zenoh\"\n").unwrap_err();
        assert!(e.to_string().contains("zenoh"), "{e}");
        let t: Wrapper = toml::from_str(
            "[topics]\ncmd_vel_stamped = true\n[topics.qos.scan]\n\
             reliability = \"reliable\"\ndurability = \"volatile\"\ndepth = 3\n",
        )
        .unwrap();
        assert!(t.topics.cmd_vel_stamped);
        assert_eq!(t.topics.qos.scan, TopicQos::reliable(3));
        // The other topics keep their defaults.
        assert_eq!(t.topics.qos.odom, TopicsQos::default().odom);
        t.topics.validate().unwrap();
        // A topic's QoS is all or nothing.
        let e = toml::from_str::<Wrapper>("[topics.qos.scan]\ndepth = 3\n").unwrap_err();
        assert!(e.to_string().contains("missing field"), "{e}");
        let e = toml::from_str::<Wrapper>(
            "[topics.qos.pose]\nreliability = \"sometimes\"\ndurability = \"volatile\"\ndepth = 1\n",
        )
        .unwrap_err();
        assert!(e.to_string().contains("sometimes"), "{e}");
        let mut bad = RosTopics::default();
        bad.qos.markers.depth = 0;
        let e = bad.validate().unwrap_err();
        assert!(
            e.to_string().starts_with("topics.qos.markers.depth = 0"),
            "{e}"
        );
        // The goal pictures' name and QoS, from a profile.
        let t: Wrapper = toml::from_str(
            "[topics]\ngoal_image = \"/robot1/goal_picture\"\n[topics.qos.goal_image]\n\
             reliability = \"best_effort\"\ndurability = \"volatile\"\ndepth = 1\n",
        )
        .unwrap();
        assert_eq!(t.topics.goal_image, "/robot1/goal_picture");
        assert_eq!(t.topics.qos.goal_image, TopicQos::sensor(1));
        t.topics.validate().unwrap();
        let mut bad = RosTopics::default();
        bad.qos.goal_image.depth = 1001;
        let e = bad.validate().unwrap_err();
        assert!(
            e.to_string()
                .starts_with("topics.qos.goal_image.depth = 1001"),
            "{e}"
        );
    }
}
