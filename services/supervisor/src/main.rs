//! `remora-supervisor`: the supervisor as a service, for a graph that systemd runs (one unit per
//! process, per-process restart by systemd). It does not spawn anything: it watches the inputs
//! and decides the failsafes (docs/supervisor.md).
//!
//! | topic | type | direction | rate / buffer |
//! |---|---|---|---|
//! | carrier_estimate | CarrierEstimate | in | latest, gated by `inputs.carrier_estimate_max_age_s` |
//! | follower_state | FollowerState | in | latest |
//! | autopilot_status | AutopilotStatus | in | latest |
//! | velocity_reference | VelocityReference | in | latest (land mode) |
//! | supervisor_command | SupervisorCommand | out | `supervisor.rate_hz` (20 Hz) |
//!
//! The graph counts as ready when every flight process publishes (follower state, status,
//! estimate, reference); until then the command is Standby without the offboard request.
//! After a landing or a hand back the flight is over: the process keeps commanding that final
//! state until it is restarted (the next flight).

use remora_bus::{Bus, InputGate, Subscriber, SubscriberOptions, WaitSet, now_ns};
use remora_config::InputLimits;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, FollowerState, SupervisorCommand, VelocityReference,
};
use remora_supervisor::monitor::{Inputs, Latest};
use remora_supervisor::policy::Policy;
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

fn run(config: remora_config::Config) -> anyhow::Result<()> {
    let limits = config.inputs.clone();
    let bus = Bus::open(&config.vehicle.namespace, "supervisor")?;
    // read on the tick: no listener, so publishers spend no wake-up on the supervisor
    let polled = SubscriberOptions::latest().polled();
    let estimates = bus.subscriber::<CarrierEstimate>(polled)?;
    let states = bus.subscriber::<FollowerState>(polled)?;
    let statuses = bus.subscriber::<AutopilotStatus>(polled)?;
    let references = bus.subscriber::<VelocityReference>(polled)?;
    let mut commands = bus.publisher::<SupervisorCommand>()?;
    let ns = InputLimits::ns;
    let mut gates = [
        InputGate::new("carrier_estimate", ns(limits.carrier_estimate_max_age_s)),
        InputGate::new("follower_state", ns(limits.follower_state_max_age_s)),
        InputGate::new("autopilot_status", ns(limits.autopilot_status_max_age_s)),
        InputGate::new(
            "velocity_reference",
            ns(limits.velocity_reference_max_age_s),
        ),
    ];
    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    let tick = waiter.every(Duration::from_secs_f64(1.0 / config.supervisor.rate_hz))?;
    let mut policy = Policy::new(config.supervisor.clone());
    let mut inputs = Inputs::default();
    let mut last_phase = policy.phase();
    eprintln!(
        "{NAME}: ready: namespace {}, {} Hz",
        config.vehicle.namespace, config.supervisor.rate_hz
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
        take(&estimates, &mut gates[0], &mut inputs.estimate, now)?;
        take(&states, &mut gates[1], &mut inputs.state, now)?;
        take(&statuses, &mut gates[2], &mut inputs.status, now)?;
        take(&references, &mut gates[3], &mut inputs.reference, now)?;
        let ready = inputs.estimate.count > 0
            && inputs.state.count > 0
            && inputs.status.count > 0
            && inputs.reference.count > 0;
        policy.step(&inputs.observations(now, &limits, ready, false));
        if policy.phase() != last_phase {
            eprintln!(
                "{NAME}: {:?} -> {:?} ({:?})",
                last_phase,
                policy.phase(),
                policy.reason()
            );
            last_phase = policy.phase();
        }
        commands.publish(policy.decision().command(now))?;
    }
    // Stopped while in control: hand back for a moment, so the bridge asks for position hold.
    policy.shut_down(now_ns() as f64 * 1e-9);
    let d = policy.decision();
    for _ in 0..10 {
        commands.publish(d.command(now_ns()))?;
        std::thread::sleep(Duration::from_millis(50));
    }
    let rejected: u64 = gates.iter().map(|g| g.counters().rejected()).sum();
    eprintln!("{NAME}: stopped ({rejected} input samples rejected)");
    Ok(())
}

/// The newest sample of `sub`, if its gate admits it, into `into`.
fn take<T: remora_msgs::Message>(
    sub: &Subscriber<T>,
    gate: &mut InputGate,
    into: &mut Latest<T>,
    now: u64,
) -> anyhow::Result<()> {
    if let Some(r) = sub.latest()?
        && gate.admit(&r, now).is_ok()
    {
        into.set(r.sample, now);
    }
    Ok(())
}
