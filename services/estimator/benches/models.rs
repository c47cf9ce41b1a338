//! Cost of one filter step of each motion model (not a test: prints distributions, asserts
//! nothing). A step is what the estimator does per camera frame at 30 Hz: push the Follower
//! states since the last frame, fuse the frame's measurement, publish `estimate_at(now)`.
//! Also counts heap allocations over the timed steps (a counting global allocator): 0 expected.
//!
//! Run: `cargo bench -p remora-estimator --bench models`.

// The counting allocator needs `unsafe impl GlobalAlloc`; nothing else here is unsafe.
#![allow(unsafe_code)]

use remora_core::{Quat, Vec3};
use remora_estimator::{
    CarrierFilter, EstimatorParams, FollowerSample, MarkerObservation, ModelKind,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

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
    for model in [ModelKind::Cv, ModelKind::Ca, ModelKind::Ct, ModelKind::Imm] {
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
            });
            k += 1;
            black_box(f.estimate_at(t));
        };
        for _ in 0..300 {
            step(&mut f);
        }
        let mut ns = Vec::with_capacity(steps);
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..steps {
            let t0 = Instant::now();
            step(&mut f);
            ns.push(t0.elapsed().as_nanos() as f64);
        }
        let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
        ns.sort_by(|a, b| a.total_cmp(b));
        let q = |p: f64| ns[((p * ns.len() as f64).ceil() as usize).clamp(1, ns.len()) - 1];
        println!(
            "{:<4} p50 {:>7.0} ns  p99 {:>7.0} ns  max {:>8.0} ns  allocations/step {}",
            model.name(),
            q(0.5),
            q(0.99),
            ns[ns.len() - 1],
            allocations as f64 / steps as f64
        );
    }
}
