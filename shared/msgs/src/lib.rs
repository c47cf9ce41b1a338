//! remora-msgs: the one definition of every sample exchanged between remora processes.
//!
//! Every type here is a fixed-size `#[repr(C)]` struct, `ZeroCopySend`, with an explicit
//! versioned iceoryx2 type name `remora.<Name>.v1`; no `String`, `Vec` or pointer ever goes into
//! shared memory. Layouts carry no implicit padding: where a struct needs filling up to its
//! 8-byte alignment, an explicit `reserved` byte array does it (write zeros, ignore on read).
//! The layout tests in this crate pin every size and field offset, so a Python `ctypes.Structure`
//! (or anything else) can mirror the types field for field.
//!
//! Conventions (docs/frames.md): SI units, angles in rad; inertial frame ENU, body frame FLU,
//! camera frame OpenCV (x right, y down, z along the optical axis). Quaternions are stored
//! `[w, x, y, z]` and rotate body (FLU) vectors into ENU. Times are CLOCK_MONOTONIC nanoseconds
//! of this host (see [`Header`]). No field of any sample may be NaN or infinite: there is no
//! "NaN means unset" anywhere; where a value can be absent, the field's doc says which
//! finite value or flag says so. [`Message::validate`] enforces that, the ranges and the enums.
//!
//! Every sample type and [`Header`] also derive `serde::Serialize`/`Deserialize` with the field
//! names as they are (the recorder writes them as JSON; `remora report` reads them back).
//!
//! Accessors (`position()`, `attitude()`, …) return remora-core [`Vec3`]/[`Quat`]/[`Mat3`]; call
//! them on validated samples (a zero quaternion normalises to NaN).

mod frame;
mod samples;

pub use frame::{FrameHeader, PixelFormat};
pub use samples::*;

pub use iceoryx2::prelude::ZeroCopySend;
use remora_core::nalgebra::Quaternion;
use remora_core::{Mat3, Quat, Vec3};

/// Topic of [`FollowerState`].
pub const TOPIC_FOLLOWER_STATE: &str = "follower_state";
/// Topic of [`MarkerMeasurement`].
pub const TOPIC_MARKER: &str = "marker";
/// Topic of [`CarrierEstimate`].
pub const TOPIC_CARRIER_ESTIMATE: &str = "carrier_estimate";
/// Topic of [`CarrierTelemetry`].
pub const TOPIC_CARRIER_TELEMETRY: &str = "carrier_telemetry";
/// Topic of [`VelocityReference`].
pub const TOPIC_VELOCITY_REFERENCE: &str = "velocity_reference";
/// Topic of [`RateThrustCommand`].
pub const TOPIC_RATE_THRUST: &str = "rate_thrust";
/// Topic of [`SupervisorCommand`].
pub const TOPIC_SUPERVISOR_COMMAND: &str = "supervisor_command";
/// Topic of [`AutopilotStatus`].
pub const TOPIC_AUTOPILOT_STATUS: &str = "autopilot_status";
/// Topic of [`GroundTruth`].
pub const TOPIC_GROUND_TRUTH: &str = "ground_truth";
/// Topic of camera images: `[u8]` payload with a [`FrameHeader`] user header.
pub const TOPIC_CAMERA_FRAME: &str = "camera_frame";
/// Topic of the MAVLink bridge's record of each setpoint it put on the wire: a
/// [`RateThrustCommand`] as sent, `stamp_ns`/`origin_ns` copied from the command,
/// `publish_ns` = the moment the SET_ATTITUDE_TARGET bytes were handed to the socket (the
/// end point of latency profiling). Published after the send, never on the command's path.
pub const TOPIC_SETPOINT_SENT: &str = "setpoint_sent";

/// A topic of the graph and the sample type it carries (untyped: for tables, the graph, the
/// recorder's dispatch by type). Built from a [`Topic`] with [`Topic::info`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicInfo {
    /// The topic, `[a-z0-9_]`: the service `remora/<namespace>/<name>`.
    pub name: &'static str,
    /// The iceoryx2 type name of its samples (`remora.<Name>.v<N>`; camera frames: the
    /// [`FrameHeader`]'s, the payload being the pixels).
    pub type_name: &'static str,
}

/// A topic and, in its type, the sample it carries: `topic::FOLLOWER_STATE` is a
/// `Topic<FollowerState>`, so a port opened on it is typed by the compiler
/// (`remora_config::ports::Ports::input`).
#[derive(Debug)]
pub struct Topic<T> {
    /// The topic's name.
    pub name: &'static str,
    /// The iceoryx2 type name of `T`.
    pub type_name: &'static str,
    sample: core::marker::PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T: Message> Topic<T> {
    /// `T` on the topic `name`.
    pub const fn new(name: &'static str) -> Self {
        Self {
            name,
            type_name: T::TYPE_NAME,
            sample: core::marker::PhantomData,
        }
    }
}

impl<T> Topic<T> {
    /// Name and type name.
    pub const fn info(&self) -> TopicInfo {
        TopicInfo {
            name: self.name,
            type_name: self.type_name,
        }
    }
}

/// The typed topics of the graph: each topic's name and sample type, declared once. Adding a
/// topic: its constant here and its entry in [`TOPICS`].
pub mod topic {
    use super::*;

    pub const FOLLOWER_STATE: Topic<FollowerState> = Topic::new(TOPIC_FOLLOWER_STATE);
    pub const MARKER: Topic<MarkerMeasurement> = Topic::new(TOPIC_MARKER);
    pub const CARRIER_ESTIMATE: Topic<CarrierEstimate> = Topic::new(TOPIC_CARRIER_ESTIMATE);
    pub const CARRIER_TELEMETRY: Topic<CarrierTelemetry> = Topic::new(TOPIC_CARRIER_TELEMETRY);
    pub const VELOCITY_REFERENCE: Topic<VelocityReference> = Topic::new(TOPIC_VELOCITY_REFERENCE);
    pub const RATE_THRUST: Topic<RateThrustCommand> = Topic::new(TOPIC_RATE_THRUST);
    pub const SUPERVISOR_COMMAND: Topic<SupervisorCommand> = Topic::new(TOPIC_SUPERVISOR_COMMAND);
    pub const AUTOPILOT_STATUS: Topic<AutopilotStatus> = Topic::new(TOPIC_AUTOPILOT_STATUS);
    pub const GROUND_TRUTH: Topic<GroundTruth> = Topic::new(TOPIC_GROUND_TRUTH);
    /// `[u8]` pixels with a [`FrameHeader`] user header (`remora_bus::Bus::frame_publisher`).
    pub const CAMERA_FRAME: Topic<FrameHeader> = Topic {
        name: TOPIC_CAMERA_FRAME,
        type_name: FRAME_TYPE_NAME,
        sample: core::marker::PhantomData,
    };
    /// The bridge's record of each setpoint on the wire: the command as sent.
    pub const SETPOINT_SENT: Topic<RateThrustCommand> = Topic::new(TOPIC_SETPOINT_SENT);
}

/// The iceoryx2 type name of [`FrameHeader`] (the user header of camera frames).
pub const FRAME_TYPE_NAME: &str = "remora.FrameHeader.v1";

/// Every topic of the graph with its sample type: the one table the graph's ports, the
/// recorder and the tools that walk the whole graph read.
pub const TOPICS: [TopicInfo; 11] = [
    topic::FOLLOWER_STATE.info(),
    topic::MARKER.info(),
    topic::CARRIER_ESTIMATE.info(),
    topic::CARRIER_TELEMETRY.info(),
    topic::VELOCITY_REFERENCE.info(),
    topic::RATE_THRUST.info(),
    topic::SUPERVISOR_COMMAND.info(),
    topic::AUTOPILOT_STATUS.info(),
    topic::GROUND_TRUTH.info(),
    topic::CAMERA_FRAME.info(),
    topic::SETPOINT_SENT.info(),
];

/// Every topic's name, in [`TOPICS`] order.
pub const ALL_TOPICS: [&str; TOPICS.len()] = {
    let mut names = [""; TOPICS.len()];
    let mut i = 0;
    while i < TOPICS.len() {
        names[i] = TOPICS[i].name;
        i += 1;
    }
    names
};

/// The entry of [`TOPICS`] named `name`.
pub fn topic_info(name: &str) -> Option<TopicInfo> {
    TOPICS.iter().copied().find(|t| t.name == name)
}

/// Largest allowed deviation of a stored quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// The common header, first field of every sample (and of [`FrameHeader`]).
///
/// All times are CLOCK_MONOTONIC nanoseconds of this host (`remora_bus::now_ns()`), so the
/// chain capture → detection → estimate → reference → command can be read off the samples.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("remora.Header.v1")]
#[repr(C)]
pub struct Header {
    /// Per-publisher sequence number, 1 for the first sample, +1 per sample; written by
    /// `remora_bus::Publisher::publish`. 0 = never published (a sample built but not sent).
    pub seq: u64,
    /// Time of validity of the content, CLOCK_MONOTONIC ns; set by the producer.
    pub stamp_ns: u64,
    /// Capture time (CLOCK_MONOTONIC ns) of the camera frame whose information this sample
    /// carries, propagated unchanged down the chain; 0 if it carries none.
    pub origin_ns: u64,
    /// Time the sample was handed to iceoryx2, CLOCK_MONOTONIC ns; written by the publisher.
    pub publish_ns: u64,
}

impl Header {
    /// Header with the producer's fields set; `seq` and `publish_ns` are left 0 for the publisher.
    pub fn stamped(stamp_ns: u64, origin_ns: u64) -> Self {
        Self {
            seq: 0,
            stamp_ns,
            origin_ns,
            publish_ns: 0,
        }
    }
}

/// Why a sample failed [`Message::validate`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SampleError {
    /// A floating-point field is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite { field: &'static str },
    /// A number is outside its documented range.
    #[error("{field} = {value} is out of range ({expected})")]
    OutOfRange {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A quaternion's norm differs from 1 by more than [`QUATERNION_NORM_TOLERANCE`].
    #[error("{field} is not a unit quaternion (norm {norm})")]
    NotUnitQuaternion { field: &'static str, norm: f64 },
    /// An enumeration or boolean field holds an undefined value.
    #[error("{field} = {value} is not a defined value")]
    InvalidEnum { field: &'static str, value: u64 },
}

/// What every sample type offers to the bus and to consumers.
pub trait Message: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// The iceoryx2 type name, identical to the `#[type_name]` attribute.
    const TYPE_NAME: &'static str;
    /// The topic this type is published on by default (`TOPIC_*`).
    const TOPIC: &'static str;
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutable (the publisher stamps `seq` and `publish_ns`).
    fn header_mut(&mut self) -> &mut Header;
    /// Checks that every float is finite, every enum/boolean is defined, every quaternion is
    /// unit within [`QUATERNION_NORM_TOLERANCE`] and every documented range holds.
    fn validate(&self) -> Result<(), SampleError>;
}

// ---------------------------------------------------------------------------------------------
// Conversions between the stored arrays and remora-core types.

/// `[x, y, z]` → [`Vec3`].
pub fn vec3(a: &[f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// [`Vec3`] → `[x, y, z]`.
pub fn array3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// `[w, x, y, z]` → [`Quat`] (normalised; a zero quaternion gives NaN, so validate first).
pub fn quat(a: &[f64; 4]) -> Quat {
    Quat::from_quaternion(Quaternion::new(a[0], a[1], a[2], a[3]))
}

/// [`Quat`] → `[w, x, y, z]`.
pub fn array_wxyz(q: &Quat) -> [f64; 4] {
    let q = q.quaternion();
    [q.w, q.i, q.j, q.k]
}

/// Row-major `[m00, m01, m02, m10, …, m22]` → [`Mat3`].
pub fn mat3(a: &[f64; 9]) -> Mat3 {
    Mat3::from_row_slice(a)
}

/// [`Mat3`] → row-major `[m00, m01, m02, m10, …, m22]`.
pub fn array9_row_major(m: &Mat3) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = m[(r, c)];
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Validation vocabulary, shared by the sample types.

pub(crate) fn finite(field: &'static str, values: &[f64]) -> Result<(), SampleError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SampleError::NonFinite { field })
    }
}

/// Relative tolerance of the covariance checks: |a_ij − a_ji| and the most negative eigenvalue
/// may reach this fraction of the largest |a_ij| (rounding of a computed covariance).
pub const COVARIANCE_TOLERANCE: f64 = 1e-9;

/// A row-major 3 × 3 covariance: finite, symmetric and positive semi-definite within
/// [`COVARIANCE_TOLERANCE`].
pub(crate) fn covariance(field: &'static str, a: &[f64; 9]) -> Result<(), SampleError> {
    finite(field, a)?;
    let scale = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let tol = COVARIANCE_TOLERANCE * scale;
    let asym = [(0, 1), (0, 2), (1, 2)]
        .iter()
        .map(|&(i, j)| (a[3 * i + j] - a[3 * j + i]).abs())
        .fold(0.0_f64, f64::max);
    if asym > tol {
        return Err(SampleError::OutOfRange {
            field,
            value: asym,
            expected: "a symmetric matrix (this is the largest |a_ij - a_ji|)",
        });
    }
    let min_eig = mat3(a).symmetric_eigenvalues().min();
    if min_eig < -tol {
        return Err(SampleError::OutOfRange {
            field,
            value: min_eig,
            expected: "positive semi-definite (this is the smallest eigenvalue)",
        });
    }
    Ok(())
}

pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<(), SampleError> {
    finite(field, &[value])?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(SampleError::OutOfRange {
            field,
            value,
            expected: ">= 0",
        })
    }
}

pub(crate) fn all_non_negative(field: &'static str, values: &[f64]) -> Result<(), SampleError> {
    values.iter().try_for_each(|v| non_negative(field, *v))
}

pub(crate) fn in_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    expected: &'static str,
) -> Result<(), SampleError> {
    finite(field, &[value])?;
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(SampleError::OutOfRange {
            field,
            value,
            expected,
        })
    }
}

pub(crate) fn unit_quaternion(field: &'static str, q: &[f64; 4]) -> Result<(), SampleError> {
    finite(field, q)?;
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
        Ok(())
    } else {
        Err(SampleError::NotUnitQuaternion { field, norm })
    }
}

pub(crate) fn boolean(field: &'static str, value: u8) -> Result<(), SampleError> {
    if value <= 1 {
        Ok(())
    } else {
        Err(SampleError::InvalidEnum {
            field,
            value: value.into(),
        })
    }
}

/// Defines a `#[repr(u8)]` enum stored as `u8` in samples, with `TryFrom<u8>`.
macro_rules! u8_enum {
    ($(#[$meta:meta])* $name:ident, $field:literal { $($(#[$vmeta:meta])* $variant:ident = $value:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value,)+
        }

        impl TryFrom<u8> for $name {
            type Error = SampleError;
            fn try_from(value: u8) -> Result<Self, SampleError> {
                match value {
                    $($value => Ok(Self::$variant),)+
                    other => Err(SampleError::InvalidEnum { field: $field, value: other.into() }),
                }
            }
        }

        impl From<$name> for u8 {
            fn from(value: $name) -> u8 {
                value as u8
            }
        }
    };
}
pub(crate) use u8_enum;

#[cfg(test)]
mod tests;
