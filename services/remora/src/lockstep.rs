//! The lockstep simulator: every layer of remora as library calls in one thread, on simulated
//! time, deterministic for a seed. The same code as the services, without the processes.
//!
//! Rates (all derived from the 500 Hz physics step): camera as the scenario says, Follower state
//! and control 250 Hz, estimator `estimator.rate_hz`, guidance `guidance.rate_hz`. The Follower
//! state given to the laws is the true one (the autopilot's estimate, paper Assumption 1.3).

use crate::estimator_metrics::EstimatorMetrics;
use crate::report::{Outcome, RunMetrics, Running};
use remora_config::{Config, Scenario, StateSource};
use remora_control::{Controller, ControllerInputs, VelocityReference};
use remora_core::{Quat, Vec3};
use remora_estimator::{CarrierFilter, FollowerSample, MarkerObservation};
use remora_guidance::{Guidance, Mode};
use remora_sim::{CameraModel, ContactEvent, FollowerState, RateThrustCommand, World};

/// Rate of the Follower state stream and of the control law, Hz.
pub const CONTROL_RATE_HZ: f64 = 250.0;

/// Everything a run needs, checked once for a campaign.
#[derive(Debug, Clone)]
pub struct Setup {
    pub scenario: Scenario,
    pub config: Config,
    pub world: remora_sim::WorldParams,
    pub camera: remora_sim::CameraModelParams,
}

impl Setup {
    pub fn new(scenario: Scenario, config: Config) -> Self {
        let world = scenario.world_params();
        let camera = scenario.camera_params(&config.estimator);
        Self {
            scenario,
            config,
            world,
            camera,
        }
    }
}

/// Number of physics steps per period of a loop at `rate_hz` (at least 1).
fn divider(physics_hz: f64, rate_hz: f64) -> u64 {
    ((physics_hz / rate_hz).round() as u64).max(1)
}

/// One run with `seed`; returns its metrics.
pub fn run(setup: &Setup, seed: u64) -> anyhow::Result<RunMetrics> {
    let scenario = &setup.scenario;
    let config = &setup.config;
    let physics_hz = setup.world.physics_rate_hz;
    let dt = 1.0 / physics_hz;
    let control_div = divider(physics_hz, CONTROL_RATE_HZ);
    let estimator_div = divider(physics_hz, config.estimator.rate_hz);
    let guidance_div = divider(physics_hz, config.guidance.rate_hz);
    let control_dt = control_div as f64 * dt;

    let mut start = FollowerState::hovering(
        Vec3::from(scenario.follower.position),
        &setup.world.follower,
    );
    start.attitude = Quat::from_euler_angles(0.0, 0.0, scenario.follower.yaw);
    let mut world =
        World::new(&setup.world, start, seed).map_err(|e| anyhow::anyhow!("world model: {e}"))?;
    let mut camera = CameraModel::new(&setup.camera, seed);
    let mut estimator = CarrierFilter::new(config.estimator.clone())
        .map_err(|e| anyhow::anyhow!("estimator: {e}"))?;
    let mut guidance = Guidance::new(config.guidance.clone());
    let mut controller = Controller::new(config.control.clone());
    let mass = setup.world.follower.mass_kg;

    let mut reference = VelocityReference::hover();
    let mut command =
        RateThrustCommand::from_specific_thrust(Vec3::zeros(), remora_core::GRAVITY_M_S2, mass);
    let mut carrier_estimate: Option<(Vec3, Vec3)> = None;
    let mut armed = true;
    let mut land_time: Option<f64> = None;
    let mut final_inplane = None;
    let mut inplane = Running::default();
    let mut est_metrics = EstimatorMetrics::new(estimator_div as f64 * dt, scenario.duration_s);
    let mut max_rate = 0.0_f64;
    let mut max_descent = 0.0_f64;
    let mut switches = 0;

    let steps = (scenario.duration_s * physics_hz).ceil() as u64;
    let mut outcome = Outcome::Timeout;
    let mut touchdown_offset = None;
    let mut end_time = scenario.duration_s;
    for step in 0..steps {
        let t = step as f64 * dt;
        let truth = world.truth();

        if step % control_div == 0 {
            let sample = FollowerSample {
                t_s: t,
                position_enu_m: truth.follower_position_m,
                velocity_enu_m_s: truth.follower_velocity_m_s,
                attitude: truth.follower_attitude,
            };
            // A rejected sample (never expected here) only costs the estimator a pose.
            let _ = estimator.push_follower(sample);
        }
        if let Some(m) = camera.sample(&truth) {
            let _ = estimator.fuse(&MarkerObservation {
                capture_s: m.capture_t_s,
                position_camera_m: m.marker_camera_m,
            });
        }
        if step % estimator_div == 0 {
            carrier_estimate = match scenario.state_source {
                StateSource::Mocap => Some((truth.carrier_position_m, truth.carrier_velocity_m_s)),
                StateSource::Vision => {
                    let e = estimator.estimate_at(t);
                    if e.position_enu_m.iter().all(|x| x.is_finite()) {
                        if e.status == remora_estimator::EstimatorStatus::Tracking {
                            est_metrics.push(
                                e.position_enu_m,
                                e.velocity_enu_m_s,
                                truth.carrier_position_m,
                                truth.carrier_velocity_m_s,
                            );
                        } else {
                            est_metrics.gap();
                        }
                        Some((e.position_enu_m, e.velocity_enu_m_s))
                    } else {
                        est_metrics.gap();
                        None
                    }
                }
            };
        }
        if step % guidance_div == 0 && armed {
            if let Some((x_t, v_t)) = carrier_estimate {
                let out = guidance.update(truth.follower_position_m, x_t, v_t);
                reference = VelocityReference::from(&out);
                switches = out.mode_switches;
                let e_true = truth.relative_position_m();
                let r_true = e_true.x.hypot(e_true.y);
                inplane.push(r_true);
                if out.mode == Mode::Land {
                    land_time = Some(t);
                    final_inplane = Some(r_true);
                    armed = false;
                }
            }
        }
        if armed {
            let rel_vz = truth.follower_velocity_m_s.z - truth.carrier_velocity_m_s.z;
            max_descent = max_descent.max(-rel_vz);
        }
        if step % control_div == 0 && armed {
            let rt = controller.step(
                &ControllerInputs {
                    follower_velocity_enu: truth.follower_velocity_m_s,
                    follower_attitude: truth.follower_attitude,
                    reference,
                    heading_enu_rad: config.guidance.heading_enu_rad,
                },
                control_dt,
            );
            max_rate = max_rate.max(rt.body_rate_flu_rad_s.norm());
            command = RateThrustCommand::from_specific_thrust(
                rt.body_rate_flu_rad_s,
                rt.thrust_specific_m_s2,
                mass,
            );
        }
        if let Some(event) = world.step(dt, &command, armed) {
            end_time = t + dt;
            match event {
                ContactEvent::Touchdown(td) => {
                    touchdown_offset = Some(td.offset_m);
                    outcome = if td.armed || land_time.is_none() {
                        Outcome::Crashed
                    } else {
                        Outcome::Landed
                    };
                }
                ContactEvent::GroundContact(_) => outcome = Outcome::Crashed,
            }
            break;
        }
    }

    Ok(RunMetrics {
        seed,
        outcome,
        success: outcome == Outcome::Landed,
        ttl_s: land_time,
        final_inplane_error_m: final_inplane,
        inplane_error_mean_m: inplane.mean(),
        inplane_error_std_m: inplane.std(),
        mode_switches: switches,
        touchdown_offset_m: touchdown_offset,
        estimator: est_metrics.finish(),
        max_body_rate_cmd_rad_s: max_rate,
        max_descent_speed_m_s: max_descent,
        end_time_s: end_time,
    })
}

/// `runs` runs with seeds `seed`, `seed + 1`, ... on `threads` threads; results in seed order,
/// so the output does not depend on the thread count.
pub fn campaign(
    setup: &Setup,
    seed: u64,
    runs: usize,
    threads: usize,
) -> anyhow::Result<Vec<RunMetrics>> {
    let threads = threads.clamp(1, runs.max(1));
    let mut results: Vec<Option<anyhow::Result<RunMetrics>>> = (0..runs).map(|_| None).collect();
    std::thread::scope(|s| {
        let chunks: Vec<_> = results.chunks_mut(runs.div_ceil(threads).max(1)).collect();
        let mut first = 0;
        for chunk in chunks {
            let base = first;
            first += chunk.len();
            s.spawn(move || {
                for (i, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(run(setup, seed + (base + i) as u64));
                }
            });
        }
    });
    results
        .into_iter()
        .map(|r| r.expect("every run is filled"))
        .collect()
}
