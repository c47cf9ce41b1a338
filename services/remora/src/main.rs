//! `remora`: the command line.
//!
//! ```text
//! remora sim --scenario FILE [--runs N] [--seed S] [--config FILE] [--threads T] [--json]
//!            [--trace FILE]
//! remora envelope --scenario FILE [--runs N] [--out DIR] [--speeds LIST] [--turn-rates LIST]
//!                 [--winds LIST] [--seed S] [--config FILE] [--threads T]
//! remora report LOG [--scenario FILE] [--json] [--plots DIR]
//! remora check-config FILE
//! remora graph [--json]
//! remora deploy-files [--check] [DIR]
//! ```
//! Every command answers `--help`/`-h` (usage on stdout, exit 0); errors go to stderr with
//! exit status 2 (1: `sitl` did not land, `deploy-files --check` found a difference).

use anyhow::{Context, bail};
use remora::lockstep::{self, Setup};
use remora::report::CampaignReport;
use remora_config::{Config, Scenario};
use std::path::PathBuf;
use std::process::ExitCode;

const SIM_USAGE: &str =
    "  remora sim --scenario FILE [--runs N] [--seed S] [--config FILE] [--threads T] [--json]
             [--trace FILE]
      Lockstep Monte Carlo simulation: N runs (default 1) with seeds S, S+1, ... (default: the
      scenario's seed). Prints a table, or one JSON object with --json. --trace FILE also
      writes the first run's time series (Follower, Carrier truth, estimate, telemetry and
      marker fixes, supervisor phase) as JSON, for plots (services/remora/src/rendezvous_plot.py).";
const SITL_USAGE: &str =
    "  remora sitl --scenario FILE [--config FILE] [--namespace NS] [--run-dir DIR]
              [--link-proxy SIM_PORT:BRIDGE_PORT] [--viewer IP:PORT]
              [--autopilot builtin|ardupilot] [--json]
      Real-time SITL: the whole process graph against the simulated autopilot, supervised by
      this process; ends with the landing report of one run. Exit 0 if it landed.
      --autopilot ardupilot: ArduCopter SITL (scripts/ardupilot-sitl finds it) flies the
      Follower and its ship (SIM_SHIP_*) is the Carrier, on the scenario's circle (default:
      builtin, remora's PX4-like simulator).
      --link-proxy: the simulated autopilot sends to 127.0.0.1:SIM_PORT, the bridge listens on
      127.0.0.1:BRIDGE_PORT; a proxy in between (tests/faults) forwards and checks the link.
      --viewer: also run remora-viewer, the live Foxglove WebSocket view, on IP:PORT
      (e.g. 127.0.0.1:8765; open it in Foxglove: Open connection, Foxglove WebSocket).";
const ENVELOPE_USAGE: &str =
    "  remora envelope --scenario FILE [--runs N] [--out DIR] [--speeds LIST] [--turn-rates LIST]
                  [--winds LIST] [--seed S] [--config FILE] [--threads T]
      The landing envelope around a scenario: lockstep campaigns of N runs (default 20) per
      cell of Carrier speed (m/s, default 0,0.25,...,1.5) x turn rate (rad/s, default
      0,0.2,...,0.8: 0 = straight, else a circle of radius speed/turn rate) x mean wind (m/s^2,
      default the scenario's); LIST = comma-separated values. Writes DIR/envelope.json and the
      heat map DIR/envelope.png (default DIR: envelope-<scenario name>).";
const REPORT_USAGE: &str = "  remora report LOG [--scenario FILE] [--json] [--plots DIR]
      One flight from its flight log (MCAP): landing metrics (within the scenario's duration if
      given), the latency chain (per hop and end to end), loop jitter; --plots DIR draws the
      PNG figures with matplotlib from the project's .venv (or $REMORA_PYTHON).";
const CHECK_CONFIG_USAGE: &str = "  remora check-config FILE
      Validates a configuration file; prints every invalid key and exits non-zero.";
const GRAPH_USAGE: &str = "  remora graph [--json]
      The process graph (shared/config/src/graph.rs): the vehicle's processes (the systemd
      units) and the SITL ones, as JSON.";
const DEPLOY_FILES_USAGE: &str = "  remora deploy-files [--check] [DIR]
      Writes the files generated from the process graph and the configuration defaults into
      DIR (default: deploy): the systemd units, their real-time drop-ins, remora.target,
      remora.toml and the generated block of install.sh. --check writes nothing: it lists the
      files that differ from what it would write and exits 1 if any does.";

fn usage() -> String {
    format!(
        "remora: the vision-landing graph's command line\nusage:\n{SIM_USAGE}\n{SITL_USAGE}\n\
         {ENVELOPE_USAGE}\n{REPORT_USAGE}\n{CHECK_CONFIG_USAGE}\n{GRAPH_USAGE}\n{DEPLOY_FILES_USAGE}\n  \
         remora --version\n  remora COMMAND --help"
    )
}

/// `--help` / `-h` of a subcommand: its usage on stdout, exit 0.
fn help(text: &str) -> anyhow::Result<ExitCode> {
    println!("usage:\n{text}");
    Ok(ExitCode::SUCCESS)
}

/// The error of an unexpected argument, with the subcommand's usage.
fn unexpected(arg: lexopt::Arg, text: &str) -> anyhow::Error {
    anyhow::anyhow!("{}\nusage:\n{text}", arg.unexpected())
}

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
        Some(Long("help")) | Some(Short('h')) => {
            println!("{}", usage());
            return Ok(ExitCode::SUCCESS);
        }
        None => bail!("a COMMAND is needed\n{}", usage()),
        Some(other) => bail!("{}\n{}", other.unexpected(), usage()),
    };
    match command.as_str() {
        "sim" => sim(parser),
        "envelope" => envelope(parser),
        "sitl" => sitl(parser),
        "graph" => graph(parser),
        "report" => report(parser),
        "deploy-files" => deploy_files(parser),
        "check-config" => {
            let path: PathBuf = match parser.next()? {
                Some(Value(v)) => v.into(),
                Some(Long("help") | Short('h')) => return help(CHECK_CONFIG_USAGE),
                Some(other) => return Err(unexpected(other, CHECK_CONFIG_USAGE)),
                None => bail!("check-config needs a FILE\nusage:\n{CHECK_CONFIG_USAGE}"),
            };
            if let Some(extra) = parser.next()? {
                return Err(unexpected(extra, CHECK_CONFIG_USAGE));
            }
            let config = Config::load(&path)?;
            println!(
                "{}: valid (namespace {:?})",
                path.display(),
                config.vehicle.namespace
            );
            Ok(ExitCode::SUCCESS)
        }
        other => bail!("unknown command {other:?}\n{}", usage()),
    }
}

/// The options `sim` and `envelope` share: which scenario, over which configuration, how many
/// runs from which seed, on how many threads.
struct CampaignArgs {
    scenario_path: Option<PathBuf>,
    config_path: Option<PathBuf>,
    runs: usize,
    seed: Option<u64>,
    threads: usize,
}

impl CampaignArgs {
    fn new(runs: usize) -> Self {
        Self {
            scenario_path: None,
            config_path: None,
            runs,
            seed: None,
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        }
    }

    /// Takes the long option `--name` and its value if it is one of the shared options;
    /// false if it is not.
    fn take(&mut self, name: &str, parser: &mut lexopt::Parser) -> anyhow::Result<bool> {
        use lexopt::ValueExt;
        match name {
            "scenario" => self.scenario_path = Some(parser.value()?.into()),
            "config" => self.config_path = Some(parser.value()?.into()),
            "runs" => self.runs = parser.value()?.parse().context("--runs")?,
            "seed" => self.seed = Some(parser.value()?.parse().context("--seed")?),
            "threads" => self.threads = parser.value()?.parse().context("--threads")?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The scenario, its path and the base configuration (`--config`, else the defaults);
    /// refuses a missing `--scenario` or zero runs.
    fn load(&self, command: &str, usage: &str) -> anyhow::Result<(Scenario, PathBuf, Config)> {
        let Some(path) = self.scenario_path.clone() else {
            bail!("{command} needs --scenario FILE\nusage:\n{usage}")
        };
        if self.runs == 0 {
            bail!("--runs must be at least 1");
        }
        let scenario = Scenario::load(&path)?;
        let base = match &self.config_path {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        Ok((scenario, path, base))
    }
}

fn sim(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut args = CampaignArgs::new(1);
    let mut json = false;
    let mut trace_path: Option<PathBuf> = None;
    while let Some(arg) = parser.next()? {
        let name = match arg {
            Long("json") => {
                json = true;
                continue;
            }
            Long("trace") => {
                trace_path = Some(parser.value()?.into());
                continue;
            }
            Long("help") | Short('h') => return help(SIM_USAGE),
            Long(name) => name.to_string(),
            other => return Err(unexpected(other, SIM_USAGE)),
        };
        if !args.take(&name, &mut parser)? {
            return Err(unexpected(Long(&name), SIM_USAGE));
        }
    }
    let (scenario, scenario_path, base) = args.load("sim", SIM_USAGE)?;
    let config = scenario.config_over(&base, &scenario_path.display().to_string())?;
    let seed = args.seed.unwrap_or(scenario.seed);
    let name = scenario.name.clone();
    let setup = Setup::new(scenario, config);
    let results = lockstep::campaign(&setup, seed, args.runs, args.threads)?;
    if let Some(path) = &trace_path {
        let (_, trace) = lockstep::run_traced(&setup, seed)?;
        std::fs::write(path, serde_json::to_string(&trace)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let report = CampaignReport::new(&name, seed, &results);
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.to_table());
    }
    Ok(ExitCode::SUCCESS)
}

/// Comma-separated numbers of option `name`.
fn number_list(name: &str, text: &str) -> anyhow::Result<Vec<f64>> {
    text.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .with_context(|| format!("{name}: {v:?} is not a number (comma-separated list)"))
        })
        .collect()
}

fn envelope(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut args = CampaignArgs::new(20);
    let mut out: Option<PathBuf> = None;
    let (mut speeds, mut turns, mut winds) = (None, None, None);
    while let Some(arg) = parser.next()? {
        let name = match arg {
            Long("help") | Short('h') => return help(ENVELOPE_USAGE),
            Long(name) => name.to_string(),
            other => return Err(unexpected(other, ENVELOPE_USAGE)),
        };
        if args.take(&name, &mut parser)? {
            continue;
        }
        match name.as_str() {
            "out" => out = Some(parser.value()?.into()),
            "speeds" => speeds = Some(number_list("--speeds", &parser.value()?.string()?)?),
            "turn-rates" => turns = Some(number_list("--turn-rates", &parser.value()?.string()?)?),
            "winds" => winds = Some(number_list("--winds", &parser.value()?.string()?)?),
            _ => return Err(unexpected(Long(&name), ENVELOPE_USAGE)),
        }
    }
    let (scenario, scenario_path, base) = args.load("envelope", ENVELOPE_USAGE)?;
    let (runs, threads) = (args.runs, args.threads);
    let mut axes = remora::envelope::Axes::around(&scenario);
    axes.speed_m_s = speeds.unwrap_or(axes.speed_m_s);
    axes.turn_rate_rad_s = turns.unwrap_or(axes.turn_rate_rad_s);
    axes.wind_m_s2 = winds.unwrap_or(axes.wind_m_s2);
    let seed = args.seed.unwrap_or(scenario.seed);
    let dir = out.unwrap_or_else(|| PathBuf::from(format!("envelope-{}", scenario.name)));
    let origin = scenario_path.display().to_string();
    let map = remora::envelope::sweep(&scenario, &base, &origin, &axes, seed, runs, threads)?;
    for c in &map.cells {
        println!(
            "speed {:>5} m/s  turn {:>5} rad/s  wind {:>5} m/s^2  success {:.2}  ttl {}  touchdown p95 {}",
            c.speed_m_s,
            c.turn_rate_rad_s,
            c.wind_m_s2,
            c.success_rate,
            c.ttl_s_median.map_or("-".into(), |t| format!("{t:.2} s")),
            c.touchdown_p95_m
                .map_or("-".into(), |d| format!("{:.3} m", d)),
        );
    }
    for p in remora::envelope::write(&map, &dir, &remora::flight::venv_python())? {
        println!("wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn report(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut log_path: Option<PathBuf> = None;
    let mut scenario_path: Option<PathBuf> = None;
    let mut plots: Option<PathBuf> = None;
    let mut json = false;
    while let Some(arg) = parser.next()? {
        match arg {
            Value(v) if log_path.is_none() => log_path = Some(v.into()),
            Long("scenario") => scenario_path = Some(parser.value()?.into()),
            Long("plots") => plots = Some(parser.value()?.into()),
            Long("json") => json = true,
            Long("help") | Short('h') => return help(REPORT_USAGE),
            other => return Err(unexpected(other, REPORT_USAGE)),
        }
    }
    let Some(log_path) = log_path else {
        bail!("report needs a flight LOG\nusage:\n{REPORT_USAGE}")
    };
    let (duration_s, estimator_period_s) = match &scenario_path {
        Some(p) => {
            let scenario = Scenario::load(p)?;
            let config = scenario.config_over(&Config::default(), &p.display().to_string())?;
            (scenario.duration_s, 1.0 / config.estimator.rate_hz)
        }
        None => (f64::INFINITY, 1.0 / Config::default().estimator.rate_hz),
    };
    let log = remora_recorder::FlightLog::open(&log_path)
        .with_context(|| format!("reading {}", log_path.display()))?;
    let flight = remora::flight::FlightReport::from_log(&log, duration_s, estimator_period_s)?;
    let written = match &plots {
        Some(dir) => flight.plot(dir, &remora::flight::venv_python())?,
        None => Vec::new(),
    };
    if json {
        let mut v = flight.to_json();
        v["log"] = serde_json::json!(log_path);
        v["plots"] = serde_json::json!(written);
        println!("{}", serde_json::to_string(&v)?);
    } else {
        let m = &flight.metrics;
        println!(
            "{}: {:?}  ttl {}  final in-plane {}  touchdown offset {}  mode switches {}",
            log_path.display(),
            m.outcome,
            m.ttl_s.map_or("-".into(), |t| format!("{t:.2} s")),
            m.final_inplane_error_m
                .map_or("-".into(), |e| format!("{:.1} mm", e * 1e3)),
            m.touchdown_offset_m
                .map_or("-".into(), |e| format!("{:.1} mm", e * 1e3)),
            m.mode_switches
        );
        print!("{}", flight.latency.to_table());
        for p in &written {
            println!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The latency, jitter and CPU lines of a SITL report's `extra`.
fn print_profile(extra: &serde_json::Value) {
    let d =
        |v: &serde_json::Value| format!("p50 {} p99 {} max {} µs", v["p50"], v["p99"], v["max"]);
    let l = &extra["latency_us"];
    println!("latency state_to_wire   {}", d(&l["state_to_wire"]));
    println!("latency capture_to_wire {}", d(&l["capture_to_wire"]));
    if let Some(stages) = l["stages"].as_object() {
        for (stage, h) in stages {
            println!("  stage {stage:<18} {}", d(h));
        }
    }
    if let Some(j) = extra["jitter"].as_object() {
        for (k, v) in j {
            println!(
                "jitter {k:<8} period {}; |period - median| {}",
                d(&v["period_us"]),
                d(&v["jitter_us"])
            );
        }
    }
    println!(
        "cpu graph {}% of one core (simulator {}%): {}",
        extra["cpu"]["graph_percent"],
        extra["cpu"]["simulator_percent"],
        extra["cpu"]["per_process"]
    );
}

fn sitl(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut opts = remora::sitl::SitlOptions {
        scenario: PathBuf::new(),
        config: None,
        namespace: None,
        run_dir: None,
        link_proxy: None,
        viewer: None,
        ardupilot: false,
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
            Long("autopilot") => {
                let v = parser.value()?.string()?;
                opts.ardupilot = match v.as_str() {
                    "builtin" => false,
                    "ardupilot" => true,
                    _ => bail!("--autopilot: must be \"builtin\" or \"ardupilot\" (got {v:?})"),
                };
            }
            Long("viewer") => {
                let v = parser.value()?.string()?;
                v.parse::<std::net::SocketAddr>()
                    .with_context(|| format!("--viewer IP:PORT (got {v:?})"))?;
                opts.viewer = Some(v);
            }
            Long("json") => json = true,
            Long("help") | Short('h') => return help(SITL_USAGE),
            other => return Err(unexpected(other, SITL_USAGE)),
        }
    }
    let Some(scenario) = scenario else {
        bail!("sitl needs --scenario FILE\nusage:\n{SITL_USAGE}")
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
        print_profile(&result.extra);
    }
    Ok(if result.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `remora graph [--json]`: the process table as JSON (the deploy tests read the units' names
/// and dependencies against it). JSON is the only format; `--json` is accepted for clarity.
fn graph(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use remora_config::graph::{self, ProcessSpec};
    while let Some(arg) = parser.next()? {
        match arg {
            lexopt::Arg::Long("json") => {}
            lexopt::Arg::Long("help") | lexopt::Arg::Short('h') => return help(GRAPH_USAGE),
            other => return Err(unexpected(other, GRAPH_USAGE)),
        }
    }
    let list = |ps: Vec<ProcessSpec>| -> Vec<serde_json::Value> {
        ps.iter()
            .map(|p| {
                serde_json::json!({
                    "name": p.name, "binary": p.binary,
                    "runtime": format!("{:?}", p.runtime).to_lowercase(),
                    "role": format!("{:?}", p.role), "inputs": p.input_topics().collect::<Vec<_>>(),
                    "outputs": p.output_topics().collect::<Vec<_>>(),
                    "after": p.after, "rate_hz": p.rate_hz,
                    "realtime_priority": p.realtime_priority, "watchdog_s": p.watchdog_s,
                    "summary": p.summary,
                })
            })
            .collect()
    };
    let out = serde_json::json!({
        "vehicle": list(graph::vehicle_processes()),
        "vehicle_optional": list(graph::optional_vehicle_processes()),
        "sitl": list(graph::sitl_processes(false)),
        "sitl_render": list(graph::sitl_processes(true)),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}

/// `remora deploy-files [--check] [DIR]`: the files generated from the graph and the defaults
/// (`remora_config::deploy`), written into DIR or compared with it.
fn deploy_files(mut parser: lexopt::Parser) -> anyhow::Result<ExitCode> {
    use lexopt::prelude::*;
    let mut dir = PathBuf::from("deploy");
    let mut check = false;
    while let Some(arg) = parser.next()? {
        match arg {
            Long("check") => check = true,
            Value(v) => dir = v.into(),
            Long("help") | Short('h') => return help(DEPLOY_FILES_USAGE),
            other => return Err(unexpected(other, DEPLOY_FILES_USAGE)),
        }
    }
    let install_path = dir.join("install.sh");
    let install = std::fs::read_to_string(&install_path)
        .with_context(|| format!("reading {}", install_path.display()))?;
    let files = remora_config::deploy::generated_files(&install).map_err(anyhow::Error::msg)?;
    let mut differ = 0;
    for f in &files {
        let path = dir.join(&f.path);
        let same = std::fs::read_to_string(&path).is_ok_and(|t| t == f.text);
        if check {
            if !same {
                println!("differs: {}", path.display());
                differ += 1;
            }
        } else if !same {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            std::fs::write(&path, &f.text)
                .with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
        }
    }
    if check && differ > 0 {
        eprintln!(
            "remora: {differ} generated file(s) differ: run `remora deploy-files {}`",
            dir.display()
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
