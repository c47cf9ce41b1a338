//! The sample types of the process graph (docs/architecture.md).

use crate::{
    Header, Message, SampleError, ZeroCopySend, all_non_negative, array_wxyz, array3,
    array9_row_major, boolean, covariance, finite, in_range, mat3, non_negative, quat, u8_enum,
    unit_quaternion, vec3,
};
use remora_core::{Mat3, Quat, Vec3};

macro_rules! impl_message {
    ($ty:ty, $type_name:literal, $topic:expr) => {
        impl Message for $ty {
            const TYPE_NAME: &'static str = $type_name;
            const TOPIC: &'static str = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn validate(&self) -> Result<(), SampleError> {
                self.check()
            }
        }

        impl $ty {
            /// Checks that every float is finite, every enum/boolean is defined, every
            /// quaternion is unit within [`crate::QUATERNION_NORM_TOLERANCE`] and every
            /// documented range holds (also available as [`Message::validate`]).
            pub fn validate(&self) -> Result<(), SampleError> {
                self.check()
            }
        }
    };
}

// =============================================================================================
// FollowerState

/// The Follower's own state as estimated by its autopilot (paper Assumption 1.3).
/// Published by the MAVLink bridge on [`crate::TOPIC_FOLLOWER_STATE`] as received (≈200 Hz).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.FollowerState.v1")]
#[repr(C)]
pub struct FollowerState {
    /// Common header; `stamp_ns` = time of validity of the autopilot's estimate (its
    /// timestamp mapped to this host's CLOCK_MONOTONIC), `origin_ns` = 0.
    pub header: Header,
    /// Position of the Follower's body origin in the local ENU frame, m.
    pub position_enu_m: [f64; 3],
    /// Velocity of the Follower in ENU, m/s.
    pub velocity_enu_m_s: [f64; 3],
    /// Attitude, unit quaternion `[w, x, y, z]` rotating FLU body vectors into ENU.
    pub attitude_enu_flu: [f64; 4],
    /// Angular velocity of the body relative to ENU, expressed in FLU, rad/s.
    pub body_rate_flu_rad_s: [f64; 3],
}
impl_message!(
    FollowerState,
    "remora.FollowerState.v1",
    crate::TOPIC_FOLLOWER_STATE
);

impl FollowerState {
    /// Builds a state from remora-core types (`header.seq`/`publish_ns` are set on publish).
    pub fn new(
        header: Header,
        position: &Vec3,
        velocity: &Vec3,
        attitude: &Quat,
        rate: &Vec3,
    ) -> Self {
        Self {
            header,
            position_enu_m: array3(position),
            velocity_enu_m_s: array3(velocity),
            attitude_enu_flu: array_wxyz(attitude),
            body_rate_flu_rad_s: array3(rate),
        }
    }
    /// Position, ENU, m.
    pub fn position(&self) -> Vec3 {
        vec3(&self.position_enu_m)
    }
    /// Velocity, ENU, m/s.
    pub fn velocity(&self) -> Vec3 {
        vec3(&self.velocity_enu_m_s)
    }
    /// Attitude FLU → ENU.
    pub fn attitude(&self) -> Quat {
        quat(&self.attitude_enu_flu)
    }
    /// Body rate, FLU, rad/s.
    pub fn body_rate(&self) -> Vec3 {
        vec3(&self.body_rate_flu_rad_s)
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("position_enu_m", &self.position_enu_m)?;
        finite("velocity_enu_m_s", &self.velocity_enu_m_s)?;
        unit_quaternion("attitude_enu_flu", &self.attitude_enu_flu)?;
        finite("body_rate_flu_rad_s", &self.body_rate_flu_rad_s)
    }
}

// =============================================================================================
// MarkerMeasurement

/// `flags` bit: corners were refined to sub-pixel precision.
pub const MARKER_FLAG_SUBPIXEL: u32 = 1 << 0;
/// `flags` bit: the planar pose was ambiguous (the two IPPE solutions score alike).
pub const MARKER_FLAG_AMBIGUOUS: u32 = 1 << 1;
/// `flags` bit: the marker touches the image border (partially visible corners).
pub const MARKER_FLAG_AT_BORDER: u32 = 1 << 2;
/// Every defined `flags` bit; others must be zero.
pub const MARKER_FLAGS_KNOWN: u32 =
    MARKER_FLAG_SUBPIXEL | MARKER_FLAG_AMBIGUOUS | MARKER_FLAG_AT_BORDER;

/// One processed camera frame: where the deck marker is, in the camera frame, and how well.
/// Published by vision on [`crate::TOPIC_MARKER`] once per processed frame, detected or not,
/// so that a missing marker and a dead vision process can be told apart.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.MarkerMeasurement.v3")]
#[repr(C)]
pub struct MarkerMeasurement {
    /// Common header; `stamp_ns` = `origin_ns` = capture time of the processed frame.
    pub header: Header,
    /// Deck centre in the camera frame (OpenCV: x right, y down, z along the optical axis), m.
    /// `[0, 0, 0]` when `detected == 0`; z > 0 when detected.
    pub position_camera_m: [f64; 3],
    /// Covariance of `position_camera_m`, camera frame, m², row-major 3 × 3: symmetric,
    /// finite, positive semi-definite (checked by `validate`). The producer's own error model
    /// (vision: the PnP Jacobian and the corner noise; the statistical camera: the noise it
    /// draws). All zeros = not estimated (consumers then use their own floor); zeros when
    /// `detected == 0`.
    pub covariance_camera_m2: [f64; 9],
    /// The four image corners of the marker the pose came from, distorted image pixels (x
    /// right, y down, the top-left pixel's centre at (0, 0)), in ArUco's order (the marker's
    /// top-left, top-right, bottom-right, bottom-left): `[u0, v0, u1, v1, u2, v2, u3, v3]`.
    /// Finite. All zeros = not given (and when `detected == 0`). Absent in a v2 log: read as
    /// zeros.
    #[serde(default)]
    pub corners_px: [f64; 8],
    /// The image region the marker was found in, px: `[x0, y0, x1, y1]` (x1, y1 exclusive),
    /// the tracker's region of interest or the whole frame. Finite, 0 ≤ x0 ≤ x1, 0 ≤ y0 ≤ y1.
    /// All zeros = not given (and when `detected == 0`). Absent in a v2 log: read as zeros.
    #[serde(default)]
    pub roi_px: [f64; 4],
    /// RMS reprojection error of the marker corners under the estimated pose, px (≥ 0);
    /// 0 when `detected == 0`.
    pub reprojection_error_px: f64,
    /// Detector's confidence in [0, 1], 1 best; 0 when `detected == 0` or not graded.
    pub quality: f64,
    /// ArUco id of the detected marker; 0 when `detected == 0`.
    pub marker_id: u32,
    /// Bit set of `MARKER_FLAG_*`; undefined bits must be 0.
    pub flags: u32,
    /// 1 = marker detected and the fields above are a measurement; 0 = frame processed, no
    /// marker found (consumers must ignore the measurement fields).
    pub detected: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 7],
}
impl_message!(
    MarkerMeasurement,
    "remora.MarkerMeasurement.v3",
    crate::TOPIC_MARKER
);

impl MarkerMeasurement {
    /// A detection of `marker_id` at `position_camera` (camera frame, m) with the covariance
    /// `covariance_camera` of that position (camera frame, m²; zeros = not estimated).
    #[allow(clippy::too_many_arguments)]
    pub fn detection(
        header: Header,
        marker_id: u32,
        position_camera: &Vec3,
        covariance_camera: &Mat3,
        reprojection_error_px: f64,
        quality: f64,
        flags: u32,
    ) -> Self {
        Self {
            header,
            position_camera_m: array3(position_camera),
            covariance_camera_m2: array9_row_major(covariance_camera),
            corners_px: [0.0; 8],
            roi_px: [0.0; 4],
            reprojection_error_px,
            quality,
            marker_id,
            flags,
            detected: 1,
            reserved: [0; 7],
        }
    }
    /// This detection with its image corners (px, ArUco's order, see
    /// [`MarkerMeasurement::corners_px`]) and the region it was found in (`[x0, y0, x1, y1]`,
    /// px).
    pub fn with_image(self, corners_px: [[f64; 2]; 4], roi_px: [f64; 4]) -> Self {
        Self {
            corners_px: [
                corners_px[0][0],
                corners_px[0][1],
                corners_px[1][0],
                corners_px[1][1],
                corners_px[2][0],
                corners_px[2][1],
                corners_px[3][0],
                corners_px[3][1],
            ],
            roi_px,
            ..self
        }
    }
    /// `Some(the four image corners, px, ArUco's order)` if detected and given.
    pub fn corners(&self) -> Option<[[f64; 2]; 4]> {
        let c = &self.corners_px;
        (self.detected == 1 && c.iter().any(|&v| v != 0.0))
            .then(|| [[c[0], c[1]], [c[2], c[3]], [c[4], c[5]], [c[6], c[7]]])
    }
    /// `Some([x0, y0, x1, y1], px)`: the region the marker was found in, if detected and given.
    pub fn roi(&self) -> Option<[f64; 4]> {
        (self.detected == 1 && self.roi_px.iter().any(|&v| v != 0.0)).then_some(self.roi_px)
    }
    /// A processed frame in which no marker was found.
    pub fn no_detection(header: Header) -> Self {
        Self {
            header,
            position_camera_m: [0.0; 3],
            covariance_camera_m2: [0.0; 9],
            corners_px: [0.0; 8],
            roi_px: [0.0; 4],
            reprojection_error_px: 0.0,
            quality: 0.0,
            marker_id: 0,
            flags: 0,
            detected: 0,
            reserved: [0; 7],
        }
    }
    /// `Some(deck centre in the camera frame, m)` if detected.
    pub fn position_camera(&self) -> Option<Vec3> {
        (self.detected == 1).then(|| vec3(&self.position_camera_m))
    }
    /// `Some(covariance of the position, camera frame, m²)` if detected (zeros = not
    /// estimated).
    pub fn covariance_camera(&self) -> Option<Mat3> {
        (self.detected == 1).then(|| mat3(&self.covariance_camera_m2))
    }
    /// Whether a marker was detected.
    pub fn is_detected(&self) -> bool {
        self.detected == 1
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("position_camera_m", &self.position_camera_m)?;
        covariance("covariance_camera_m2", &self.covariance_camera_m2)?;
        finite("corners_px", &self.corners_px)?;
        finite("roi_px", &self.roi_px)?;
        let [x0, y0, x1, y1] = self.roi_px;
        if !(0.0 <= x0 && x0 <= x1 && 0.0 <= y0 && y0 <= y1) {
            return Err(SampleError::OutOfRange {
                field: "roi_px",
                value: if x0 < 0.0 || x0 > x1 { x0 } else { y0 },
                expected: "[x0, y0, x1, y1] with 0 <= x0 <= x1 and 0 <= y0 <= y1",
            });
        }
        non_negative("reprojection_error_px", self.reprojection_error_px)?;
        in_range("quality", self.quality, 0.0, 1.0, "[0, 1]")?;
        boolean("detected", self.detected)?;
        if self.flags & !MARKER_FLAGS_KNOWN != 0 {
            return Err(SampleError::InvalidEnum {
                field: "flags",
                value: self.flags.into(),
            });
        }
        if self.detected == 1 && self.position_camera_m[2] <= 0.0 {
            return Err(SampleError::OutOfRange {
                field: "position_camera_m[2]",
                value: self.position_camera_m[2],
                expected: "> 0 (in front of the camera)",
            });
        }
        Ok(())
    }
}

// =============================================================================================
// CarrierEstimate

u8_enum!(
    /// State of the Carrier estimator (`CarrierEstimate::status`).
    CarrierStatus, "status" {
        /// No or too few measurements yet; position/velocity not usable.
        Initializing = 0,
        /// Corrected by recent measurements.
        Tracking = 1,
        /// Predicting without recent measurements; uncertainty growing.
        Coasting = 2,
        /// Coasted too long; the estimate must not be used for control.
        Lost = 3,
        /// No usable marker track: position/velocity come from the Carrier's own telemetry
        /// (`CarrierTelemetry`), corrected by the estimated telemetry-to-marker bias. Metres
        /// of error: good enough to fly over the Carrier at the rendezvous height, never to
        /// descend towards the deck (guidance's rendezvous).
        Telemetry = 4,
    }
);

/// The estimator's reconstruction of the Carrier deck centre (paper section IV).
/// Published by the estimator on [`crate::TOPIC_CARRIER_ESTIMATE`] at 100 Hz and on every
/// correction.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.CarrierEstimate.v2")]
#[repr(C)]
pub struct CarrierEstimate {
    /// Common header; `stamp_ns` = time the estimate is valid for, `origin_ns` = capture time
    /// of the last frame whose measurement was fused (0 if none yet).
    pub header: Header,
    /// Deck centre position x_t, ENU, m.
    pub position_enu_m: [f64; 3],
    /// Deck velocity v_t, ENU, m/s.
    pub velocity_enu_m_s: [f64; 3],
    /// Standard deviation of each position component (square root of the covariance
    /// diagonal), ENU, m, ≥ 0.
    pub position_std_m: [f64; 3],
    /// Standard deviation of each velocity component, ENU, m/s, ≥ 0.
    pub velocity_std_m_s: [f64; 3],
    /// Time from the last accepted measurement's capture to `stamp_ns`, s, ≥ 0; 0 while
    /// `accepted == 0`.
    pub last_measurement_age_s: f64,
    /// Measurements accepted (fused) since the estimator started.
    pub accepted: u64,
    /// Measurements rejected (gating, invalid, late) since the estimator started.
    pub rejected: u64,
    /// The manoeuvre detector's fading average of the marker measurements' normalised
    /// innovations squared, ε̄ (dimensionless, ≥ 0; mean 3 for a Carrier the motion model
    /// predicts, as χ²(3)); 0 without a marker track (initializing, telemetry).
    pub manoeuvre_nis: f64,
    /// The manoeuvre detector's bias statistic β = ‖ū‖² / v of the fading mean ū of the
    /// whitened innovations (dimensionless, ≥ 0; χ²(3)-distributed for a Carrier the motion
    /// model predicts); 0 without a marker track.
    pub manoeuvre_bias: f64,
    /// [`CarrierStatus`] as u8: 0 initializing, 1 tracking, 2 coasting, 3 lost, 4 telemetry.
    pub status: u8,
    /// 1 while the estimator's manoeuvre detector declares the Carrier manoeuvring
    /// (`manoeuvre_nis` above `estimator.manoeuvre.nis_threshold`), else 0: its last
    /// measurements disagreed with the motion model (a corner, a brake, a climb), so the
    /// prediction is less trustworthy than its σ alone says. Guidance does not start (and
    /// pauses) the final low stretch of the landing meanwhile.
    pub manoeuvring: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 6],
}
impl_message!(
    CarrierEstimate,
    "remora.CarrierEstimate.v2",
    crate::TOPIC_CARRIER_ESTIMATE
);

impl CarrierEstimate {
    /// Builds an estimate from remora-core types.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        header: Header,
        status: CarrierStatus,
        position: &Vec3,
        velocity: &Vec3,
        position_std: &Vec3,
        velocity_std: &Vec3,
        last_measurement_age_s: f64,
        accepted: u64,
        rejected: u64,
    ) -> Self {
        Self {
            header,
            position_enu_m: array3(position),
            velocity_enu_m_s: array3(velocity),
            position_std_m: array3(position_std),
            velocity_std_m_s: array3(velocity_std),
            last_measurement_age_s,
            accepted,
            rejected,
            manoeuvre_nis: 0.0,
            manoeuvre_bias: 0.0,
            status: status.into(),
            manoeuvring: 0,
            reserved: [0; 6],
        }
    }
    /// The same estimate with the manoeuvre detector's state: ε̄ `nis` and β `bias`
    /// (dimensionless, ≥ 0) and whether it declares a manoeuvre.
    pub fn with_manoeuvre(mut self, nis: f64, bias: f64, manoeuvring: bool) -> Self {
        self.manoeuvre_nis = nis;
        self.manoeuvre_bias = bias;
        self.manoeuvring = manoeuvring.into();
        self
    }
    /// Whether the estimator declares the Carrier manoeuvring (`manoeuvring != 0`).
    pub fn is_manoeuvring(&self) -> bool {
        self.manoeuvring != 0
    }
    /// Deck centre, ENU, m.
    pub fn position(&self) -> Vec3 {
        vec3(&self.position_enu_m)
    }
    /// Deck velocity, ENU, m/s.
    pub fn velocity(&self) -> Vec3 {
        vec3(&self.velocity_enu_m_s)
    }
    /// Position standard deviations, m.
    pub fn position_std(&self) -> Vec3 {
        vec3(&self.position_std_m)
    }
    /// Velocity standard deviations, m/s.
    pub fn velocity_std(&self) -> Vec3 {
        vec3(&self.velocity_std_m_s)
    }
    /// The status, `None` if the byte is undefined (never after `validate`).
    pub fn status(&self) -> Option<CarrierStatus> {
        CarrierStatus::try_from(self.status).ok()
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("position_enu_m", &self.position_enu_m)?;
        finite("velocity_enu_m_s", &self.velocity_enu_m_s)?;
        all_non_negative("position_std_m", &self.position_std_m)?;
        all_non_negative("velocity_std_m_s", &self.velocity_std_m_s)?;
        non_negative("last_measurement_age_s", self.last_measurement_age_s)?;
        non_negative("manoeuvre_nis", self.manoeuvre_nis)?;
        non_negative("manoeuvre_bias", self.manoeuvre_bias)?;
        boolean("manoeuvring", self.manoeuvring)?;
        CarrierStatus::try_from(self.status).map(|_| ())
    }
}

// =============================================================================================
// CarrierTelemetry

/// The Carrier's own state as its autopilot reports it over MAVLink (GNSS grade: metres of
/// error), converted to the Follower's local ENU frame by the bridge. Published by the MAVLink
/// bridge on [`crate::TOPIC_CARRIER_TELEMETRY`] as received (5–10 Hz); read by the estimator.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.CarrierTelemetry.v1")]
#[repr(C)]
pub struct CarrierTelemetry {
    /// Common header; `stamp_ns` = time of validity of the Carrier autopilot's state (its
    /// timestamp mapped to this host's CLOCK_MONOTONIC), not its arrival; `origin_ns` = 0.
    pub header: Header,
    /// Carrier position in the Follower's local ENU frame, m.
    pub position_enu_m: [f64; 3],
    /// Carrier velocity in ENU, m/s.
    pub velocity_enu_m_s: [f64; 3],
    /// MAVLink system id of the Carrier's autopilot that sent it, 1–255.
    pub source_system_id: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 7],
}
impl_message!(
    CarrierTelemetry,
    "remora.CarrierTelemetry.v1",
    crate::TOPIC_CARRIER_TELEMETRY
);

impl CarrierTelemetry {
    /// Builds a telemetry sample from remora-core types.
    pub fn new(header: Header, position: &Vec3, velocity: &Vec3, source_system_id: u8) -> Self {
        Self {
            header,
            position_enu_m: array3(position),
            velocity_enu_m_s: array3(velocity),
            source_system_id,
            reserved: [0; 7],
        }
    }
    /// Carrier position, ENU, m.
    pub fn position(&self) -> Vec3 {
        vec3(&self.position_enu_m)
    }
    /// Carrier velocity, ENU, m/s.
    pub fn velocity(&self) -> Vec3 {
        vec3(&self.velocity_enu_m_s)
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("position_enu_m", &self.position_enu_m)?;
        finite("velocity_enu_m_s", &self.velocity_enu_m_s)?;
        in_range(
            "source_system_id",
            f64::from(self.source_system_id),
            1.0,
            255.0,
            "1-255",
        )
    }
}

// =============================================================================================
// VelocityReference

u8_enum!(
    /// Phase of the hybrid landing logic (docs/control.md); copied into the commands.
    GuidanceMode, "mode" {
        /// Match the Carrier's velocity at the safe height h_s above the deck.
        Synchronize = 0,
        /// Close the horizontal error while holding height.
        Approach = 1,
        /// Descend onto the deck.
        Land = 2,
    }
);

/// Output of the outer loop: the velocity reference u_v and the terms the inner loop needs.
/// Published by guidance on [`crate::TOPIC_VELOCITY_REFERENCE`] at 50 Hz.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.VelocityReference.v1")]
#[repr(C)]
pub struct VelocityReference {
    /// Common header; `stamp_ns` = time of the Follower state used, `origin_ns` = that of the
    /// CarrierEstimate used.
    pub header: Header,
    /// Velocity reference u_v = v_t + γ_q(e_p), ENU, m/s.
    pub velocity_ref_enu_m_s: [f64; 3],
    /// Saturated feedback term γ_q(e_p), ENU, m/s.
    pub gamma_enu_m_s: [f64; 3],
    /// Jacobian J = D γ_q evaluated at e_p, row-major `[J00, J01, J02, J10, …, J22]`, 1/s.
    pub jacobian: [f64; 9],
    /// Carrier deck velocity v_t used, ENU, m/s.
    pub carrier_velocity_enu_m_s: [f64; 3],
    /// Position error e_p = x_f − x_t (Follower minus deck centre), ENU, m.
    pub position_error_enu_m: [f64; 3],
    /// Height above the deck held in synchronize/approach, h_s, m, ≥ 0.
    pub hold_height_m: f64,
    /// [`GuidanceMode`] as u8: 0 synchronize, 1 approach, 2 land.
    pub mode: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 7],
}
impl_message!(
    VelocityReference,
    "remora.VelocityReference.v1",
    crate::TOPIC_VELOCITY_REFERENCE
);

impl VelocityReference {
    /// Builds a reference from remora-core types.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        header: Header,
        mode: GuidanceMode,
        velocity_ref: &Vec3,
        gamma: &Vec3,
        jacobian: &Mat3,
        carrier_velocity: &Vec3,
        position_error: &Vec3,
        hold_height_m: f64,
    ) -> Self {
        Self {
            header,
            velocity_ref_enu_m_s: array3(velocity_ref),
            gamma_enu_m_s: array3(gamma),
            jacobian: array9_row_major(jacobian),
            carrier_velocity_enu_m_s: array3(carrier_velocity),
            position_error_enu_m: array3(position_error),
            hold_height_m,
            mode: mode.into(),
            reserved: [0; 7],
        }
    }
    /// u_v, ENU, m/s.
    pub fn velocity_ref(&self) -> Vec3 {
        vec3(&self.velocity_ref_enu_m_s)
    }
    /// γ_q(e_p), ENU, m/s.
    pub fn gamma(&self) -> Vec3 {
        vec3(&self.gamma_enu_m_s)
    }
    /// J = D γ_q, 1/s.
    pub fn jacobian(&self) -> Mat3 {
        mat3(&self.jacobian)
    }
    /// v_t, ENU, m/s.
    pub fn carrier_velocity(&self) -> Vec3 {
        vec3(&self.carrier_velocity_enu_m_s)
    }
    /// e_p, ENU, m.
    pub fn position_error(&self) -> Vec3 {
        vec3(&self.position_error_enu_m)
    }
    /// The mode, `None` if the byte is undefined (never after `validate`).
    pub fn mode(&self) -> Option<GuidanceMode> {
        GuidanceMode::try_from(self.mode).ok()
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("velocity_ref_enu_m_s", &self.velocity_ref_enu_m_s)?;
        finite("gamma_enu_m_s", &self.gamma_enu_m_s)?;
        finite("jacobian", &self.jacobian)?;
        finite("carrier_velocity_enu_m_s", &self.carrier_velocity_enu_m_s)?;
        finite("position_error_enu_m", &self.position_error_enu_m)?;
        non_negative("hold_height_m", self.hold_height_m)?;
        GuidanceMode::try_from(self.mode).map(|_| ())
    }
}

// =============================================================================================
// RateThrustCommand

/// Output of the inner loop, sent by the bridge as SET_ATTITUDE_TARGET (body rates + thrust).
/// Published by control on [`crate::TOPIC_RATE_THRUST`] on every FollowerState (≈200 Hz).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.RateThrustCommand.v1")]
#[repr(C)]
pub struct RateThrustCommand {
    /// Common header; `stamp_ns` = time of the FollowerState it answers, `origin_ns` copied
    /// from the VelocityReference used.
    pub header: Header,
    /// Commanded angular velocity, FLU, rad/s.
    pub body_rate_flu_rad_s: [f64; 3],
    /// Commanded collective thrust divided by the vehicle mass (along body +z, up), m/s², ≥ 0.
    /// The bridge normalises it with the hover-thrust fraction.
    pub thrust_specific_m_s2: f64,
    /// [`GuidanceMode`] as u8, copied from the VelocityReference used.
    pub mode: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 7],
}
impl_message!(
    RateThrustCommand,
    "remora.RateThrustCommand.v1",
    crate::TOPIC_RATE_THRUST
);

impl RateThrustCommand {
    /// Builds a command from remora-core types.
    pub fn new(
        header: Header,
        mode: GuidanceMode,
        body_rate: &Vec3,
        thrust_specific_m_s2: f64,
    ) -> Self {
        Self {
            header,
            body_rate_flu_rad_s: array3(body_rate),
            thrust_specific_m_s2,
            mode: mode.into(),
            reserved: [0; 7],
        }
    }
    /// Commanded body rate, FLU, rad/s.
    pub fn body_rate(&self) -> Vec3 {
        vec3(&self.body_rate_flu_rad_s)
    }
    /// The mode, `None` if the byte is undefined (never after `validate`).
    pub fn mode(&self) -> Option<GuidanceMode> {
        GuidanceMode::try_from(self.mode).ok()
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("body_rate_flu_rad_s", &self.body_rate_flu_rad_s)?;
        non_negative("thrust_specific_m_s2", self.thrust_specific_m_s2)?;
        GuidanceMode::try_from(self.mode).map(|_| ())
    }
}

// =============================================================================================
// SupervisorCommand

u8_enum!(
    /// State of the supervisor's machine (docs/supervisor.md).
    SupervisorState, "state" {
        /// Nothing running that could command the vehicle.
        Idle = 0,
        /// Services up, setpoints streamed, not in offboard control.
        Standby = 1,
        /// remora is in control (offboard).
        Offboard = 2,
        /// Holding: no descent, keep synchronised at the safe height.
        Hold = 3,
        /// Abort the landing: climb away from the deck.
        Abort = 4,
        /// Control handed back to the autopilot's own modes.
        HandBack = 5,
    }
);

/// The supervisor's decisions, read by guidance and the bridge.
/// Published by the supervisor on [`crate::TOPIC_SUPERVISOR_COMMAND`] at 20 Hz.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.SupervisorCommand.v1")]
#[repr(C)]
pub struct SupervisorCommand {
    /// Common header; `stamp_ns` = decision time, `origin_ns` = 0.
    pub header: Header,
    /// Safe height above the deck for synchronize/hold/abort, m, > 0.
    pub safe_height_m: f64,
    /// [`SupervisorState`] as u8: 0 idle, 1 standby, 2 offboard, 3 hold, 4 abort, 5 hand_back.
    pub state: u8,
    /// 1 = the bridge shall request (or keep) OFFBOARD mode; 0 = do not request it.
    pub request_offboard: u8,
    /// 1 = guidance must not descend (hold at `safe_height_m`); 0 = descent allowed.
    pub hold_descent: u8,
    /// 1 = abort the landing (climb to `safe_height_m` and hold); 0 = no abort.
    pub abort: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 4],
}
impl_message!(
    SupervisorCommand,
    "remora.SupervisorCommand.v1",
    crate::TOPIC_SUPERVISOR_COMMAND
);

impl SupervisorCommand {
    /// Builds a command.
    pub fn new(
        header: Header,
        state: SupervisorState,
        request_offboard: bool,
        hold_descent: bool,
        abort: bool,
        safe_height_m: f64,
    ) -> Self {
        Self {
            header,
            safe_height_m,
            state: state.into(),
            request_offboard: request_offboard.into(),
            hold_descent: hold_descent.into(),
            abort: abort.into(),
            reserved: [0; 4],
        }
    }
    /// The state, `None` if the byte is undefined (never after `validate`).
    pub fn state(&self) -> Option<SupervisorState> {
        SupervisorState::try_from(self.state).ok()
    }
    /// `request_offboard == 1`.
    pub fn requests_offboard(&self) -> bool {
        self.request_offboard == 1
    }
    /// `hold_descent == 1`.
    pub fn holds_descent(&self) -> bool {
        self.hold_descent == 1
    }
    /// `abort == 1`.
    pub fn aborts(&self) -> bool {
        self.abort == 1
    }
    fn check(&self) -> Result<(), SampleError> {
        finite("safe_height_m", &[self.safe_height_m])?;
        if self.safe_height_m <= 0.0 {
            return Err(SampleError::OutOfRange {
                field: "safe_height_m",
                value: self.safe_height_m,
                expected: "> 0",
            });
        }
        SupervisorState::try_from(self.state)?;
        boolean("request_offboard", self.request_offboard)?;
        boolean("hold_descent", self.hold_descent)?;
        boolean("abort", self.abort)
    }
}

// =============================================================================================
// AutopilotStatus

u8_enum!(
    /// MAVLink `MAV_LANDED_STATE`, as reported by EXTENDED_SYS_STATE.
    LandedState, "landed" {
        /// Not reported.
        Undefined = 0,
        /// On the ground (or on the deck).
        OnGround = 1,
        /// Flying.
        InAir = 2,
        /// Taking off.
        Takeoff = 3,
        /// Landing.
        Landing = 4,
    }
);

/// The autopilot's state as seen by the MAVLink bridge.
/// Published by the bridge on [`crate::TOPIC_AUTOPILOT_STATUS`] on every HEARTBEAT and state
/// change (≥ 1 Hz).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.AutopilotStatus.v1")]
#[repr(C)]
pub struct AutopilotStatus {
    /// Common header; `stamp_ns` = time the status was assembled, `origin_ns` = 0.
    pub header: Header,
    /// CLOCK_MONOTONIC ns at which the last HEARTBEAT from the autopilot was received;
    /// 0 = none received yet.
    pub last_heartbeat_ns: u64,
    /// HEARTBEAT `custom_mode` (autopilot-specific flight mode; PX4: main/sub mode bytes).
    pub custom_mode: u32,
    /// 1 = armed, 0 = disarmed.
    pub armed: u8,
    /// HEARTBEAT `base_mode` (MAV_MODE_FLAG bits).
    pub base_mode: u8,
    /// 1 = the autopilot is in OFFBOARD (PX4) / GUIDED (ArduPilot) mode; 0 = not.
    pub offboard_active: u8,
    /// 1 = heartbeats arrive within the bridge's timeout; 0 = link lost.
    pub link_alive: u8,
    /// [`LandedState`] as u8 (MAV_LANDED_STATE): 0 undefined, 1 on ground, 2 in air,
    /// 3 takeoff, 4 landing.
    pub landed: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 7],
}
impl_message!(
    AutopilotStatus,
    "remora.AutopilotStatus.v1",
    crate::TOPIC_AUTOPILOT_STATUS
);

impl AutopilotStatus {
    /// The landed state, `None` if the byte is undefined (never after `validate`).
    pub fn landed_state(&self) -> Option<LandedState> {
        LandedState::try_from(self.landed).ok()
    }
    /// `armed == 1`.
    pub fn is_armed(&self) -> bool {
        self.armed == 1
    }
    /// `offboard_active == 1`.
    pub fn is_offboard(&self) -> bool {
        self.offboard_active == 1
    }
    /// `link_alive == 1`.
    pub fn is_link_alive(&self) -> bool {
        self.link_alive == 1
    }
    fn check(&self) -> Result<(), SampleError> {
        boolean("armed", self.armed)?;
        boolean("offboard_active", self.offboard_active)?;
        boolean("link_alive", self.link_alive)?;
        LandedState::try_from(self.landed).map(|_| ())
    }
}

// =============================================================================================
// GroundTruth

u8_enum!(
    /// What the simulated Follower touches (`GroundTruth::contact`).
    Contact, "contact" {
        /// Airborne.
        None = 0,
        /// Resting on or touching the Carrier's deck.
        Deck = 1,
        /// On the ground.
        Ground = 2,
    }
);

/// The simulator's true state of both vehicles; for the sim camera, tests and logs only —
/// no flight service may read it. Published by sim on [`crate::TOPIC_GROUND_TRUTH`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("remora.GroundTruth.v1")]
#[repr(C)]
pub struct GroundTruth {
    /// Common header; `stamp_ns` = host time corresponding to `sim_time_s`, `origin_ns` = 0.
    pub header: Header,
    /// Simulation time, s, ≥ 0.
    pub sim_time_s: f64,
    /// Follower body origin, ENU, m.
    pub follower_position_enu_m: [f64; 3],
    /// Follower velocity, ENU, m/s.
    pub follower_velocity_enu_m_s: [f64; 3],
    /// Follower attitude, unit quaternion `[w, x, y, z]`, FLU → ENU.
    pub follower_attitude_enu_flu: [f64; 4],
    /// Follower angular velocity, FLU, rad/s.
    pub follower_body_rate_flu_rad_s: [f64; 3],
    /// Carrier deck centre, ENU, m.
    pub carrier_position_enu_m: [f64; 3],
    /// Carrier deck velocity, ENU, m/s.
    pub carrier_velocity_enu_m_s: [f64; 3],
    /// Carrier deck acceleration, ENU, m/s².
    pub carrier_acceleration_enu_m_s2: [f64; 3],
    /// Carrier attitude, unit quaternion `[w, x, y, z]`, Carrier FLU → ENU.
    pub carrier_attitude_enu_flu: [f64; 4],
    /// Radius of the (circular) landing deck, m, > 0.
    pub deck_radius_m: f64,
    /// 1 = the simulated Follower is armed, 0 = disarmed.
    pub armed: u8,
    /// [`Contact`] as u8: 0 none, 1 deck, 2 ground.
    pub contact: u8,
    /// Explicit padding to the 8-byte alignment; write 0.
    pub reserved: [u8; 6],
}
impl_message!(
    GroundTruth,
    "remora.GroundTruth.v1",
    crate::TOPIC_GROUND_TRUTH
);

/// The true state of one rigid body, as remora-core types (for [`GroundTruth::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyTruth {
    /// Position, ENU, m.
    pub position: Vec3,
    /// Velocity, ENU, m/s.
    pub velocity: Vec3,
    /// Attitude FLU → ENU.
    pub attitude: Quat,
    /// Follower: body rate, FLU, rad/s. Carrier: acceleration, ENU, m/s².
    pub rate_or_acceleration: Vec3,
}

impl BodyTruth {
    /// A body at rest at `position` (ENU, m), level (attitude identity).
    pub fn at_rest(position: Vec3) -> Self {
        Self {
            position,
            velocity: Vec3::zeros(),
            attitude: Quat::identity(),
            rate_or_acceleration: Vec3::zeros(),
        }
    }
}

impl GroundTruth {
    /// Builds a ground-truth sample; `carrier.rate_or_acceleration` is the deck acceleration.
    pub fn new(
        header: Header,
        sim_time_s: f64,
        follower: &BodyTruth,
        carrier: &BodyTruth,
        deck_radius_m: f64,
        armed: bool,
        contact: Contact,
    ) -> Self {
        Self {
            header,
            sim_time_s,
            follower_position_enu_m: array3(&follower.position),
            follower_velocity_enu_m_s: array3(&follower.velocity),
            follower_attitude_enu_flu: array_wxyz(&follower.attitude),
            follower_body_rate_flu_rad_s: array3(&follower.rate_or_acceleration),
            carrier_position_enu_m: array3(&carrier.position),
            carrier_velocity_enu_m_s: array3(&carrier.velocity),
            carrier_acceleration_enu_m_s2: array3(&carrier.rate_or_acceleration),
            carrier_attitude_enu_flu: array_wxyz(&carrier.attitude),
            deck_radius_m,
            armed: armed.into(),
            contact: contact.into(),
            reserved: [0; 6],
        }
    }
    /// The Follower's true state (`rate_or_acceleration` = body rate, FLU).
    pub fn follower(&self) -> BodyTruth {
        BodyTruth {
            position: vec3(&self.follower_position_enu_m),
            velocity: vec3(&self.follower_velocity_enu_m_s),
            attitude: quat(&self.follower_attitude_enu_flu),
            rate_or_acceleration: vec3(&self.follower_body_rate_flu_rad_s),
        }
    }
    /// The Carrier's true state (`rate_or_acceleration` = deck acceleration, ENU).
    pub fn carrier(&self) -> BodyTruth {
        BodyTruth {
            position: vec3(&self.carrier_position_enu_m),
            velocity: vec3(&self.carrier_velocity_enu_m_s),
            attitude: quat(&self.carrier_attitude_enu_flu),
            rate_or_acceleration: vec3(&self.carrier_acceleration_enu_m_s2),
        }
    }
    /// The contact, `None` if the byte is undefined (never after `validate`).
    pub fn contact(&self) -> Option<Contact> {
        Contact::try_from(self.contact).ok()
    }
    fn check(&self) -> Result<(), SampleError> {
        non_negative("sim_time_s", self.sim_time_s)?;
        finite("follower_position_enu_m", &self.follower_position_enu_m)?;
        finite("follower_velocity_enu_m_s", &self.follower_velocity_enu_m_s)?;
        unit_quaternion("follower_attitude_enu_flu", &self.follower_attitude_enu_flu)?;
        finite(
            "follower_body_rate_flu_rad_s",
            &self.follower_body_rate_flu_rad_s,
        )?;
        finite("carrier_position_enu_m", &self.carrier_position_enu_m)?;
        finite("carrier_velocity_enu_m_s", &self.carrier_velocity_enu_m_s)?;
        finite(
            "carrier_acceleration_enu_m_s2",
            &self.carrier_acceleration_enu_m_s2,
        )?;
        unit_quaternion("carrier_attitude_enu_flu", &self.carrier_attitude_enu_flu)?;
        finite("deck_radius_m", &[self.deck_radius_m])?;
        if self.deck_radius_m <= 0.0 {
            return Err(SampleError::OutOfRange {
                field: "deck_radius_m",
                value: self.deck_radius_m,
                expected: "> 0",
            });
        }
        boolean("armed", self.armed)?;
        Contact::try_from(self.contact).map(|_| ())
    }
}
