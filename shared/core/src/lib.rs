//! remora-core: the conventions every remora crate shares.
//!
//! - [`frames`]: ENU/FLU (remora's internal frames) ↔ NED/FRD (the autopilot's), and the camera
//!   frame (OpenCV: x right, y down, z along the optical axis).
//! - [`math`]: the hat/vee maps of so(3) and small helpers used by the control laws.
//! - [`check`]: the validation vocabulary of configuration and scenario files: every error names
//!   the key and the allowed range.
//!
//! SI units throughout, angles in rad. Nothing here reads a clock or does I/O.

pub mod check;
pub mod frames;
pub mod math;

pub use nalgebra;

/// 3-vector of `f64`, the type of every position, velocity and acceleration in remora.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of `f64`.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// Unit quaternion rotating body (FLU) vectors into the inertial (ENU) frame.
pub type Quat = nalgebra::UnitQuaternion<f64>;

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.81;
