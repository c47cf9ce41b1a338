//! Benchmarks of the flight core (not tests: they print distributions, they assert nothing).
//!
//! - the cost of one step of each layer — estimator (predict + fuse), guidance, control
//!   (velocity + attitude), world model — p50 / p99 / max in ns;
//! - the lockstep speed: wall time of whole simulated landings, and the real-time factor;
//! - heap allocations per control step (a counting global allocator), which must be 0.
//!
//! Run: `cargo bench -p remora --bench layers`.

mod common;

use remora::lockstep::{self, Setup};
use remora_config::{Config, Scenario};
use remora_control::{ControllerInputs, VelocityReference};
use remora_core::{Quat, Vec3};
use remora_estimator::{CarrierEstimator, FollowerSample, MarkerObservation};
use remora_guidance::Guidance;
use remora_sim::{FollowerState, RateThrustCommand, World};
use remora_testkit::bench::{CountingAllocator, Distribution, time_each};
use std::hint::black_box;
use std::path::Path;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn print_distribution(name: &str, ns: Vec<f64>) {
    let d = Distribution::of(ns);
    println!(
        "{name:<34} n={:<7} p50 {:>9.0} ns  p99 {:>9.0} ns  max {:>9.0} ns",
        d.n, d.p50, d.p99, d.max
    );
}

fn main() {
    println!(
        "machine: {} cores, {}",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0),
        std::env::consts::ARCH
    );
    let config = Config::default();
    let n = 20_000;

    // Estimator: one predict-to-now (estimate_at) and one fusion of a measurement.
    let mut est = CarrierEstimator::new(config.estimator.clone()).unwrap();
    let pose = |t: f64| FollowerSample {
        t_s: t,
        position_enu_m: Vec3::new(0.1 * t, 0.0, 2.5),
        velocity_enu_m_s: Vec3::new(0.1, 0.0, 0.0),
        attitude: Quat::identity(),
    };
    let marker = |t: f64| MarkerObservation {
        capture_s: t,
        position_camera_m: Vec3::new(0.0, 0.0, 1.5 + 0.001 * (t * 7.0).sin()),
        covariance_camera_m2: remora_core::Mat3::zeros(),
    };
    for i in 0..10 {
        est.push_follower(pose(i as f64 * 0.004)).unwrap();
    }
    let mut t = 0.04;
    print_distribution(
        "estimator fuse (predict+update)",
        time_each(n, |_| {
            t += 0.004;
            est.push_follower(pose(t)).unwrap();
            black_box(est.fuse(&marker(t)).ok());
        }),
    );
    print_distribution(
        "estimator estimate_at (predict)",
        time_each(n, |i| {
            black_box(est.estimate_at(t + i as f64 * 1e-4));
        }),
    );

    // Guidance.
    let mut guidance = Guidance::new(config.guidance.clone());
    print_distribution(
        "guidance update",
        time_each(n, |i| {
            let s = i as f64 * 1e-3;
            black_box(guidance.update(
                Vec3::new(s.sin(), 0.75, 2.5),
                Vec3::new(0.0, 1.0, 1.0),
                Vec3::new(-0.25, 0.0, 0.0),
            ));
        }),
    );

    // Control (velocity + attitude).
    let mut step = common::ControlStep::new(&config);
    print_distribution(
        "control step (velocity+attitude)",
        time_each(n, |i| step.run(i)),
    );

    // World model, one 500 Hz physics step.
    let world_params = remora_sim::WorldParams::default();
    let mut world = World::new(
        &world_params,
        FollowerState::hovering(Vec3::new(0.0, 0.0, 2.5), &world_params.follower),
        1,
    )
    .unwrap();
    let hover =
        RateThrustCommand::from_specific_thrust(Vec3::zeros(), remora_core::GRAVITY_M_S2, 1.0);
    print_distribution(
        "world step (500 Hz)",
        time_each(n, |_| {
            black_box(world.step(0.002, &hover, true));
        }),
    );

    // Allocations per control step: a full layer chain, many steps.
    let controller = step.controller();
    let before = CountingAllocator::allocations();
    for i in 0..10_000 {
        let tt = t + i as f64 * 0.004;
        let _ = est.push_follower(pose(tt));
        let _ = est.fuse(&marker(tt));
        let e = est.estimate_at(tt);
        let g = guidance.update(
            Vec3::new(0.0, 0.75, 2.5),
            e.position_enu_m,
            e.velocity_enu_m_s,
        );
        let rt = controller.step(
            &ControllerInputs {
                follower_velocity_enu: Vec3::zeros(),
                follower_attitude: Quat::identity(),
                reference: VelocityReference::from(&g),
                heading_enu_rad: 0.0,
            },
            0.004,
        );
        black_box(world.step(
            0.004,
            &RateThrustCommand::from_specific_thrust(
                rt.body_rate_flu_rad_s,
                rt.thrust_specific_m_s2,
                1.0,
            ),
            true,
        ));
    }
    let allocations = CountingAllocator::allocations() - before;
    println!("heap allocations over 10000 estimator+guidance+control+world steps: {allocations}");

    // Lockstep speed: whole landings.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    for name in [
        "paper-circle-025-mocap",
        "paper-circle-025-vision",
        "paper-line-040-vision",
    ] {
        let scenario = Scenario::load(&root.join(format!("{name}.toml"))).unwrap();
        let config = scenario.config_over(&Config::default(), name).unwrap();
        let setup = Setup::new(scenario, config);
        let mut simulated = Vec::new();
        let wall = time_each(200, |i| {
            let r = lockstep::run(&setup, 1 + i as u64).unwrap();
            simulated.push(r.end_time_s);
        });
        let total_sim: f64 = simulated.iter().sum();
        let total_wall: f64 = wall.iter().sum::<f64>() * 1e-9;
        print_distribution(&format!("lockstep run {name} (wall)"), wall.clone());
        println!(
            "{:<34} simulated {:.1} s per run on average, real-time factor {:.0}x, a 20 s landing in {:.2} ms",
            "",
            total_sim / simulated.len() as f64,
            total_sim / total_wall,
            20.0 / (total_sim / total_wall) * 1e3
        );
    }
}
