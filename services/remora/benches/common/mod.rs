//! What more than one bench times, defined once.

use remora::latency::Dist;
use remora_config::Config;
use remora_control::{Controller, ControllerInputs, VelocityReference};
use remora_core::{Quat, Vec3};
use remora_guidance::Guidance;
use std::hint::black_box;
use std::time::Instant;

/// Wall time of each of `n` calls of `f(i)`, µs.
#[allow(dead_code)] // used by some of the benches that include this module
pub fn time_each(n: usize, mut f: impl FnMut(usize)) -> Dist {
    Dist::from_us(
        (0..n)
            .map(|i| {
                let t0 = Instant::now();
                f(i);
                t0.elapsed().as_nanos() as f64 * 1e-3
            })
            .collect(),
    )
}

/// The state path's in-process compute beyond the bridge's decode: one control step
/// ([`ControlStep`]) and the bridge's path for one command (`Bridge::on_command`: checks +
/// SET_ATTITUDE_TARGET encode; `Link::send`: MAVLink 2 serialisation + `sendto` on a UDP
/// socket nobody reads, as in flight but waking no one), `n` of each.
#[allow(dead_code)] // used by some of the benches that include this module
pub fn state_path_compute(config: &Config, n: usize) -> (Dist, Dist) {
    let mut step = ControlStep::new(config);
    let control = time_each(n, |i| step.run(i));
    let sink = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut params = config.mavlink.clone();
    params.endpoint = format!("udpout:{}", sink.local_addr().unwrap());
    let link = remora_mavlink::Link::open(&params).expect("a UDP link");
    let mut bridge = remora_mavlink::Bridge::new(params.clone(), 0);
    let t0 = remora_bus::now_ns();
    let mut sent = 0u64;
    let encode_send = time_each(n, |i| {
        let now = t0 + (i as u64 + 1) * 1000;
        let cmd = remora_mavlink::RateThrustIn {
            stamp_ns: now,
            body_rate_flu: Vec3::new(0.1, -0.2, 0.05),
            thrust_specific: 9.81,
            land: false,
        };
        if let Some(m) = bridge.on_command(cmd, now) {
            sent += u64::from(link.send(&m).is_ok());
        }
    });
    assert!(
        sent > 0,
        "the bridge sent nothing: the timing would be of the refusal path"
    );
    (control, encode_send)
}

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
