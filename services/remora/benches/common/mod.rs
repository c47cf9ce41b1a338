//! What more than one bench times, defined once.

use remora_config::Config;
use remora_control::{Controller, ControllerInputs, VelocityReference};
use remora_core::{Quat, Vec3};
use remora_guidance::Guidance;
use std::hint::black_box;

/// One control step (velocity and attitude layers, dt 4 ms) against a guidance reference for
/// a Follower 0.75 m off a Carrier moving west at 0.25 m/s; the Follower's state varies with
/// the step number.
pub struct ControlStep {
    controller: Controller,
    reference: VelocityReference,
}

impl ControlStep {
    pub fn new(config: &Config) -> Self {
        let reference = VelocityReference::from(&Guidance::new(config.guidance.clone()).update(
            Vec3::new(0.0, 0.75, 2.5),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(-0.25, 0.0, 0.0),
        ));
        Self {
            controller: Controller::new(config.control.clone()),
            reference,
        }
    }

    /// The controller, as the steps left it.
    #[allow(dead_code)] // used by one of the benches that include this module
    pub fn controller(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Step `i` of a run.
    pub fn run(&mut self, i: usize) {
        let s = i as f64 * 1e-3;
        black_box(self.controller.step(
            &ControllerInputs {
                follower_velocity_enu: Vec3::new(0.1 * s.sin(), 0.0, 0.0),
                follower_attitude: Quat::from_euler_angles(0.05 * s.cos(), 0.0, 0.0),
                reference: self.reference,
                heading_enu_rad: 0.0,
            },
            0.004,
        ));
    }
}
