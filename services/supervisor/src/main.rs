//! `remora-supervisor`: the supervisor as a service, for a graph that systemd runs (one unit per
//! process, per-process restart by systemd). It does not spawn anything: it watches the inputs
//! and decides the failsafes (docs/supervisor.md) with the one supervisor loop
//! ([`remora_supervisor::supervisor::Supervisor`], shared with `remora sitl` and the lockstep).
//!
//! | topic | type | direction | rate / buffer |
//! |---|---|---|---|
//! | carrier_estimate | CarrierEstimate | in | latest, polled; `inputs.carrier_estimate_max_age_s` |
//! | autopilot_status | AutopilotStatus | in | latest, polled; `inputs.autopilot_status_max_age_s` |
//! | follower_state | FollowerState | in | latest, polled; `inputs.follower_state_max_age_s` |
//! | velocity_reference | VelocityReference | in | latest, polled (land mode); `inputs.velocity_reference_max_age_s` |
//! | marker | MarkerMeasurement | in | latest, polled (vision ready); `inputs.marker_max_age_s` |
//! | rate_thrust | RateThrustCommand | in | latest, polled (control ready); `inputs.follower_state_max_age_s` |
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

use remora_bus::{Bus, InputGate, Subscriber, SubscriberOptions, WaitSet, now_ns};
use remora_config::InputLimits;
use remora_config::graph;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, FollowerState, MarkerMeasurement, Message, RateThrustCommand,
    VelocityReference,
};
use remora_supervisor::supervisor::{Sample, Supervisor, input_topics};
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

/// One input: its subscription and gate, and how its sample reaches the supervisor.
struct Input<T: Message> {
    sub: Subscriber<T>,
    gate: InputGate,
    wrap: fn(T) -> Sample,
}

impl<T: Message> Input<T> {
    fn open(bus: &Bus, max_age_s: f64, wrap: fn(T) -> Sample) -> anyhow::Result<Self> {
        // read on the tick: no listener, so publishers spend no wake-up on the supervisor
        Ok(Self {
            sub: bus.subscriber::<T>(SubscriberOptions::latest().polled())?,
            gate: InputGate::new(T::TOPIC, InputLimits::ns(max_age_s)),
            wrap,
        })
    }

    /// The newest sample, if its gate admits it, into the supervisor.
    fn take(&mut self, supervisor: &mut Supervisor, now: u64) -> anyhow::Result<()> {
        if let Some(r) = self.sub.latest()?
            && self.gate.admit(&r, now).is_ok()
        {
            supervisor.receive((self.wrap)(r.sample), now);
        }
        Ok(())
    }
}

fn run(config: remora_config::Config) -> anyhow::Result<()> {
    let l = config.inputs.clone();
    let bus = Bus::open(&config.vehicle.namespace, "supervisor")?;
    let mut estimates = Input::<CarrierEstimate>::open(
        &bus,
        l.carrier_estimate_max_age_s,
        Sample::CarrierEstimate,
    )?;
    let mut statuses = Input::<AutopilotStatus>::open(
        &bus,
        l.autopilot_status_max_age_s,
        Sample::AutopilotStatus,
    )?;
    let mut states =
        Input::<FollowerState>::open(&bus, l.follower_state_max_age_s, Sample::FollowerState)?;
    let mut references = Input::<VelocityReference>::open(
        &bus,
        l.velocity_reference_max_age_s,
        Sample::VelocityReference,
    )?;
    let mut markers = Input::<MarkerMeasurement>::open(&bus, l.marker_max_age_s, Sample::Marker)?;
    let mut commands_in =
        Input::<RateThrustCommand>::open(&bus, l.follower_state_max_age_s, Sample::RateThrust)?;
    let opened = [
        CarrierEstimate::TOPIC,
        AutopilotStatus::TOPIC,
        FollowerState::TOPIC,
        VelocityReference::TOPIC,
        MarkerMeasurement::TOPIC,
        RateThrustCommand::TOPIC,
    ];
    anyhow::ensure!(
        opened == input_topics(),
        "the graph's supervisor inputs {:?} differ from the ports opened {opened:?}",
        input_topics()
    );
    let mut commands = bus.publisher::<remora_msgs::SupervisorCommand>()?;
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
        estimates.take(&mut supervisor, now)?;
        statuses.take(&mut supervisor, now)?;
        states.take(&mut supervisor, now)?;
        references.take(&mut supervisor, now)?;
        markers.take(&mut supervisor, now)?;
        commands_in.take(&mut supervisor, now)?;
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
        &estimates.gate,
        &statuses.gate,
        &states.gate,
        &references.gate,
        &markers.gate,
        &commands_in.gate,
    ];
    let rejected: u64 = gates.iter().map(|g| g.counters().rejected()).sum();
    eprintln!("{NAME}: stopped ({rejected} input samples rejected)");
    Ok(())
}
