//! No heap allocation per filter step, for every motion model: a counting global allocator
//! around push_follower / fuse / estimate_at after the filter is built.

// The counting allocator needs `unsafe impl GlobalAlloc`; nothing else here is unsafe.
#![allow(unsafe_code)]

use remora_core::{Quat, Vec3};
use remora_estimator::{
    CarrierFilter, EstimatorParams, FollowerSample, MarkerObservation, ModelKind,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    /// Allocations made by this thread (other test threads do not count).
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|a| a.get())
}

#[test]
fn no_model_allocates_per_step() {
    for model in ModelKind::ALL {
        // GIVEN a filter of this model (built: allocation allowed here)
        let mut f = CarrierFilter::new(EstimatorParams {
            model,
            ..EstimatorParams::paper()
        })
        .unwrap();
        let follower = |t: f64| FollowerSample {
            t_s: t,
            position_enu_m: Vec3::new(0.3 * t, 0.0, 2.5),
            velocity_enu_m_s: Vec3::new(0.3, 0.0, 0.0),
            attitude: Quat::from_euler_angles(0.02, 0.01, 0.5),
        };
        let carrier = |t: f64| Vec3::new((0.5 * t).cos(), (0.5 * t).sin(), 1.0);
        // WHEN it runs 2000 steps (8 Follower states, a measurement — every 50th an outlier —
        // and an estimate each), including initialisation, gating and re-initialisation
        let before = allocations();
        let mut t = 0.0;
        for k in 0..2000 {
            for _ in 0..8 {
                t += 1.0 / 240.0;
                f.push_follower(follower(t)).unwrap();
            }
            let c = t - 0.03;
            let mut y = f.camera().measure(&follower(c), &carrier(c));
            if k % 50 == 49 {
                y.x += 2.0;
            }
            let _ = f.fuse(&MarkerObservation {
                capture_s: c,
                position_camera_m: y,
                covariance_camera_m2: remora_core::Mat3::zeros(),
            });
            std::hint::black_box(f.estimate_at(t));
            std::hint::black_box(f.mode_probabilities());
        }
        // THEN nothing was allocated
        assert_eq!(allocations() - before, 0, "{model:?}");
        assert!(f.estimate_at(t).accepted > 1900);
    }
}
