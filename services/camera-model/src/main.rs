//! remora-camera-model: the SITL camera stand-in — the camera measurement model of the lockstep
//! simulator (`remora_sim::CameraModel`: rate, latency, bias, noise, dropouts, field of view) as
//! a process, in place of a camera and the vision process (`[camera] model = "measurement"`).
//!
//! Ports: `graph::CAMERA_MODEL`, opened from it (buffering and the age limit are there).
//!
//! | dir | topic | type | rate | use |
//! |---|---|---|---|---|
//! | in | `ground_truth` | GroundTruth | `sitl.ground_truth_rate_hz` (200 Hz) | every one is a call of the model |
//! | out | `marker` | MarkerMeasurement | the scenario camera's rate (30 Hz), one per frame | stamp = origin = host time of the capture; published at capture + latency |
//!
//! Needs `--scenario` (camera, seed = `scenario.seed`, `[[faults]]`). Each GroundTruth is one
//! call of the model (time = `sim_time_s`); a frame with a detection is published with
//! `detected = 1`, a frame without one (dropout, out of view, or a `marker_loss` fault active at
//! the capture's simulated time) with `detected = 0`, so that liveness shows. If simulated time
//! runs backwards (a restarted sim) the model restarts. A frame captured before the world clock
//! started (`sim_time_s` = 0: the world is frozen until the autopilot hands over to remora) has
//! `detected = 0`: frames flow (liveness, readiness) but the first detection is of the running
//! world, the Carrier already moving, as in the lockstep simulator.
//!
//! stderr: one `ready` line once the ports are open, then the first frame, a summary at most
//! every 5 s, fault starts/ends. Exit 0 on SIGINT/SIGTERM (ports dropped), 1 on a bus error, 2 on
//! bad arguments, configuration or a missing `--scenario`.

use anyhow::{Context, Result};
use remora_bus::{Bus, WaitSet, now_ns};
use remora_camera_model::{FrameTracker, marker_lost, sim_truth};
use remora_config::{Config, Scenario, graph, ports::Ports, service};
use remora_msgs::topic;
use remora_sim::CameraModel;
use std::process::ExitCode;

const NAME: &str = "remora-camera-model";
const REPORT_EVERY_NS: u64 = 5_000_000_000;

fn main() -> ExitCode {
    let Some((_args, setup)) = service::start(NAME, &[]) else {
        return ExitCode::SUCCESS;
    };
    let Some(scenario) = setup.scenario.as_ref() else {
        eprintln!("{NAME}: error: --scenario FILE is required (the camera, seed and faults)");
        return ExitCode::from(2);
    };
    service::finish(NAME, run(&setup.config, scenario))
}

fn run(config: &Config, scenario: &Scenario) -> Result<()> {
    let ns = &config.vehicle.namespace;
    let params = scenario.camera_params(&config.estimator);
    let mut camera = CameraModel::new(&params, scenario.seed);
    let mut frames = FrameTracker::new(&params);
    let bus = Bus::open(ns, "camera-model").context("opening the bus")?;
    let mut ports = Ports::open(&bus, &graph::CAMERA_MODEL, config)?;
    let truths = ports.input(topic::GROUND_TRUTH)?;
    let mut markers = ports.output(topic::MARKER)?;
    ports.finish()?;

    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    waiter.attach(&truths)?;
    eprintln!(
        "{NAME}: ready (namespace {ns}, scenario {:?}, seed {}, {} Hz, latency {} s, dropout {}, \
         {} marker-loss fault(s), publishing {})",
        scenario.name,
        scenario.seed,
        params.rate_hz,
        params.latency_s,
        params.dropout_prob,
        scenario
            .faults
            .iter()
            .filter(|f| f.kind == remora_config::FaultKind::MarkerLoss)
            .count(),
        markers.service_name()
    );

    let mut out = Vec::new();
    let mut first_stamp_ns: Option<u64> = None;
    let mut last_sim_time = f64::NEG_INFINITY;
    let mut lost = false;
    let (mut detected, mut missing) = (0u64, 0u64);
    let mut reported = (0, 0);
    let mut last_report_ns = now_ns();
    loop {
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            break;
        }
        while let Some(rx) = truths.next()? {
            let gt = rx.sample;
            if gt.sim_time_s < last_sim_time {
                eprintln!(
                    "{NAME}: simulated time went back ({} s -> {} s): camera restarted",
                    last_sim_time, gt.sim_time_s
                );
                camera = CameraModel::new(&params, scenario.seed);
                frames = FrameTracker::new(&params);
                first_stamp_ns = None;
            }
            last_sim_time = gt.sim_time_s;
            if marker_lost(&scenario.faults, gt.sim_time_s) != lost {
                lost = !lost;
                eprintln!(
                    "{NAME}: marker_loss fault {} at sim time {:.3} s",
                    if lost { "active" } else { "over" },
                    gt.sim_time_s
                );
            }
            // The camera runs on the host clock (frames are taken while the world is frozen
            // before offboard, without a detection); faults are on the world clock.
            let camera_t = (gt.header.stamp_ns - *first_stamp_ns.get_or_insert(gt.header.stamp_ns))
                as f64
                * 1e-9;
            let mut truth = sim_truth(&gt);
            truth.time_s = camera_t;
            let corners = camera.marker_corners_px(&truth);
            let delivered = camera.sample(&truth);
            frames.on_sample(camera_t, corners, delivered, &mut out);
            for mut frame in out.drain(..) {
                let capture_world_s = gt.sim_time_s - (camera_t - frame.capture_t_s);
                let world_frozen = gt.sim_time_s <= 0.0 || capture_world_s < 0.0;
                if world_frozen || marker_lost(&scenario.faults, capture_world_s.max(0.0)) {
                    frame.detection = None;
                }
                let m = frame.message(&[], gt.header.stamp_ns, camera_t);
                m.validate().context("built an invalid MarkerMeasurement")?;
                if m.is_detected() {
                    detected += 1;
                } else {
                    missing += 1;
                }
                if markers.publish(m)? == 1 {
                    eprintln!("{NAME}: first frame published");
                }
            }
        }
        let now = now_ns();
        if (detected, missing) != reported && now - last_report_ns >= REPORT_EVERY_NS {
            eprintln!(
                "{NAME}: frames with marker {detected}, without {missing}; ground truth {:?}",
                truths.gate().counters()
            );
            reported = (detected, missing);
            last_report_ns = now;
        }
    }
    Ok(())
}
