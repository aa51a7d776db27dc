//! The error of a config value that fails validation: it names the field by its dotted TOML
//! path (e.g. `source.serial.baud`).
//!
//! Bottom layer: each layer validates its own config type with it, so no layer below
//! [`crate::config`] imports the config module.

use std::fmt;

/// A configuration error that names the offending field (dotted path, e.g. `source.serial.baud`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct FieldError {
    pub field: String,
    pub message: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "config field `{}`: {}", self.field, self.message)
    }
}
