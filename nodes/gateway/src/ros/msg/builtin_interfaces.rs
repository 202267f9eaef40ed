//! `builtin_interfaces`: `Time` and `Duration`.

use serde::{Deserialize, Serialize};

use super::ros_message;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch of the clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `< 1e9` in a well-formed stamp.
    pub nanosec: u32,
}
ros_message!(Time, "builtin_interfaces", "msg", "Time");

impl Time {
    /// The stamp for `ns` nanoseconds since the epoch (saturating at the `i32` seconds range).
    pub fn from_nanos(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Self {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch; `None` for a negative time or `nanosec >= 1e9`.
    pub fn to_nanos(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds (negative for a negative duration).
    pub sec: i32,
    /// Nanoseconds added to `sec`, `< 1e9`.
    pub nanosec: u32,
}
ros_message!(Duration, "builtin_interfaces", "msg", "Duration");

impl Duration {
    /// Seconds as a float.
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}
