//! The vision processes' settings, loaded and validated by the one configuration loader of the
//! graph (`remora_config::service::ServiceArgs::load`: the configuration file, the scenario's
//! `[config]` overrides, `--namespace`) and handed to Python as JSON: `{"config": <Config>,
//! "scenario": <Scenario> | null}`, every key present with its default. Python
//! (`remora_vision.config`) reads this and parses no TOML itself. No PyO3 here.

use remora_config::service::ServiceArgs;
use std::path::PathBuf;

/// The effective configuration (and scenario) as JSON, or the loader's error (naming the key
/// and the allowed range).
pub fn load_settings_json(
    config: Option<&str>,
    scenario: Option<&str>,
    namespace: Option<&str>,
) -> Result<String, String> {
    let args = ServiceArgs {
        config: config.map(PathBuf::from),
        scenario: scenario.map(PathBuf::from),
        namespace: namespace.map(str::to_string),
        ..ServiceArgs::default()
    };
    let setup = args.load()?;
    let out = serde_json::json!({ "config": setup.config, "scenario": setup.scenario });
    serde_json::to_string(&out).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> String {
        let dir =
            std::env::temp_dir().join(format!("remora-pyext-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    #[test]
    fn defaults_overrides_and_errors_come_from_the_rust_loader() {
        let v: serde_json::Value =
            serde_json::from_str(&load_settings_json(None, None, None).unwrap()).unwrap();
        assert_eq!(v["config"]["vision"]["render"]["supersample"], 2);
        assert!(v["scenario"].is_null());
        let c = file("v.toml", "[vision]\nlayout = \"nested\"\n");
        let v: serde_json::Value =
            serde_json::from_str(&load_settings_json(Some(&c), None, Some("ns1")).unwrap())
                .unwrap();
        assert_eq!(v["config"]["vision"]["layout"], "nested");
        assert_eq!(v["config"]["vehicle"]["namespace"], "ns1");
        // the same range as every other process: supersample in [1, 4]
        let bad = file("bad.toml", "[vision.render]\nsupersample = 9\n");
        let e = load_settings_json(Some(&bad), None, None).unwrap_err();
        assert!(e.contains("vision.render.supersample"), "{e}");
        let unknown = file("unknown.toml", "[vision]\nbogus = 1\n");
        assert!(
            load_settings_json(Some(&unknown), None, None)
                .unwrap_err()
                .contains("bogus")
        );
    }
}
