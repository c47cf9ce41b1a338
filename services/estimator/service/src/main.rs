//! remora-estimator: the Carrier estimator (paper §IV, docs/estimator.md, latency-exact fusion) as a
//! process of the graph.
//!
//! Ports (`graph::ESTIMATOR`, opened from it: buffering and age limits are there):
//!
//! | dir | topic | type | rate | use |
//! |---|---|---|---|---|
//! | in | `follower_state` | FollowerState | ≈200 Hz | every one, polled: drained on each wake-up |
//! | in | `marker` | MarkerMeasurement | camera rate (30 Hz), `detected == 0` frames included | every one; wakes the loop (age: capture → arrival) |
//! | in | `carrier_telemetry` | CarrierTelemetry | the Carrier's telemetry (5–10 Hz), when the bridge has it | every one, polled: drained on each wake-up (age: validity → arrival) |
//! | out | `carrier_estimate` | CarrierEstimate | `estimator.rate_hz` ticks (100 Hz) + right after each fusion | stamp = now (predicted to it), origin = capture of the last fused frame; a fusion's estimate wakes the listeners, a tick's is published quietly (read on the consumers' own wake-ups) |
//!
//! Follower states go into the filter's history (drained before the markers of the same
//! wake-up, so a marker finds the pose at its capture time); a detection is fused at its capture
//! time (`stamp_ns`); frames without a marker are counted, not fused. Before the filter is
//! initialised (no marker yet: the Carrier not in view) each tick publishes the status alone,
//! `Initializing` (`EstimatorService::estimate`), so the process is ready and seen alive without
//! a marker; every sample is validated before it is published (never a NaN). `rejected` = the filter's rejections + markers refused by the input gate.
//!
//! stderr: one `ready` line once the ports are open, then status changes and a summary at most
//! every 5 s when counts changed. Exit 0 on SIGINT/SIGTERM (ports dropped), 1 on a bus error or
//! invalid estimator parameters, 2 on bad arguments or configuration.

use anyhow::{Context, Result, anyhow};
use remora_bus::{Bus, WaitSet, now_ns};
use remora_config::{Config, graph, ports::Ports, service};
use remora_estimator_service::{EstimatorService, MarkerOutcome};
use remora_msgs::{CarrierEstimate, topic};
use std::process::ExitCode;
use std::time::Duration;

const NAME: &str = "remora-estimator";
const REPORT_EVERY_NS: u64 = 5_000_000_000;

fn main() -> ExitCode {
    service::main(NAME, run)
}

fn run(config: &Config) -> Result<()> {
    let ns = &config.vehicle.namespace;
    let mut law = EstimatorService::new(config.estimator.clone())
        .map_err(|e| anyhow!("invalid estimator parameters:\n{e}"))?;
    let bus = Bus::open(ns, "estimator").context("opening the bus")?;
    let mut ports = Ports::open(&bus, &graph::ESTIMATOR, config)?;
    let markers = ports.input(topic::MARKER)?;
    let states = ports.input(topic::FOLLOWER_STATE)?;
    let telemetry = ports.input(topic::CARRIER_TELEMETRY)?;
    let mut estimates = ports.output(topic::CARRIER_ESTIMATE)?;
    ports.finish()?;

    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    waiter.attach(&markers)?;
    let tick = waiter.every(Duration::from_secs_f64(1.0 / config.estimator.rate_hz))?;
    eprintln!(
        "{NAME}: ready (namespace {ns}, model {}, {} Hz, publishing {})",
        config.estimator.model.name(),
        config.estimator.rate_hz,
        estimates.service_name()
    );
    // systemd (Type=notify): dependants start once the ports are open.
    remora_bus::sd_notify::ready();
    // systemd WatchdogSec=: one ping per half period while the loop turns (it ticks).
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();

    let mut last_status = None;
    let mut last_report_ns = now_ns();
    let mut reported = (0, 0, 0, 0, 0);
    loop {
        watchdog.kick();
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        // states first: a marker of this wake-up needs the pose at its capture time
        while let Some(rx) = states.next()? {
            law.on_follower_state(&rx.sample);
        }
        while let Some(rx) = telemetry.next()? {
            // a refusal is counted by the fusion (reported below)
            let _ = law.on_telemetry(&rx.sample, now_ns());
        }
        let mut published = false;
        // markers are read on every wake, not only when their event fired: a notification
        // lost between processes delays a marker to the next tick, never to the next marker
        while let Some(rx) = markers.next()? {
            match law.on_marker(&rx.sample) {
                MarkerOutcome::Accepted(fused) => {
                    if let remora_estimator::Fused::Initialised(reason) = fused {
                        eprintln!("{NAME}: filter initialised ({reason:?})");
                    }
                    let now = now_ns();
                    if let Some(e) = law.estimate(now, markers.gate().counters().rejected()) {
                        publish(&mut estimates, e, Wake::Listeners)?;
                        published = true;
                    }
                }
                MarkerOutcome::NoMarker | MarkerOutcome::Rejected(_) => {}
            }
        }
        let now = now_ns();
        if wake.fired(tick)
            && !published
            && let Some(e) = law.estimate(now, markers.gate().counters().rejected())
        {
            publish(&mut estimates, e, Wake::Nobody)?;
        }
        let estimate = law
            .filter()
            .estimate_at(remora_estimator_service::seconds(now));
        if last_status != Some(estimate.status) {
            eprintln!(
                "{NAME}: status {:?} (accepted {}, rejected {})",
                estimate.status, estimate.accepted, estimate.rejected
            );
            last_status = Some(estimate.status);
        }
        let counts = (
            estimate.accepted,
            estimate.rejected,
            law.frames_without_marker(),
            states.gate().counters().rejected()
                + markers.gate().counters().rejected()
                + telemetry.gate().counters().rejected(),
            law.telemetry().counts().accepted,
        );
        if counts != reported && now - last_report_ns >= REPORT_EVERY_NS {
            eprintln!(
                "{NAME}: markers accepted {}, rejected {:?}, frames without marker {}, \
                 Follower states refused by the history {}; telemetry {:?}; inputs: {} {:?}; \
                 {} {:?}; {} {:?}",
                estimate.accepted,
                estimate.rejected_by,
                law.frames_without_marker(),
                estimate.follower_samples_rejected,
                law.telemetry().counts(),
                states.gate().topic(),
                states.gate().counters(),
                markers.gate().topic(),
                markers.gate().counters(),
                telemetry.gate().topic(),
                telemetry.gate().counters(),
            );
            reported = counts;
            last_report_ns = now;
        }
    }
    Ok(())
}

/// Whether a publish wakes the estimate's listeners (guidance): a fusion does, guidance steps on
/// it at once; a prediction of the tick does not, guidance reads it on its own tick.
enum Wake {
    Listeners,
    Nobody,
}

fn publish(
    estimates: &mut remora_bus::Publisher<CarrierEstimate>,
    e: CarrierEstimate,
    wake: Wake,
) -> Result<()> {
    let seq = match wake {
        Wake::Listeners => estimates.publish(e)?,
        Wake::Nobody => estimates.publish_quietly(e)?,
    };
    if seq == 1 {
        eprintln!("{NAME}: first carrier estimate published");
    }
    Ok(())
}
