//! The ROS 2 side of the gateway: message types and their wire format.
//!
//! - [`msg`]: every type whose wire format Humble and Jazzy share, written once;
//! - [`humble`] / [`jazzy`]: what differs (nav2's `NavigateToPose` result);
//! - [`NavigateToPoseResult`]: either distro's result, for code that serves both;
//! - [`Distro`]: which of the two the gateway speaks; [`Distro::DEFAULT`] follows the Cargo
//!   feature (`jazzy`, the default, or `humble`), a profile may choose the other at run
//!   time. Every type of both distros is compiled in every build.
//! - [`cdr`]: the exact bytes a type has on the wire; `uint8[]` fields go through serde as
//!   byte strings (same bytes, copied at once: decoding a 1 MiB image took 1.3 ms as a
//!   sequence of `u8`, 0.04 ms as bytes, here).
//!
//! What cannot be chosen at run time is ros2-client's Gid format (24 bytes up to Humble,
//! 16 from Iron on), which its own `humble`/`jazzy` features fix at compile time; the
//! gateway's features forward to them. [`Distro::matches_gid_build`] tells whether a
//! run-time choice agrees with the build.

mod bytes;
pub mod cdr;
mod fixed;
pub mod humble;
pub mod jazzy;
pub mod msg;

use serde::{Deserialize, Serialize};

/// A ROS 2 distribution the gateway can speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distro {
    /// ROS 2 Humble Hawksbill (LTS, 2022).
    Humble,
    /// ROS 2 Jazzy Jalisco (LTS, 2024).
    Jazzy,
}

impl Distro {
    /// The distro of this build: `Jazzy` when the `jazzy` feature is on (the default, and
    /// also when both are on, as ros2-client's feature chain then builds for Jazzy),
    /// `Humble` with only `humble`.
    pub const DEFAULT: Distro = if cfg!(feature = "jazzy") || !cfg!(feature = "humble") {
        Distro::Jazzy
    } else {
        Distro::Humble
    };

    /// Both distros.
    pub const ALL: [Distro; 2] = [Distro::Humble, Distro::Jazzy];

    /// The lower-case name (`ROS_DISTRO`'s value).
    pub const fn as_str(self) -> &'static str {
        match self {
            Distro::Humble => "humble",
            Distro::Jazzy => "jazzy",
        }
    }

    /// Whether ros2-client was built with this distro's Gid format (Humble: 24 bytes,
    /// Jazzy: 16). When not, topics still work but ROS tools do not list the gateway's
    /// node and services may not match.
    pub fn matches_gid_build(self) -> bool {
        let built = ros2_client::COMPILED_ROS_DISTRO;
        match self {
            Distro::Humble => built < ros2_client::RosDistro::Iron,
            Distro::Jazzy => built >= ros2_client::RosDistro::Iron,
        }
    }
}

impl Default for Distro {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl std::fmt::Display for Distro {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A `NavigateToPose` result of either distro.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NavigateToPoseResult {
    /// Humble's (empty) result.
    Humble(humble::NavigateToPoseResult),
    /// Jazzy's result with error code and message.
    Jazzy(jazzy::NavigateToPoseResult),
}

impl NavigateToPoseResult {
    /// The distro the result is from.
    pub fn distro(&self) -> Distro {
        match self {
            Self::Humble(_) => Distro::Humble,
            Self::Jazzy(_) => Distro::Jazzy,
        }
    }

    /// Nav2's error code and message, when the distro has them and the code is not `NONE`.
    pub fn error(&self) -> Option<(u16, &str)> {
        match self {
            Self::Humble(_) => None,
            Self::Jazzy(r) if r.error_code == jazzy::NavigateToPoseResult::NONE => None,
            Self::Jazzy(r) => Some((r.error_code, r.error_msg.as_str())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_distro_follows_the_features_and_the_gid_build() {
        let want = if cfg!(feature = "jazzy") || !cfg!(feature = "humble") {
            Distro::Jazzy
        } else {
            Distro::Humble
        };
        assert_eq!(Distro::DEFAULT, want);
        assert!(Distro::DEFAULT.matches_gid_build());
        let other = if want == Distro::Jazzy {
            Distro::Humble
        } else {
            Distro::Jazzy
        };
        assert!(!other.matches_gid_build());
        let gid_len = ros2_client::gid::GID_LENGTH;
        assert_eq!(gid_len, if want == Distro::Jazzy { 16 } else { 24 });
    }

    #[test]
    fn type_names() {
        use msg::RosMessage;
        use msg::action_msgs::CancelGoalRequest;
        use msg::sensor_msgs::LaserScan;
        assert_eq!(LaserScan::ros_type(), "sensor_msgs/msg/LaserScan");
        assert_eq!(LaserScan::dds_type(), "sensor_msgs::msg::dds_::LaserScan_");
        let theirs = ros2_client::MessageTypeName::new(LaserScan::PACKAGE, LaserScan::NAME);
        assert_eq!(theirs.dds_msg_type(), LaserScan::dds_type());
        assert_eq!(
            CancelGoalRequest::dds_type(),
            "action_msgs::srv::dds_::CancelGoal_Request_"
        );
        assert_eq!(
            jazzy::NavigateToPoseResult::ros_type(),
            humble::NavigateToPoseResult::ros_type()
        );
    }

    #[test]
    fn distro_names_and_results() {
        for d in Distro::ALL {
            let json = format!("\"{d}\"");
            assert_eq!(serde_json::from_str::<Distro>(&json).unwrap(), d);
        }
        let ok = NavigateToPoseResult::Jazzy(jazzy::NavigateToPoseResult::default());
        assert_eq!(ok.error(), None);
        let failed = NavigateToPoseResult::Jazzy(jazzy::NavigateToPoseResult {
            error_code: 102,
            error_msg: "no path".into(),
        });
        assert_eq!(failed.error(), Some((102, "no path")));
        let humble = NavigateToPoseResult::Humble(humble::NavigateToPoseResult::default());
        assert_eq!((humble.error(), humble.distro()), (None, Distro::Humble));
    }
}
