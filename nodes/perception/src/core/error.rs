//! The one error type of the perception library. Every variant names the numbers that
//! disagree, so a log line is enough to find the faulty producer.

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
    ViewSource {
        id: u32,
        error: crate::core::views::ViewSourceError,
    },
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
