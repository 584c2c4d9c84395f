//! TOML configuration files read into serde structs, with errors that name the file,
//! the line (from toml) or the field and what was expected.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable file.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML or not the expected keys (toml names line and column).
    #[error("{path}: {source}")]
    Toml {
        /// File.
        path: PathBuf,
        /// Cause, with line and column.
        source: toml::de::Error,
    },
    /// A value out of its range.
    #[error("{path}: {field} = {value} is invalid: {expected}")]
    Range {
        /// File.
        path: PathBuf,
        /// Key.
        field: &'static str,
        /// Value found.
        value: f64,
        /// What is allowed.
        expected: String,
    },
}

/// Reads and parses a TOML file.
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<(T, String), ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok((parse_toml(&text, path)?, text))
}

/// Parses TOML text; `path` names it in errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|source| ConfigError::Toml {
        path: path.to_owned(),
        source,
    })
}

/// Checks that every `(field, value)` satisfies `ok`, else names the first that does not.
pub fn check_all(
    path: &Path,
    fields: &[(&'static str, f64)],
    ok: impl Fn(f64) -> bool,
    expected: &str,
) -> Result<(), ConfigError> {
    match fields.iter().find(|(_, v)| !ok(*v)) {
        None => Ok(()),
        Some(&(field, value)) => Err(ConfigError::Range {
            path: path.to_owned(),
            field,
            value,
            expected: expected.to_owned(),
        }),
    }
}

/// The first of a file section's `fields` (name, value) that is not a finite
/// positive number, as the error naming `section.name`.
pub fn check_positive(section: &str, fields: &[(&str, f64)]) -> Result<(), String> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((key, v)) => Err(format!("{section}.{key} = {v}: expected a positive number")),
        None => Ok(()),
    }
}
