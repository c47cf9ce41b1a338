//! The SITL camera stand-in's logic, kept out of `main.rs` so it can be tested without a bus:
//! GroundTruth samples drive [`remora_sim::CameraModel`] (the lockstep simulator's camera), and
//! every frame it captures becomes one MarkerMeasurement — a detection, or `detected = 0` for a
//! dropout, a marker out of view or an injected `marker_loss` fault — published when the model
//! delivers it (capture + latency), stamped with the capture's host time.
//!
//! Frame times are tracked here with the model's own schedule (t_k = k / rate_hz, captured at
//! the first truth sample with time ≥ t_k), so a frame without a detection is published at its
//! delivery time as well: the model delivers in capture order, so a pending frame older than a
//! delivered one, or due while nothing is delivered, had no detection.

use remora_config::{Fault, FaultKind};
use remora_msgs::{Contact, GroundTruth, Header, MarkerMeasurement};
use remora_sim::{CameraMeasurement, CameraModelParams, ContactState};
use std::collections::VecDeque;

/// Same tolerance as the model's schedule, s.
const TIME_EPS_S: f64 = 1e-9;

/// The world model's truth from a GroundTruth sample (time = `sim_time_s`). The sample carries
/// neither thrust nor wind, which the camera does not use: both 0.
pub fn sim_truth(gt: &GroundTruth) -> remora_sim::GroundTruth {
    let follower = gt.follower();
    let carrier = gt.carrier();
    remora_sim::GroundTruth {
        time_s: gt.sim_time_s,
        follower_position_m: follower.position,
        follower_velocity_m_s: follower.velocity,
        follower_attitude: follower.attitude,
        follower_body_rate_flu_rad_s: follower.rate_or_acceleration,
        follower_thrust_n: 0.0,
        follower_armed: gt.armed == 1,
        carrier_position_m: carrier.position,
        carrier_velocity_m_s: carrier.velocity,
        carrier_acceleration_m_s2: carrier.rate_or_acceleration,
        deck_attitude: carrier.attitude,
        deck_radius_m: gt.deck_radius_m,
        wind_m_s2: remora_core::Vec3::zeros(),
        contact: match gt.contact() {
            Some(Contact::Deck) => ContactState::OnDeck,
            Some(Contact::Ground) => ContactState::Crashed,
            _ => ContactState::Airborne,
        },
    }
}

/// Host time (CLOCK_MONOTONIC ns) of simulated time `t_s`, from a GroundTruth sample stamped
/// `stamp_ns` at simulated time `sim_time_s`.
pub fn host_time_ns(stamp_ns: u64, sim_time_s: f64, t_s: f64) -> u64 {
    let offset_ns = ((sim_time_s - t_s) * 1e9).round();
    if offset_ns >= 0.0 {
        stamp_ns.saturating_sub(offset_ns as u64)
    } else {
        stamp_ns.saturating_add((-offset_ns) as u64)
    }
}

/// Whether a `marker_loss` fault hides the marker at simulated time `t_s`.
pub fn marker_lost(faults: &[Fault], t_s: f64) -> bool {
    faults
        .iter()
        .any(|f| f.kind == FaultKind::MarkerLoss && f.active_at(t_s))
}

/// One frame to publish.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Capture time, simulated s.
    pub capture_t_s: f64,
    /// The model's detection, `None`: no marker in this frame.
    pub detection: Option<CameraMeasurement>,
    /// The marker's true image corners at the capture (px, ArUco's order:
    /// `CameraModel::marker_corners_px`), `None` if not known.
    pub corners_px: Option<[[f64; 2]; 4]>,
    /// The camera's image size [width, height], px (the region a detection reports).
    pub image_px: [u32; 2],
    /// Its focal length, px (pin-hole, principal point at the image centre).
    pub focal_px: f64,
}

/// The measured corners: the true ones moved by the image offset of the measured centre from
/// the true one (`focal_px`, the principal point at the image centre), so that the corners and
/// the published position tell the same story.
fn measured_corners(
    truth_px: [[f64; 2]; 4],
    m: &CameraMeasurement,
    focal_px: f64,
) -> [[f64; 2]; 4] {
    let project = |p: &remora_core::Vec3| [focal_px * p.x / p.z, focal_px * p.y / p.z];
    let (a, b) = (
        project(&m.marker_camera_m),
        project(&m.truth_marker_camera_m),
    );
    truth_px.map(|[u, v]| [u + a[0] - b[0], v + a[1] - b[1]])
}

impl Frame {
    /// The sample: stamp = origin = the capture's host time; a detection only if no
    /// `marker_loss` fault is active at the capture.
    pub fn message(
        &self,
        faults: &[Fault],
        gt_stamp_ns: u64,
        gt_sim_time_s: f64,
    ) -> MarkerMeasurement {
        let t_ns = host_time_ns(gt_stamp_ns, gt_sim_time_s, self.capture_t_s);
        let header = Header::stamped(t_ns, t_ns);
        match self.detection {
            Some(m) if !marker_lost(faults, self.capture_t_s) && m.marker_camera_m.z > 0.0 => {
                let d = MarkerMeasurement::detection(
                    header,
                    0,
                    &m.marker_camera_m,
                    &m.covariance_camera_m2,
                    0.0,
                    0.0,
                    0,
                );
                match self.corners_px {
                    Some(c) if m.truth_marker_camera_m.z > 0.0 => {
                        let [w, h] = self.image_px.map(f64::from);
                        d.with_image(measured_corners(c, &m, self.focal_px), [0.0, 0.0, w, h])
                    }
                    _ => d,
                }
            }
            _ => MarkerMeasurement::no_detection(header),
        }
    }
}

/// The frames captured and not yet published, on the model's schedule.
#[derive(Debug, Clone)]
pub struct FrameTracker {
    rate_hz: f64,
    latency_s: f64,
    image_px: [u32; 2],
    focal_px: f64,
    next_capture: u64,
    /// Capture times of the frames in flight and the marker's true corners then, oldest first.
    pending: VecDeque<(f64, Option<[[f64; 2]; 4]>)>,
}

impl FrameTracker {
    pub fn new(params: &CameraModelParams) -> Self {
        let width = f64::from(params.resolution_px[0]);
        Self {
            rate_hz: params.rate_hz,
            latency_s: params.latency_s,
            image_px: params.resolution_px,
            focal_px: 0.5 * width / (0.5 * params.horizontal_fov_deg.to_radians()).tan(),
            next_capture: 0,
            pending: VecDeque::new(),
        }
    }

    /// Call with every truth time `t_s`, the marker's true image corners at `t_s`
    /// (`CameraModel::marker_corners_px`) and what `CameraModel::sample` returned for it
    /// (after the call); `out` receives the frames to publish now, oldest first.
    pub fn on_sample(
        &mut self,
        t_s: f64,
        corners_px: Option<[[f64; 2]; 4]>,
        delivered: Option<CameraMeasurement>,
        out: &mut Vec<Frame>,
    ) {
        // the model's schedule (CameraModel::sample)
        if t_s + TIME_EPS_S >= self.next_capture as f64 / self.rate_hz {
            self.next_capture = ((t_s + TIME_EPS_S) * self.rate_hz).floor() as u64 + 1;
            self.pending.push_back((t_s, corners_px));
        }
        match delivered {
            Some(m) => {
                // frames captured before the delivered one were not detected
                self.publish_undetected(out, |c| c < m.capture_t_s - TIME_EPS_S);
                let mut corners_px = None;
                if self
                    .pending
                    .front()
                    .is_some_and(|&(c, _)| (c - m.capture_t_s).abs() <= TIME_EPS_S)
                {
                    corners_px = self.pending.pop_front().and_then(|(_, k)| k);
                }
                out.push(Frame {
                    capture_t_s: m.capture_t_s,
                    detection: Some(m),
                    corners_px,
                    image_px: self.image_px,
                    focal_px: self.focal_px,
                });
            }
            None => {
                // nothing due in the model: every frame due by now had no detection
                let latency_s = self.latency_s;
                self.publish_undetected(out, |c| c + latency_s <= t_s + TIME_EPS_S);
            }
        }
    }

    /// Pops the oldest pending captures while `undetected(capture_t_s)` holds, each a frame
    /// without a detection.
    fn publish_undetected(&mut self, out: &mut Vec<Frame>, undetected: impl Fn(f64) -> bool) {
        while let Some(&(c, _)) = self.pending.front() {
            if !undetected(c) {
                break;
            }
            self.pending.pop_front();
            out.push(Frame {
                capture_t_s: c,
                detection: None,
                corners_px: None,
                image_px: self.image_px,
                focal_px: self.focal_px,
            });
        }
    }

    /// Frames captured and not yet published.
    pub fn in_flight(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::Vec3;
    use remora_msgs::BodyTruth;
    use remora_sim::CameraModel;

    /// The Follower at rest at `follower` over the deck at rest at 1 m.
    fn gt(sim_time_s: f64, stamp_ns: u64, follower: Vec3) -> GroundTruth {
        let follower = BodyTruth::at_rest(follower);
        let deck = BodyTruth::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let h = Header::stamped(stamp_ns, 0);
        GroundTruth::new(h, sim_time_s, &follower, &deck, 0.25, true, Contact::None)
    }

    /// Runs `seconds` of 200 Hz truth through the model and the tracker.
    fn run(
        params: &CameraModelParams,
        faults: &[Fault],
        seconds: f64,
        follower: impl Fn(f64) -> Vec3,
    ) -> Vec<(u64, MarkerMeasurement)> {
        let mut camera = CameraModel::new(params, 1);
        let mut frames = FrameTracker::new(params);
        let mut out = Vec::new();
        let mut published = Vec::new();
        const T0: u64 = 1_000_000_000_000;
        for k in 0..(seconds * 200.0) as u64 {
            let t = k as f64 / 200.0;
            let stamp = T0 + k * 5_000_000;
            let sample = gt(t, stamp, follower(t));
            let truth = sim_truth(&sample);
            let corners = camera.marker_corners_px(&truth);
            let m = camera.sample(&truth);
            frames.on_sample(t, corners, m, &mut out);
            for f in out.drain(..) {
                published.push((stamp, f.message(faults, stamp, t)));
            }
        }
        published
    }

    #[test]
    fn host_time_of_a_capture_is_the_stamp_minus_the_elapsed_sim_time() {
        assert_eq!(host_time_ns(1_000_000_000, 10.0, 9.97), 970_000_000);
        assert_eq!(host_time_ns(1_000_000_000, 10.0, 10.01), 1_010_000_000);
        assert_eq!(host_time_ns(10, 10.0, 0.0), 0);
    }

    #[test]
    fn every_frame_is_published_once_at_its_delivery_with_its_capture_stamp() {
        // GIVEN the default 30 Hz camera 1.5 m above the marker, with 30 % dropouts
        let params = CameraModelParams {
            dropout_prob: 0.3,
            ..CameraModelParams::default()
        };
        let out = run(&params, &[], 2.0, |_| Vec3::new(0.0, 0.0, 2.5));
        // THEN one sample per frame (60 frames in 2 s, minus the last in flight)
        assert!((58..=60).contains(&out.len()), "{}", out.len());
        let detected = out.iter().filter(|(_, m)| m.is_detected()).count();
        assert!(detected > 30 && detected < 55, "{detected}");
        for (published_ns, m) in &out {
            assert!(m.validate().is_ok());
            assert_eq!(m.header.stamp_ns, m.header.origin_ns);
            // published at capture + latency (30 ms), on the 5 ms truth grid
            let delay = published_ns - m.header.stamp_ns;
            assert!((30_000_000..35_000_000).contains(&delay), "{delay}");
        }
        // in capture order, one frame period apart
        for w in out.windows(2) {
            let dt = w[1].1.header.stamp_ns - w[0].1.header.stamp_ns;
            assert!((30_000_000..=35_000_000).contains(&dt), "{dt}");
        }
        // a detection is the marker 1.5 m below (noise and bias aside)
        let (_, m) = out.iter().find(|(_, m)| m.is_detected()).unwrap();
        assert!((m.position_camera().unwrap().z - 1.5).abs() < 0.5);
    }

    #[test]
    fn a_detection_carries_the_projected_corners_around_its_measured_centre() {
        // GIVEN the default camera 1.5 m above the 0.15 m marker, noise and bias on
        let params = CameraModelParams::default();
        let out = run(&params, &[], 1.0, |_| Vec3::new(0.05, -0.03, 2.5));
        let f = 0.5 * 320.0 / (30.0_f64.to_radians()).tan();
        let mut n = 0;
        for (_, m) in out.iter().filter(|(_, m)| m.is_detected()) {
            m.validate().unwrap();
            let c = m.corners().expect("a detection carries its corners");
            assert_eq!(m.roi(), Some([0.0, 0.0, 320.0, 240.0]));
            // THEN their centre is the measured centre's projection (the square is level and
            // nearly fronto-parallel: centroid = centre's image to well under a pixel)
            let p = m.position_camera().unwrap();
            let (u, v) = (160.0 + f * p.x / p.z, 120.0 + f * p.y / p.z);
            let cu = c.iter().map(|q| q[0]).sum::<f64>() / 4.0;
            let cv = c.iter().map(|q| q[1]).sum::<f64>() / 4.0;
            assert!(
                (cu - u).abs() < 0.2 && (cv - v).abs() < 0.2,
                "{cu},{cv} vs {u},{v}"
            );
            // and the sides are the marker seen from the true 1.5 m
            let side = (c[1][0] - c[0][0]).hypot(c[1][1] - c[0][1]);
            assert!((side - f * 0.15 / 1.5).abs() < 0.5, "side {side}");
            n += 1;
        }
        assert!(n > 20, "{n} detections");
    }

    #[test]
    fn out_of_view_and_marker_loss_frames_say_no_marker() {
        let params = CameraModelParams::default();
        let loss: Fault = Fault {
            kind: FaultKind::MarkerLoss,
            process: None,
            at_s: 0.5,
            duration_s: Some(0.5),
        };
        // GIVEN the Follower far to the side after 1.5 s (marker out of view)
        let out = run(&params, &[loss], 2.0, |t| {
            Vec3::new(if t < 1.5 { 0.0 } else { 5.0 }, 0.0, 2.5)
        });
        let t0 = 1_000_000_000_000u64;
        let at = |m: &MarkerMeasurement| (m.header.stamp_ns - t0) as f64 * 1e-9;
        for (_, m) in &out {
            let t = at(m);
            let expect = !(0.5..1.0).contains(&t) && t < 1.5;
            assert_eq!(m.is_detected(), expect, "frame at {t} s");
        }
        assert!(out.len() >= 58);
    }
}
