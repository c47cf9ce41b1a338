//! remora-control: the inner loop (adaptive velocity layer and geometric attitude layer,
//! docs/control.md) as a process of the graph.
//!
//! Ports (`graph::CONTROL`, opened from it: buffering and age limits are there):
//!
//! | dir | topic | type | rate | use |
//! |---|---|---|---|---|
//! | in | `follower_state` | FollowerState | ≈200 Hz | every admitted state is answered |
//! | in | `velocity_reference` | VelocityReference | 50 Hz + one per fused marker | the newest; a new capture's reference wakes the loop (the 50 Hz ones come quietly, read at the next state) |
//! | in | `autopilot_status` | AutopilotStatus | ≥ 1 Hz | the newest, polled |
//! | out | `rate_thrust` | RateThrustCommand | one per fresh FollowerState + one per new capture | stamp = state's (+1 ns for a re-answer), origin = reference's, mode copied |
//!
//! A command answers every admitted FollowerState while the newest reference is fresh and valid;
//! otherwise nothing is published and the controller is reset (no wind-up across a gap). A
//! reference carrying a capture the last command did not, arriving between two states, is
//! answered at once with the last state (`ControlService::on_new_capture`: dt = 0, the law does
//! not advance), so a camera measurement does not wait up to 5 ms for the next state. dt =
//! difference of consecutive state stamps, in (0, 0.05] s. While the autopilot is not in
//! offboard (or its status is stale) the controller is reset before each step: commands still
//! flow (PX4 wants the stream before it engages offboard), adaptation starts only in offboard.
//! A (re)started process starts from reset.
//!
//! Test hook: `REMORA_CONTROL_TEST_DELAY_US=N` in the environment makes the process sleep N µs
//! between computing each command and publishing it (the latency-profiling test checks that
//! the delay shows up in the control stage and nowhere else). Never set it in flight.
//!
//! stderr: one `ready` line once the ports are open, then reference/offboard changes and a
//! rejection summary at most every 5 s. Exit 0 on SIGINT/SIGTERM (ports dropped), 1 on a bus
//! error, 2 on bad arguments or configuration.

use anyhow::{Context, Result};
use remora_bus::{Bus, RejectionLog, WaitSet, now_ns};
use remora_config::{Config, graph, ports::Ports, service};
use remora_control_service::{ControlService, StepOutcome, fresh};
use remora_msgs::{AutopilotStatus, RateThrustCommand, VelocityReference, topic};
use std::process::ExitCode;

const NAME: &str = "remora-control";
const REPORT_EVERY_NS: u64 = 5_000_000_000;

fn main() -> ExitCode {
    service::main(NAME, run)
}

fn run(config: &Config) -> Result<()> {
    let ns = &config.vehicle.namespace;
    let bus = Bus::open(ns, "control").context("opening the bus")?;
    let mut ports = Ports::open(&bus, &graph::CONTROL, config)?;
    let states = ports.input(topic::FOLLOWER_STATE)?;
    let references = ports.input(topic::VELOCITY_REFERENCE)?;
    let statuses = ports.input(topic::AUTOPILOT_STATUS)?;
    let mut commands = ports.output(topic::RATE_THRUST)?;
    ports.finish()?;
    let ref_age = references.max_age_ns();
    let status_age = statuses.max_age_ns();
    let state_age = states.max_age_ns();
    let mut reference: Option<VelocityReference> = None;
    let mut status: Option<AutopilotStatus> = None;
    let mut law = ControlService::new(config.control.clone(), config.guidance.heading_enu_rad);
    let test_delay = std::env::var("REMORA_CONTROL_TEST_DELAY_US")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .filter(|us| *us > 0)
        .map(std::time::Duration::from_micros);
    if let Some(d) = test_delay {
        eprintln!("{NAME}: test hook: every command is delayed by {d:?}");
    }

    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    waiter.attach(&states)?;
    let on_reference = waiter.attach(&references)?;
    eprintln!(
        "{NAME}: ready (namespace {ns}, {:?} velocity law, publishing {})",
        law.controller().kind(),
        commands.service_name()
    );
    // systemd (Type=notify): dependants start once the ports are open. WatchdogSec=: the loop
    // is event-driven (states), so under systemd a timer makes it turn for the pings too.
    remora_bus::sd_notify::ready();
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();
    if let Some(every) = watchdog.interval() {
        waiter.every(every)?;
    }

    let mut was_commanding: Option<bool> = None;
    let mut was_adapting = false;
    let mut rejection_log = RejectionLog::new(REPORT_EVERY_NS, now_ns());
    loop {
        watchdog.kick();
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        let now = now_ns();
        if let Some(rx) = references.latest(now)? {
            reference = Some(rx.sample);
        }
        if let Some(rx) = statuses.latest(now)? {
            status = Some(rx.sample);
        }
        while let Some(rx) = states.next()? {
            let now = now_ns();
            let offboard = fresh(status.as_ref(), now, status_age).is_some_and(|s| s.is_offboard());
            let outcome = law.on_state(
                &rx.sample,
                fresh(reference.as_ref(), now, ref_age),
                offboard,
            );
            let commanding = match outcome {
                StepOutcome::Command { command, adapting } => {
                    publish(&mut commands, command, test_delay)?;
                    if adapting != was_adapting {
                        eprintln!(
                            "{NAME}: autopilot {} offboard: adaptation {}",
                            if adapting { "in" } else { "not in" },
                            if adapting { "running" } else { "held at reset" }
                        );
                        was_adapting = adapting;
                    }
                    true
                }
                StepOutcome::NoReference => false,
            };
            if was_commanding != Some(commanding) {
                if commanding {
                    eprintln!("{NAME}: fresh velocity reference: commanding");
                } else {
                    eprintln!("{NAME}: no fresh velocity reference: silent, controller reset");
                }
                was_commanding = Some(commanding);
            }
        }
        // a reference with a new capture between two states: answered now, not at the next state
        if wake.fired(on_reference) {
            let now = now_ns();
            let offboard = fresh(status.as_ref(), now, status_age).is_some_and(|s| s.is_offboard());
            if let Some(r) = fresh(reference.as_ref(), now, ref_age)
                && let Some(command) = law.on_new_capture(r, offboard, now, state_age)
            {
                publish(&mut commands, command, test_delay)?;
            }
        }
        if let Some(line) =
            rejection_log.line(&[states.gate(), references.gate(), statuses.gate()], now)
        {
            eprintln!("{NAME}: {line}");
        }
    }
    Ok(())
}

/// Validates and publishes one command (after the test hook's delay, if set).
fn publish(
    commands: &mut remora_bus::Publisher<RateThrustCommand>,
    command: RateThrustCommand,
    test_delay: Option<std::time::Duration>,
) -> Result<()> {
    command
        .validate()
        .context("the controller produced an invalid command")?;
    if let Some(d) = test_delay {
        std::thread::sleep(d); // test hook, see REMORA_CONTROL_TEST_DELAY_US
    }
    if commands.publish(command)? == 1 {
        eprintln!("{NAME}: first rate/thrust command published");
    }
    Ok(())
}
