//! Helpers shared by the lockstep integration tests (`lockstep.rs`, `rendezvous.rs`).

use remora::lockstep::Setup;
use remora::report::{Outcome, RunMetrics};
use remora_config::{Config, Scenario};
use std::path::Path;

/// The scenario file at `path` over the defaults (its own `[config]` table applied).
pub fn setup(path: &Path) -> Setup {
    let scenario = Scenario::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let config = scenario
        .config_over(&Config::default(), &path.display().to_string())
        .unwrap();
    Setup::new(scenario, config)
}

/// Every run handed back for not acquiring the marker, just after `timeout_s`, having held
/// position (no descent).
pub fn assert_not_acquired_without_descent(results: &[RunMetrics], timeout_s: f64) {
    for m in results {
        assert_eq!(m.outcome, Outcome::Aborted, "{m:?}");
        assert_eq!(m.reason, "not_acquired", "{m:?}");
        assert!(
            m.end_time_s > timeout_s && m.end_time_s < timeout_s + 1.0,
            "{m:?}"
        );
        assert!(m.max_descent_speed_m_s < 0.05, "{m:?}");
    }
}
