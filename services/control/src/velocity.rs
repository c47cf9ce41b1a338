//! Velocity layer: the adaptive law (paper eqs. 21–23, sign-corrected as in docs/control.md), the
//! PID baseline, and the bounds on the acceleration command.
//!
//! Both take the Follower velocity v_f and the guidance's [`VelocityReference`] and return the
//! desired acceleration u_a (ENU, gravity included: hover is u_a = g e3) and its time derivative
//! du_a for the attitude planner. du_a is computed analytically from the model and the observer,
//! never by differencing samples, so estimator jumps are never differentiated (docs/simulation.md).

use crate::params::ControlParams;
use remora_core::{GRAVITY_M_S2, Mat3, Vec3};
use remora_guidance::{GuidanceOutput, Mode};

/// Integration steps longer than this are cut to it (a stalled caller must not make the Euler
/// steps of the observer unstable: L·dt ≤ 0.5 with L = 10).
pub const MAX_INTEGRATION_STEP_S: f64 = 0.05;

/// What the velocity layer needs from the guidance (docs/control.md), ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityReference {
    /// u_v: commanded Follower velocity, m/s.
    pub velocity_cmd_enu: Vec3,
    /// γ_q(e_p), m/s.
    pub gamma_enu: Vec3,
    /// J = D_{e_p} γ_q, 1/s.
    pub gamma_jacobian: Mat3,
    /// v_t: Carrier velocity, m/s.
    pub carrier_velocity_enu: Vec3,
    /// q: guidance mode (used to shift the observer at a switch).
    pub mode: Mode,
}

impl VelocityReference {
    /// A hover reference: u_v = 0, γ = 0, J = 0, v_t = 0.
    pub fn hover() -> Self {
        Self {
            velocity_cmd_enu: Vec3::zeros(),
            gamma_enu: Vec3::zeros(),
            gamma_jacobian: Mat3::zeros(),
            carrier_velocity_enu: Vec3::zeros(),
            mode: Mode::Synchronize,
        }
    }

    /// Every component finite.
    pub fn is_finite(&self) -> bool {
        self.velocity_cmd_enu
            .iter()
            .chain(self.gamma_enu.iter())
            .chain(self.gamma_jacobian.iter())
            .chain(self.carrier_velocity_enu.iter())
            .all(|c| c.is_finite())
    }
}

impl From<&GuidanceOutput> for VelocityReference {
    fn from(g: &GuidanceOutput) -> Self {
        Self {
            velocity_cmd_enu: g.velocity_cmd_enu,
            gamma_enu: g.gamma_enu,
            gamma_jacobian: g.gamma_jacobian,
            carrier_velocity_enu: g.carrier_velocity_enu,
            mode: g.mode,
        }
    }
}

/// One velocity-layer step's result, ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityOutput {
    /// u_a after the bounds: desired acceleration including gravity, m/s².
    pub accel_cmd_enu: Vec3,
    /// du_a/dt of the bounded command, m/s³.
    pub accel_cmd_rate_enu: Vec3,
    /// e_v = v_f − u_v, m/s.
    pub velocity_error_enu: Vec3,
    /// â_d (adaptive) or the integral term (PID), m/s².
    pub disturbance_estimate_enu: Vec3,
    /// A bound (tilt or thrust) changed u_a.
    pub limited: bool,
}

/// Bounds of the acceleration command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelLimits {
    /// Highest tilt of u_a from e3, rad.
    pub max_tilt_rad: f64,
    /// ‖u_a‖ lower bound, m/s².
    pub thrust_min_m_s2: f64,
    /// ‖u_a‖ upper bound, m/s².
    pub thrust_max_m_s2: f64,
}

impl AccelLimits {
    pub fn from_params(p: &ControlParams) -> Self {
        Self {
            max_tilt_rad: p.max_tilt_rad,
            thrust_min_m_s2: p.thrust_min_m_s2,
            thrust_max_m_s2: p.thrust_max_m_s2,
        }
    }

    /// Bounds `u`: vertical component at least thrust_min·cos(tilt), then the horizontal part
    /// cut to the tilt bound (vertical kept), then the norm into [thrust_min, thrust_max]
    /// (direction kept). Finite for every finite `u`. Returns (bounded, changed).
    pub fn apply(&self, u: &Vec3) -> (Vec3, bool) {
        let mut limited = false;
        let z_min = self.thrust_min_m_s2 * self.max_tilt_rad.cos();
        let z = if u.z < z_min {
            limited = true;
            z_min
        } else {
            u.z
        };
        let h = u.x.hypot(u.y);
        let h_max = z * self.max_tilt_rad.tan();
        let (mut x, mut y) = (u.x, u.y);
        if h > h_max {
            let s = h_max / h;
            x *= s;
            y *= s;
            limited = true;
        }
        let mut v = Vec3::new(x, y, z);
        let n = safe_norm(&v);
        if n > self.thrust_max_m_s2 {
            v *= self.thrust_max_m_s2 / n;
            limited = true;
        } else if n < self.thrust_min_m_s2 {
            v *= self.thrust_min_m_s2 / n;
            limited = true;
        }
        (v, limited)
    }

    /// Time derivative of `apply(u(t))` given du = du/dt: du itself where no bound is active,
    /// else the directional derivative of the (static, piecewise smooth) bound map along du,
    /// by a central difference of that map — not of any signal.
    pub fn apply_rate(&self, u: &Vec3, du: &Vec3) -> Vec3 {
        let n_du = safe_norm(du);
        if n_du == 0.0 || !n_du.is_finite() {
            return Vec3::zeros();
        }
        let d = du / n_du;
        let s = 1e-6 * safe_norm(u).max(1.0);
        let (plus, _) = self.apply(&(u + d * s));
        let (minus, _) = self.apply(&(u - d * s));
        (plus - minus) * (n_du / (2.0 * s))
    }
}

/// ‖v‖ without overflow for any finite v.
pub fn safe_norm(v: &Vec3) -> f64 {
    v.x.hypot(v.y).hypot(v.z)
}

/// Projection operator (paper eq. 24, docs/control.md), one component: y(1 − f(θ)) when
/// f(θ) > 0 and yθ > 0, else y, with f(θ) = (θ² − θ_M²)/(2εθ_M + ε²) (0 at |θ| = θ_M, 1 at
/// θ_M + ε).
pub fn proj(theta: f64, y: f64, theta_max: f64, eps: f64) -> f64 {
    let f = (theta * theta - theta_max * theta_max) / (2.0 * eps * theta_max + eps * eps);
    if f > 0.0 && y * theta > 0.0 {
        y * (1.0 - f)
    } else {
        y
    }
}

/// γ_v(e) per axis: M tanh(K_v e / M), and its diagonal Jacobian.
fn gamma_v(k_v: &Vec3, m: f64, e: &Vec3) -> (Vec3, Mat3) {
    let mut g = Vec3::zeros();
    let mut d = Vec3::zeros();
    for i in 0..3 {
        let t = (k_v[i] * e[i] / m).tanh();
        g[i] = m * t;
        d[i] = k_v[i] * (1.0 - t) * (1.0 + t);
    }
    (g, Mat3::from_diagonal(&d))
}

fn e3() -> Vec3 {
    Vec3::new(0.0, 0.0, 1.0)
}

fn finite(v: &Vec3) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// The adaptive velocity law (docs/control.md):
///
/// - e_v = v_f − u_v, γ_v(e_v) = M tanh(K_v e_v / M) per axis,
/// - u_a = g e3 − J (v_f − v_t) − γ_v(e_v) − â_d  (note e_v − γ_q = v_f − v_t; the paper's
///   eq. 23 prints +γ_v, the closed loop it proves (26) needs −γ_v),
/// - observer d/dt ê_v = −g e3 + J (v_f − v_t) + u_a + â_d + L (e_v − ê_v) (Remark 3's eq. 25),
///   evaluated with the *bounded* u_a: identical to eq. 21 while no bound is active, and the
///   observer keeps describing the real loop when one is (no wind-up of â_d),
/// - d/dt â_d = proj(â_d, −Γ_d (ê_v − 2 e_v)) per component, |â_d| ≤ a_M + ε,
/// - du_a = −J ḋ − Dγ_v ė_v − d/dt â_d with ė_v ≈ d/dt ê_v (the observer's derivative, which
///   includes the disturbance-error correction) and ḋ = d/dt(v_f − v_t) ≈ ė_v − J (v_f − v_t);
///   J̇ is neglected.
///
/// State: ê_v, â_d (each 3 numbers), whether ê_v is initialised, last mode and u_v.
#[derive(Debug, Clone)]
pub struct AdaptiveVelocity {
    k_v: Vec3,
    m_sat: f64,
    gamma_d: f64,
    l_obs: f64,
    a_max: f64,
    eps: f64,
    pub(crate) shift_on_switch: bool,
    limits: AccelLimits,
    e_v_hat: Vec3,
    a_d_hat: Vec3,
    initialized: bool,
    last_mode: Mode,
    last_u_v: Vec3,
    /// +1 would be the paper's printed eq. 23 (tests only show that it fails).
    pub(crate) gamma_v_sign: f64,
}

impl AdaptiveVelocity {
    pub fn new(p: &ControlParams) -> Self {
        Self {
            k_v: Vec3::from(p.k_v),
            m_sat: p.m_sat,
            gamma_d: p.gamma_d,
            l_obs: p.l_obs,
            a_max: p.a_max,
            eps: p.proj_eps,
            shift_on_switch: p.shift_observer_on_mode_switch,
            limits: AccelLimits::from_params(p),
            e_v_hat: Vec3::zeros(),
            a_d_hat: Vec3::zeros(),
            initialized: false,
            last_mode: Mode::Synchronize,
            last_u_v: Vec3::zeros(),
            gamma_v_sign: -1.0,
        }
    }

    /// Safe state for a (re)started process: â_d = 0, and ê_v = e_v at the next step.
    pub fn reset(&mut self) {
        self.a_d_hat = Vec3::zeros();
        self.e_v_hat = Vec3::zeros();
        self.initialized = false;
    }

    /// Warm start of â_d (e.g. from the last flight log), each component clamped to ±a_M;
    /// non-finite components are taken as 0.
    pub fn set_disturbance_estimate(&mut self, a_d: Vec3) {
        self.a_d_hat = a_d.map(|c| {
            if c.is_finite() {
                c.clamp(-self.a_max, self.a_max)
            } else {
                0.0
            }
        });
    }

    /// â_d, m/s².
    pub fn disturbance_estimate(&self) -> Vec3 {
        self.a_d_hat
    }

    /// ê_v, m/s (meaningless before the first step).
    pub fn observer_state(&self) -> Vec3 {
        self.e_v_hat
    }

    /// One step of length `dt` (s, ≥ 0; cut to [`MAX_INTEGRATION_STEP_S`]): the output is the
    /// law at the current state, then the state is integrated (explicit Euler). `None` (state
    /// untouched) when an input or `dt` is not finite or dt < 0.
    pub fn step(&mut self, v_f: &Vec3, r: &VelocityReference, dt: f64) -> Option<VelocityOutput> {
        if !(finite(v_f) && r.is_finite() && dt.is_finite() && dt >= 0.0) {
            return None;
        }
        let g = GRAVITY_M_S2;
        let j = &r.gamma_jacobian;
        let e_v = v_f - r.velocity_cmd_enu;
        let rel = v_f - r.carrier_velocity_enu; // = e_v − γ_q
        if !(finite(&e_v) && finite(&rel)) {
            return None;
        }
        let mut e_v_hat = self.e_v_hat;
        if !self.initialized {
            e_v_hat = e_v;
        } else if self.shift_on_switch && r.mode != self.last_mode {
            // e_v jumps by −Δu_v at the switch: move ê_v with it so ẽ_v = ê_v − e_v is kept.
            e_v_hat -= r.velocity_cmd_enu - self.last_u_v;
        }
        let (gv, dgv) = gamma_v(&self.k_v, self.m_sat, &e_v);
        let j_rel = j * rel;
        let u_raw = e3() * g - j_rel + gv * self.gamma_v_sign - self.a_d_hat;
        let (u, limited) = self.limits.apply(&u_raw);

        let e_v_hat_dot = -e3() * g + j_rel + u + self.a_d_hat + (e_v - e_v_hat) * self.l_obs;
        let mut a_d_hat_dot = Vec3::zeros();
        for i in 0..3 {
            let y = -self.gamma_d * (e_v_hat[i] - 2.0 * e_v[i]);
            a_d_hat_dot[i] = proj(self.a_d_hat[i], y, self.a_max, self.eps);
        }
        let rel_dot = e_v_hat_dot - j_rel;
        let du_raw = -(j * rel_dot) + dgv * e_v_hat_dot * self.gamma_v_sign - a_d_hat_dot;
        let du = if limited {
            self.limits.apply_rate(&u_raw, &du_raw)
        } else {
            du_raw
        };

        let out = VelocityOutput {
            accel_cmd_enu: u,
            accel_cmd_rate_enu: du,
            velocity_error_enu: e_v,
            disturbance_estimate_enu: self.a_d_hat,
            limited,
        };
        if !(finite(&u) && finite(&du) && finite(&e_v_hat_dot) && finite(&a_d_hat_dot)) {
            return None;
        }

        let h = dt.min(MAX_INTEGRATION_STEP_S);
        let bound = self.a_max + self.eps;
        let new_e_v_hat = e_v_hat + e_v_hat_dot * h;
        let new_a_d_hat = (self.a_d_hat + a_d_hat_dot * h).map(|c| c.clamp(-bound, bound));
        if finite(&new_e_v_hat) {
            self.e_v_hat = new_e_v_hat;
            self.a_d_hat = new_a_d_hat;
            self.initialized = true;
        } else {
            self.reset();
        }
        self.last_mode = r.mode;
        self.last_u_v = r.velocity_cmd_enu;
        Some(out)
    }
}

/// The PID baseline ("Old" in Table II): u_a = g e3 + Kp e + Ki∫e − Kd·a_f with e = u_v − v_f,
/// a_f the measured Follower acceleration (difference of v_f, first-order low-pass) — derivative
/// on the measurement, so reference steps do not kick. No feed-forward, no observer.
/// Anti-windup: the integral term is clamped per axis to ±pid_integral_limit and is not
/// integrated while a bound is active and the increment would push further into it.
/// du_a = Kp (u̇_v − a_f) + Ki e with u̇_v ≈ −J (v_f − v_t) (the derivative term's rate is
/// neglected).
#[derive(Debug, Clone)]
pub struct PidVelocity {
    kp: Vec3,
    ki: Vec3,
    kd: Vec3,
    i_limit: f64,
    cutoff_hz: f64,
    limits: AccelLimits,
    integral: Vec3,
    accel_filtered: Vec3,
    last_v_f: Option<Vec3>,
}

impl PidVelocity {
    pub fn new(p: &ControlParams) -> Self {
        Self {
            kp: Vec3::from(p.pid_kp),
            ki: Vec3::from(p.pid_ki),
            kd: Vec3::from(p.pid_kd),
            i_limit: p.pid_integral_limit_m_s2,
            cutoff_hz: p.pid_d_cutoff_hz,
            limits: AccelLimits::from_params(p),
            integral: Vec3::zeros(),
            accel_filtered: Vec3::zeros(),
            last_v_f: None,
        }
    }

    /// Integral, filter and last measurement cleared.
    pub fn reset(&mut self) {
        self.integral = Vec3::zeros();
        self.accel_filtered = Vec3::zeros();
        self.last_v_f = None;
    }

    /// The integral term Ki∫e, m/s².
    pub fn integral_term(&self) -> Vec3 {
        self.integral
    }

    /// One step; `None` (state untouched) on a non-finite input or dt < 0.
    pub fn step(&mut self, v_f: &Vec3, r: &VelocityReference, dt: f64) -> Option<VelocityOutput> {
        if !(finite(v_f) && r.is_finite() && dt.is_finite() && dt >= 0.0) {
            return None;
        }
        let e = r.velocity_cmd_enu - v_f;
        let rel = v_f - r.carrier_velocity_enu;
        if !(finite(&e) && finite(&rel)) {
            return None;
        }
        let h = dt.min(MAX_INTEGRATION_STEP_S);
        let mut accel_filtered = self.accel_filtered;
        if let (Some(last), true) = (self.last_v_f, h > 0.0) {
            let raw = (v_f - last) / dt.max(h);
            let tau = 1.0 / (std::f64::consts::TAU * self.cutoff_hz);
            accel_filtered += (raw - accel_filtered) * (h / (h + tau));
        }
        let u_raw = e3() * GRAVITY_M_S2 + self.kp.component_mul(&e) + self.integral
            - self.kd.component_mul(&accel_filtered);
        let (u, limited) = self.limits.apply(&u_raw);
        let u_v_dot = -(r.gamma_jacobian * rel);
        let du_raw = self.kp.component_mul(&(u_v_dot - accel_filtered)) + self.ki.component_mul(&e);
        let du = if limited {
            self.limits.apply_rate(&u_raw, &du_raw)
        } else {
            du_raw
        };
        if !(finite(&u) && finite(&du) && finite(&accel_filtered)) {
            return None;
        }
        let excess = u_raw - u;
        let mut integral = self.integral;
        for i in 0..3 {
            let inc = self.ki[i] * e[i] * h;
            if !limited || inc * excess[i] < 0.0 {
                integral[i] = (integral[i] + inc).clamp(-self.i_limit, self.i_limit);
            }
        }
        let out = VelocityOutput {
            accel_cmd_enu: u,
            accel_cmd_rate_enu: du,
            velocity_error_enu: -e,
            disturbance_estimate_enu: self.integral,
            limited,
        };
        self.integral = integral;
        self.accel_filtered = accel_filtered;
        self.last_v_f = Some(*v_f);
        Some(out)
    }
}
