//! `remora-supervisor`: the supervisor as a service, for a graph that systemd runs (one unit per
//! process, per-process restart by systemd). It does not spawn anything: it watches the inputs
//! and decides the failsafes (docs/supervisor.md) with the one supervisor loop
//! ([`remora_supervisor::supervisor::Supervisor`], shared with `remora sitl` and the lockstep).
//!
//! Ports (`graph::SUPERVISOR`, opened from it: buffering and age limits are there; every
//! input is read on the tick, newest only, polled):
//!
//! | topic | type | direction | use |
//! |---|---|---|---|
//! | carrier_estimate | CarrierEstimate | in | policy; estimator ready |
//! | autopilot_status | AutopilotStatus | in | policy; bridge ready |
//! | follower_state | FollowerState | in | policy |
//! | velocity_reference | VelocityReference | in | land mode; guidance ready |
//! | marker | MarkerMeasurement | in | vision ready |
//! | rate_thrust | RateThrustCommand | in | control ready |
//! | supervisor_command | SupervisorCommand | out | `supervisor.rate_hz` (20 Hz) |
//!
//! The inputs are `graph::SUPERVISOR.inputs`. A process of `graph::vehicle_processes()` is
//! ready once its first output carried a sample; until every one is, the command is Standby
//! without the offboard request. After a landing or a hand back the flight is over: the
//! process keeps commanding that final state until it is restarted (the next flight).
//!
//! stderr: one `ready` line once the ports are open, the processes still awaited, every phase
//! change with its reason. Exit 0 on SIGINT/SIGTERM (after handing back if in control), 1 on a
//! bus error, 2 on bad arguments or configuration.

use remora_bus::{Bus, Input, WaitSet, now_ns};
use remora_config::graph;
use remora_config::ports::Ports;
use remora_msgs::{Message, topic};
use remora_supervisor::supervisor::{Sample, Supervisor};
use std::process::ExitCode;
use std::time::Duration;

const NAME: &str = "remora-supervisor";

fn main() -> ExitCode {
    let Some((_args, setup)) = remora_config::service::start(NAME, &[]) else {
        return ExitCode::SUCCESS;
    };
    match run(setup.config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{NAME}: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The newest sample of `input`, if its gate admits it, into the supervisor.
fn take<T: Message>(
    input: &Input<T>,
    wrap: fn(T) -> Sample,
    supervisor: &mut Supervisor,
    now: u64,
) -> anyhow::Result<()> {
    if let Some(r) = input.latest(now)? {
        supervisor.receive(wrap(r.sample), now);
    }
    Ok(())
}

fn run(config: remora_config::Config) -> anyhow::Result<()> {
    let bus = Bus::open(&config.vehicle.namespace, "supervisor")?;
    let mut ports = Ports::open(&bus, &graph::SUPERVISOR, &config)?;
    let estimates = ports.input(topic::CARRIER_ESTIMATE)?;
    let statuses = ports.input(topic::AUTOPILOT_STATUS)?;
    let states = ports.input(topic::FOLLOWER_STATE)?;
    let references = ports.input(topic::VELOCITY_REFERENCE)?;
    let markers = ports.input(topic::MARKER)?;
    let commands_in = ports.input(topic::RATE_THRUST)?;
    let mut commands = ports.output(topic::SUPERVISOR_COMMAND)?;
    ports.finish()?;
    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    let tick = waiter.every(Duration::from_secs_f64(1.0 / config.supervisor.rate_hz))?;
    let mut supervisor = Supervisor::new(
        config.supervisor.clone(),
        config.inputs.clone(),
        &graph::vehicle_processes(),
    );
    let mut last_phase = supervisor.policy().phase();
    let mut awaited = supervisor.not_ready();
    eprintln!(
        "{NAME}: ready: namespace {}, {} Hz, waiting for {:?}",
        config.vehicle.namespace, config.supervisor.rate_hz, awaited
    );
    // systemd (Type=notify): ready once the ports are open; WatchdogSec=: pinged from the tick.
    remora_bus::sd_notify::ready();
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();
    loop {
        watchdog.kick();
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        if !wake.fired(tick) {
            continue;
        }
        let now = now_ns();
        take(&estimates, Sample::CarrierEstimate, &mut supervisor, now)?;
        take(&statuses, Sample::AutopilotStatus, &mut supervisor, now)?;
        take(&states, Sample::FollowerState, &mut supervisor, now)?;
        take(&references, Sample::VelocityReference, &mut supervisor, now)?;
        take(&markers, Sample::Marker, &mut supervisor, now)?;
        take(&commands_in, Sample::RateThrust, &mut supervisor, now)?;
        let not_ready = supervisor.not_ready();
        if not_ready != awaited {
            eprintln!("{NAME}: waiting for {not_ready:?}");
            awaited = not_ready;
        }
        supervisor.step(now, false);
        let phase = supervisor.policy().phase();
        if phase != last_phase {
            eprintln!(
                "{NAME}: {last_phase:?} -> {phase:?} ({:?})",
                supervisor.policy().reason()
            );
            last_phase = phase;
        }
        commands.publish(supervisor.command(now))?;
    }
    // Stopped while in control: hand back for a moment, so the bridge asks for position hold.
    supervisor.shut_down(now_ns());
    for _ in 0..10 {
        commands.publish(supervisor.command(now_ns()))?;
        std::thread::sleep(Duration::from_millis(50));
    }
    let gates = [
        estimates.gate(),
        statuses.gate(),
        states.gate(),
        references.gate(),
        markers.gate(),
        commands_in.gate(),
    ];
    let rejected: u64 = gates.iter().map(|g| g.counters().rejected()).sum();
    eprintln!("{NAME}: stopped ({rejected} input samples rejected)");
    Ok(())
}
