//! Why a config file is refused, and the helpers every section's validation uses: the
//! lowest part of the config layer (the file reader and every section use it).

use crate::robot::model::ModelError;
use std::path::Path;

/// Why a config file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema.
    #[error("{path}: {message}")]
    Syntax {
        /// File path.
        path: String,
        /// Parser message with line and column.
        message: String,
    },
    /// A value breaks a rule.
    #[error("{path}: `{field}` = {value}: {rule}")]
    Invalid {
        /// File path.
        path: String,
        /// Dotted field name.
        field: String,
        /// The value as written.
        value: String,
        /// The rule it breaks.
        rule: String,
    },
    /// Names the file's kind does not know (misspelt sections or keys), all of them.
    #[error("{}", errors.join("\n"))]
    Unknown {
        /// One line per unknown name, with the nearest valid one.
        errors: Vec<String>,
    },
    /// A section the file must have is missing.
    #[error("{path}: missing section [{section}]")]
    Missing {
        /// File path.
        path: String,
        /// The section.
        section: &'static str,
    },
    /// The URDF named by the config could not be turned into a model.
    #[error("{path}: robot model {urdf}: {source}")]
    Model {
        /// Config file path.
        path: String,
        /// URDF path as resolved.
        urdf: String,
        /// Why the model was rejected.
        source: ModelError,
    },
}

/// Parses a TOML document into `T`, mapping errors to [`ConfigError::Syntax`].
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Syntax { path: path.display().to_string(), message: e.to_string() })
}

/// Reads a file into a string, mapping errors to [`ConfigError::Io`].
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.display().to_string(), source })
}

/// Rule check helper: `Err(ConfigError::Invalid)` naming `field`, `value` and `rule`.
pub fn invalid(
    path: &Path,
    field: impl Into<String>,
    value: impl std::fmt::Display,
    rule: impl Into<String>,
) -> ConfigError {
    ConfigError::Invalid {
        path: path.display().to_string(),
        field: field.into(),
        value: value.to_string(),
        rule: rule.into(),
    }
}
