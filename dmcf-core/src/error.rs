//! Errors shared by the layer configs.
use thiserror::Error;

/// A config value that is out of range, naming the field.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("config field `{field}`: {message}")]
pub struct ConfigError {
    pub field: &'static str,
    pub message: String,
}

impl ConfigError {
    pub fn new(field: &'static str, message: impl Into<String>) -> Self {
        ConfigError { field, message: message.into() }
    }
}
