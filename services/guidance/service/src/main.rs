//! remora-guidance: the outer loop (position layer and landing automaton, docs/control.md) as a
//! process of the graph.
//!
//! Ports (`graph::GUIDANCE`, opened from it: buffering and age limits are there):
//!
//! | dir | topic | type | rate | use |
//! |---|---|---|---|---|
//! | in | `carrier_estimate` | CarrierEstimate | 100 Hz + per fusion | the newest; a fusion's estimate wakes the loop (the ticks' predictions come quietly) |
//! | in | `follower_state` | FollowerState | ≈200 Hz | the newest, polled |
//! | in | `supervisor_command` | SupervisorCommand | 20 Hz | the newest, polled |
//! | out | `velocity_reference` | VelocityReference | `guidance.rate_hz` ticks (50 Hz) + one per new capture | stamp = Follower state's, origin = estimate's; a new capture's wakes the listeners (control), a tick's is published quietly |
//!
//! A step runs on every tick and, at once, on an estimate carrying a capture not yet used (the
//! estimator publishes right after each fusion): a new camera measurement reaches the
//! reference without waiting up to one tick (20 ms at 50 Hz). The law takes no dt, so the extra
//! steps change nothing but the age of the information behind the reference.
//!
//! Publishes only while the supervisor command is fresh and says Standby/Offboard/Hold/Abort and
//! the Follower state is fresh (`remora_guidance_service::decide`): the position layer on a
//! fresh tracking or coasting estimate; without one (the Carrier not yet in view, a stale or
//! lost estimate) a position hold, u_v = 0, so the setpoint stream never stops while the
//! supervisor decides. Hold (state Hold or `hold_descent`) → `Guidance::hold()`, else
//! `release()`; abort → a climb to `safe_height_m` above the last known deck, then u_v = 0.
//!
//! stderr: one `ready` line once the ports are open, then decision changes, mode changes and a
//! rejection summary at most every 5 s. Exit 0 on SIGINT/SIGTERM (ports dropped), 1 on a bus
//! error, 2 on bad arguments or configuration.

use anyhow::{Context, Result};
use remora_bus::{Bus, RejectionLog, WaitSet, now_ns};
use remora_config::{Config, graph, ports::Ports, service};
use remora_guidance_service::{Decision, GuidanceService, Latest};
use remora_msgs::topic;
use std::process::ExitCode;
use std::time::Duration;

const NAME: &str = "remora-guidance";
const REPORT_EVERY_NS: u64 = 5_000_000_000;

fn main() -> ExitCode {
    service::main(NAME, run)
}

fn run(config: &Config) -> Result<()> {
    let ns = &config.vehicle.namespace;
    let bus = Bus::open(ns, "guidance").context("opening the bus")?;
    let mut ports = Ports::open(&bus, &graph::GUIDANCE, config)?;
    let estimates = ports.input(topic::CARRIER_ESTIMATE)?;
    let states = ports.input(topic::FOLLOWER_STATE)?;
    let commands = ports.input(topic::SUPERVISOR_COMMAND)?;
    let mut references = ports.output(topic::VELOCITY_REFERENCE)?;
    ports.finish()?;
    let est_age = estimates.max_age_ns();
    let state_age = states.max_age_ns();
    let cmd_age = commands.max_age_ns();
    let mut estimate = Latest::new(est_age);
    let mut state = Latest::new(state_age);
    let mut command = Latest::new(cmd_age);
    let mut law = GuidanceService::new(config.guidance.clone());

    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    waiter.attach(&estimates)?;
    let tick = waiter.every(Duration::from_secs_f64(1.0 / config.guidance.rate_hz))?;
    eprintln!(
        "{NAME}: ready (namespace {ns}, {} Hz, publishing {})",
        config.guidance.rate_hz,
        references.service_name()
    );
    // systemd (Type=notify): dependants start once the ports are open.
    remora_bus::sd_notify::ready();
    // systemd WatchdogSec=: one ping per half period while the loop turns (it ticks).
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();

    let mut last_decision: Option<Decision> = None;
    let mut last_mode = law.guidance().mode();
    let mut rejection_log = RejectionLog::new(REPORT_EVERY_NS, now_ns());
    loop {
        watchdog.kick();
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        let now = now_ns();
        let mut new_capture = false;
        if let Some(rx) = estimates.latest(now)? {
            new_capture = law.is_new_capture(&rx.sample);
            estimate.set(rx.sample, rx.sample.header.stamp_ns);
        }
        if let Some(rx) = states.latest(now)? {
            state.set(rx.sample, rx.sample.header.stamp_ns);
        }
        if let Some(rx) = commands.latest(now)? {
            command.set(rx.sample, rx.sample.header.stamp_ns);
        }
        if !wake.fired(tick) && !new_capture {
            continue;
        }
        let now = now_ns();
        let fresh_estimate = estimate.fresh(now);
        let (decision, reference) = law.step(command.fresh(now), state.fresh(now), fresh_estimate);
        if let Some(reference) = reference {
            // a new capture's reference wakes control at once; a tick's is read at its next state
            let seq = if new_capture {
                references.publish(reference)?
            } else {
                references.publish_quietly(reference)?
            };
            if seq == 1 {
                eprintln!("{NAME}: first velocity reference published");
            }
        }
        if last_decision != Some(decision) {
            eprintln!("{NAME}: {decision:?}");
            last_decision = Some(decision);
        }
        let mode = law.guidance().mode();
        if mode != last_mode {
            eprintln!(
                "{NAME}: mode {last_mode:?} -> {mode:?} (switches {}, h_s {:.3} m)",
                law.guidance().mode_switches(),
                law.guidance().sync_height_m()
            );
            last_mode = mode;
        }
        if let Some(line) =
            rejection_log.line(&[estimates.gate(), states.gate(), commands.gate()], now)
        {
            eprintln!("{NAME}: {line}");
        }
    }
    Ok(())
}
