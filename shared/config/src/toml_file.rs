//! Reading a typed TOML file: the steps the configuration and the scenario files share, each
//! failure reported as a [`ConfigError`], which the scenario's error wraps.

use crate::ConfigError;
use remora_core::check::InvalidValues;
use serde::de::DeserializeOwned;
use std::path::Path;

/// Reads `path` and hands its text to `parse` with the path as the origin.
pub(crate) fn load<T, E: From<ConfigError>>(
    path: &Path,
    parse: impl FnOnce(&str, &str) -> Result<T, E>,
) -> Result<T, E> {
    let text = std::fs::read_to_string(path).map_err(|source| {
        E::from(ConfigError::Read {
            path: path.display().to_string(),
            source,
        })
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses `text` as a TOML table.
pub(crate) fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    text.parse()
        .map_err(|e: toml::de::Error| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.message().to_string(),
        })
}

/// Deserialises `table` (an error names the dotted key), then checks it with `validate`.
pub(crate) fn deserialize_valid<T: DeserializeOwned>(
    table: toml::Table,
    origin: &str,
    validate: impl FnOnce(&T) -> Result<(), InvalidValues>,
) -> Result<T, ConfigError> {
    let value: T = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        ConfigError::Key {
            origin: origin.to_string(),
            key: e.path().to_string(),
            message: e.inner().to_string(),
        }
    })?;
    validate(&value).map_err(|values| ConfigError::Values {
        origin: origin.to_string(),
        values,
    })?;
    Ok(value)
}
