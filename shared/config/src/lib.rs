//! remora-config: the one configuration file of the whole graph, and the scenario files of the
//! simulators.
//!
//! Both are TOML, typed with serde, `deny_unknown_fields` everywhere, defaults written once (in
//! each law's parameter struct: the paper's gains), and validated after parsing. Every error names
//! the dotted key (`guidance.r_m`) and what is allowed, so a person can fix the file.
//!
//! A scenario may override any configuration value with a `[config]` table, merged over the
//! configuration it is run with and validated the same way.

mod config;
pub mod deploy;
pub mod graph;
pub mod ports;
mod scenario;
pub mod service;
mod toml_file;
pub mod vision;

pub use config::{
    Config, ConfigError, InputLimits, RecorderParams, SitlParams, SupervisorParams, VehicleConfig,
    ViewerParams,
};
pub use scenario::{
    CameraKind, CameraSpec, CarrierSpec, Fault, FaultKind, FollowerSpec, Scenario, ScenarioError,
    StateSource, TrajectoryKind, WindSpec,
};
