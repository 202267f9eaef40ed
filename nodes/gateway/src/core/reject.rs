//! Why a ROS message is rejected at the boundary, and the per-kind counters with a "log
//! once per kind" helper (the caller does the logging).

use aifnav_messages::{FieldName, MessageError};

/// A ROS message (or a stack message bound for ROS) that the gateway refuses. Every
/// variant names the field and the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// A float is NaN or infinite where only finite values are allowed.
    #[error("{field} = {value}: must be a finite number")]
    NotFinite {
        /// The field.
        field: FieldName,
        /// Its value.
        value: f64,
    },
    /// A value outside its allowed range.
    #[error("{field} = {value}: must be {expected}")]
    OutOfRange {
        /// The field.
        field: FieldName,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// `range_min` greater than (or equal to) `range_max`.
    #[error("{field} = {range_min}: greater than or equal to range_max = {range_max}")]
    RangeOrder {
        /// The field (`LaserScan.range_min`).
        field: FieldName,
        /// The minimum.
        range_min: f64,
        /// The maximum.
        range_max: f64,
    },
    /// An angle increment of 0, or one whose sign disagrees with `angle_max - angle_min`.
    #[error("{field} = {value}: {reason}")]
    AngleIncrement {
        /// The field (`LaserScan.angle_increment`).
        field: FieldName,
        /// Its value.
        value: f64,
        /// What is wrong with it.
        reason: String,
    },
    /// More elements than the stack's message can hold.
    #[error("{field} = {value}: exceeds the capacity of {capacity}")]
    OverCapacity {
        /// The field.
        field: FieldName,
        /// The count.
        value: usize,
        /// The capacity.
        capacity: usize,
    },
    /// Image data shorter than `height × step` (or a step shorter than a row).
    #[error("{field} = {actual} bytes: {height} rows of step {step} need {expected} bytes")]
    ShortImageData {
        /// The field (`Image.data` or `Image.step`).
        field: FieldName,
        /// Bytes present.
        actual: usize,
        /// Bytes needed.
        expected: usize,
        /// Rows.
        height: u32,
        /// Bytes a row as declared.
        step: u32,
    },
    /// An image encoding the gateway does not translate.
    #[error("{field} = {value:?}: unknown encoding (rgb8, bgr8 or mono8)")]
    UnknownEncoding {
        /// The field (`Image.encoding`).
        field: FieldName,
        /// Its value.
        value: String,
    },
    /// Image sizes that disagree with the configuration or with the other cameras.
    #[error(
        "{field} = {actual_width} x {actual_height}: expected {expected_width} x {expected_height}"
    )]
    SizeMismatch {
        /// The field (`Image.width`).
        field: FieldName,
        /// Width received.
        actual_width: u32,
        /// Height received.
        actual_height: u32,
        /// Width expected.
        expected_width: u32,
        /// Height expected.
        expected_height: u32,
    },
    /// A quaternion whose norm is not 1 (within the configured tolerance).
    #[error("{field} has norm {norm}: not a unit quaternion")]
    NonUnitQuaternion {
        /// The field (e.g. `Odometry.pose.pose.orientation`).
        field: FieldName,
        /// Its norm.
        norm: f64,
    },
    /// A frame id other than the configured one.
    #[error("{field} = {actual:?}: expected {expected:?}")]
    FrameMismatch {
        /// The field (`header.frame_id` or `child_frame_id`).
        field: FieldName,
        /// The frame received.
        actual: String,
        /// The frame configured.
        expected: String,
    },
    /// A header stamp that is not a time (negative seconds, nanoseconds ≥ 1e9).
    #[error("{field} = {sec} s {nanosec} ns: not a valid stamp")]
    BadStamp {
        /// The field (`header.stamp`).
        field: FieldName,
        /// Seconds.
        sec: i32,
        /// Nanoseconds.
        nanosec: u32,
    },
    /// Fields that contradict each other.
    #[error("{field} = {value}: {reason}")]
    Inconsistent {
        /// The field.
        field: FieldName,
        /// Its value.
        value: f64,
        /// Which other field it contradicts.
        reason: String,
    },
    /// A stack message (translated, or bound for ROS) failed its own validation.
    #[error("invalid stack message: {0}")]
    Message(#[source] MessageError),
}

/// The kind of a [`Rejection`], for counters and log-once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RejectKind {
    /// [`Rejection::NotFinite`].
    NotFinite,
    /// [`Rejection::OutOfRange`].
    OutOfRange,
    /// [`Rejection::RangeOrder`].
    RangeOrder,
    /// [`Rejection::AngleIncrement`].
    AngleIncrement,
    /// [`Rejection::OverCapacity`].
    OverCapacity,
    /// [`Rejection::ShortImageData`].
    ShortImageData,
    /// [`Rejection::UnknownEncoding`].
    UnknownEncoding,
    /// [`Rejection::SizeMismatch`].
    SizeMismatch,
    /// [`Rejection::NonUnitQuaternion`].
    NonUnitQuaternion,
    /// [`Rejection::FrameMismatch`].
    FrameMismatch,
    /// [`Rejection::BadStamp`].
    BadStamp,
    /// [`Rejection::Inconsistent`].
    Inconsistent,
    /// [`Rejection::Message`].
    Message,
}

impl RejectKind {
    /// Every kind, in counter order.
    pub const ALL: [RejectKind; 13] = [
        Self::NotFinite,
        Self::OutOfRange,
        Self::RangeOrder,
        Self::AngleIncrement,
        Self::OverCapacity,
        Self::ShortImageData,
        Self::UnknownEncoding,
        Self::SizeMismatch,
        Self::NonUnitQuaternion,
        Self::FrameMismatch,
        Self::BadStamp,
        Self::Inconsistent,
        Self::Message,
    ];

    /// A stable snake-case name (for logs and metrics).
    pub const fn name(self) -> &'static str {
        match self {
            Self::NotFinite => "not_finite",
            Self::OutOfRange => "out_of_range",
            Self::RangeOrder => "range_order",
            Self::AngleIncrement => "angle_increment",
            Self::OverCapacity => "over_capacity",
            Self::ShortImageData => "short_image_data",
            Self::UnknownEncoding => "unknown_encoding",
            Self::SizeMismatch => "size_mismatch",
            Self::NonUnitQuaternion => "non_unit_quaternion",
            Self::FrameMismatch => "frame_mismatch",
            Self::BadStamp => "bad_stamp",
            Self::Inconsistent => "inconsistent",
            Self::Message => "message",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl Rejection {
    /// The kind.
    pub fn kind(&self) -> RejectKind {
        match self {
            Self::NotFinite { .. } => RejectKind::NotFinite,
            Self::OutOfRange { .. } => RejectKind::OutOfRange,
            Self::RangeOrder { .. } => RejectKind::RangeOrder,
            Self::AngleIncrement { .. } => RejectKind::AngleIncrement,
            Self::OverCapacity { .. } => RejectKind::OverCapacity,
            Self::ShortImageData { .. } => RejectKind::ShortImageData,
            Self::UnknownEncoding { .. } => RejectKind::UnknownEncoding,
            Self::SizeMismatch { .. } => RejectKind::SizeMismatch,
            Self::NonUnitQuaternion { .. } => RejectKind::NonUnitQuaternion,
            Self::FrameMismatch { .. } => RejectKind::FrameMismatch,
            Self::BadStamp { .. } => RejectKind::BadStamp,
            Self::Inconsistent { .. } => RejectKind::Inconsistent,
            Self::Message(_) => RejectKind::Message,
        }
    }

    /// The field the rejection is about.
    pub fn field(&self) -> FieldName {
        match self {
            Self::NotFinite { field, .. }
            | Self::OutOfRange { field, .. }
            | Self::RangeOrder { field, .. }
            | Self::AngleIncrement { field, .. }
            | Self::OverCapacity { field, .. }
            | Self::ShortImageData { field, .. }
            | Self::UnknownEncoding { field, .. }
            | Self::SizeMismatch { field, .. }
            | Self::NonUnitQuaternion { field, .. }
            | Self::FrameMismatch { field, .. }
            | Self::BadStamp { field, .. }
            | Self::Inconsistent { field, .. } => *field,
            Self::Message(e) => e.field(),
        }
    }
}

impl From<MessageError> for Rejection {
    fn from(e: MessageError) -> Self {
        Self::Message(e)
    }
}

/// Rejections counted per kind, and which kinds have been logged.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RejectionCounters {
    counts: [u64; RejectKind::ALL.len()],
    logged: [bool; RejectKind::ALL.len()],
}

impl RejectionCounters {
    /// Counts `rejection`; returns `true` the first time its kind is seen, when the caller
    /// should log it (later ones of the kind are only counted).
    pub fn record(&mut self, rejection: &Rejection) -> bool {
        let i = rejection.kind().index();
        self.counts[i] = self.counts[i].saturating_add(1);
        !std::mem::replace(&mut self.logged[i], true)
    }

    /// How many rejections of `kind` were counted.
    pub fn count(&self, kind: RejectKind) -> u64 {
        self.counts[kind.index()]
    }

    /// All rejections counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// `(kind, count)` of every kind counted at least once.
    pub fn nonzero(&self) -> impl Iterator<Item = (RejectKind, u64)> + '_ {
        RejectKind::ALL
            .into_iter()
            .map(|k| (k, self.count(k)))
            .filter(|&(_, n)| n > 0)
    }
}

/// Shared checks.
pub(crate) mod check {
    use aifnav_messages::FieldName;

    use super::Rejection;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::geometry_msgs::Quaternion;

    pub fn finite(field: FieldName, v: f64) -> Result<f64, Rejection> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(Rejection::NotFinite { field, value: v })
        }
    }

    pub fn stamp(field: FieldName, t: Time) -> Result<u64, Rejection> {
        t.to_nanos().ok_or(Rejection::BadStamp {
            field,
            sec: t.sec,
            nanosec: t.nanosec,
        })
    }

    pub fn frame(field: FieldName, actual: &str, expected: Option<&str>) -> Result<(), Rejection> {
        match expected {
            Some(e) if e != actual => Err(Rejection::FrameMismatch {
                field,
                actual: actual.to_owned(),
                expected: e.to_owned(),
            }),
            _ => Ok(()),
        }
    }

    /// Finite components and `| |q| - 1 | <= tolerance`; returns the yaw.
    pub fn unit_quaternion(
        field: FieldName,
        q: &Quaternion,
        tolerance: f64,
    ) -> Result<f64, Rejection> {
        for v in [q.x, q.y, q.z, q.w] {
            finite(field, v)?;
        }
        let norm = q.norm_squared().sqrt();
        if (norm - 1.0).abs() > tolerance {
            return Err(Rejection::NonUnitQuaternion { field, norm });
        }
        Ok(q.yaw())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_log_once_per_kind() {
        let mut c = RejectionCounters::default();
        let nan = Rejection::NotFinite {
            field: FieldName::new("LaserScan.angle_min"),
            value: f64::NAN,
        };
        let enc = Rejection::UnknownEncoding {
            field: FieldName::new("Image.encoding"),
            value: "yuv".into(),
        };
        assert!(c.record(&nan));
        assert!(!c.record(&nan));
        assert!(c.record(&enc));
        assert!(!c.record(&nan));
        assert_eq!(c.count(RejectKind::NotFinite), 3);
        assert_eq!(c.count(RejectKind::UnknownEncoding), 1);
        assert_eq!(c.count(RejectKind::RangeOrder), 0);
        assert_eq!(c.total(), 4);
        assert_eq!(
            c.nonzero().collect::<Vec<_>>(),
            vec![(RejectKind::NotFinite, 3), (RejectKind::UnknownEncoding, 1)]
        );
        assert_eq!(nan.field(), FieldName::new("LaserScan.angle_min"));
        assert_eq!(enc.kind().name(), "unknown_encoding");
        // Every kind has its own counter slot.
        let names: std::collections::HashSet<_> =
            RejectKind::ALL.iter().map(|k| k.name()).collect();
        assert_eq!(names.len(), RejectKind::ALL.len());
        for (i, k) in RejectKind::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
    }
}
