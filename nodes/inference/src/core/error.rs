//! Errors of the inference core, one enum per operation.

use aifnav_config::ConfigError;

/// Why [`crate::Model::new`] refused its parameters.
pub type NewModelError = ConfigError;

/// Why [`crate::Model::update`] rejected a step. The model is left exactly as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A field of the step input is NaN, out of range or inconsistent.
    #[error("step input field `{field}` = {value}: {reason}")]
    InvalidInput {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
}

/// Why a goal was refused by [`crate::Model::set_goal`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalError {
    /// A goal needs a preferred observation, a preferred pose, or both.
    #[error("a goal needs an observation, a pose, or both")]
    Empty,
    /// The pose or radius of the goal is not finite, or the radius is not positive.
    #[error("goal field `{field}` = {value}: must be finite (and the radius > 0)")]
    InvalidPose { field: &'static str, value: String },
    /// The observation id is beyond the supported range.
    #[error("goal observation id {0} is out of range")]
    ObservationOutOfRange(u32),
}

/// Why a snapshot could not be restored. Nothing is ever partially restored.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes do not start with the aifnav snapshot magic: not a snapshot.
    #[error("not an aifnav model snapshot (bad magic)")]
    BadMagic,
    /// The snapshot was written by a format version this build does not read.
    #[error(
        "snapshot format version {found} is not supported (this build reads version {supported})"
    )]
    UnsupportedVersion { found: u32, supported: u32 },
    /// The file is shorter than its header says: truncated.
    #[error("snapshot truncated: {0}")]
    Truncated(&'static str),
    /// The checksum does not match: the file is corrupt.
    #[error(
        "snapshot checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): the file is corrupt"
    )]
    Checksum { stored: u32, computed: u32 },
    /// The payload does not decode.
    #[error("snapshot payload does not decode: {0}")]
    Decode(#[source] postcard::Error),
    /// The payload decodes but is inconsistent (index out of range, NaN count...).
    #[error("snapshot is inconsistent: {0}")]
    Inconsistent(String),
    /// The goal stored in the snapshot is refused.
    #[error("snapshot is inconsistent: goal: {0}")]
    Goal(#[source] GoalError),
    /// The parameters stored in the snapshot are invalid.
    #[error("snapshot parameters invalid: {0}")]
    Params(#[from] ConfigError),
}
