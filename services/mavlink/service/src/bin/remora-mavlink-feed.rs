//! remora-mavlink-feed: a test helper that plays the rest of the graph for `remora-mavlink`
//! over iceoryx2: it publishes a scripted RateThrustCommand stream and SupervisorCommand at
//! 20 Hz on a namespace, and (with `--watch`) prints what the bridge publishes as JSON lines.
//!
//! | reads | writes |
//! |---|---|
//! | `follower_state`, `autopilot_status`, `carrier_telemetry` (with `--watch`) | `rate_thrust` (scripted), `supervisor_command` (20 Hz, unless `--supervisor none`); stdout: one JSON line per watched sample, `{"topic": ..., "sample": {...}}`, and a last line `{"done": true, ...}` |
//!
//! ```text
//! remora-mavlink-feed --namespace t1 --duration-s 3 --rate-hz 200 --rate-flu 0,0,0.5 \
//!     --thrust-specific 9.81 --supervisor offboard --land-at-s 1.5 --watch
//! ```
//!
//! Script (times in s from the start): commands in [`--command-start-s`, `--command-stop-s`)
//! at `--rate-hz`, body rate `--rate-flu x,y,z` (rad/s, FLU), `--thrust-specific` (m/s²),
//! mode Approach, Land from `--land-at-s`; `--stale-by-s`: stamps that much in the past;
//! `--nan-every N`: every N-th command has a NaN roll rate; `--quiet`: commands published
//! without waking the bridge (a lost notification, every time). Supervisor: `--supervisor
//! none|standby|offboard|hold|abort|hand_back` (state and flags as the supervisor would send
//! them), until `--supervisor-stop-s`. Paced by a WaitSet (no sleeping loop); stops at
//! `--duration-s` or on SIGINT/SIGTERM, exit 0.

use anyhow::{Result, bail};
use remora_bus::{Bus, SubscriberOptions, WaitSet, now_ns};
use remora_core::Vec3;
use remora_msgs::{
    AutopilotStatus, CarrierTelemetry, FollowerState, GuidanceMode, Header, RateThrustCommand,
    SupervisorCommand, SupervisorState,
};
use std::time::Duration;

const USAGE: &str = "\
remora-mavlink-feed: test helper playing the graph for remora-mavlink over iceoryx2
usage: remora-mavlink-feed --namespace NS [--duration-s S] [--rate-hz HZ]
         [--command-start-s S] [--command-stop-s S] [--rate-flu X,Y,Z] [--thrust-specific A]
         [--land-at-s S] [--stale-by-s S] [--nan-every N] [--quiet]
         [--supervisor none|standby|offboard|hold|abort|hand_back] [--supervisor-stop-s S]
         [--watch] [--version] [--help]
  publishes a scripted rate_thrust stream (body rate FLU, rad/s; specific thrust, m/s^2) and
  supervisor_command at 20 Hz; --watch prints follower_state / autopilot_status /
  carrier_telemetry as JSON lines; --quiet publishes the commands without waking the bridge";

struct Script {
    namespace: String,
    duration_s: f64,
    rate_hz: f64,
    command_start_s: f64,
    command_stop_s: f64,
    rate_flu: Vec3,
    thrust_specific: f64,
    land_at_s: f64,
    stale_by_s: f64,
    nan_every: u64,
    supervisor: Option<SupervisorState>,
    supervisor_stop_s: f64,
    watch: bool,
    /// Commands published without a notification (`--quiet`).
    quiet: bool,
}

fn parse_vec3(s: &str) -> Result<Vec3> {
    remora_core::math::parse_vec3(s).map_err(|e| anyhow::anyhow!("--rate-flu {e}"))
}

fn parse_args() -> Result<Script> {
    use lexopt::prelude::*;
    let mut s = Script {
        namespace: String::new(),
        duration_s: 3.0,
        rate_hz: 200.0,
        command_start_s: 0.0,
        command_stop_s: f64::INFINITY,
        rate_flu: Vec3::zeros(),
        thrust_specific: remora_core::GRAVITY_M_S2,
        land_at_s: f64::INFINITY,
        stale_by_s: 0.0,
        nan_every: 0,
        supervisor: None,
        supervisor_stop_s: f64::INFINITY,
        watch: false,
        quiet: false,
    };
    let mut p = lexopt::Parser::from_env();
    while let Some(arg) = p.next()? {
        match arg {
            Long("namespace") => s.namespace = p.value()?.string()?,
            Long("duration-s") => s.duration_s = p.value()?.parse()?,
            Long("rate-hz") => s.rate_hz = p.value()?.parse()?,
            Long("command-start-s") => s.command_start_s = p.value()?.parse()?,
            Long("command-stop-s") => s.command_stop_s = p.value()?.parse()?,
            Long("rate-flu") => s.rate_flu = parse_vec3(&p.value()?.string()?)?,
            Long("thrust-specific") => s.thrust_specific = p.value()?.parse()?,
            Long("land-at-s") => s.land_at_s = p.value()?.parse()?,
            Long("stale-by-s") => s.stale_by_s = p.value()?.parse()?,
            Long("nan-every") => s.nan_every = p.value()?.parse()?,
            Long("supervisor-stop-s") => s.supervisor_stop_s = p.value()?.parse()?,
            Long("supervisor") => {
                s.supervisor = match p.value()?.string()?.as_str() {
                    "none" => None,
                    "standby" => Some(SupervisorState::Standby),
                    "offboard" => Some(SupervisorState::Offboard),
                    "hold" => Some(SupervisorState::Hold),
                    "abort" => Some(SupervisorState::Abort),
                    "hand_back" => Some(SupervisorState::HandBack),
                    other => bail!(
                        "--supervisor must be none, standby, offboard, hold, abort or hand_back (got {other:?})"
                    ),
                }
            }
            Long("watch") => s.watch = true,
            Long("quiet") => s.quiet = true,
            Long("help") | Short('h') => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            Long("version") => {
                println!("remora-mavlink-feed {}", env!("CARGO_PKG_VERSION"));
                std::process::exit(0);
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    if s.namespace.is_empty() {
        bail!("--namespace NS is required");
    }
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0) {
        bail!("--rate-hz must be > 0 (got {})", s.rate_hz);
    }
    Ok(s)
}

fn supervisor_command(state: SupervisorState, now: u64) -> SupervisorCommand {
    use SupervisorState::*;
    let request_offboard = matches!(state, Offboard | Hold | Abort);
    SupervisorCommand::new(
        Header::stamped(now, 0),
        state,
        request_offboard,
        matches!(state, Hold | Abort),
        state == Abort,
        1.5,
    )
}

fn main() -> Result<()> {
    let s = parse_args()?;
    let bus = Bus::open(&s.namespace, "mavlink-feed")?;
    let mut commands = bus.publisher::<RateThrustCommand>()?;
    let mut supervisor = bus.publisher::<SupervisorCommand>()?;
    let states = bus.subscriber::<FollowerState>(SubscriberOptions::lossless(64))?;
    let statuses = bus.subscriber::<AutopilotStatus>(SubscriberOptions::lossless(64))?;
    let telemetry = bus.subscriber::<CarrierTelemetry>(SubscriberOptions::lossless(64))?;
    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    let on_command = waiter.every(Duration::from_secs_f64(1.0 / s.rate_hz))?;
    let on_supervisor = waiter.every(Duration::from_millis(50))?;
    let on_state = waiter.attach(&states)?;
    let on_status = waiter.attach(&statuses)?;
    let on_telemetry = waiter.attach(&telemetry)?;
    eprintln!("remora-mavlink-feed: ready: namespace {:?}", s.namespace);

    let start = now_ns();
    let at = |t: f64| start.saturating_add((t.max(0.0) * 1e9) as u64);
    let (cmd_start, cmd_stop, land_at) =
        (at(s.command_start_s), at(s.command_stop_s), at(s.land_at_s));
    let (end, sup_stop) = (at(s.duration_s), at(s.supervisor_stop_s));
    let stale_ns = (s.stale_by_s * 1e9) as u64;
    let (mut n_commands, mut n_supervisor) = (0u64, 0u64);
    let print = |topic: &str, sample: serde_json::Value| {
        println!("{}", serde_json::json!({"topic": topic, "sample": sample}));
    };
    loop {
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        let now = now_ns();
        if now >= end {
            break;
        }
        if wake.fired(on_command) && now >= cmd_start && now < cmd_stop {
            n_commands += 1;
            let mut rate = s.rate_flu;
            if s.nan_every > 0 && n_commands.is_multiple_of(s.nan_every) {
                rate.x = f64::NAN;
            }
            let mode = if now >= land_at {
                GuidanceMode::Land
            } else {
                GuidanceMode::Approach
            };
            let stamp = now.saturating_sub(stale_ns);
            let command =
                RateThrustCommand::new(Header::stamped(stamp, 0), mode, &rate, s.thrust_specific);
            if s.quiet {
                commands.publish_quietly(command)?;
            } else {
                commands.publish(command)?;
            }
        }
        if wake.fired(on_supervisor)
            && now < sup_stop
            && let Some(state) = s.supervisor
        {
            n_supervisor += 1;
            supervisor.publish(supervisor_command(state, now))?;
        }
        if s.watch {
            if wake.fired(on_state) {
                while let Some(rx) = states.receive()? {
                    print("follower_state", serde_json::to_value(rx.sample)?);
                }
            }
            if wake.fired(on_status) {
                while let Some(rx) = statuses.receive()? {
                    print("autopilot_status", serde_json::to_value(rx.sample)?);
                }
            }
            if wake.fired(on_telemetry) {
                while let Some(rx) = telemetry.receive()? {
                    print("carrier_telemetry", serde_json::to_value(rx.sample)?);
                }
            }
        } else {
            while states.receive()?.is_some() {}
            while statuses.receive()?.is_some() {}
            while telemetry.receive()?.is_some() {}
        }
    }
    println!(
        "{}",
        serde_json::json!({"done": true, "commands_published": n_commands, "supervisor_published": n_supervisor})
    );
    drop(waiter);
    drop((commands, supervisor, states, statuses, telemetry));
    drop(bus);
    Ok(())
}
