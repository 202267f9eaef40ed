//! The one error type of the perception library. Every variant names the numbers that
//! disagree, so a log line is enough to find the faulty producer.

use std::sync::Arc;

/// Everything that can go wrong in `aifnav-perception`. Nothing in this crate panics on
/// bad input; it returns one of these.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// An image or panorama buffer whose length is not `width × height × channels`.
    #[error(
        "buffer holds {actual} bytes but {width}×{height}×{channels} = {expected} were expected"
    )]
    BufferLength {
        expected: usize,
        actual: usize,
        width: usize,
        height: usize,
        channels: usize,
    },
    /// Width or height is zero, or `width × height × channels` overflows `usize`.
    #[error("invalid image size {width}×{height} ({channels} channel(s))")]
    InvalidSize {
        width: usize,
        height: usize,
        channels: usize,
    },
    /// Two images that must have the same size do not.
    #[error("image sizes differ: {a_width}×{a_height} vs {b_width}×{b_height}")]
    SizeMismatch {
        a_width: usize,
        a_height: usize,
        b_width: usize,
        b_height: usize,
    },
    /// An image smaller than the 7×7 SSIM window (scikit-image raises the same way).
    #[error("image {width}×{height} is smaller than the {window}×{window} SSIM window")]
    TooSmall {
        width: usize,
        height: usize,
        window: usize,
    },
    /// A configuration value or an argument out of its domain.
    #[error("{field} = {value}: {reason}")]
    InvalidParameter {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    /// A PGM/PPM byte stream that cannot be parsed.
    #[error("bad PNM data: {0}")]
    BadPnm(&'static str),
    /// The matcher's view source could not give a stored view it had to compare (e.g. its
    /// record in the view journal is damaged or missing; the error says which file and
    /// offset).
    #[error("stored view {id}: {error}")]
    ViewSource { id: u32, error: ViewSourceError },
}

impl PerceptionError {
    pub(crate) fn param(
        field: &'static str,
        value: impl std::fmt::Display,
        reason: &'static str,
    ) -> Self {
        PerceptionError::InvalidParameter {
            field,
            value: value.to_string(),
            reason,
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = PerceptionError> = std::result::Result<T, E>;

/// Why a [`ViewSource`](crate::core::views::ViewSource) could not give a view: the source's own error, kept whole (see
/// [`ViewSourceError::downcast_ref`]; e.g. [`ViewReadError`](crate::store::ViewReadError)
/// names the journal file and the record's offset).
#[derive(Debug, Clone)]
pub struct ViewSourceError(Arc<dyn std::error::Error + Send + Sync + 'static>);

impl ViewSourceError {
    /// Wraps a source's error.
    pub fn new(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self(Arc::new(e))
    }
    /// The source's error, if it is a `T`.
    pub fn downcast_ref<T: std::error::Error + 'static>(&self) -> Option<&T> {
        self.0.downcast_ref::<T>()
    }
}

impl std::fmt::Display for ViewSourceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for ViewSourceError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// Two errors are equal when they say the same (the source's error need not be
/// comparable).
impl PartialEq for ViewSourceError {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.to_string() == other.0.to_string()
    }
}
