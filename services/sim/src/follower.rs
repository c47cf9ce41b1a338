//! The Follower: a rigid body driven by collective thrust along body z and by body rates, the
//! model of the paper's eqs. (1)–(3) in ENU (inertial) / FLU (body):
//!
//! ```text
//! Ṙ = R S(ω)                       (1)  S = hat map, ω body rate (FLU)
//! ẋ = v                            (2)
//! m v̇ = −m g e3 + t R e3 + f_e     (3)  f_e = −k_d m v + m a_w  (linear drag + wind)
//! ```
//!
//! The autopilot's inner loops are modelled as first-order lags: ω̇ = (ω_cmd − ω)/τ_ω and
//! ṫ = (t_cmd − t)/τ_t with t_cmd clamped to [0, max_thrust]. Both lags are discretised exactly
//! (factor 1 − e^(−h/τ)), so a step response reaches 63.2 % at t = τ for any step h. The body
//! rate's change is also bounded per axis, |ω̇_i| ≤ α_i, as an autopilot's rate input shaping
//! bounds it (ArduCopter: `ATC_ACCEL_R_MAX`, `ATC_ACCEL_P_MAX`, `ATC_ACCEL_Y_MAX`).
//!
//! Integration, one step h: actuators first (lags), then semi-implicit Euler
//! v ← v + h a(x, v, R, t), x ← x + h v (new v), and the attitude by the exponential map
//! R ← R exp(h S(ω)) with the new ω, the quaternion renormalised.
//!
//! Disarmed: the motors stop at once (thrust 0) and produce no torque, so the body rate is held
//! (no aerodynamic damping modelled); the commands are ignored.

use remora_core::check::Checker;
use remora_core::{GRAVITY_M_S2, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// What the autopilot is asked for: body rates and collective thrust (docs/frames.md: sent as
/// SET_ATTITUDE_TARGET). Non-finite components are treated as 0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RateThrustCommand {
    /// Commanded body rate, rad/s, FLU.
    pub body_rate_flu_rad_s: Vec3,
    /// Commanded collective thrust, N, along body +z; clamped to [0, `max_thrust_n`].
    pub thrust_n: f64,
}

impl RateThrustCommand {
    /// From a specific thrust (thrust / mass, m/s², the form of the control output and of
    /// `remora_msgs::RateThrustCommand`) and the mass it was computed for.
    pub fn from_specific_thrust(
        body_rate_flu_rad_s: Vec3,
        thrust_specific_m_s2: f64,
        mass_kg: f64,
    ) -> Self {
        Self {
            body_rate_flu_rad_s,
            thrust_n: thrust_specific_m_s2 * mass_kg,
        }
    }
}

/// Physical parameters of the Follower. The paper gives no mass; the defaults describe a small
/// 1 kg quadrotor with a thrust-to-weight ratio of 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FollowerParams {
    /// Mass, kg, > 0. Default 1.0.
    pub mass_kg: f64,
    /// Maximum collective thrust, N, > 0. Default 2 · m · g = 19.62 N (thrust-to-weight 2).
    pub max_thrust_n: f64,
    /// Time constant of the autopilot's body-rate loop, s, ≥ 0 (0 = perfect tracking).
    /// Default 0.03.
    pub rate_time_constant_s: f64,
    /// Bound of the body rate's change per axis (FLU roll, pitch, yaw), rad/s², > 0. Default
    /// ArduCopter's defaults: `ATC_ACCEL_R_MAX` = `ATC_ACCEL_P_MAX` = 110000 cdeg/s² (19.2) and
    /// `ATC_ACCEL_Y_MAX` = 27000 cdeg/s² (4.71); ArduCopter SITL's roll rate ramps at 19.1 rad/s²
    /// when asked for a step (`remora sitl --autopilot ardupilot`, docs/control.md "Fitted to
    /// the autopilot's rate loop").
    pub max_angular_accel_rad_s2: [f64; 3],
    /// Time constant of the thrust (motor) response, s, ≥ 0. Default 0.02.
    pub thrust_time_constant_s: f64,
    /// Linear drag coefficient k_d, 1/s, ≥ 0: drag force −k_d m v (v inertial, still air).
    /// Default 0.1 (terminal speed g/k_d ≈ 98 m/s: a mild effect at landing speeds).
    pub linear_drag_per_s: f64,
}

impl Default for FollowerParams {
    fn default() -> Self {
        Self {
            mass_kg: 1.0,
            max_thrust_n: 2.0 * 1.0 * GRAVITY_M_S2,
            rate_time_constant_s: 0.03,
            max_angular_accel_rad_s2: [19.2, 19.2, 4.71],
            thrust_time_constant_s: 0.02,
            linear_drag_per_s: 0.1,
        }
    }
}

impl FollowerParams {
    /// Records every invalid value (keys relative to the caller's section).
    pub fn validate(&self, c: &mut Checker) {
        c.positive("mass_kg", self.mass_kg);
        c.positive("max_thrust_n", self.max_thrust_n);
        c.non_negative("rate_time_constant_s", self.rate_time_constant_s);
        for (i, a) in self.max_angular_accel_rad_s2.iter().enumerate() {
            c.positive(&format!("max_angular_accel_rad_s2[{i}]"), *a);
        }
        c.non_negative("thrust_time_constant_s", self.thrust_time_constant_s);
        c.non_negative("linear_drag_per_s", self.linear_drag_per_s);
    }

    /// Thrust that balances gravity, N.
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * GRAVITY_M_S2
    }
}

/// The Follower's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerState {
    /// Centre of mass, m, ENU.
    pub position_m: Vec3,
    /// Velocity, m/s, ENU.
    pub velocity_m_s: Vec3,
    /// Attitude: rotates FLU body vectors into ENU (R_f of the paper).
    pub attitude: Quat,
    /// Body rate ω, rad/s, FLU.
    pub body_rate_flu_rad_s: Vec3,
    /// Delivered collective thrust, N (the state of the thrust lag).
    pub thrust_n: f64,
}

impl FollowerState {
    /// Level, at rest, motors off, at `position_m`.
    pub fn at_rest(position_m: Vec3) -> Self {
        Self {
            position_m,
            velocity_m_s: Vec3::zeros(),
            attitude: Quat::identity(),
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust_n: 0.0,
        }
    }

    /// Level, at rest, thrust already at the hover value (an equilibrium without wind or drag).
    pub fn hovering(position_m: Vec3, params: &FollowerParams) -> Self {
        Self {
            thrust_n: params.hover_thrust_n(),
            ..Self::at_rest(position_m)
        }
    }
}

/// Exact discretisation factor of a first-order lag: x ← x + α (u − x), α = 1 − e^(−h/τ).
pub(crate) fn lag_factor(h: f64, tau: f64) -> f64 {
    if tau <= 0.0 {
        1.0
    } else {
        -(-h / tau).exp_m1()
    }
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// The Follower's dynamics (parameters + state).
#[derive(Debug, Clone)]
pub struct Follower {
    params: FollowerParams,
    state: FollowerState,
}

impl Follower {
    pub fn new(params: FollowerParams, state: FollowerState) -> Self {
        Self { params, state }
    }

    pub fn params(&self) -> &FollowerParams {
        &self.params
    }

    pub fn state(&self) -> &FollowerState {
        &self.state
    }

    /// Overwrites the state (the world uses this to carry the Follower on the deck).
    pub fn set_state(&mut self, state: FollowerState) {
        self.state = state;
    }

    /// Advances the thrust and body-rate lags by `h` s (no motion). Disarmed: thrust 0, rate held.
    pub fn step_actuators(&mut self, h: f64, command: &RateThrustCommand, armed: bool) {
        let s = &mut self.state;
        if !armed {
            s.thrust_n = 0.0;
            return;
        }
        let thrust_cmd = finite_or_zero(command.thrust_n).clamp(0.0, self.params.max_thrust_n);
        s.thrust_n += lag_factor(h, self.params.thrust_time_constant_s) * (thrust_cmd - s.thrust_n);
        let w_cmd = command.body_rate_flu_rad_s.map(finite_or_zero);
        let change =
            lag_factor(h, self.params.rate_time_constant_s) * (w_cmd - s.body_rate_flu_rad_s);
        for (i, d) in change.iter().enumerate() {
            let bound = self.params.max_angular_accel_rad_s2[i] * h;
            s.body_rate_flu_rad_s[i] += d.clamp(-bound, bound);
        }
    }

    /// Translational acceleration, m/s², ENU, of the current state under the disturbance
    /// acceleration `disturbance_m_s2` (wind): −g e3 + (t/m) R e3 − k_d v + a_w.
    pub fn acceleration(&self, disturbance_m_s2: &Vec3) -> Vec3 {
        let s = &self.state;
        let thrust_dir = s.attitude * Vec3::z();
        Vec3::new(0.0, 0.0, -GRAVITY_M_S2) + thrust_dir * (s.thrust_n / self.params.mass_kg)
            - s.velocity_m_s * self.params.linear_drag_per_s
            + disturbance_m_s2
    }

    /// One integration step of `h` s (see the module doc for the scheme).
    pub fn step(
        &mut self,
        h: f64,
        command: &RateThrustCommand,
        armed: bool,
        disturbance_m_s2: &Vec3,
    ) {
        self.step_actuators(h, command, armed);
        let a = self.acceleration(disturbance_m_s2);
        let s = &mut self.state;
        s.velocity_m_s += a * h;
        s.position_m += s.velocity_m_s * h;
        s.attitude *= Quat::from_scaled_axis(s.body_rate_flu_rad_s * h);
        s.attitude.renormalize_fast();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 0.002;

    fn run(f: &mut Follower, t_s: f64, cmd: &RateThrustCommand, armed: bool, dist: Vec3) {
        let n = (t_s / H).round() as usize;
        for _ in 0..n {
            f.step(H, cmd, armed, &dist);
        }
    }

    #[test]
    fn the_body_rate_changes_at_most_at_the_angular_acceleration_bound() {
        // GIVEN a step command of 3 rad/s on every axis WHEN the lag alone would reach 63 % in
        // τ = 30 ms THEN the rate ramps at the bound instead (19.2 roll/pitch, 4.71 yaw rad/s²).
        let p = FollowerParams::default();
        let mut f = Follower::new(p, FollowerState::hovering(Vec3::zeros(), &p));
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::new(3.0, -3.0, 3.0),
            thrust_n: p.hover_thrust_n(),
        };
        run(&mut f, 0.05, &cmd, true, Vec3::zeros());
        let w = f.state().body_rate_flu_rad_s;
        assert!((w.x - 19.2 * 0.05).abs() < 1e-9, "{w:?}");
        assert!((w.y + 19.2 * 0.05).abs() < 1e-9, "{w:?}");
        assert!((w.z - 4.71 * 0.05).abs() < 1e-9, "{w:?}");
        // AND a small step is the lag's (the bound not active).
        let mut f = Follower::new(p, FollowerState::hovering(Vec3::zeros(), &p));
        let small = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::new(0.1, 0.0, 0.0),
            ..cmd
        };
        run(&mut f, 0.03, &small, true, Vec3::zeros());
        let x = f.state().body_rate_flu_rad_s.x;
        assert!((x - 0.1 * (1.0 - (-1.0_f64).exp())).abs() < 1e-3, "{x}");
    }

    fn no_drag() -> FollowerParams {
        FollowerParams {
            linear_drag_per_s: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn hover_thrust_keeps_the_position() {
        // GIVEN a level Follower at hover thrust, no drag, no wind
        let p = no_drag();
        let x0 = Vec3::new(1.0, -2.0, 3.0);
        let mut f = Follower::new(p, FollowerState::hovering(x0, &p));
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust_n: p.hover_thrust_n(),
        };
        // WHEN it is flown for 10 s
        run(&mut f, 10.0, &cmd, true, Vec3::zeros());
        // THEN it has not moved
        assert!(
            (f.state().position_m - x0).norm() < 1e-9,
            "{:?}",
            f.state().position_m
        );
        assert!(f.state().velocity_m_s.norm() < 1e-9);
    }

    #[test]
    fn constant_rate_gives_the_exponential_attitude() {
        // GIVEN a Follower already turning at ω (no lag transient)
        let p = no_drag();
        let w = Vec3::new(0.3, -0.2, 0.5);
        // from a tilted, yawed attitude (so a world-frame integration would differ)
        let r0 = Quat::from_euler_angles(0.4, -0.3, 1.2);
        let mut s = FollowerState::hovering(Vec3::new(0.0, 0.0, 100.0), &p);
        s.attitude = r0;
        s.body_rate_flu_rad_s = w;
        let mut f = Follower::new(p, s);
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: w,
            thrust_n: p.hover_thrust_n(),
        };
        // WHEN flown for 2 s
        run(&mut f, 2.0, &cmd, true, Vec3::zeros());
        // THEN R = R0 exp(2 S(ω)) (body rates: right multiplication)
        let expected = r0 * Quat::from_scaled_axis(w * 2.0);
        assert!(
            f.state()
                .attitude
                .angle_to(&(Quat::from_scaled_axis(w * 2.0) * r0))
                > 0.1
        );
        assert!(f.state().attitude.angle_to(&expected) < 1e-9);
    }

    #[test]
    fn yaw_rate_step_follows_the_first_order_lag() {
        // GIVEN a level Follower at rest, commanded a yaw rate step of 1 rad/s, the angular
        // acceleration unbounded (the lag alone)
        let p = FollowerParams {
            max_angular_accel_rad_s2: [f64::INFINITY; 3],
            ..no_drag()
        };
        let mut f = Follower::new(p, FollowerState::hovering(Vec3::new(0.0, 0.0, 10.0), &p));
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::new(0.0, 0.0, 1.0),
            thrust_n: p.hover_thrust_n(),
        };
        // WHEN flown for τ
        let tau = p.rate_time_constant_s;
        run(&mut f, tau, &cmd, true, Vec3::zeros());
        // THEN the rate is at 63.2 %
        assert!((f.state().body_rate_flu_rad_s.z - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        // AND after 1 s the yaw angle is ∫ω = T − τ(1 − e^(−T/τ)) (to the O(h) of Euler)
        run(&mut f, 1.0 - tau, &cmd, true, Vec3::zeros());
        let yaw = f.state().attitude.euler_angles().2;
        let expected = 1.0 - tau * (1.0 - (-1.0 / tau).exp());
        assert!((yaw - expected).abs() < 2.0 * H, "{yaw} vs {expected}");
        // AND the thrust direction stayed vertical, so the Follower still hovers
        assert!(f.state().velocity_m_s.norm() < 1e-9);
    }

    #[test]
    fn thrust_lag_reaches_63_percent_at_tau() {
        let p = no_drag();
        let mut f = Follower::new(p, FollowerState::at_rest(Vec3::new(0.0, 0.0, 10.0)));
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust_n: 10.0,
        };
        run(&mut f, p.thrust_time_constant_s, &cmd, true, Vec3::zeros());
        assert!((f.state().thrust_n - 10.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9);
        // The command is clamped to the maximum.
        let big = RateThrustCommand {
            thrust_n: 1e6,
            ..cmd
        };
        run(&mut f, 1.0, &big, true, Vec3::zeros());
        assert!((f.state().thrust_n - p.max_thrust_n).abs() < 1e-9);
        let neg = RateThrustCommand {
            thrust_n: -5.0,
            ..cmd
        };
        run(&mut f, 1.0, &neg, true, Vec3::zeros());
        assert!(f.state().thrust_n.abs() < 1e-9);
    }

    #[test]
    fn disarmed_falls_freely() {
        // GIVEN a hovering Follower that is disarmed, commanded full thrust
        let p = no_drag();
        let z0 = 100.0;
        let mut f = Follower::new(p, FollowerState::hovering(Vec3::new(0.0, 0.0, z0), &p));
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::new(1.0, 0.0, 0.0),
            thrust_n: 20.0,
        };
        // WHEN 2 s pass
        run(&mut f, 2.0, &cmd, false, Vec3::zeros());
        // THEN v = −g t exactly and z = z0 − g t²/2 to the O(h) of semi-implicit Euler
        let s = f.state();
        assert_eq!(s.thrust_n, 0.0);
        assert!((s.velocity_m_s.z + GRAVITY_M_S2 * 2.0).abs() < 1e-9);
        let z_exact = z0 - 0.5 * GRAVITY_M_S2 * 4.0;
        // (semi-implicit Euler: z_n = z0 − g h² n(n+1)/2 = z0 − g t²/2 − g h t/2)
        assert!((s.position_m.z - (z_exact - GRAVITY_M_S2 * H * 2.0 / 2.0)).abs() < 1e-9);
        // AND the rate command was ignored
        assert_eq!(s.body_rate_flu_rad_s, Vec3::zeros());
    }

    #[test]
    fn drag_gives_the_terminal_velocity() {
        // GIVEN k_d = 2 1/s and a disturbance pushing east at 1 m/s²
        let p = FollowerParams {
            linear_drag_per_s: 2.0,
            ..Default::default()
        };
        let mut f = Follower::new(p, FollowerState::at_rest(Vec3::new(0.0, 0.0, 1000.0)));
        // WHEN falling disarmed for 10 s (5 time constants … 20)
        run(
            &mut f,
            10.0,
            &RateThrustCommand::default(),
            false,
            Vec3::new(1.0, 0.0, 0.0),
        );
        // THEN v = (a_w − g e3)/k_d
        let v = f.state().velocity_m_s;
        assert!(
            (v - Vec3::new(0.5, 0.0, -GRAVITY_M_S2 / 2.0)).norm() < 1e-6,
            "{v:?}"
        );
        // AND after one time constant 1/k_d the speed had reached 63 % (checked on a fresh run)
        let mut g = Follower::new(p, FollowerState::at_rest(Vec3::new(0.0, 0.0, 1000.0)));
        run(
            &mut g,
            0.5,
            &RateThrustCommand::default(),
            false,
            Vec3::zeros(),
        );
        let frac = g.state().velocity_m_s.z / (-GRAVITY_M_S2 / 2.0);
        assert!((frac - 0.632).abs() < 0.005, "{frac}");
    }

    #[test]
    fn tilted_thrust_accelerates_horizontally() {
        // GIVEN a Follower pitched by θ (nose down about FLU y is a positive pitch: thrust
        // tilts towards +x) with thrust m g / cos θ
        let p = no_drag();
        let theta: f64 = 0.2;
        let mut s = FollowerState::at_rest(Vec3::new(0.0, 0.0, 10.0));
        s.attitude = Quat::from_euler_angles(0.0, theta, 0.0);
        s.thrust_n = p.hover_thrust_n() / theta.cos();
        let f = Follower::new(p, s);
        // THEN the acceleration is g tan θ along +x, none vertically
        let a = f.acceleration(&Vec3::zeros());
        assert!(
            (a - Vec3::new(GRAVITY_M_S2 * theta.tan(), 0.0, 0.0)).norm() < 1e-12,
            "{a:?}"
        );
    }

    #[test]
    fn validation_names_the_keys() {
        let mut c = Checker::new();
        c.section("follower", |c| {
            FollowerParams {
                mass_kg: 0.0,
                rate_time_constant_s: -1.0,
                ..Default::default()
            }
            .validate(c)
        });
        let text = c.finish().unwrap_err().to_string();
        assert!(text.contains("follower.mass_kg"), "{text}");
        assert!(text.contains("follower.rate_time_constant_s"), "{text}");
        let mut ok = Checker::new();
        FollowerParams::default().validate(&mut ok);
        assert!(ok.finish().is_ok());
    }
}
