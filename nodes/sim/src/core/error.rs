//! Errors of the simulator (parameters, poses, scenario events). Map problems are
//! [`crate::core::map::MapError`].

use crate::core::geom::Pose2;

/// A rejected parameter, pose or event. Each variant names the field / id and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("{field} = {value}: {reason}")]
    InvalidParam {
        field: String,
        value: String,
        reason: String,
    },
    #[error("{what} pose ({:.3}, {:.3}, {:.3}) is not free: the robot footprint overlaps a wall, unknown space or a box", pose.x, pose.y, pose.yaw)]
    PoseBlocked { what: &'static str, pose: Pose2 },
    #[error("{what} pose {pose:?} is not finite")]
    PoseNotFinite { what: &'static str, pose: Pose2 },
    #[error("no box with id `{id}`")]
    UnknownBox { id: String },
    #[error("a box with id `{id}` already exists")]
    DuplicateBox { id: String },
    #[error("box `{id}`: {field} = {value}: must be finite (sizes and height > 0)")]
    InvalidBox {
        id: String,
        field: &'static str,
        value: f64,
    },
    /// An error from before a resume point (a refused scenario event), its message as it
    /// was.
    #[error("{0}")]
    Restored(String),
}

/// A profile section's error (`section.field = value: reason`) as the simulator's.
impl From<aifnav_config::ConfigError> for SimError {
    fn from(e: aifnav_config::ConfigError) -> Self {
        let aifnav_config::ConfigError::Invalid {
            field,
            value,
            reason,
        } = e;
        SimError::InvalidParam {
            field,
            value,
            reason,
        }
    }
}

impl SimError {
    pub fn param(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        SimError::InvalidParam {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Checks `v` is finite and > 0.
pub(crate) fn positive(field: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::param(field, v, "must be a finite number > 0"))
    }
}

/// Checks `v` is finite and >= 0.
pub(crate) fn non_negative(field: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SimError::param(field, v, "must be a finite number >= 0"))
    }
}
