//! Cost of one filter step of each motion model (not a test: prints distributions, asserts
//! nothing). A step is what the estimator does per camera frame at 30 Hz: push the Follower
//! states since the last frame, fuse the frame's measurement, publish `estimate_at(now)`.
//! Also counts heap allocations over the timed steps (a counting global allocator): 0 expected.
//!
//! Run: `cargo bench -p remora-estimator --bench models`.

use remora_core::{Quat, Vec3};
use remora_estimator::{
    CarrierFilter, EstimatorParams, FollowerSample, MarkerObservation, ModelKind,
};
use remora_testkit::bench::{CountingAllocator, Distribution};
use std::hint::black_box;
use std::time::Instant;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn carrier_at(t: f64) -> Vec3 {
    Vec3::new((0.4 * t).cos(), (0.4 * t).sin(), 1.0)
}

fn follower_at(t: f64) -> FollowerSample {
    FollowerSample {
        t_s: t,
        position_enu_m: carrier_at(t) + Vec3::new(0.05, -0.03, 1.5),
        velocity_enu_m_s: Vec3::new(-0.4 * (0.4 * t).sin(), 0.4 * (0.4 * t).cos(), 0.0),
        attitude: Quat::from_euler_angles(0.05, -0.03, 0.2),
    }
}

fn main() {
    let steps = 20_000;
    println!(
        "estimator step (8 Follower states + fuse + estimate_at), {steps} steps per model; \
         machine: {} ({} cores)",
        std::env::consts::ARCH,
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    for model in ModelKind::ALL {
        let mut f = CarrierFilter::new(EstimatorParams {
            model,
            ..EstimatorParams::default()
        })
        .unwrap();
        let (mut t, mut k) = (0.0, 0usize);
        let mut step = |f: &mut CarrierFilter| {
            for _ in 0..8 {
                t += 1.0 / 240.0;
                let _ = f.push_follower(follower_at(t));
            }
            let capture = t - 0.03;
            let noise = Vec3::new((k as f64).sin(), (1.7 * k as f64).cos(), 0.3) * 0.03;
            let y = f
                .camera()
                .measure(&follower_at(capture), &carrier_at(capture))
                + noise;
            let _ = f.fuse(&MarkerObservation {
                capture_s: capture,
                position_camera_m: y,
                covariance_camera_m2: remora_core::Mat3::zeros(),
            });
            k += 1;
            black_box(f.estimate_at(t));
        };
        for _ in 0..300 {
            step(&mut f);
        }
        // The samples' buffer is allocated before the count starts.
        let mut ns = Vec::with_capacity(steps);
        let before = CountingAllocator::allocations();
        for _ in 0..steps {
            let t0 = Instant::now();
            step(&mut f);
            ns.push(t0.elapsed().as_nanos() as f64);
        }
        let allocations = CountingAllocator::allocations() - before;
        let d = Distribution::of(ns);
        println!(
            "{:<4} p50 {:>7.0} ns  p99 {:>7.0} ns  max {:>8.0} ns  allocations/step {}",
            model.name(),
            d.p50,
            d.p99,
            d.max,
            allocations as f64 / steps as f64
        );
    }
}
