//! Frame conversions. remora computes in ENU (inertial) and FLU (body); PX4 and ArduPilot speak
//! NED and FRD. The MAVLink bridge converts at the wire and nowhere else.
//!
//! - ENU ↔ NED position/velocity: (x, y, z) ↔ (y, x, −z). The map is its own inverse.
//! - FLU ↔ FRD body vectors: (x, y, z) ↔ (x, −y, −z). Also its own inverse.
//! - Attitude: R_ned_frd = T_ne · R_enu_flu · T_bf, with T the two axis maps above.
//! - Camera (OpenCV): x right, y down, z along the optical axis. A down-looking camera with its
//!   image "up" towards the body's front has C_bc (body FLU → camera) = rows [0 −1 0; −1 0 0; 0 0 −1].

use crate::{Mat3, Quat, Vec3};
use nalgebra::Rotation3;

/// ENU vector → NED vector (position, velocity, acceleration).
pub fn enu_to_ned(v: &Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// NED vector → ENU vector.
pub fn ned_to_enu(v: &Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// FLU body vector → FRD body vector (angular rate, body force).
pub fn flu_to_frd(v: &Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

/// FRD body vector → FLU body vector.
pub fn frd_to_flu(v: &Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

fn enu_ned_matrix() -> Mat3 {
    Mat3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

fn flu_frd_matrix() -> Mat3 {
    Mat3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
}

/// Attitude FLU→ENU (remora) → attitude FRD→NED (autopilot).
pub fn attitude_enu_flu_to_ned_frd(q: &Quat) -> Quat {
    let r = enu_ned_matrix() * q.to_rotation_matrix().matrix() * flu_frd_matrix();
    Quat::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
}

/// Attitude FRD→NED (autopilot) → attitude FLU→ENU (remora).
pub fn attitude_ned_frd_to_enu_flu(q: &Quat) -> Quat {
    // Both axis maps are involutions, so the conversion is its own inverse.
    attitude_enu_flu_to_ned_frd(q)
}

/// The rotation body FLU → camera (OpenCV) of a camera looking straight down, image top towards
/// the body's front (+x FLU). Camera x (right) = body −y, camera y (down the image) = body −x,
/// camera z (optical axis) = body −z.
pub fn down_camera_from_body() -> Mat3 {
    Mat3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// Yaw (rad, ENU: 0 = facing east, counter-clockwise positive) → NED yaw (0 = north, clockwise).
pub fn yaw_enu_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_enu)
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn vectors_round_trip() {
        let v = Vec3::new(1.5, -2.0, 3.25);
        assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
        assert_eq!(frd_to_flu(&flu_to_frd(&v)), v);
    }

    #[test]
    fn hand_made_cases() {
        // 1 m east, 2 m north, 3 m up is 2 m north, 1 m east, 3 m up (down = −3).
        assert_eq!(
            enu_to_ned(&Vec3::new(1.0, 2.0, 3.0)),
            Vec3::new(2.0, 1.0, -3.0)
        );
        // A left (FLU +y) rate is a right (FRD −y) rate; a counter-clockwise yaw rate (FLU +z,
        // seen from above) is a negative FRD z rate.
        assert_eq!(
            flu_to_frd(&Vec3::new(0.0, 1.0, 1.0)),
            Vec3::new(0.0, -1.0, -1.0)
        );
    }

    #[test]
    fn level_attitudes_map_to_ned_yaw() {
        // Facing east in ENU (identity) is yaw +90° in NED.
        let q_ned = attitude_enu_flu_to_ned_frd(&Quat::identity());
        let (roll, pitch, yaw) = q_ned.euler_angles();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        assert!((yaw - FRAC_PI_2).abs() < 1e-12);
        // Facing north in ENU (yaw +90°) is yaw 0 in NED.
        let q_north = Quat::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let (_, _, yaw) = attitude_enu_flu_to_ned_frd(&q_north).euler_angles();
        assert!(yaw.abs() < 1e-12);
        assert!((yaw_enu_to_ned(FRAC_PI_2)).abs() < 1e-12);
    }

    #[test]
    fn attitude_round_trips_and_agrees_with_vector_maps() {
        let q = Quat::from_euler_angles(0.2, -0.4, 1.1);
        let back = attitude_ned_frd_to_enu_flu(&attitude_enu_flu_to_ned_frd(&q));
        assert!(q.angle_to(&back) < 1e-12);
        // Rotating a body vector then converting equals converting then rotating.
        let b = Vec3::new(0.3, 0.5, -0.9);
        let lhs = enu_to_ned(&(q * b));
        let rhs = attitude_enu_flu_to_ned_frd(&q) * flu_to_frd(&b);
        assert!((lhs - rhs).norm() < 1e-12);
    }

    #[test]
    fn down_camera_sees_the_ground_along_its_axis() {
        let c = down_camera_from_body();
        assert!((c.determinant() - 1.0).abs() < 1e-12);
        // A point straight below the body (FLU −z) is on the optical axis (camera +z).
        assert_eq!(c * Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0));
        // A point ahead of the body is towards the top of the image (camera −y).
        assert_eq!(c * Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0));
    }

    #[test]
    fn wrap_pi_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 7.0] {
            let w = wrap_pi(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
