//! The lockstep simulator: every layer of remora as library calls in one thread, on simulated
//! time, deterministic for a seed. The same code as the services, without the processes.
//!
//! Rates (all derived from the 500 Hz physics step): camera as the scenario says, Follower state
//! and control 250 Hz, estimator `estimator.rate_hz`, guidance `guidance.rate_hz`. The Follower
//! state given to the laws is the true one (the autopilot's estimate, paper Assumption 1.3).

use crate::landing::{Contact, LandingObserver};
use crate::report::RunMetrics;
use remora_config::{Config, FaultKind, Scenario, StateSource};
use remora_control::{Controller, ControllerInputs, VelocityReference};
use remora_core::{Quat, Vec3};
use remora_estimator::{CarrierFilter, EstimatorStatus, FollowerSample, MarkerObservation};
use remora_guidance::{Guidance, Mode};
use remora_sim::{CameraModel, ContactEvent, FollowerState, RateThrustCommand, World};
use remora_supervisor::policy::{AutopilotView, EstimateView, Observations, Policy, Track};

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
    let supervisor_div = divider(physics_hz, config.supervisor.rate_hz);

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
    let mut estimate_view: Option<EstimateView> = None;
    let mut armed = true;
    let mut observer = LandingObserver::new(scenario.duration_s, estimator_div as f64 * dt);
    let mut policy = Policy::new(config.supervisor.clone());
    let steps = (scenario.duration_s * physics_hz).ceil() as u64;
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
        let measurement = camera.sample(&truth);
        if let Some(m) = measurement.filter(|m| !marker_lost(scenario, m.capture_t_s)) {
            let _ = estimator.fuse(&MarkerObservation {
                capture_s: m.capture_t_s,
                position_camera_m: m.marker_camera_m,
                covariance_camera_m2: m.covariance_camera_m2,
            });
        }
        if step % estimator_div == 0 {
            carrier_estimate = match scenario.state_source {
                StateSource::Mocap => Some((truth.carrier_position_m, truth.carrier_velocity_m_s)),
                StateSource::Vision => {
                    let e = estimator.estimate_at(t);
                    let usable = e.position_enu_m.iter().all(|x| x.is_finite());
                    let tracking = usable && e.status == EstimatorStatus::Tracking;
                    observer.estimate(
                        tracking.then_some((e.position_enu_m, e.velocity_enu_m_s)),
                        truth.carrier_position_m,
                        truth.carrier_velocity_m_s,
                    );
                    estimate_view = usable.then(|| EstimateView {
                        status: track_of(e.status),
                        measurement_age_s: e.age_s,
                        deck_height_m: e.position_enu_m.z,
                    });
                    usable.then_some((e.position_enu_m, e.velocity_enu_m_s))
                }
            };
        }
        if step % supervisor_div == 0 && armed {
            // The supervisor's marker-loss policy, as in the graph; the lockstep has no autopilot
            // to hand back to, so an abort ends the run.
            let decision = policy.step(&Observations {
                now_s: t,
                graph_ready: true,
                estimate: match scenario.state_source {
                    StateSource::Mocap => Some(EstimateView {
                        status: Track::Tracking,
                        measurement_age_s: 0.0,
                        deck_height_m: truth.carrier_position_m.z,
                    }),
                    StateSource::Vision => estimate_view,
                },
                follower_height_m: Some(truth.follower_position_m.z),
                autopilot: Some(AutopilotView {
                    offboard_active: true,
                    armed,
                    landed: false,
                }),
                landing: observer.land_time_s().is_some(),
                process_lost: false,
            });
            if decision.abort {
                observer.aborted(t);
                break;
            }
            if decision.hold_descent {
                guidance.hold();
            } else {
                guidance.release();
            }
        }
        if step % guidance_div == 0 && armed {
            if let Some((x_t, v_t)) = carrier_estimate {
                let out = guidance.update(truth.follower_position_m, x_t, v_t);
                reference = VelocityReference::from(&out);
                observer.guidance(t, out.mode, truth.relative_position_m());
                if out.mode == Mode::Land {
                    armed = false;
                }
            }
        }
        if armed {
            observer.relative_vertical_velocity(
                t,
                truth.follower_velocity_m_s.z - truth.carrier_velocity_m_s.z,
            );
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
            observer.body_rate_command(rt.body_rate_flu_rad_s.norm());
            command = RateThrustCommand::from_specific_thrust(
                rt.body_rate_flu_rad_s,
                rt.thrust_specific_m_s2,
                mass,
            );
        }
        observer.time(t);
        if let Some(event) = world.step(dt, &command, armed) {
            let contact = match event {
                ContactEvent::Touchdown(td) => Contact::Deck {
                    offset_m: td.offset_m,
                    armed: td.armed,
                },
                ContactEvent::GroundContact(_) => Contact::Ground,
            };
            observer.contact(t + dt, contact);
            break;
        }
    }
    Ok(observer.finish(seed))
}

/// True while a `marker_loss` fault of the scenario hides the marker at capture time `t_s`.
fn marker_lost(scenario: &Scenario, t_s: f64) -> bool {
    scenario
        .faults
        .iter()
        .any(|f| f.kind == FaultKind::MarkerLoss && f.active_at(t_s))
}

fn track_of(status: EstimatorStatus) -> Track {
    match status {
        EstimatorStatus::Initializing => Track::Initializing,
        EstimatorStatus::Tracking => Track::Tracking,
        EstimatorStatus::Coasting => Track::Coasting,
        EstimatorStatus::Lost => Track::Lost,
    }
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
