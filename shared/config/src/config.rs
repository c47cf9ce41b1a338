//! The graph's configuration: one file, one section per process.

use remora_control::ControlParams;
use remora_core::check::{Checker, InvalidValues};
use remora_estimator::EstimatorParams;
use remora_guidance::GuidanceParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Identity of the vehicle the graph runs on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleConfig {
    /// Prefix of every iceoryx2 service name (`remora/<namespace>/<topic>`), so that two vehicles
    /// or two tests on one host never share a topic. Allowed: 1–32 characters of `[a-z0-9_-]`.
    pub namespace: String,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            namespace: "follower".to_string(),
        }
    }
}

impl VehicleConfig {
    fn validate(&self, c: &mut Checker) {
        let ok = !self.namespace.is_empty()
            && self.namespace.len() <= 32
            && self
                .namespace
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
        if !ok {
            c.fail(
                "namespace",
                format!(
                    "must be 1-32 characters of [a-z0-9_-] (got {:?})",
                    self.namespace
                ),
            );
        }
    }
}

/// The whole graph's configuration. Every section defaults to the paper's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub vehicle: VehicleConfig,
    /// Carrier estimator (paper §IV).
    pub estimator: EstimatorParams,
    /// Position layer and landing logic (paper §III-A).
    pub guidance: GuidanceParams,
    /// Velocity and attitude layers (paper §III-B, §III-C).
    pub control: ControlParams,
}

/// A configuration that cannot be used: where and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}: invalid TOML: {message}")]
    Syntax { origin: String, message: String },
    /// A key that does not exist or a value of the wrong type, named by its dotted path.
    #[error("{origin}: {key}: {message}")]
    Key {
        origin: String,
        key: String,
        message: String,
    },
    /// Values of the right type outside their allowed range (every one found).
    #[error("{origin}: invalid values:\n{values}")]
    Values {
        origin: String,
        values: InvalidValues,
    },
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates a configuration; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| ConfigError::Syntax {
                    origin: origin.to_string(),
                    message: e.message().to_string(),
                })?;
        Self::from_table(table, origin)
    }

    /// Builds and validates a configuration from an already parsed TOML table.
    pub fn from_table(table: toml::Table, origin: &str) -> Result<Self, ConfigError> {
        let config: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                ConfigError::Key {
                    origin: origin.to_string(),
                    key: e.path().to_string(),
                    message: e.inner().to_string(),
                }
            })?;
        config.validate().map_err(|values| ConfigError::Values {
            origin: origin.to_string(),
            values,
        })?;
        Ok(config)
    }

    /// This configuration with `overrides` merged over it (tables merged key by key, other values
    /// replaced), then validated as a whole.
    pub fn with_overrides(
        &self,
        overrides: &toml::Table,
        origin: &str,
    ) -> Result<Self, ConfigError> {
        let mut base = toml::Table::try_from(self).expect("a Config always serialises to TOML");
        merge(&mut base, overrides);
        Self::from_table(base, origin)
    }

    /// Checks every value; returns all the invalid ones.
    pub fn validate(&self) -> Result<(), InvalidValues> {
        let mut c = Checker::new();
        c.section("vehicle", |s| self.vehicle.validate(s));
        c.section("estimator", |s| self.estimator.validate(s));
        c.section("guidance", |s| self.guidance.validate(s));
        c.section("control", |s| self.control.validate(s));
        c.finish()
    }

    /// The configuration as TOML text (all values, defaults included).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serialises to TOML")
    }
}

/// Deep merge of TOML tables: `over` wins, tables merge recursively.
pub(crate) fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let config = Config::default();
        config.validate().unwrap();
        let back = Config::from_toml_str(&config.to_toml_string(), "round-trip").unwrap();
        assert_eq!(back, config);
    }

    #[test]
    fn an_empty_file_is_the_defaults() {
        assert_eq!(
            Config::from_toml_str("", "empty").unwrap(),
            Config::default()
        );
    }

    #[test]
    fn unknown_key_is_named_with_its_path() {
        let err = Config::from_toml_str("[guidance]\nr_mm = 0.1\n", "test.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("test.toml"), "{text}");
        assert!(text.contains("r_mm"), "{text}");
        assert!(matches!(err, ConfigError::Key { .. }), "{err:?}");
    }

    #[test]
    fn wrong_type_is_named_with_its_path() {
        let err = Config::from_toml_str("[guidance]\nk3 = \"fast\"\n", "t").unwrap_err();
        match err {
            ConfigError::Key { key, .. } => assert_eq!(key, "guidance.k3"),
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    #[test]
    fn out_of_range_values_are_all_reported_with_key_and_range() {
        let text =
            "[guidance]\nk3 = -1.0\nr_m = 0.2\nr_t = 0.1\n[vehicle]\nnamespace = \"Bad Name\"\n";
        let err = Config::from_toml_str(text, "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("guidance.k3: must be"), "{msg}");
        assert!(
            msg.contains("guidance.r_m: must be < guidance.r_t"),
            "{msg}"
        );
        assert!(msg.contains("vehicle.namespace"), "{msg}");
    }

    #[test]
    fn overrides_merge_and_are_validated() {
        let base = Config::default();
        let over: toml::Table = "[guidance]\nr_m = 0.05\nr_t = 0.08\n".parse().unwrap();
        let merged = base.with_overrides(&over, "scenario").unwrap();
        assert_eq!(merged.guidance.r_m, 0.05);
        assert_eq!(merged.guidance.k_perp, base.guidance.k_perp);
        let bad: toml::Table = "[guidance]\nr_m = 0.5\n".parse().unwrap();
        let msg = base
            .with_overrides(&bad, "scenario")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("guidance.r_m"), "{msg}");
    }
}
