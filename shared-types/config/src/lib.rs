//! Configuration schema: the robot profile and its sections. Loaded from TOML; every
//! field is validated, and errors name the key (and the file, when loaded from one).

#![forbid(unsafe_code)]

mod model;
mod profile;
mod sections;
mod topics;

pub use model::{LearningRates, ModelParams, OnGoalReached, RateRow, SeenFloorParams};
pub use profile::{ProfileError, RobotProfile};
pub use sections::{
    BaseParams, CameraParams, ControlBackend, ControlParams, LidarParams, MapParams,
    PerceptionParams, RenderParams, SimParams, SsimKernel,
};
pub use topics::{
    QosDurability, QosReliability, RosServiceMapping, RosTopics, TopicQos, TopicsQos,
};

/// A configuration value that is out of range or inconsistent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `field` holds `value`, which breaks `reason`.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        field: String,
        value: String,
        reason: String,
    },
}

impl ConfigError {
    pub fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        ConfigError::Invalid {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Small range checks shared by the sections' `validate()`.
pub(crate) mod check {
    use super::ConfigError;

    pub fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(ConfigError::invalid(field, v, "must be a finite number"))
        }
    }
    pub fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
        finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(ConfigError::invalid(field, v, "must be > 0"))
        }
    }
    pub fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
        finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(ConfigError::invalid(field, v, "must be >= 0"))
        }
    }
    pub fn non_negative_owned(field: String, v: f64) -> Result<(), ConfigError> {
        non_negative(&field, v)
    }
    pub fn non_positive_owned(field: String, v: f64) -> Result<(), ConfigError> {
        finite(&field, v)?;
        if v <= 0.0 {
            Ok(())
        } else {
            Err(ConfigError::invalid(field, v, "must be <= 0"))
        }
    }
    /// Strictly between 0 and 1.
    pub fn open_unit(field: &str, v: f64) -> Result<(), ConfigError> {
        finite(field, v)?;
        if v > 0.0 && v < 1.0 {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                field,
                v,
                "must be strictly between 0 and 1",
            ))
        }
    }
    pub fn range_u32(field: &str, v: u32, lo: u32, hi: u32) -> Result<(), ConfigError> {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                field,
                v,
                format!("must be between {lo} and {hi}"),
            ))
        }
    }
    /// Finite and `lo <= v <= hi`.
    pub fn range_f64(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        finite(field, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(ConfigError::invalid(
                field,
                v,
                format!("must be between {lo} and {hi}"),
            ))
        }
    }
}
