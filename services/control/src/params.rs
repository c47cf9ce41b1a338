//! Parameters of the velocity and attitude layers. Defaults are the paper's (section III-C/D, V)
//! where it gives them; every other value is chosen and justified on its field.

use remora_core::GRAVITY_M_S2;
use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// Which velocity loop drives the attitude layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VelocityController {
    /// The paper's observer-based adaptive law (eqs. 21–23, sign-corrected, docs/control.md).
    #[default]
    Adaptive,
    /// The baseline ("Old" in Table II): PID on the velocity error, no disturbance observer.
    Pid,
}

/// Velocity- and attitude-layer parameters (config section `control`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlParams {
    /// Velocity loop: `"adaptive"` (default) or `"pid"`.
    pub velocity_controller: VelocityController,

    /// K_v: per-axis (ENU x, y, z) slope of the velocity stabilizer γ_v, 1/s, > 0. Paper: 3.
    pub k_v: [f64; 3],
    /// M: saturation level of γ_v per axis, m/s², > a_max. Paper: 4.9.
    pub m_sat: f64,
    /// Γ_d: adaptation gain (Γ_d = gamma_d·I), 1/s, > 0. Paper: 15.
    pub gamma_d: f64,
    /// L: observer output-injection gain (L = l_obs·I), 1/s, > 0. Paper: 10.
    pub l_obs: f64,
    /// a_M: bound of each component of the disturbance estimate â_d, m/s², 0 < a_max < m_sat.
    /// Not in the paper. Chosen 2.5: docs/simulation.md found a steady 4 m/s² disturbance never
    /// rejected with a_M = 3 and 2 m/s² fine, so a_M must exceed the largest disturbance to be
    /// rejected (wind drag of a small multirotor ≈ 1–2 m/s², the circle's Carrier acceleration
    /// ω²r = 0.16 m/s²) — and it also caps the tilt a wrong estimate can command
    /// (atan(2.5/9.81) ≈ 14° per axis).
    pub a_max: f64,
    /// ε of the projection operator: width of the band beyond a_M in which the adaptation is
    /// bent back; â_d stays within ±(a_M + ε), m/s², > 0. Not in the paper. Chosen 0.25 =
    /// a_M/10: narrow enough to keep the bound tight, wide enough that the projection's
    /// gain (1/ε²-steep) stays well resolved at 200 Hz with Γ_d = 15.
    pub proj_eps: f64,
    /// Shift the observer state ê_v by the jump of u_v at a guidance mode switch, so that the
    /// reference step (not a disturbance) does not disturb â_d (docs/simulation.md: the post-switch
    /// descent peak drops from 0.405 to 0.365 m/s). Not in the paper. Default true.
    pub shift_observer_on_mode_switch: bool,

    /// K_R: diagonal attitude gain (body x, y, z), 1/s, > 0. Default diag(2.8, 2.8, 9.2): small-
    /// angle tilt gain ½(k_y + k_z) = 6 rad/s/rad, yaw ½(k_x + k_y) = 2.8. The paper's
    /// diag(2.8, 2.8, 17.2) (tilt gain 10) is pinned by the paper-* scenarios: with it,
    /// ArduCopter SITL's rate loop (≈ 25 ms late, its change bounded at 19.2 rad/s²) holds a
    /// ±3.5 rad/s roll limit cycle on ArduPilot's 0.5 m/s ship and never lands; with 6 it lands
    /// (`remora sitl --autopilot ardupilot --scenario scenarios/ardupilot/ship-050.toml`).
    pub k_r: [f64; 3],

    /// Follower mass, kg, > 0: t_c = m‖u_a‖ (N). Not in the paper; 1.0 for a small multirotor
    /// (the scenario or the airframe config overrides it).
    pub mass_kg: f64,
    /// α: the angular acceleration the autopilot grants per body axis (FLU roll, pitch, yaw),
    /// rad/s², > 0. The attitude feedback asks for at most the rate it can stop within the
    /// remaining error at this deceleration (docs/control.md, "shaped attitude feedback"). Not in
    /// the paper. Chosen [10, 10, 4]: about half of ArduCopter's default rate input shaping
    /// (`ATC_ACCEL_R_MAX`/`P_MAX` 19.2, `Y_MAX` 4.71 rad/s²), leaving room for its ≈ 25 ms
    /// response delay. The feedback is unchanged (linear) below α/κ² of error: 0.28 rad with the
    /// default tilt gain 6, 0.1 rad with the paper's 10.
    pub max_angular_accel_rad_s2: [f64; 3],
    /// Bound of the norm of the planned rate ω_p in the feed-forward term R_eᵀ ω_p, rad/s, > 0
    /// (direction kept). Not in the paper. ω_p comes from du_a, which follows every step of the
    /// reference (a new marker fix, a mode switch); unbounded, those steps reach the autopilot
    /// as rate spikes it cannot follow, and ArduCopter SITL rolled ±45° and lost the deck
    /// (docs/control.md). Chosen 0.5: a landing's planned attitude turns slowly (≤ 0.3 rad within
    /// about a second) and the feedback closes the rest; over the envelope scenarios (100 runs
    /// each) 0.5 lands the lemniscate 0.98, against 0.92 with 1.0, 0.74 with 2.0 and 0.92 (the
    /// hover in wind) with 0.1.
    pub max_planned_rate_rad_s: f64,
    /// Bound of the norm of the commanded body rate, rad/s, > 0 (direction kept). Chosen 6
    /// (≈ 340°/s): above what the nominal loop asks (10 rad/s/rad × the ≤ 0.3 rad attitude
    /// errors of a landing) and far below the 14–107 rad/s spikes docs/simulation.md calls faults.
    pub max_body_rate_rad_s: f64,
    /// Bound of the tilt of u_a from the vertical, rad, in (0, 1.4]. Chosen 0.6 (≈ 34°): the
    /// saturated γ_v (M = 4.9) plus â_d (2.5) per horizontal axis asks for at most ≈ 37°, so the
    /// bound only cuts faults (the failing run of docs/simulation.md tilted 33°), and keeps p3 × h_d well
    /// away from 0 in the planner.
    pub max_tilt_rad: f64,
    /// Lowest specific thrust ‖u_a‖ commanded, m/s², in (0, g). Chosen 2.0 (≈ 0.2 g): keeps the
    /// rotors' authority for attitude and u_a far from 0 (free fall, paper footnote 1).
    pub thrust_min_m_s2: f64,
    /// Highest specific thrust commanded, m/s², > g. Chosen 20 (thrust-to-weight ≈ 2, a typical
    /// small multirotor).
    pub thrust_max_m_s2: f64,

    /// PID baseline: proportional gain per axis, 1/s, ≥ 0. Chosen 3 = K_v, the adaptive law's
    /// slope at 0, so both loops have the same small-signal bandwidth (the paper does not give
    /// the gains of [17]).
    pub pid_kp: [f64; 3],
    /// PID baseline: integral gain per axis, 1/s², ≥ 0. Chosen 2.25 = kp²/4: the PI pair on a
    /// point mass is critically damped (double pole at −1.5 rad/s).
    pub pid_ki: [f64; 3],
    /// PID baseline: derivative gain (on the measured acceleration), s, ≥ 0. Chosen 0.1: light
    /// damping, a 10 % virtual mass.
    pub pid_kd: [f64; 3],
    /// PID baseline: bound of each component of the integral term ki∫e, m/s², ≥ 0. Chosen 2.5 =
    /// a_max, the adaptive law's disturbance authority, for a fair comparison.
    pub pid_integral_limit_m_s2: f64,
    /// PID baseline: cut-off of the first-order filter on the measured acceleration, Hz, > 0.
    /// Chosen 10 Hz: below the 200 Hz state rate's noise, above the loop's 0.5 Hz bandwidth.
    pub pid_d_cutoff_hz: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        Self {
            velocity_controller: VelocityController::Adaptive,
            k_v: [3.0; 3],
            m_sat: 4.9,
            gamma_d: 15.0,
            l_obs: 10.0,
            a_max: 2.5,
            proj_eps: 0.25,
            shift_observer_on_mode_switch: true,
            k_r: [2.8, 2.8, 9.2],
            max_angular_accel_rad_s2: [10.0, 10.0, 4.0],
            max_planned_rate_rad_s: 0.5,
            mass_kg: 1.0,
            max_body_rate_rad_s: 6.0,
            max_tilt_rad: 0.6,
            thrust_min_m_s2: 2.0,
            thrust_max_m_s2: 20.0,
            pid_kp: [3.0; 3],
            pid_ki: [2.25; 3],
            pid_kd: [0.1; 3],
            pid_integral_limit_m_s2: 2.5,
            pid_d_cutoff_hz: 10.0,
        }
    }
}

fn non_negative_all(c: &mut Checker, key: &str, values: &[f64]) {
    if let Some(bad) = values.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        c.fail(
            key,
            format!("every component must be a finite number >= 0 (got {bad})"),
        );
    }
}

impl ControlParams {
    /// Records every invalid value in `c`, keyed by field name (the caller wraps the keys in a
    /// section, e.g. `c.section("control", |s| p.validate(s))`).
    pub fn validate(&self, c: &mut Checker) {
        c.all_positive("k_v", &self.k_v);
        c.positive("m_sat", self.m_sat);
        c.positive("gamma_d", self.gamma_d);
        c.positive("l_obs", self.l_obs);
        c.positive("a_max", self.a_max);
        c.less_than("a_max", self.a_max, "m_sat", self.m_sat);
        c.positive("proj_eps", self.proj_eps);
        // Positive diagonal K_R: tr(K_R) I − K_R is then positive definite (Proposition 2).
        c.all_positive("k_r", &self.k_r);
        c.all_positive("max_angular_accel_rad_s2", &self.max_angular_accel_rad_s2);
        c.positive("mass_kg", self.mass_kg);
        c.positive("max_planned_rate_rad_s", self.max_planned_rate_rad_s);
        c.positive("max_body_rate_rad_s", self.max_body_rate_rad_s);
        if !(self.max_tilt_rad.is_finite() && self.max_tilt_rad > 0.0 && self.max_tilt_rad <= 1.4) {
            c.fail(
                "max_tilt_rad",
                format!("must be in (0, 1.4] (got {})", self.max_tilt_rad),
            );
        }
        c.positive("thrust_min_m_s2", self.thrust_min_m_s2);
        c.less_than(
            "thrust_min_m_s2",
            self.thrust_min_m_s2,
            "thrust_max_m_s2",
            self.thrust_max_m_s2,
        );
        if self.thrust_min_m_s2.is_nan() || self.thrust_min_m_s2 >= GRAVITY_M_S2 {
            c.fail(
                "thrust_min_m_s2",
                format!(
                    "must be < g = {GRAVITY_M_S2} (got {})",
                    self.thrust_min_m_s2
                ),
            );
        }
        if !(self.thrust_max_m_s2.is_finite() && self.thrust_max_m_s2 > GRAVITY_M_S2) {
            c.fail(
                "thrust_max_m_s2",
                format!(
                    "must be a finite number > g = {GRAVITY_M_S2} (got {})",
                    self.thrust_max_m_s2
                ),
            );
        }
        non_negative_all(c, "pid_kp", &self.pid_kp);
        non_negative_all(c, "pid_ki", &self.pid_ki);
        non_negative_all(c, "pid_kd", &self.pid_kd);
        c.non_negative("pid_integral_limit_m_s2", self.pid_integral_limit_m_s2);
        c.positive("pid_d_cutoff_hz", self.pid_d_cutoff_hz);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_papers() {
        let p = ControlParams::default();
        let mut c = Checker::new();
        p.validate(&mut c);
        assert!(c.finish().is_ok());
        assert_eq!(
            (p.k_v, p.m_sat, p.gamma_d, p.l_obs),
            ([3.0; 3], 4.9, 15.0, 10.0)
        );
        assert_eq!(p.k_r, [2.8, 2.8, 9.2]);
    }

    #[test]
    fn validate_names_bad_keys() {
        let p = ControlParams {
            k_v: [3.0, -1.0, 3.0],
            a_max: 5.0,
            proj_eps: 0.0,
            max_tilt_rad: 2.0,
            thrust_max_m_s2: 5.0,
            pid_ki: [f64::NAN, 0.0, 0.0],
            max_angular_accel_rad_s2: [10.0, 0.0, 4.0],
            max_planned_rate_rad_s: f64::NAN,
            ..ControlParams::default()
        };
        let mut c = Checker::new();
        c.section("control", |s| p.validate(s));
        let err = c.finish().unwrap_err();
        let keys: Vec<&str> = err.0.iter().map(|e| e.key.as_str()).collect();
        for k in [
            "control.k_v",
            "control.a_max",
            "control.proj_eps",
            "control.max_tilt_rad",
            "control.thrust_max_m_s2",
            "control.pid_ki",
            "control.max_angular_accel_rad_s2",
            "control.max_planned_rate_rad_s",
        ] {
            assert!(keys.contains(&k), "{k} missing from {keys:?}");
        }
        assert!(!keys.contains(&"control.gamma_d"));
    }

    #[test]
    fn toml_names_and_unknown_keys() {
        let p: ControlParams =
            toml::from_str("velocity_controller = \"pid\"\na_max = 2.0\n").unwrap();
        assert_eq!(p.velocity_controller, VelocityController::Pid);
        assert_eq!((p.a_max, p.m_sat), (2.0, 4.9));
        let p: ControlParams = toml::from_str("velocity_controller = \"adaptive\"\n").unwrap();
        assert_eq!(p.velocity_controller, VelocityController::Adaptive);
        assert!(toml::from_str::<ControlParams>("velocity_controller = \"PID\"\n").is_err());
        assert!(toml::from_str::<ControlParams>("k_vv = [1.0, 1.0, 1.0]\n").is_err());
    }
}
