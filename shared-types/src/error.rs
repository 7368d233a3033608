//! Configuration errors: each names the key, the offending value and what is allowed.

use std::path::PathBuf;

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not fit the schema (unknown key, wrong type).
    /// The message from `toml` names the line, column and key.
    #[error("{origin}: {message}")]
    Parse {
        /// The file name or "<string>".
        origin: String,
        /// What the parser said.
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("`{key}` = {value} is invalid: {allowed}")]
    Invalid {
        /// Dotted path of the key, e.g. `plant.theta.values[0]`.
        key: String,
        /// The value as written.
        value: String,
        /// What would have been accepted.
        allowed: String,
    },
    /// A preset name that does not exist.
    #[error("`{key}` = \"{name}\" is not a known preset; known presets: {known}")]
    UnknownPreset {
        /// Dotted path of the key.
        key: String,
        /// The name given.
        name: String,
        /// The names that exist.
        known: String,
    },
}

impl ConfigError {
    /// Shorthand for [`ConfigError::Invalid`].
    pub fn invalid(key: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        ConfigError::Invalid { key: key.into(), value: value.to_string(), allowed: allowed.into() }
    }
}
