//! Velocity layer (adaptive observer, PID baseline) and attitude layer (planner, geometric
//! controller) (pure library).
//!
//! Paper section III-C/D (*Vision-based Air-to-Air Autonomous Landing of underactuated VTOL UAVs*) as fixed by docs/control.md:
//! [`velocity`] turns the guidance's reference into the desired acceleration u_a (ENU, gravity
//! included) and its derivative; [`attitude`] plans R_p, ω_p from them and computes the body-rate
//! command ω_c; [`Controller`] chains both and bounds the result (body-rate norm, tilt of u_a,
//! specific thrust). Nothing here reads a clock or does I/O; `dt` is passed in, in seconds, and
//! no step allocates.
//!
//! Every output is finite: a non-finite input (or dt) yields the neutral command (level the
//! vehicle at the set heading, hover thrust) with [`CommandStatus::Neutral`] and leaves the
//! state untouched.

pub mod attitude;
pub mod params;
pub mod velocity;

pub use params::{ControlParams, VelocityController};
pub use velocity::{AdaptiveVelocity, PidVelocity, VelocityOutput, VelocityReference};

use remora_core::math::clamp_norm;
use remora_core::{GRAVITY_M_S2, Mat3, Quat, Vec3};

/// Inputs of one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInputs {
    /// v_f: Follower velocity, ENU, m/s (the autopilot's estimate).
    pub follower_velocity_enu: Vec3,
    /// R_f: Follower attitude, body FLU → ENU (renormalised here).
    pub follower_attitude: Quat,
    /// The latest guidance sample.
    pub reference: VelocityReference,
    /// Heading set-point h_d, rad, ENU yaw.
    pub heading_enu_rad: f64,
}

/// How a command was produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandStatus {
    /// The law, no bound active.
    Nominal,
    /// The law with a bound active (tilt, thrust or body rate).
    Limited,
    /// An input was not finite (or dt < 0): neutral command, state untouched.
    Neutral,
}

/// The command sent to the autopilot (SET_ATTITUDE_TARGET body rates + thrust).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateThrust {
    /// ω_c: commanded body rate, FLU, rad/s (norm ≤ max_body_rate_rad_s).
    pub body_rate_flu_rad_s: Vec3,
    /// ‖u_a‖: commanded specific thrust along body z, m/s², in [thrust_min, thrust_max].
    pub thrust_specific_m_s2: f64,
    /// t_c = m‖u_a‖, N.
    pub thrust_n: f64,
    pub status: CommandStatus,
}

/// Internals of the last step, for logging and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepDetail {
    /// Bounded u_a, ENU, m/s².
    pub accel_cmd_enu: Vec3,
    /// du_a/dt, ENU, m/s³.
    pub accel_cmd_rate_enu: Vec3,
    /// e_v = v_f − u_v, ENU, m/s.
    pub velocity_error_enu: Vec3,
    /// â_d (adaptive) or the PID integral term, ENU, m/s².
    pub disturbance_estimate_enu: Vec3,
    /// R_p, body → ENU.
    pub planned_attitude: Mat3,
    /// ω_p, planned body frame, rad/s.
    pub planned_rate: Vec3,
    /// Angle of R_e = R_pᵀ R_f, rad.
    pub attitude_error_rad: f64,
}

impl Default for StepDetail {
    fn default() -> Self {
        Self {
            accel_cmd_enu: Vec3::new(0.0, 0.0, GRAVITY_M_S2),
            accel_cmd_rate_enu: Vec3::zeros(),
            velocity_error_enu: Vec3::zeros(),
            disturbance_estimate_enu: Vec3::zeros(),
            planned_attitude: Mat3::identity(),
            planned_rate: Vec3::zeros(),
            attitude_error_rad: 0.0,
        }
    }
}

#[derive(Debug, Clone)]
enum VelocityLaw {
    Adaptive(AdaptiveVelocity),
    Pid(PidVelocity),
}

/// Velocity + attitude layers.
#[derive(Debug, Clone)]
pub struct Controller {
    params: ControlParams,
    k_r: Vec3,
    max_accel: Vec3,
    law: VelocityLaw,
    last: StepDetail,
}

impl Controller {
    /// `params` should have passed [`ControlParams::validate`].
    pub fn new(params: ControlParams) -> Self {
        let law = match params.velocity_controller {
            VelocityController::Adaptive => VelocityLaw::Adaptive(AdaptiveVelocity::new(&params)),
            VelocityController::Pid => VelocityLaw::Pid(PidVelocity::new(&params)),
        };
        Self {
            k_r: Vec3::from(params.k_r),
            max_accel: Vec3::from(params.max_angular_accel_rad_s2),
            params,
            law,
            last: StepDetail::default(),
        }
    }

    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    pub fn kind(&self) -> VelocityController {
        self.params.velocity_controller
    }

    /// Internals of the last non-neutral step.
    pub fn last(&self) -> &StepDetail {
        &self.last
    }

    /// Safe state for a restarted process: adaptive â_d = 0 and ê_v = e_v at the next step;
    /// PID integral and filter cleared.
    pub fn reset(&mut self) {
        match &mut self.law {
            VelocityLaw::Adaptive(a) => a.reset(),
            VelocityLaw::Pid(p) => p.reset(),
        }
    }

    /// Warm start of â_d (adaptive only; clamped to ±a_M).
    pub fn set_disturbance_estimate(&mut self, a_d: Vec3) {
        if let VelocityLaw::Adaptive(a) = &mut self.law {
            a.set_disturbance_estimate(a_d);
        }
    }

    /// One step of length `dt` s (≥ 0): velocity law → planner → geometric controller →
    /// bounds. Always finite.
    pub fn step(&mut self, inputs: &ControllerInputs, dt: f64) -> RateThrust {
        let q = inputs.follower_attitude.into_inner();
        let q_ok = q.coords.iter().all(|c| c.is_finite()) && q.norm() > 1e-6;
        let r_f = if q_ok {
            Some(*Quat::new_normalize(q).to_rotation_matrix().matrix())
        } else {
            None
        };
        let heading_ok = inputs.heading_enu_rad.is_finite();
        let (Some(r_f), true) = (r_f, heading_ok) else {
            return self.neutral(r_f.as_ref(), inputs.heading_enu_rad);
        };
        // Validate everything before the velocity law touches its state.
        if !(inputs.follower_velocity_enu.iter().all(|c| c.is_finite())
            && inputs.reference.is_finite()
            && dt.is_finite()
            && dt >= 0.0)
        {
            return self.neutral(Some(&r_f), inputs.heading_enu_rad);
        }
        let h_d = attitude::heading_vector(inputs.heading_enu_rad);
        // Planner first on a trial copy: commit the law's state only if the whole chain is
        // finite.
        let mut law = self.law.clone();
        let out = match &mut law {
            VelocityLaw::Adaptive(a) => {
                a.step(&inputs.follower_velocity_enu, &inputs.reference, dt)
            }
            VelocityLaw::Pid(p) => p.step(&inputs.follower_velocity_enu, &inputs.reference, dt),
        };
        let Some(out) = out else {
            return self.neutral(Some(&r_f), inputs.heading_enu_rad);
        };
        let Some(plan) = attitude::plan(&out.accel_cmd_enu, &out.accel_cmd_rate_enu, &h_d) else {
            return self.neutral(Some(&r_f), inputs.heading_enu_rad);
        };
        let plan = attitude::Plan {
            rate: clamp_norm(plan.rate, self.params.max_planned_rate_rad_s),
            ..plan
        };
        let w_raw = attitude::body_rate_command(&self.k_r, &self.max_accel, &plan, &r_f);
        let w = clamp_norm(w_raw, self.params.max_body_rate_rad_s);
        let rate_limited = w != w_raw;
        let thrust = velocity::safe_norm(&out.accel_cmd_enu);
        if !(w.iter().all(|c| c.is_finite()) && thrust.is_finite()) {
            return self.neutral(Some(&r_f), inputs.heading_enu_rad);
        }
        self.law = law;
        self.last = StepDetail {
            accel_cmd_enu: out.accel_cmd_enu,
            accel_cmd_rate_enu: out.accel_cmd_rate_enu,
            velocity_error_enu: out.velocity_error_enu,
            disturbance_estimate_enu: out.disturbance_estimate_enu,
            planned_attitude: plan.rotation,
            planned_rate: plan.rate,
            attitude_error_rad: attitude::rotation_angle(&(plan.rotation.transpose() * r_f)),
        };
        RateThrust {
            body_rate_flu_rad_s: w,
            thrust_specific_m_s2: thrust,
            thrust_n: self.params.mass_kg * thrust,
            status: if out.limited || rate_limited {
                CommandStatus::Limited
            } else {
                CommandStatus::Nominal
            },
        }
    }

    /// Level the vehicle (p3 = e3) at the set heading (or, if that is not finite, the current
    /// one), hover thrust; zero rate when the attitude itself is unusable.
    fn neutral(&self, r_f: Option<&Mat3>, heading_enu_rad: f64) -> RateThrust {
        let mut w = Vec3::zeros();
        if let Some(r_f) = r_f {
            let x = r_f.column(0);
            let h = if heading_enu_rad.is_finite() {
                attitude::heading_vector(heading_enu_rad)
            } else if x.x.hypot(x.y) > 1e-3 {
                Vec3::new(x.x, x.y, 0.0).normalize()
            } else {
                Vec3::x()
            };
            let level = Vec3::new(0.0, 0.0, GRAVITY_M_S2);
            if let Some(p) = attitude::plan(&level, &Vec3::zeros(), &h) {
                let c = attitude::body_rate_command(&self.k_r, &self.max_accel, &p, r_f);
                if c.iter().all(|v| v.is_finite()) {
                    w = clamp_norm(c, self.params.max_body_rate_rad_s);
                }
            }
        }
        RateThrust {
            body_rate_flu_rad_s: w,
            thrust_specific_m_s2: GRAVITY_M_S2,
            thrust_n: self.params.mass_kg * GRAVITY_M_S2,
            status: CommandStatus::Neutral,
        }
    }
}

#[cfg(test)]
mod tests;
