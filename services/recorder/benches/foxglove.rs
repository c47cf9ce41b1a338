//! Cost of the Foxglove channels (not a test: prints distributions, asserts nothing).
//!
//! - `view`: one flight-second of samples at the SITL rates (Follower state, ground truth and
//!   setpoints 200 Hz, estimates 100 Hz, references 50 Hz, markers 30 Hz, supervisor 20 Hz)
//!   through [`FoxgloveView`]: the derived messages and their JSON, per flight-second.
//! - `jpeg`: one `/camera/image` message of a 320×240 BGR frame (JPEG + base64 + JSON), done on
//!   the recorder's encoder thread at `recorder.image_rate_hz` (5 Hz by default).
//!
//! CPU share = time per flight-second / 1 s. Run: `cargo bench -p remora-recorder --bench foxglove`.

use remora_config::Config;
use remora_msgs::{
    CarrierEstimate, FollowerState, FrameHeader, GroundTruth, Header, MarkerMeasurement,
    PixelFormat, RateThrustCommand, SupervisorCommand, VelocityReference,
};
use remora_recorder::foxglove::{Feed, FoxgloveView, SceneParams, image_message};
use remora_testkit::bench::{Distribution, time_each};
use std::hint::black_box;

const Q: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn header(seq: u64, ns: u64) -> Header {
    Header {
        seq,
        stamp_ns: ns,
        origin_ns: ns,
        publish_ns: ns + 1_000,
    }
}

/// Feeds flight-second `s` (5 ms steps) to the view; returns the JSON bytes produced.
fn one_second(view: &mut FoxgloveView, s: u64) -> usize {
    let mut out = Vec::new();
    let mut bytes = 0;
    for k in 0..200u64 {
        let i = s * 200 + k;
        let ns = 1_000_000_000 + i * 5_000_000;
        let t = i as f64 * 0.005;
        let carrier = [(0.25 * t).cos(), (0.25 * t).sin(), 1.0];
        let follower = [carrier[0] + 0.05, carrier[1], 2.0];
        GroundTruth {
            header: header(i + 1, ns),
            sim_time_s: t,
            follower_position_enu_m: follower,
            follower_velocity_enu_m_s: [0.0; 3],
            follower_attitude_enu_flu: Q,
            follower_body_rate_flu_rad_s: [0.0; 3],
            carrier_position_enu_m: carrier,
            carrier_velocity_enu_m_s: [0.25, 0.0, 0.0],
            carrier_acceleration_enu_m_s2: [0.0; 3],
            carrier_attitude_enu_flu: Q,
            deck_radius_m: 0.25,
            armed: 1,
            contact: 0,
            reserved: [0; 6],
        }
        .feed("ground_truth", view, &mut out);
        FollowerState {
            header: header(i + 1, ns),
            position_enu_m: follower,
            velocity_enu_m_s: [0.25, 0.0, -0.1],
            attitude_enu_flu: Q,
            body_rate_flu_rad_s: [0.0; 3],
        }
        .feed("follower_state", view, &mut out);
        let mut sent = RateThrustCommand {
            header: header(i + 1, ns),
            body_rate_flu_rad_s: [0.0; 3],
            thrust_specific_m_s2: 9.81,
            mode: 1,
            reserved: [0; 7],
        };
        sent.header.publish_ns = ns + 1_500_000;
        sent.feed(remora_msgs::TOPIC_SETPOINT_SENT, view, &mut out);
        if k % 2 == 0 {
            CarrierEstimate {
                header: header(i / 2 + 1, ns),
                position_enu_m: carrier,
                velocity_enu_m_s: [0.25, 0.0, 0.0],
                position_std_m: [0.01; 3],
                velocity_std_m_s: [0.05; 3],
                last_measurement_age_s: 0.03,
                accepted: i,
                rejected: 0,
                status: 1,
                reserved: [0; 7],
            }
            .feed("carrier_estimate", view, &mut out);
        }
        if k % 4 == 0 {
            VelocityReference {
                header: header(i / 4 + 1, ns),
                velocity_ref_enu_m_s: [0.0; 3],
                gamma_enu_m_s: [0.0; 3],
                jacobian: [0.0; 9],
                carrier_velocity_enu_m_s: [0.25, 0.0, 0.0],
                position_error_enu_m: [0.05, 0.0, 1.0],
                hold_height_m: 1.5,
                mode: 1,
                reserved: [0; 7],
            }
            .feed("velocity_reference", view, &mut out);
        }
        if k % 7 == 0 {
            MarkerMeasurement::detection(
                header(i / 7 + 1, ns),
                0,
                &remora_core::Vec3::new(0.05, 0.0, 1.0),
                &remora_core::Mat3::from_diagonal(&remora_core::Vec3::new(1e-6, 1e-6, 1e-4)),
                0.3,
                0.9,
                0,
            )
            .feed("marker", view, &mut out);
        }
        if k % 10 == 0 {
            SupervisorCommand {
                header: header(i / 10 + 1, ns),
                safe_height_m: 1.5,
                state: 2,
                request_offboard: 1,
                hold_descent: 0,
                abort: 0,
                reserved: [0; 4],
            }
            .feed("supervisor_command", view, &mut out);
        }
        for (topic, n) in [
            ("follower_state", 1),
            ("ground_truth", 1),
            ("setpoint_sent", 1),
        ] {
            view.received(topic, n, ns, &mut out);
        }
        bytes += out.iter().map(|o| o.json.len()).sum::<usize>();
        out.clear();
    }
    bytes
}

fn print(name: &str, d: Distribution, unit: &str) {
    println!(
        "{name:<34} n {:>4}  p50 {:>8.3} {unit}  p99 {:>8.3} {unit}  max {:>8.3} {unit}",
        d.n, d.p50, d.p99, d.max
    );
}

fn main() {
    let params = SceneParams::from_config(&Config::default(), 5.0);
    let mut view = FoxgloveView::new(params);
    one_second(&mut view, 0); // warm-up
    let mut bytes = 0;
    let t = time_each(30, |s| {
        bytes = black_box(one_second(&mut view, s as u64 + 1))
    });
    let ms: Vec<f64> = t.iter().map(|ns| ns * 1e-6).collect();
    print("view, per flight-second", Distribution::of(ms), "ms");
    println!("  JSON produced per flight-second: {bytes} B (images excluded)");

    let frame = FrameHeader::packed(5, 320, 240, PixelFormat::Bgr8);
    let pixels: Vec<u8> = (0..320 * 240 * 3).map(|i| ((i * 7) % 251) as u8).collect();
    let mut size = 0;
    let t = time_each(100, |_| {
        size = black_box(image_message(&frame, &pixels).unwrap())
            .json
            .len()
    });
    let ms: Vec<f64> = t.iter().map(|ns| ns * 1e-6).collect();
    let d = Distribution::of(ms);
    print("jpeg, one 320x240 BGR image", d, "ms");
    println!(
        "  message {size} B; at 5 Hz: {:.2} % of one core (p50)",
        d.p50 * 5.0 / 10.0
    );
}
