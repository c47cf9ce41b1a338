//! The lockstep simulator: the flight graph's own service code in one thread, on simulated
//! time, deterministic for a seed.
//!
//! The estimator, guidance, control and supervisor are the `*Service` structs and the
//! [`Supervisor`] the processes run; this module plays the bus between them. Each sample is
//! built as its producer's process builds it (remora_msgs types, stamps in ns of simulated
//! time + [`CLOCK_OFFSET_NS`], so that no stamp is 0, which means "none" for an origin) and
//! handed to its consumers at the instant it is published, with their reactions:
//!
//! - FollowerState (the bridge, [`CONTROL_RATE_HZ`], the true state: the autopilot's estimate,
//!   paper Assumption 1.3) → estimator history, guidance and supervisor (latest), control
//!   (answers it at once with its newest fresh reference);
//! - MarkerMeasurement (the camera model at its capture time, delivered after its latency) →
//!   estimator: an accepted fusion publishes a CarrierEstimate at once;
//! - CarrierTelemetry (the scenario's `[carrier.telemetry]`, stamped at its validity time,
//!   delivered after its latency, from system id [`CARRIER_SYSTEM_ID`]) → estimator;
//! - CarrierEstimate (also on the estimator's tick when nothing was published in that step)
//!   → guidance: a new capture makes guidance step at once; supervisor (latest);
//! - VelocityReference (guidance's tick and new-capture steps) → control (latest; a new
//!   capture is answered at once with the last state, `ControlService::on_new_capture`);
//!   supervisor;
//! - SupervisorCommand (the supervisor's tick) → guidance (latest);
//! - AutopilotStatus (with each state) → control and supervisor: armed; in offboard while the
//!   supervisor requests it (the lockstep's t = 0 is the landing start, the instant SITL's
//!   world clock starts, so the autopilot engages at once).
//!
//! Events of one physics step run in this order: state (and control's answer), markers,
//! telemetry, estimator tick, supervisor tick, guidance tick. The rate/thrust command acts on the physics
//! until the next one. The readiness the supervisor waits for is that of the bridge,
//! estimator, guidance and control (the camera model is not a process here).
//!
//! Rates (all derived from the 500 Hz physics step): camera as the scenario says, Follower
//! state 250 Hz, estimator `estimator.rate_hz`, guidance `guidance.rate_hz`, supervisor
//! `supervisor.rate_hz`. A run ends at contact, at the end of the scenario, or when the
//! supervisor aborts or hands back (the lockstep has no autopilot to hand back to).

use crate::landing::{Contact, LandingObserver};
use crate::report::RunMetrics;
use remora_config::graph;
use remora_config::{Config, FaultKind, Scenario, StateSource};
use remora_control_service::{ControlService, StepOutcome, fresh};
use remora_core::{Quat, Vec3};
use remora_estimator_service::{EstimatorService, MarkerOutcome};
use remora_guidance_service::{GuidanceService, Latest};
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierStatus, CarrierTelemetry, GuidanceMode, Header,
    LandedState, MarkerMeasurement, SupervisorCommand, VelocityReference,
};
use remora_sim::{CameraModel, ContactEvent, FollowerState, RateThrustCommand, World};
use remora_supervisor::policy::Phase;
use remora_supervisor::supervisor::{Sample, Supervisor};

/// Rate of the Follower state stream, Hz (control answers every state).
pub const CONTROL_RATE_HZ: f64 = 250.0;

/// The MAVLink system id the simulated Carrier's telemetry comes from (the SITL world's).
pub use remora_sim::autopilot_wire::CARRIER_SYSTEM_ID;

/// Added to every stamp: simulated time t s is stamped `CLOCK_OFFSET_NS + t · 1e9` ns.
pub const CLOCK_OFFSET_NS: u64 = 1_000_000_000;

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

/// The stamp of simulated time `t_s` (≥ 0), ns.
pub fn stamp_ns(t_s: f64) -> u64 {
    CLOCK_OFFSET_NS + (t_s.max(0.0) * 1e9).round() as u64
}

/// The processes whose readiness the lockstep's supervisor waits for.
fn lockstep_graph() -> [graph::ProcessSpec; 4] {
    [
        graph::MAVLINK,
        graph::ESTIMATOR,
        graph::GUIDANCE,
        graph::CONTROL,
    ]
}

/// The graph of one run: the services and what each subscriber holds, plus the observer.
struct Graph<'a> {
    setup: &'a Setup,
    estimator: EstimatorService,
    guidance: GuidanceService,
    control: ControlService,
    supervisor: Supervisor,
    // guidance's subscriptions
    g_estimate: Latest<CarrierEstimate>,
    g_state: Latest<remora_msgs::FollowerState>,
    g_command: Latest<SupervisorCommand>,
    // control's subscriptions
    c_reference: Option<VelocityReference>,
    c_status: Option<AutopilotStatus>,
    /// The command acting on the physics, and whether the Follower is armed.
    command: RateThrustCommand,
    armed: bool,
    observer: LandingObserver,
    /// The truth of this step (what the observer compares with) and its time, s.
    truth: remora_sim::GroundTruth,
    t_s: f64,
    counts: SampleCounts,
    /// The newest published estimate (for the trace).
    last_estimate: Option<CarrierEstimate>,
}

/// One run's time series for a plot (`remora sim --trace FILE`): every
/// [`TRACE_PERIOD_S`] the Follower, the Carrier's truth, the published estimate and the
/// supervisor's phase; and every telemetry and marker fix as delivered (ENU, m).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Trace {
    pub scenario: String,
    pub seed: u64,
    /// s.
    pub t: Vec<f64>,
    pub follower_m: Vec<[f64; 3]>,
    pub carrier_m: Vec<[f64; 3]>,
    pub estimate_m: Vec<[f64; 3]>,
    /// The CarrierEstimate status name ("initializing", "tracking", "coasting", "lost",
    /// "telemetry"; "none" before the first).
    pub estimate_status: Vec<&'static str>,
    /// The estimate's manoeuvre NIS average ε̄ (`CarrierEstimate::manoeuvre_nis`,
    /// dimensionless; NaN before the first estimate).
    pub estimate_manoeuvre_nis: Vec<f64>,
    /// The estimate's manoeuvre bias statistic β (`CarrierEstimate::manoeuvre_bias`).
    pub estimate_manoeuvre_bias: Vec<f64>,
    /// The estimate declares the Carrier manoeuvring (`CarrierEstimate::manoeuvring`).
    pub estimate_manoeuvring: Vec<bool>,
    /// The guidance mode of the last reference, the paper's q (0 synchronize, 1 approach,
    /// 2 land; 255 before the first).
    pub guidance_mode: Vec<u8>,
    /// The supervisor's phase, `Phase`'s name in snake_case.
    pub phase: Vec<String>,
    /// Telemetry fixes: [validity t, x, y, z] as reported.
    pub telemetry_fixes: Vec<[f64; 4]>,
    /// Marker fixes: [capture t, x, y, z], the measurement put into ENU with the Follower's
    /// true pose at delivery (a few cm off while moving: the plot's only).
    pub marker_fixes: Vec<[f64; 4]>,
}

/// Period of the [`Trace`]'s series, s.
pub const TRACE_PERIOD_S: f64 = 0.05;

fn status_name(e: Option<&CarrierEstimate>) -> &'static str {
    match e.and_then(|e| e.status()) {
        None => "none",
        Some(CarrierStatus::Initializing) => "initializing",
        Some(CarrierStatus::Tracking) => "tracking",
        Some(CarrierStatus::Coasting) => "coasting",
        Some(CarrierStatus::Lost) => "lost",
        Some(CarrierStatus::Telemetry) => "telemetry",
    }
}

fn snake(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

/// Samples published on the lockstep's bus in one run (what a test of the glue counts).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleCounts {
    pub follower_state: u64,
    pub marker: u64,
    pub carrier_telemetry: u64,
    /// Telemetry samples the estimator refused (stale, jump, disagreeing, …).
    pub carrier_telemetry_rejected: u64,
    pub carrier_estimate: u64,
    pub velocity_reference: u64,
    pub rate_thrust: u64,
    pub supervisor_command: u64,
    /// Guidance steps on an estimate with a new capture (between its ticks or on them).
    pub guidance_new_capture_steps: u64,
    /// Commands re-answering the last state with a new capture (`on_new_capture`).
    pub control_reanswers: u64,
    /// Simulated time the supervisor first was in control (offboard engaged, descent
    /// allowed), s.
    pub in_control_s: Option<f64>,
}

impl Graph<'_> {
    fn ns_limit(s: f64) -> u64 {
        remora_config::InputLimits::ns(s)
    }

    /// Control's view of the autopilot: its newest status is fresh and shows OFFBOARD.
    fn control_sees_offboard(&self, now: u64) -> bool {
        let max_age = Self::ns_limit(self.setup.config.inputs.autopilot_status_max_age_s);
        fresh(self.c_status.as_ref(), now, max_age).is_some_and(|s| s.is_offboard())
    }

    /// The bridge publishes the Follower state (and the autopilot status) at `now`.
    fn publish_state(&mut self, now: u64) {
        let t = &self.truth;
        let s = remora_msgs::FollowerState::new(
            Header::stamped(now, 0),
            &t.follower_position_m,
            &t.follower_velocity_m_s,
            &t.follower_attitude,
            &t.follower_body_rate_flu_rad_s,
        );
        self.counts.follower_state += 1;
        let offboard = self.supervisor.command(now).requests_offboard();
        let status = AutopilotStatus {
            header: Header::stamped(now, 0),
            last_heartbeat_ns: now,
            custom_mode: 0,
            armed: self.armed.into(),
            base_mode: 0,
            offboard_active: offboard.into(),
            link_alive: 1,
            landed: LandedState::InAir as u8,
            reserved: [0; 7],
        };
        self.c_status = Some(status);
        self.supervisor
            .receive(Sample::AutopilotStatus(status), now);
        self.supervisor.receive(Sample::FollowerState(s), now);
        if self.setup.scenario.state_source == StateSource::Vision {
            self.estimator.on_follower_state(&s);
        }
        self.g_state.set(s, now);
        // control answers every state at once
        let limits = &self.setup.config.inputs;
        let offboard = self.control_sees_offboard(now);
        let reference = fresh(
            self.c_reference.as_ref(),
            now,
            Self::ns_limit(limits.velocity_reference_max_age_s),
        );
        if let StepOutcome::Command { command, .. } = self.control.on_state(&s, reference, offboard)
        {
            self.publish_command(&command, now);
        }
    }

    /// Control's command reaches the bridge (and the supervisor).
    fn publish_command(&mut self, c: &remora_msgs::RateThrustCommand, now: u64) {
        if c.validate().is_err() {
            return; // the control process refuses to publish it (never expected)
        }
        self.counts.rate_thrust += 1;
        self.supervisor.receive(Sample::RateThrust(*c), now);
        self.observer.body_rate_command(c.body_rate().norm());
        self.command = RateThrustCommand::from_specific_thrust(
            c.body_rate(),
            c.thrust_specific_m_s2,
            self.setup.world.follower.mass_kg,
        );
    }

    /// A processed frame reaches the estimator at `now`.
    fn publish_marker(&mut self, m: MarkerMeasurement, now: u64) -> bool {
        self.counts.marker += 1;
        self.supervisor.receive(Sample::Marker(m), now);
        if let MarkerOutcome::Accepted(_) = self.estimator.on_marker(&m)
            && let Some(e) = self.estimator.estimate(now, 0)
        {
            self.publish_estimate(e, now);
            return true;
        }
        false
    }

    /// A telemetry fix reaches the estimator at `now`.
    fn publish_telemetry(&mut self, t: CarrierTelemetry, now: u64) {
        self.counts.carrier_telemetry += 1;
        if t.validate().is_err() || self.estimator.on_telemetry(&t, now).is_err() {
            self.counts.carrier_telemetry_rejected += 1;
        }
    }

    fn publish_estimate(&mut self, e: CarrierEstimate, now: u64) {
        self.counts.carrier_estimate += 1;
        let t = &self.truth;
        let tracking = e.status() == Some(CarrierStatus::Tracking);
        self.observer.estimate(
            tracking.then(|| (e.position(), e.velocity())),
            t.carrier_position_m,
            t.carrier_velocity_m_s,
        );
        self.supervisor.receive(Sample::CarrierEstimate(e), now);
        let new_capture = self.guidance.is_new_capture(&e);
        self.g_estimate.set(e, e.header.stamp_ns);
        self.last_estimate = Some(e);
        if new_capture {
            self.counts.guidance_new_capture_steps += 1;
            self.guidance_step(now);
        }
    }

    /// One guidance step on its fresh inputs (tick or new capture).
    fn guidance_step(&mut self, now: u64) {
        let fresh_estimate = self.g_estimate.fresh(now).copied();
        let (_, reference) = self.guidance.step(
            self.g_command.fresh(now),
            self.g_state.fresh(now),
            fresh_estimate.as_ref(),
        );
        if let Some(r) = reference {
            self.publish_reference(r, now);
        }
    }

    fn publish_reference(&mut self, r: VelocityReference, now: u64) {
        self.counts.velocity_reference += 1;
        self.supervisor.receive(Sample::VelocityReference(r), now);
        if let Some(mode) = r.mode() {
            let mode = match mode {
                GuidanceMode::Synchronize => remora_guidance::Mode::Synchronize,
                GuidanceMode::Approach => remora_guidance::Mode::Approach,
                GuidanceMode::Land => remora_guidance::Mode::Land,
            };
            self.observer
                .guidance(self.t_s, mode, self.truth.relative_position_m());
            if mode == remora_guidance::Mode::Land {
                // the autopilot's land mode: disarmed at once, the deck takes the Follower
                self.armed = false;
            }
        }
        self.c_reference = Some(r);
        let limits = &self.setup.config.inputs;
        let offboard = self.control_sees_offboard(now);
        if let Some(c) = self.control.on_new_capture(
            &r,
            offboard,
            now,
            Self::ns_limit(limits.follower_state_max_age_s),
        ) {
            self.counts.control_reanswers += 1;
            self.publish_command(&c, now);
        }
    }

    /// Motion capture instead of the estimator: the true Carrier, tracking.
    fn mocap_estimate(&self, now: u64) -> CarrierEstimate {
        let t = &self.truth;
        CarrierEstimate::new(
            Header::stamped(now, 0),
            CarrierStatus::Tracking,
            &t.carrier_position_m,
            &t.carrier_velocity_m_s,
            &Vec3::zeros(),
            &Vec3::zeros(),
            0.0,
            0,
            0,
        )
    }
}

/// One run with `seed`; returns its metrics.
pub fn run(setup: &Setup, seed: u64) -> anyhow::Result<RunMetrics> {
    run_counted(setup, seed).map(|(m, _)| m)
}

/// One run with `seed`; its metrics and the samples its bus carried.
pub fn run_counted(setup: &Setup, seed: u64) -> anyhow::Result<(RunMetrics, SampleCounts)> {
    run_inner(setup, seed, None)
}

/// One run with `seed`; its metrics and its [`Trace`].
pub fn run_traced(setup: &Setup, seed: u64) -> anyhow::Result<(RunMetrics, Trace)> {
    let mut trace = Trace {
        scenario: setup.scenario.name.clone(),
        seed,
        ..Default::default()
    };
    let (m, _) = run_inner(setup, seed, Some(&mut trace))?;
    Ok((m, trace))
}

fn run_inner(
    setup: &Setup,
    seed: u64,
    mut trace: Option<&mut Trace>,
) -> anyhow::Result<(RunMetrics, SampleCounts)> {
    let scenario = &setup.scenario;
    let config = &setup.config;
    let physics_hz = setup.world.physics_rate_hz;
    let dt = 1.0 / physics_hz;
    let control_div = divider(physics_hz, CONTROL_RATE_HZ);
    let estimator_div = divider(physics_hz, config.estimator.rate_hz);
    let guidance_div = divider(physics_hz, config.guidance.rate_hz);
    let supervisor_div = divider(physics_hz, config.supervisor.rate_hz);

    let mut start = FollowerState::hovering(
        Vec3::from(scenario.follower.position),
        &setup.world.follower,
    );
    start.attitude = Quat::from_euler_angles(0.0, 0.0, scenario.follower.yaw);
    let mut world =
        World::new(&setup.world, start, seed).map_err(|e| anyhow::anyhow!("world model: {e}"))?;
    let mut camera = CameraModel::new(&setup.camera, seed);
    let mut telemetry = scenario
        .carrier
        .telemetry
        .as_ref()
        .map(|p| remora_sim::TelemetryModel::new(p, seed));
    let limits = &config.inputs;
    let ns = remora_config::InputLimits::ns;
    let mut g = Graph {
        setup,
        estimator: EstimatorService::new(config.estimator.clone())
            .map_err(|e| anyhow::anyhow!("estimator: {e}"))?,
        guidance: GuidanceService::new(config.guidance.clone()),
        control: ControlService::new(config.control.clone(), config.guidance.heading_enu_rad),
        supervisor: Supervisor::new(
            config.supervisor.clone(),
            config.inputs.clone(),
            &lockstep_graph(),
        ),
        g_estimate: Latest::new(ns(limits.carrier_estimate_max_age_s)),
        g_state: Latest::new(ns(limits.follower_state_max_age_s)),
        g_command: Latest::new(ns(limits.supervisor_command_max_age_s)),
        c_reference: None,
        c_status: None,
        command: RateThrustCommand::from_specific_thrust(
            Vec3::zeros(),
            remora_core::GRAVITY_M_S2,
            setup.world.follower.mass_kg,
        ),
        armed: true,
        observer: LandingObserver::new(scenario.duration_s, estimator_div as f64 * dt),
        truth: world.truth(),
        t_s: 0.0,
        counts: SampleCounts::default(),
        last_estimate: None,
    };
    let vision = scenario.state_source == StateSource::Vision;
    let steps = (scenario.duration_s * physics_hz).ceil() as u64;
    for step in 0..steps {
        let t = step as f64 * dt;
        let now = stamp_ns(t);
        g.truth = world.truth();
        g.t_s = t;
        if g.armed {
            if step % control_div == 0 {
                g.publish_state(now);
            }
            let mut published = false;
            if let Some(m) = camera.sample(&g.truth)
                && vision
            {
                let capture = stamp_ns(m.capture_t_s);
                let header = Header::stamped(capture, capture);
                let frame = if marker_lost(scenario, m.capture_t_s) {
                    MarkerMeasurement::no_detection(header)
                } else {
                    MarkerMeasurement::detection(
                        header,
                        0,
                        &m.marker_camera_m,
                        &m.covariance_camera_m2,
                        0.0,
                        0.0,
                        0,
                    )
                };
                if let Some(tr) = trace.as_deref_mut()
                    && !marker_lost(scenario, m.capture_t_s)
                {
                    let mount = remora_estimator::CameraMount::from_params(&config.estimator);
                    let t = &g.truth;
                    let p = mount.invert(
                        &remora_estimator::FollowerSample {
                            t_s: m.capture_t_s,
                            position_enu_m: t.follower_position_m,
                            velocity_enu_m_s: t.follower_velocity_m_s,
                            attitude: t.follower_attitude,
                        },
                        &m.marker_camera_m,
                    );
                    tr.marker_fixes.push([m.capture_t_s, p.x, p.y, p.z]);
                }
                published = g.publish_marker(frame, now);
            }
            if let Some(f) = telemetry.as_mut().and_then(|m| m.sample(&g.truth))
                && vision
                && !telemetry_lost(scenario, f.valid_t_s)
            {
                let sample = CarrierTelemetry::new(
                    Header::stamped(stamp_ns(f.valid_t_s), 0),
                    &f.position_m,
                    &f.velocity_m_s,
                    CARRIER_SYSTEM_ID,
                );
                g.publish_telemetry(sample, now);
                if let Some(tr) = trace.as_deref_mut() {
                    let p = f.position_m;
                    tr.telemetry_fixes.push([f.valid_t_s, p.x, p.y, p.z]);
                }
            }
            if step % estimator_div == 0 && !published {
                let e = if vision {
                    g.estimator.estimate(now, 0)
                } else {
                    Some(g.mocap_estimate(now))
                };
                if let Some(e) = e {
                    g.publish_estimate(e, now);
                }
            }
            if step % supervisor_div == 0 {
                g.supervisor.step(now, false);
                if g.counts.in_control_s.is_none()
                    && g.supervisor.policy().phase() == Phase::InControl
                {
                    g.counts.in_control_s = Some(t);
                }
                if matches!(
                    g.supervisor.policy().phase(),
                    Phase::Aborting | Phase::HandedBack
                ) {
                    g.observer
                        .aborted(t, g.supervisor.policy().reason().map(|r| r.name()));
                    break;
                }
                let c = g.supervisor.command(now);
                g.counts.supervisor_command += 1;
                g.g_command.set(c, now);
            }
            if step % guidance_div == 0 {
                g.guidance_step(now);
            }
        }
        if let Some(tr) = trace.as_deref_mut()
            && step % divider(physics_hz, 1.0 / TRACE_PERIOD_S) == 0
        {
            let t_ = &g.truth;
            let e = g.last_estimate;
            tr.t.push(t);
            tr.follower_m.push(t_.follower_position_m.into());
            tr.carrier_m.push(t_.carrier_position_m.into());
            tr.estimate_m
                .push(e.map_or([f64::NAN; 3], |e| e.position_enu_m));
            tr.estimate_status.push(status_name(e.as_ref()));
            tr.estimate_manoeuvre_nis
                .push(e.map_or(f64::NAN, |e| e.manoeuvre_nis));
            tr.estimate_manoeuvre_bias
                .push(e.map_or(f64::NAN, |e| e.manoeuvre_bias));
            tr.estimate_manoeuvring
                .push(e.is_some_and(|e| e.is_manoeuvring()));
            tr.guidance_mode
                .push(g.c_reference.map_or(u8::MAX, |r| r.mode));
            tr.phase
                .push(snake(&format!("{:?}", g.supervisor.policy().phase())));
        }
        if g.armed {
            g.observer.relative_vertical_velocity(
                t,
                g.truth.follower_velocity_m_s.z - g.truth.carrier_velocity_m_s.z,
            );
        }
        g.observer.time(t);
        if let Some(event) = world.step(dt, &g.command, g.armed) {
            let contact = match event {
                ContactEvent::Touchdown(td) => Contact::Deck {
                    offset_m: td.offset_m,
                    armed: td.armed,
                },
                ContactEvent::GroundContact(_) => Contact::Ground,
            };
            g.observer.contact(t + dt, contact);
            break;
        }
    }
    let go_arounds = g.supervisor.policy().go_arounds();
    g.observer.go_arounds(go_arounds);
    Ok((g.observer.finish(seed), g.counts))
}

/// True while a `marker_loss` fault of the scenario hides the marker at capture time `t_s`.
fn marker_lost(scenario: &Scenario, t_s: f64) -> bool {
    scenario
        .faults
        .iter()
        .any(|f| f.kind == FaultKind::MarkerLoss && f.active_at(t_s))
}

/// True while a `telemetry_loss` fault of the scenario drops the fixes valid at `t_s`.
fn telemetry_lost(scenario: &Scenario, t_s: f64) -> bool {
    scenario
        .faults
        .iter()
        .any(|f| f.kind == FaultKind::TelemetryLoss && f.active_at(t_s))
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
