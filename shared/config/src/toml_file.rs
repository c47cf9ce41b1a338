//! Reading a typed TOML file: the steps the configuration and the scenario files share, each
//! failure reported through the file's own error enum ([`FileError`]).

use remora_core::check::InvalidValues;
use serde::de::DeserializeOwned;
use std::path::Path;

/// An error enum with a variant for each way a TOML file can be unusable. `origin` names the
/// file (its path, or what the text came from).
pub(crate) trait FileError: Sized {
    /// The file cannot be read.
    fn read(path: String, source: std::io::Error) -> Self;
    /// The text is not TOML.
    fn syntax(origin: String, message: String) -> Self;
    /// A key that does not exist or a value of the wrong type, named by its dotted path.
    fn key(origin: String, key: String, message: String) -> Self;
    /// Values of the right type outside their allowed range (every one found).
    fn values(origin: String, values: InvalidValues) -> Self;
}

/// Implements [`FileError`] for an error enum whose variants `Read { path, source }`,
/// `Syntax { origin, message }`, `Key { origin, key, message }` and `Values { origin, values }`
/// are those failures.
macro_rules! impl_file_error {
    ($error:ty) => {
        impl $crate::toml_file::FileError for $error {
            fn read(path: String, source: std::io::Error) -> Self {
                Self::Read { path, source }
            }
            fn syntax(origin: String, message: String) -> Self {
                Self::Syntax { origin, message }
            }
            fn key(origin: String, key: String, message: String) -> Self {
                Self::Key {
                    origin,
                    key,
                    message,
                }
            }
            fn values(origin: String, values: ::remora_core::check::InvalidValues) -> Self {
                Self::Values { origin, values }
            }
        }
    };
}
pub(crate) use impl_file_error;

/// Reads `path` and hands its text to `parse` with the path as the origin.
pub(crate) fn load<T, E: FileError>(
    path: &Path,
    parse: impl FnOnce(&str, &str) -> Result<T, E>,
) -> Result<T, E> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| E::read(path.display().to_string(), source))?;
    parse(&text, &path.display().to_string())
}

/// Parses `text` as a TOML table.
pub(crate) fn parse_table<E: FileError>(text: &str, origin: &str) -> Result<toml::Table, E> {
    text.parse()
        .map_err(|e: toml::de::Error| E::syntax(origin.to_string(), e.message().to_string()))
}

/// Deserialises `table` (an error names the dotted key), then checks it with `validate`.
pub(crate) fn deserialize_valid<T: DeserializeOwned, E: FileError>(
    table: toml::Table,
    origin: &str,
    validate: impl FnOnce(&T) -> Result<(), InvalidValues>,
) -> Result<T, E> {
    let value: T = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        E::key(
            origin.to_string(),
            e.path().to_string(),
            e.inner().to_string(),
        )
    })?;
    validate(&value).map_err(|values| E::values(origin.to_string(), values))?;
    Ok(value)
}
