//! The library's error type. Every error names the field or value at fault and what was
//! expected; nothing in the library panics on user input.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("unknown env `{name}`; expected one of: {expected}")]
    UnknownEnv { name: String, expected: String },

    #[error("unknown config key `{key}`; expected one of: {expected}")]
    UnknownKey { key: String, expected: String },

    #[error("invalid value for `{field}`: {message}")]
    InvalidValue { field: String, message: String },

    #[error("config error: {0}")]
    Config(String),

    #[error("wrong shape for `{what}`: expected {expected}, got {got}")]
    Shape { what: String, expected: String, got: String },

    #[error("invalid action for instance {index}{component}: {message}")]
    Action { index: usize, component: String, message: String },

    #[error("unknown state field `{field}` for env {env}; expected one of: {expected}")]
    UnknownStateField { env: String, field: String, expected: String },

    #[error("gpu: {0}")]
    Gpu(String),

    /// A learner's tensor that could not be read back, or its state that could not be
    /// serialised; the message names which.
    #[error("learner: {0}")]
    Learner(String),

    /// A file that could not be read or written; the OS error is part of the message (it is
    /// not a `source` as well, which would print it twice in an error chain).
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidValue { field: field.into(), message: message.into() }
    }

    pub fn io(path: &std::path::Path, error: std::io::Error) -> Self {
        Error::Io { path: path.display().to_string(), error }
    }
}
