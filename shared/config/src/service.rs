//! The command line every service binary shares:
//!
//! ```text
//! remora-<name> [--config FILE] [--scenario FILE] [--namespace NS] [--check-config]
//!               [--version] [--help]
//! ```
//! `--config`: the graph configuration (default: the built-in defaults). `--scenario`: a scenario
//! whose `[config]` overrides are merged over it (SITL), and which the simulated processes fly.
//! `--namespace` overrides `vehicle.namespace`. `--check-config` validates and exits.
//! `--help`/`-h` prints the usage (what the process reads and writes, from [`crate::graph`]) on
//! stdout and exits 0; a bad argument prints the error and the usage on stderr and exits 2.

use crate::{Config, Scenario};
use std::fmt::Display;
use std::path::PathBuf;
use std::process::ExitCode;

/// Parsed service arguments.
#[derive(Debug, Clone, Default)]
pub struct ServiceArgs {
    pub config: Option<PathBuf>,
    pub scenario: Option<PathBuf>,
    pub namespace: Option<String>,
    pub check_config: bool,
    pub version: bool,
    pub help: bool,
    /// Arguments the service defines itself (`--output FILE` of the recorder, ...), in order.
    pub extra: Vec<(String, String)>,
}

/// What a service runs with.
#[derive(Debug, Clone)]
pub struct ServiceSetup {
    pub config: Config,
    pub scenario: Option<Scenario>,
}

impl ServiceArgs {
    /// Parses `std::env::args`; `extra` are the `--key VALUE` options the service accepts
    /// beyond the common ones.
    pub fn from_env(extra: &[ExtraOption]) -> Result<Self, String> {
        Self::parse(std::env::args_os().skip(1), extra)
    }

    pub fn parse(
        args: impl IntoIterator<Item = std::ffi::OsString>,
        extra: &[ExtraOption],
    ) -> Result<Self, String> {
        use lexopt::prelude::*;
        let mut out = ServiceArgs::default();
        let mut parser = lexopt::Parser::from_args(args);
        let value = |p: &mut lexopt::Parser| -> Result<String, String> {
            p.value()
                .map_err(|e| e.to_string())?
                .into_string()
                .map_err(|v| format!("not UTF-8: {v:?}"))
        };
        while let Some(arg) = parser.next().map_err(|e| e.to_string())? {
            match arg {
                Long("config") => out.config = Some(value(&mut parser)?.into()),
                Long("scenario") => out.scenario = Some(value(&mut parser)?.into()),
                Long("namespace") => out.namespace = Some(value(&mut parser)?),
                Long("check-config") => out.check_config = true,
                Long("version") => out.version = true,
                Long("help") | Short('h') => out.help = true,
                Long(key) if extra.iter().any(|o| o.key == key) => {
                    let key = key.to_string();
                    out.extra.push((key, value(&mut parser)?));
                }
                other => return Err(other.unexpected().to_string()),
            }
        }
        Ok(out)
    }

    /// The value of an extra option.
    pub fn extra(&self, key: &str) -> Option<&str> {
        self.extra
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Loads and validates the configuration (and the scenario, with its overrides).
    pub fn load(&self) -> Result<ServiceSetup, String> {
        let base = match &self.config {
            Some(p) => Config::load(p).map_err(|e| e.to_string())?,
            None => Config::default(),
        };
        let (mut config, scenario) = match &self.scenario {
            Some(p) => {
                let s = Scenario::load(p).map_err(|e| e.to_string())?;
                (
                    s.config_over(&base, &p.display().to_string())
                        .map_err(|e| e.to_string())?,
                    Some(s),
                )
            }
            None => (base, None),
        };
        if let Some(ns) = &self.namespace {
            config.vehicle.namespace = ns.clone();
            config.validate().map_err(|e| format!("--namespace: {e}"))?;
        }
        Ok(ServiceSetup { config, scenario })
    }
}

/// An option a service accepts beyond the common ones: `--<key> <VALUE>`.
#[derive(Debug, Clone, Copy)]
pub struct ExtraOption {
    pub key: &'static str,
    /// The value's placeholder in the usage (`FILE`, `all|odometry|pair`).
    pub value: &'static str,
    pub help: &'static str,
}

/// The usage of service binary `name`: what it is and what it reads and writes (its entry of
/// [`crate::graph`]), then the common options and `extra`.
pub fn usage(name: &str, extra: &[ExtraOption]) -> String {
    use std::fmt::Write;
    let mut u = String::new();
    if let Some(p) = crate::graph::by_binary(name) {
        let list = |t: Vec<&str>| {
            if t.is_empty() {
                "-".to_string()
            } else {
                t.join(", ")
            }
        };
        let _ = writeln!(u, "{name}: {}", p.summary);
        let _ = writeln!(u, "  reads  {}", list(p.input_topics().collect()));
        let _ = writeln!(u, "  writes {}", list(p.output_topics().collect()));
    }
    let _ = write!(
        u,
        "usage: {name} [--config FILE] [--scenario FILE] [--namespace NS] [--check-config] [--version] [--help]"
    );
    for o in extra {
        let _ = write!(u, " [--{} {}]", o.key, o.value);
    }
    u.push_str(
        "
  --config FILE      the graph configuration (TOML); default: the built-in defaults
  --scenario FILE    a scenario: its [config] overrides are merged over the configuration
  --namespace NS     overrides vehicle.namespace (services are remora/<NS>/<topic>)
  --check-config     validate the configuration, print one line and exit
  --version          print the version and exit
  -h, --help         print this help and exit",
    );
    for o in extra {
        let _ = write!(
            u,
            "\n  --{:<16} {}",
            format!("{} {}", o.key, o.value),
            o.help
        );
    }
    u
}

/// The standard start of a service `main`: parse, answer `--help` / `--version` /
/// `--check-config`, load. Returns `None` when the process should exit 0 now; exits with status
/// 2 and a message naming the problem (on stderr) on bad arguments or configuration.
pub fn start(name: &str, extra: &[ExtraOption]) -> Option<(ServiceArgs, ServiceSetup)> {
    let fail = |msg: String| -> ! {
        eprintln!("{name}: error: {msg}");
        std::process::exit(2)
    };
    let args = ServiceArgs::from_env(extra)
        .unwrap_or_else(|e| fail(format!("{e}\n{}", usage(name, extra))));
    if args.help {
        println!("{}", usage(name, extra));
        return None;
    }
    if args.version {
        println!("{name} {}", env!("CARGO_PKG_VERSION"));
        return None;
    }
    let setup = args.load().unwrap_or_else(|e| fail(e));
    if args.check_config {
        println!(
            "{name}: configuration valid (namespace {:?})",
            setup.config.vehicle.namespace
        );
        return None;
    }
    Some((args, setup))
}

/// The standard end of a service `main`: `<name>: stopped` and status 0 after a clean stop
/// (SIGINT/SIGTERM), `<name>: error: …` with the whole cause chain (`{:#}`) and status 1 on an
/// error of the running service.
pub fn finish<E: Display>(name: &str, result: Result<(), E>) -> ExitCode {
    match result {
        Ok(()) => {
            eprintln!("{name}: stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// [`start`], then `run` with the configuration, then [`finish`]: the whole `main` of a
/// service that needs nothing but its configuration.
pub fn main<E: Display>(name: &str, run: impl FnOnce(&Config) -> Result<(), E>) -> ExitCode {
    let Some((_args, setup)) = start(name, &[]) else {
        return ExitCode::SUCCESS;
    };
    finish(name, run(&setup.config))
}

#[cfg(test)]
mod tests {
    use super::*;

    const OUTPUT: ExtraOption = ExtraOption {
        key: "output",
        value: "FILE",
        help: "where to write",
    };

    fn parse(args: &[&str]) -> Result<ServiceArgs, String> {
        ServiceArgs::parse(args.iter().map(std::ffi::OsString::from), &[OUTPUT])
    }

    #[test]
    fn common_and_extra_options() {
        let a = parse(&[
            "--config",
            "c.toml",
            "--namespace",
            "t1",
            "--output",
            "x.mcap",
        ])
        .unwrap();
        assert_eq!(a.config.as_deref(), Some(std::path::Path::new("c.toml")));
        assert_eq!(a.namespace.as_deref(), Some("t1"));
        assert_eq!(a.extra("output"), Some("x.mcap"));
        assert!(parse(&["--bogus"]).unwrap_err().contains("bogus"));
        assert!(parse(&["-h"]).unwrap().help);
        assert!(parse(&["--help"]).unwrap().help);
    }

    #[test]
    fn the_usage_names_the_ports_and_every_option() {
        let u = usage("remora-recorder", &[OUTPUT]);
        assert!(u.starts_with("remora-recorder: "), "{u}");
        assert!(u.contains("reads  follower_state"), "{u}");
        assert!(
            u.contains("[--output FILE]") && u.contains("--output FILE"),
            "{u}"
        );
        for key in [
            "--config",
            "--scenario",
            "--namespace",
            "--check-config",
            "--version",
        ] {
            assert!(u.contains(key), "{key}: {u}");
        }
    }

    #[test]
    fn a_bad_namespace_is_refused_with_the_key() {
        let a = parse(&["--namespace", "Bad NS"]).unwrap();
        assert!(a.load().unwrap_err().contains("vehicle.namespace"));
    }
}
