//! `remora`: the command line.
//!
//! ```text
//! remora sim --scenario FILE [--runs N] [--seed S] [--config FILE] [--threads T] [--json]
//! remora check-config FILE
//! ```

use anyhow::{Context, bail};
use remora::lockstep::{self, Setup};
use remora::report::CampaignReport;
use remora_config::{Config, Scenario};
use std::path::PathBuf;
use std::process::ExitCode;

const USAGE: &str = "usage:
  remora sim --scenario FILE [--runs N] [--seed S] [--config FILE] [--threads T] [--json]
      Lockstep Monte Carlo simulation: N runs (default 1) with seeds S, S+1, ... (default: the
      scenario's seed). Prints a table, or one JSON object with --json.
  remora sitl --scenario FILE [--config FILE] [--namespace NS] [--run-dir DIR]
              [--link-proxy SIM_PORT:BRIDGE_PORT] [--json]
      Real-time SITL: the whole process graph against the simulated autopilot, supervised by
      this process; ends with the landing report of one run. Exit 0 if it landed.
      --link-proxy: the simulated autopilot sends to 127.0.0.1:SIM_PORT, the bridge listens on
      127.0.0.1:BRIDGE_PORT; a proxy in between (tests/faults) forwards and checks the link.
  remora check-config FILE
      Validates a configuration file; prints every invalid key and exits non-zero.
  remora --version";

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("remora: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run() -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut parser = lexopt::Parser::from_env();
    let command = match parser.next()? {
        Some(Value(v)) => v.string()?,
        Some(Long("version")) => {
            println!("remora {}", env!("CARGO_PKG_VERSION"));
            return Ok(ExitCode::SUCCESS);
        }
        Some(Long("help")) | Some(Short('h')) | None => {
            println!("{USAGE}");
            return Ok(ExitCode::SUCCESS);
        }
        Some(other) => bail!("{}\n{USAGE}", other.unexpected()),
    };
    match command.as_str() {
        "sim" => sim(parser),
        "sitl" => sitl(parser),
        "check-config" => {
            let path: PathBuf = match parser.next()? {
                Some(Value(v)) => v.into(),
                _ => bail!("check-config needs a FILE\n{USAGE}"),
            };
            let config = Config::load(&path)?;
            println!(
                "{}: valid (namespace {:?})",
                path.display(),
                config.vehicle.namespace
            );
            Ok(ExitCode::SUCCESS)
        }
        other => bail!("unknown command {other:?}\n{USAGE}"),
    }
}

fn sim(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut scenario_path: Option<PathBuf> = None;
    let mut config_path: Option<PathBuf> = None;
    let mut runs: usize = 1;
    let mut seed: Option<u64> = None;
    let mut json = false;
    let mut threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    while let Some(arg) = parser.next()? {
        match arg {
            Long("scenario") => scenario_path = Some(parser.value()?.into()),
            Long("config") => config_path = Some(parser.value()?.into()),
            Long("runs") => runs = parser.value()?.parse().context("--runs")?,
            Long("seed") => seed = Some(parser.value()?.parse().context("--seed")?),
            Long("threads") => threads = parser.value()?.parse().context("--threads")?,
            Long("json") => json = true,
            other => bail!("{}\n{USAGE}", other.unexpected()),
        }
    }
    let Some(scenario_path) = scenario_path else {
        bail!("sim needs --scenario FILE\n{USAGE}")
    };
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let scenario = Scenario::load(&scenario_path)?;
    let base = match &config_path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let config = scenario.config_over(&base, &scenario_path.display().to_string())?;
    let seed = seed.unwrap_or(scenario.seed);
    let name = scenario.name.clone();
    let setup = Setup::new(scenario, config);
    let results = lockstep::campaign(&setup, seed, runs, threads)?;
    let report = CampaignReport::new(&name, seed, &results);
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}

fn sitl(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut opts = remora::sitl::SitlOptions {
        scenario: PathBuf::new(),
        config: None,
        namespace: None,
        run_dir: None,
        link_proxy: None,
    };
    let mut json = false;
    let mut scenario = None;
    while let Some(arg) = parser.next()? {
        match arg {
            Long("scenario") => scenario = Some(parser.value()?.into()),
            Long("config") => opts.config = Some(parser.value()?.into()),
            Long("namespace") => opts.namespace = Some(parser.value()?.string()?),
            Long("run-dir") => opts.run_dir = Some(parser.value()?.into()),
            Long("link-proxy") => {
                let v = parser.value()?.string()?;
                let ports = v
                    .split_once(':')
                    .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
                    .with_context(|| format!("--link-proxy SIM_PORT:BRIDGE_PORT (got {v:?})"))?;
                opts.link_proxy = Some(ports);
            }
            Long("json") => json = true,
            other => bail!("{}\n{USAGE}", other.unexpected()),
        }
    }
    let Some(scenario) = scenario else {
        bail!("sitl needs --scenario FILE\n{USAGE}")
    };
    opts.scenario = scenario;
    let result = remora::sitl::run(&opts)?;
    if json {
        println!("{}", serde_json::to_string(&result.to_json())?);
    } else {
        print!("{}", result.report.to_table());
        println!(
            "outcome {}  setpoint gap max {:.3} s",
            result.extra["outcome"], result.extra["setpoint_gap_max_s"]
        );
        println!("flight logs {}", result.extra["sitl"]["flight_logs"]);
    }
    Ok(if result.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
