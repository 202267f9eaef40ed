//! The error every message's `validate()` returns, and the small checks behind it.

use std::fmt;

/// The field a [`MessageError`] is about: `Message.field`, optionally with an array index
/// (`Scan.ranges[17]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FieldName {
    /// `Message.field`, e.g. `"Scan.angle_increment"`.
    pub path: &'static str,
    /// Index into an array field, if the error is about one element.
    pub index: Option<usize>,
}

impl FieldName {
    /// A scalar field.
    pub const fn new(path: &'static str) -> Self {
        Self { path, index: None }
    }

    /// One element of an array field.
    pub const fn at(path: &'static str, index: usize) -> Self {
        Self {
            path,
            index: Some(index),
        }
    }
}

impl fmt::Display for FieldName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            Some(i) => write!(f, "{}[{i}]", self.path),
            None => f.write_str(self.path),
        }
    }
}

/// A message that breaks its contract. Every variant names the field and the offending
/// value, so a node can log it, count it per field, drop the message and go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    /// A float is NaN, or infinite where only finite values are allowed.
    #[error("{field} = {value}: must be a finite number")]
    NotFinite { field: FieldName, value: f64 },
    /// A value lies outside its allowed range; `expected` says what is allowed.
    #[error("{field} = {value}: must be {expected}")]
    OutOfRange {
        field: FieldName,
        value: f64,
        expected: String,
    },
    /// A count exceeds the message's fixed capacity.
    #[error("{field} = {value}: exceeds the capacity of {capacity}")]
    OverCapacity {
        field: FieldName,
        value: usize,
        capacity: usize,
    },
    /// A value contradicts another field of the same message; `reason` names the other.
    #[error("{field} = {value}: {reason}")]
    Inconsistent {
        field: FieldName,
        value: f64,
        reason: String,
    },
    /// An enum code that this version does not know.
    #[error("{field} = {code}: unknown {kind} code")]
    UnknownCode {
        field: FieldName,
        code: u32,
        /// The Rust type of the code, e.g. `"Mode"`.
        kind: &'static str,
    },
    /// Flag bits that this version does not know.
    #[error("{field} = {bits:#x}: unknown flag bits {unknown:#x}")]
    UnknownFlags {
        field: FieldName,
        bits: u32,
        unknown: u32,
    },
    /// A slice payload whose length disagrees with its header.
    #[error(
        "{field} = {actual} bytes: the header ({width} x {height} x {channels} channels) \
         requires {expected} bytes"
    )]
    PayloadLength {
        field: FieldName,
        actual: usize,
        expected: usize,
        width: u32,
        height: u32,
        channels: u32,
    },
}

impl MessageError {
    /// The field the error is about (for per-field rejection counters).
    pub fn field(&self) -> FieldName {
        match self {
            Self::NotFinite { field, .. }
            | Self::OutOfRange { field, .. }
            | Self::OverCapacity { field, .. }
            | Self::Inconsistent { field, .. }
            | Self::UnknownCode { field, .. }
            | Self::UnknownFlags { field, .. }
            | Self::PayloadLength { field, .. } => *field,
        }
    }
}

/// Checks shared by the messages' `validate()`.
pub(crate) mod check {
    use super::{FieldName, MessageError};

    pub fn finite(field: FieldName, v: f64) -> Result<(), MessageError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(MessageError::NotFinite { field, value: v })
        }
    }

    pub fn out_of_range(field: FieldName, v: f64, expected: impl Into<String>) -> MessageError {
        MessageError::OutOfRange {
            field,
            value: v,
            expected: expected.into(),
        }
    }

    /// Finite and `lo <= v <= hi`.
    pub fn within(field: FieldName, v: f64, lo: f64, hi: f64) -> Result<(), MessageError> {
        finite(field, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(out_of_range(field, v, format!("within [{lo}, {hi}]")))
        }
    }

    /// Finite and `v >= 0`.
    pub fn non_negative(field: FieldName, v: f64) -> Result<(), MessageError> {
        finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(out_of_range(field, v, ">= 0"))
        }
    }

    /// Finite and `v > 0`.
    pub fn positive(field: FieldName, v: f64) -> Result<(), MessageError> {
        finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(out_of_range(field, v, "> 0"))
        }
    }

    pub fn capacity(field: FieldName, v: usize, capacity: usize) -> Result<(), MessageError> {
        if v <= capacity {
            Ok(())
        } else {
            Err(MessageError::OverCapacity {
                field,
                value: v,
                capacity,
            })
        }
    }

    pub fn flags(field: FieldName, bits: u32, known: u32) -> Result<(), MessageError> {
        let unknown = bits & !known;
        if unknown == 0 {
            Ok(())
        } else {
            Err(MessageError::UnknownFlags {
                field,
                bits,
                unknown,
            })
        }
    }
}
