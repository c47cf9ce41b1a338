//! The one configuration file of the graph and the scenario files: serde + TOML, validated.
