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
use remora_core::{Mat3, Quat, Vec3};
use remora_msgs::{
    BodyTruth, CarrierEstimate, CarrierStatus, Contact, FollowerState, FrameHeader, GroundTruth,
    GuidanceMode, Header, MarkerMeasurement, PixelFormat, RateThrustCommand, SupervisorCommand,
    VelocityReference,
};
use remora_recorder::foxglove::{Feed, FoxgloveView, SceneParams, image_message};
use remora_testkit::bench::{Distribution, time_each};
use std::hint::black_box;

const O: Vec3 = Vec3::new(0.0, 0.0, 0.0);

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
    let east = Vec3::new(0.25, 0.0, 0.0);
    let (airborne, tracking) = (Contact::None, CarrierStatus::Tracking);
    for k in 0..200u64 {
        let i = s * 200 + k;
        let ns = 1_000_000_000 + i * 5_000_000;
        let t = i as f64 * 0.005;
        let carrier = Vec3::new((0.25 * t).cos(), (0.25 * t).sin(), 1.0);
        let follower = Vec3::new(carrier[0] + 0.05, carrier[1], 2.0);
        let body = |position, velocity| BodyTruth {
            position,
            velocity,
            attitude: Quat::identity(),
            rate_or_acceleration: O,
        };
        let (follower_body, carrier_body) = (body(follower, O), body(carrier, east));
        GroundTruth::new(
            header(i + 1, ns),
            t,
            &follower_body,
            &carrier_body,
            0.25,
            true,
            airborne,
        )
        .feed("ground_truth", view, &mut out);
        let velocity = Vec3::new(0.25, 0.0, -0.1);
        FollowerState::new(
            header(i + 1, ns),
            &follower,
            &velocity,
            &Quat::identity(),
            &O,
        )
        .feed("follower_state", view, &mut out);
        let mut sent = RateThrustCommand::new(header(i + 1, ns), GuidanceMode::Approach, &O, 9.81);
        sent.header.publish_ns = ns + 1_500_000;
        sent.feed(remora_msgs::TOPIC_SETPOINT_SENT, view, &mut out);
        if k % 2 == 0 {
            let (p_std, v_std) = (Vec3::repeat(0.01), Vec3::repeat(0.05));
            let h = header(i / 2 + 1, ns);
            CarrierEstimate::new(h, tracking, &carrier, &east, &p_std, &v_std, 0.03, i, 0).feed(
                "carrier_estimate",
                view,
                &mut out,
            );
        }
        if k % 4 == 0 {
            let (h, error) = (header(i / 4 + 1, ns), Vec3::new(0.05, 0.0, 1.0));
            let zero = Mat3::zeros();
            VelocityReference::new(h, GuidanceMode::Approach, &O, &O, &zero, &east, &error, 1.5)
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
