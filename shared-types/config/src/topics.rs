//! `[topics]`: the ROS 2 names the gateway uses, remappable per robot.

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
    /// Nav2 `nav2_msgs/action/NavigateToPose` action name.
    pub navigate_to_pose: String,
    /// `visualization_msgs/MarkerArray` output: the cognitive map for RViz.
    pub markers: String,
    /// `geometry_msgs/PoseStamped` output: the believed pose.
    pub pose: String,
    /// TF frame of the odometry (poses of `odom`, goals sent to Nav2, markers).
    pub odom_frame: String,
    /// TF frame of the robot base.
    pub base_frame: String,
}

impl Default for RosTopics {
    fn default() -> Self {
        Self {
            scan: "/scan".into(),
            odom: "/odom".into(),
            cmd_vel: "/cmd_vel".into(),
            camera: "/camera/image_raw".into(),
            navigate_to_pose: "navigate_to_pose".into(),
            markers: "/aifnav/map_markers".into(),
            pose: "/aifnav/pose".into(),
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
        }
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
        ] {
            ros_name(field, name)?;
        }
        frame_id("topics.odom_frame", &self.odom_frame)?;
        frame_id("topics.base_frame", &self.base_frame)?;
        Ok(())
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
        let e = RosTopics {
            cmd_vel: "/cmd vel".into(),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("topics.cmd_vel = \"/cmd vel\""),
            "{e}"
        );
        let e = RosTopics {
            base_frame: "/base_link".into(),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("topics.base_frame"), "{e}");
    }
}
