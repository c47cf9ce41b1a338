//! The simulated autopilot's own position hold (PX4's "Hold" / AUTO.LOITER in SITL): what flies
//! the Follower whenever remora is not in control (before OFFBOARD, after a setpoint-loss
//! failsafe, after a hand-back).
//!
//! A simple cascade, in the world (inertial, ENU) frame, producing what the world model takes
//! (body rates FLU + collective thrust N), like PX4's position → velocity → attitude → rate chain
//! collapsed to its proportional-derivative core:
//!
//! ```text
//! a_d   = clamp(k_p (p_t − p) − k_d v)              desired acceleration (PD on position)
//! f_d   = m (a_d + g e3), tilt ≤ max_tilt            desired thrust vector
//! z_d   = f_d / ‖f_d‖, R_d = [x_d y_d z_d] with yaw ψ_t
//! e_R   = ½ vee(R_dᵀ R − Rᵀ R_d)                     attitude error (Lee et al. 2010)
//! ω_cmd = −k_att e_R + yaw feed-forward 0            P on attitude → body-rate command (FLU)
//! t_cmd = f_d · (R e3)                               thrust along the current body z
//! ```
//!
//! No integrator: a constant wind leaves a steady offset of a_w / k_p (0.1 m per 0.225 m/s²
//! with the defaults), which is what a hold needs. Pure: the state and time are passed in.

use crate::follower::{FollowerParams, FollowerState, RateThrustCommand};
use remora_core::math::{clamp_norm, vee};
use remora_core::{GRAVITY_M_S2, Mat3, Quat, Vec3};

/// Gains and limits of the hold. Defaults: a critically damped position loop at ≈1.5 rad/s,
/// under an attitude loop at 6 rad/s (the rate loop's lag is 30 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionHoldParams {
    /// Position gain, (m/s²)/m. Default 2.25.
    pub k_position: f64,
    /// Velocity (damping) gain, (m/s²)/(m/s). Default 3.0.
    pub k_velocity: f64,
    /// Attitude gain: body rate per rad of attitude error, 1/s. Default 6.0.
    pub k_attitude: f64,
    /// Largest horizontal desired acceleration, m/s². Default 3.0.
    pub max_horizontal_accel_m_s2: f64,
    /// Largest vertical desired acceleration (up or down), m/s². Default 3.0.
    pub max_vertical_accel_m_s2: f64,
    /// Largest tilt of the desired thrust from vertical, rad. Default 30°.
    pub max_tilt_rad: f64,
    /// Bound on each commanded body-rate component, rad/s. Default 3.0.
    pub max_body_rate_rad_s: f64,
}

impl Default for PositionHoldParams {
    fn default() -> Self {
        Self {
            k_position: 2.25,
            k_velocity: 3.0,
            k_attitude: 6.0,
            max_horizontal_accel_m_s2: 3.0,
            max_vertical_accel_m_s2: 3.0,
            max_tilt_rad: 30f64.to_radians(),
            max_body_rate_rad_s: 3.0,
        }
    }
}

/// What the hold keeps: a position and a heading in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldTarget {
    /// m, ENU.
    pub position_m: Vec3,
    /// rad, ENU (0 = facing east, counter-clockwise positive).
    pub yaw_rad: f64,
}

impl HoldTarget {
    /// Hold where the Follower is now, facing where it faces now.
    pub fn here(state: &FollowerState) -> Self {
        Self {
            position_m: state.position_m,
            yaw_rad: yaw_of(&state.attitude),
        }
    }
}

/// ENU yaw of a FLU → ENU attitude: the heading of the body x axis projected on the ground
/// (0 if it points straight up or down).
pub fn yaw_of(attitude: &Quat) -> f64 {
    let x = attitude * Vec3::x();
    if x.x.hypot(x.y) < 1e-9 {
        0.0
    } else {
        x.y.atan2(x.x)
    }
}

/// The position-hold law. See the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionHold {
    params: PositionHoldParams,
    mass_kg: f64,
    max_thrust_n: f64,
}

impl PositionHold {
    /// A hold for an airframe of `airframe.mass_kg`, thrust limited to `airframe.max_thrust_n`.
    pub fn new(params: PositionHoldParams, airframe: &FollowerParams) -> Self {
        Self {
            params,
            mass_kg: airframe.mass_kg,
            max_thrust_n: airframe.max_thrust_n,
        }
    }

    pub fn params(&self) -> &PositionHoldParams {
        &self.params
    }

    /// The body-rate + thrust command that holds `target` from `state`.
    pub fn command(&self, state: &FollowerState, target: &HoldTarget) -> RateThrustCommand {
        let p = &self.params;
        let e = target.position_m - state.position_m;
        let a = e * p.k_position - state.velocity_m_s * p.k_velocity;
        let a_h = clamp_norm(Vec3::new(a.x, a.y, 0.0), p.max_horizontal_accel_m_s2);
        let a_z =
            a.z.clamp(-p.max_vertical_accel_m_s2, p.max_vertical_accel_m_s2);
        // f_d / m, with the tilt bounded by shrinking the horizontal part
        let up = GRAVITY_M_S2 + a_z;
        let max_h = up.max(0.0) * p.max_tilt_rad.tan();
        let f = Vec3::new(0.0, 0.0, up) + clamp_norm(a_h, max_h);
        let z_d = if f.norm() > 1e-6 {
            f.normalize()
        } else {
            Vec3::z()
        };
        let heading = Vec3::new(target.yaw_rad.cos(), target.yaw_rad.sin(), 0.0);
        let y_d = z_d.cross(&heading).normalize();
        let x_d = y_d.cross(&z_d);
        let r_d = Mat3::from_columns(&[x_d, y_d, z_d]);
        let r = *state.attitude.to_rotation_matrix().matrix();
        let e_r = vee(&(r_d.transpose() * r - r.transpose() * r_d)) * 0.5;
        let bound = p.max_body_rate_rad_s;
        let rate = (-e_r * p.k_attitude).map(|w| w.clamp(-bound, bound));
        let thrust =
            (self.mass_kg * f.dot(&(state.attitude * Vec3::z()))).clamp(0.0, self.max_thrust_n);
        RateThrustCommand {
            body_rate_flu_rad_s: rate,
            thrust_n: thrust,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::follower::Follower;

    const DT: f64 = 0.002;

    fn fly(start: FollowerState, target: &HoldTarget, t_s: f64, wind: Vec3) -> FollowerState {
        let airframe = FollowerParams::default();
        let hold = PositionHold::new(PositionHoldParams::default(), &airframe);
        let mut f = Follower::new(airframe, start);
        let steps = (t_s / DT).round() as usize;
        for _ in 0..steps {
            let cmd = hold.command(f.state(), target);
            assert!(
                cmd.thrust_n.is_finite() && cmd.body_rate_flu_rad_s.iter().all(|w| w.is_finite())
            );
            f.step(DT, &cmd, true, &wind);
        }
        *f.state()
    }

    #[test]
    fn hovering_at_the_target_stays_there() {
        // GIVEN the Follower hovering at the target, level, facing the target yaw
        let airframe = FollowerParams::default();
        let x0 = Vec3::new(0.0, 0.75, 2.5);
        let target = HoldTarget {
            position_m: x0,
            yaw_rad: 0.0,
        };
        // WHEN held for 10 s
        let s = fly(
            FollowerState::hovering(x0, &airframe),
            &target,
            10.0,
            Vec3::zeros(),
        );
        // THEN it has not moved
        assert!((s.position_m - x0).norm() < 1e-6, "{:?}", s.position_m);
        assert!(s.velocity_m_s.norm() < 1e-6);
    }

    #[test]
    fn converges_from_many_initial_conditions() {
        // GIVEN starts offset by up to 2 m in every direction, moving at up to 1 m/s, tilted
        // and yawed away from the target heading
        let airframe = FollowerParams::default();
        let target = HoldTarget {
            position_m: Vec3::new(1.0, -2.0, 3.0),
            yaw_rad: 0.7,
        };
        let mut worst: f64 = 0.0;
        for i in 0..27 {
            let d = Vec3::new(
                (i % 3) as f64 - 1.0,
                ((i / 3) % 3) as f64 - 1.0,
                (i / 9) as f64 - 1.0,
            );
            let mut s = FollowerState::hovering(target.position_m + d * 2.0, &airframe);
            s.velocity_m_s = Vec3::new(d.y, -d.z, d.x);
            s.attitude = Quat::from_euler_angles(0.2 * d.x, -0.2 * d.y, 1.5 * d.z);
            // WHEN held for 12 s
            let end = fly(s, &target, 12.0, Vec3::zeros());
            // THEN it is at the target, at rest, on the target heading
            let err = (end.position_m - target.position_m).norm();
            worst = worst.max(err);
            assert!(err < 0.01, "start {d:?}: error {err} m");
            assert!(end.velocity_m_s.norm() < 0.01, "start {d:?}");
            assert!(
                (yaw_of(&end.attitude) - target.yaw_rad).abs() < 0.01,
                "start {d:?}"
            );
        }
        assert!(worst < 0.01);
    }

    #[test]
    fn never_tilts_beyond_the_limit_on_a_large_step() {
        // GIVEN a target 20 m away
        let airframe = FollowerParams::default();
        let target = HoldTarget {
            position_m: Vec3::new(20.0, 0.0, 2.0),
            yaw_rad: 0.0,
        };
        let hold = PositionHold::new(PositionHoldParams::default(), &airframe);
        let mut f = Follower::new(
            airframe,
            FollowerState::hovering(Vec3::new(0.0, 0.0, 2.0), &airframe),
        );
        let mut max_tilt: f64 = 0.0;
        for _ in 0..5000 {
            let cmd = hold.command(f.state(), &target);
            f.step(DT, &cmd, true, &Vec3::zeros());
            let z = f.state().attitude * Vec3::z();
            max_tilt = max_tilt.max(z.z.clamp(-1.0, 1.0).acos());
        }
        // THEN the tilt stays near the 30° bound (a small overshoot from the rate lag) and the
        // height is kept within 0.3 m
        assert!(max_tilt < 33f64.to_radians(), "{}", max_tilt.to_degrees());
        assert!((f.state().position_m.z - 2.0).abs() < 0.3);
    }

    #[test]
    fn a_constant_wind_leaves_the_predicted_offset() {
        let airframe = FollowerParams::default();
        let x0 = Vec3::new(0.0, 0.0, 2.0);
        let target = HoldTarget {
            position_m: x0,
            yaw_rad: 0.0,
        };
        let wind = Vec3::new(0.45, 0.0, 0.0);
        let s = fly(FollowerState::hovering(x0, &airframe), &target, 15.0, wind);
        let expected = 0.45 / PositionHoldParams::default().k_position;
        assert!(
            ((s.position_m.x - x0.x) - expected).abs() < 0.01,
            "{:?}",
            s.position_m
        );
    }
}
