//! Contract: a physics step (World::step) and a camera sample (CameraModel::sample) never
//! allocate on the heap. Checked with a counting global allocator (own test binary).
#![allow(unsafe_code)] // the GlobalAlloc impl; only in this test binary

use remora_core::Vec3;
use remora_sim::{
    CameraModel, CameraModelParams, CarrierTrajectory, FollowerState, RateThrustCommand, World,
    WorldParams,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_and_sampling_do_not_allocate() {
    // GIVEN a world with gusts on a smoothed waypoint path and a camera with a long latency
    let mut p = WorldParams::default();
    p.wind.gust_std_m_s2 = [0.3, 0.3, 0.1];
    p.carrier.trajectory = CarrierTrajectory::Waypoints {
        points: vec![[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [2.0, 2.0, 1.0]],
        speed: 0.5,
        smoothing_s: 1.0,
    };
    let s = FollowerState::hovering(Vec3::new(0.0, 0.0, 2.5), &p.follower);
    let mut world = World::new(&p, s, 42).unwrap();
    let cam_params = CameraModelParams {
        latency_s: 0.2,
        dropout_prob: 0.1,
        ..Default::default()
    };
    let mut cam = CameraModel::new(&cam_params, 42);
    let cmd = RateThrustCommand {
        body_rate_flu_rad_s: Vec3::zeros(),
        thrust_n: p.follower.hover_thrust_n(),
    };
    // WHEN 10 s are simulated at 500 Hz (plus one large, sub-stepped call)
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut measurements = 0usize;
    for _ in 0..5000 {
        world.step(0.002, &cmd, true);
        if cam.sample(&world.truth()).is_some() {
            measurements += 1;
        }
    }
    world.step(0.5, &cmd, true);
    let after = ALLOCS.load(Ordering::Relaxed);
    // THEN nothing was allocated, and the camera did deliver (until the deck left the view)
    assert_eq!(after - before, 0);
    assert!(measurements > 30, "{measurements}");
}
