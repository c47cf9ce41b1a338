//! Position layer: smooth saturations and the hybrid landing automaton (pure library).
//!
//! Implements section III-B of the paper (*Vision-based Air-to-Air Autonomous Landing of underactuated VTOL UAVs*) as fixed by
//! docs/control.md: with e_p = x_f − x_t (Follower minus deck centre, ENU) and e⊥ = (e_p1, e_p2),
//!
//! - u_v = −γ_q(e_p) + v_t,
//! - synchronize (q = 0): γ_0 = [σ⊥(k⊥ e⊥); σ_{v_s}^{v_s}(k3 (e_p3 − h_s))],
//! - approach (q = 1):    γ_1 = [σ⊥(k⊥ e⊥); σ_{v_s}^{v_a}(k3 e_p3)], where σ_a^b is bounded in
//!   (−a, b): above the deck (e_p3 > 0) γ3 ∈ (0, v_a) so the descent speed −u_v3 + v_t3 is below
//!   v_a; below it γ3 ∈ (−v_s, 0), the climb is bounded by v_s. (The OCR of eqs. 16–18 is garbled;
//!   this is the reading of docs/control.md, and the footnote's sat_{v_a}^{v_s} uses the opposite index
//!   convention.)
//! - hybrid automaton with hysteresis r_m < r_t, h_s reset on fall-back (Remark 2), terminal land.
//! - not in the paper: the manoeuvre pause. Below `manoeuvre_pause_height_m` the final stretch
//!   starts only at the start of a quiet segment of a manoeuvring Carrier
//!   ([`Guidance::final_stretch_allowed`], from the time since the estimator last declared a
//!   manoeuvre), and a manoeuvre declared during it falls back to synchronize at that height.
//!
//! No clock, no I/O, no allocation: [`Guidance::update`] is a static map of its inputs plus a
//! few scalars of logic state.

pub mod params;
pub mod sat;

pub use params::GuidanceParams;

use nalgebra::Vector2;
use remora_core::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// Logic state q of the hybrid automaton (paper Fig. 3). The discriminants are the paper's q.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Mode {
    /// q = 0: track the point h_s above the deck.
    Synchronize = 0,
    /// q = 1: descend towards the deck, descent speed bounded by v_a.
    Approach = 1,
    /// q = 2: inside the approach cylinder below h_a: land (disarm). Terminal.
    Land = 2,
}

impl Mode {
    /// The paper's q.
    pub fn as_u8(self) -> u8 {
        self as u8
    }

    /// From the paper's q; `None` for any other value.
    pub fn from_u8(q: u8) -> Option<Self> {
        match q {
            0 => Some(Self::Synchronize),
            1 => Some(Self::Approach),
            2 => Some(Self::Land),
            _ => None,
        }
    }
}

/// Everything the velocity layer needs from one guidance step (docs/control.md: the guidance
/// sample carries u_v, J, v_t and q so that no law is computed twice). ENU throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceOutput {
    /// q after this step's transitions.
    pub mode: Mode,
    /// u_v = −γ_q(e_p) + v_t: commanded Follower velocity, ENU, m/s.
    pub velocity_cmd_enu: Vec3,
    /// γ_q(e_p), ENU, m/s.
    pub gamma_enu: Vec3,
    /// J = D_{e_p} γ_q(e_p) (h_s held constant), 1/s. Block diagonal: planar 2×2, vertical 1×1.
    pub gamma_jacobian: Mat3,
    /// v_t: the Carrier velocity used, ENU, m/s.
    pub carrier_velocity_enu: Vec3,
    /// e_p = x_f − x_t, ENU, m (e_p3 = height above the deck).
    pub position_error_enu: Vec3,
    /// h_s: current synchronisation height above the deck, m.
    pub sync_height_m: f64,
    /// Synchronize ↔ approach transitions since start (either direction, forced ones included;
    /// the final switch to land is not counted, as in docs/simulation.md's figures).
    pub mode_switches: u32,
    /// A supervisor hold is active (no descent, approach inhibited).
    pub held: bool,
    /// Heading set-point h_d, rad, ENU yaw (from the parameters).
    pub heading_enu_rad: f64,
    /// False when an input (or e_p) was not finite: the output is then neutral (u_v = γ = v_t =
    /// e_p = 0, J = 0: hold the current velocity at zero) and the logic state did not move.
    pub valid: bool,
}

/// γ_q(e_p) and its Jacobian D_{e_p}γ_q for mode `mode` at synchronisation height `h_s`
/// (land uses the approach law: keep tracking the deck, descent ≤ v_a, until disarmed).
pub fn gamma(p: &GuidanceParams, mode: Mode, h_s: f64, e_p: &Vec3) -> (Vec3, Mat3) {
    let e_perp = Vector2::new(e_p.x, e_p.y);
    let planar = sat::planar_sat(p.k_perp, p.v_s, &e_perp);
    let planar_j = sat::planar_sat_jacobian(p.k_perp, p.v_s, &e_perp);
    let (g3, dg3) = match mode {
        Mode::Synchronize => {
            let x = p.k3 * (e_p.z - h_s);
            (sat::sym_sat(p.v_s, x), p.k3 * sat::sym_sat_deriv(p.v_s, x))
        }
        Mode::Approach | Mode::Land => {
            // σ_{v_s}^{v_a}: lower bound −v_s (climb), upper bound v_a (descent).
            let x = p.k3 * e_p.z;
            (
                sat::asym_sat(p.v_s, p.v_a, x),
                p.k3 * sat::asym_sat_deriv(p.v_s, p.v_a, x),
            )
        }
    };
    let mut j = Mat3::zeros();
    j.fixed_view_mut::<2, 2>(0, 0).copy_from(&planar_j);
    j[(2, 2)] = dg3;
    (Vec3::new(planar.x, planar.y, g3), j)
}

/// Height above the manoeuvre pause height (m) within which a manoeuvring Carrier still keeps
/// synchronize from entering approach: the synchronize law holds the Follower at the pause
/// height only to within its noise.
pub const PAUSE_TOLERANCE_M: f64 = 0.05;

/// The position layer with its hybrid logic. State: q, h_s, the switch count, the hold flag and
/// the last finite height above the deck.
#[derive(Debug, Clone)]
pub struct Guidance {
    params: GuidanceParams,
    mode: Mode,
    sync_height_m: f64,
    mode_switches: u32,
    held: bool,
    last_height_m: Option<f64>,
    /// In approach below the manoeuvre pause height, started there when allowed.
    final_stretch: bool,
}

impl Guidance {
    /// Starts in synchronize with h_s = h_s0. `params` should have passed
    /// [`GuidanceParams::validate`].
    pub fn new(params: GuidanceParams) -> Self {
        let h = params.h_s0;
        Self {
            params,
            mode: Mode::Synchronize,
            sync_height_m: h,
            mode_switches: 0,
            held: false,
            last_height_m: None,
            final_stretch: false,
        }
    }

    pub fn params(&self) -> &GuidanceParams {
        &self.params
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// h_s, m.
    pub fn sync_height_m(&self) -> f64 {
        self.sync_height_m
    }

    pub fn mode_switches(&self) -> u32 {
        self.mode_switches
    }

    pub fn is_held(&self) -> bool {
        self.held
    }

    /// One step with an exactly known deck position (motion capture): see
    /// [`Guidance::update_with_uncertainty`] with σ = 0.
    pub fn update(
        &mut self,
        follower_position_enu: Vec3,
        carrier_position_enu: Vec3,
        carrier_velocity_enu: Vec3,
    ) -> GuidanceOutput {
        self.update_with_uncertainty(
            follower_position_enu,
            carrier_position_enu,
            carrier_velocity_enu,
            0.0,
            f64::INFINITY,
        )
    }

    /// One step: transitions of the automaton on the current e_p (at most one per step), then
    /// the law of the resulting mode. Positions in m, velocity in m/s, all ENU;
    /// `deck_horizontal_std_m`: the larger horizontal standard deviation of the estimated deck
    /// position, m (the land commit, [`GuidanceParams::commit_radius_m`]; NaN refuses it);
    /// `since_manoeuvre_s`: s since the estimator last declared the Carrier manoeuvring, 0
    /// while it does, infinite if never (the pause, [`GuidanceParams::manoeuvre_pause_height_m`]).
    pub fn update_with_uncertainty(
        &mut self,
        follower_position_enu: Vec3,
        carrier_position_enu: Vec3,
        carrier_velocity_enu: Vec3,
        deck_horizontal_std_m: f64,
        since_manoeuvre_s: f64,
    ) -> GuidanceOutput {
        let e_p = follower_position_enu - carrier_position_enu;
        let finite = e_p
            .iter()
            .chain(carrier_velocity_enu.iter())
            .all(|c| c.is_finite());
        if !finite {
            return self.neutral_output();
        }
        self.transition(&e_p, deck_horizontal_std_m, since_manoeuvre_s);
        self.last_height_m = Some(e_p.z);
        let (g, j) = gamma(&self.params, self.mode, self.sync_height_m, &e_p);
        GuidanceOutput {
            mode: self.mode,
            velocity_cmd_enu: carrier_velocity_enu - g,
            gamma_enu: g,
            gamma_jacobian: j,
            carrier_velocity_enu,
            position_error_enu: e_p,
            sync_height_m: self.sync_height_m,
            mode_switches: self.mode_switches,
            held: self.held,
            heading_enu_rad: self.params.heading_enu_rad,
            valid: true,
        }
    }

    /// The rendezvous law, with the Carrier known from its telemetry alone (no marker track):
    /// u_v = v_t − γ_r, γ_r = [σ⊥(k⊥ e⊥) bounded by `rendezvous_speed_m_s`;
    /// σ_{v_s}(k3 (e_p3 − h_r))], h_r = `rendezvous_height_m`: fly to the point h_r above the
    /// predicted Carrier and hold it there. Never approach or land (no transition of the
    /// automaton, whose state is unchanged); the vertical target is h_r, never lower. Mode
    /// synchronize, h_s reported as h_r, `held`. A non-finite input gives the neutral output.
    pub fn rendezvous(
        &self,
        follower_position_enu: Vec3,
        carrier_position_enu: Vec3,
        carrier_velocity_enu: Vec3,
    ) -> GuidanceOutput {
        let p = &self.params;
        let e_p = follower_position_enu - carrier_position_enu;
        if !e_p
            .iter()
            .chain(carrier_velocity_enu.iter())
            .all(|c| c.is_finite())
        {
            return self.neutral_output();
        }
        let h_r = p.rendezvous_height_m;
        let e_perp = Vector2::new(e_p.x, e_p.y);
        let planar = sat::planar_sat(p.k_perp, p.rendezvous_speed_m_s, &e_perp);
        let planar_j = sat::planar_sat_jacobian(p.k_perp, p.rendezvous_speed_m_s, &e_perp);
        let x = p.k3 * (e_p.z - h_r);
        let (g3, dg3) = (sat::sym_sat(p.v_s, x), p.k3 * sat::sym_sat_deriv(p.v_s, x));
        let mut j = Mat3::zeros();
        j.fixed_view_mut::<2, 2>(0, 0).copy_from(&planar_j);
        j[(2, 2)] = dg3;
        let g = Vec3::new(planar.x, planar.y, g3);
        GuidanceOutput {
            mode: Mode::Synchronize,
            velocity_cmd_enu: carrier_velocity_enu - g,
            gamma_enu: g,
            gamma_jacobian: j,
            carrier_velocity_enu,
            position_error_enu: e_p,
            sync_height_m: h_r,
            mode_switches: self.mode_switches,
            held: true,
            heading_enu_rad: p.heading_enu_rad,
            valid: true,
        }
    }

    /// Whether the land decision may commit at in-plane error `r_m` (estimated) with the deck
    /// position known to `std_m`: r + 3σ within the commit radius.
    pub fn commits(&self, r_m: f64, std_m: f64) -> bool {
        r_m + 3.0 * std_m <= self.params.commit_radius_m
    }

    /// Whether the final low stretch (below the pause height) may start, `since_manoeuvre_s`
    /// after the Carrier was last declared manoeuvring (0: it is; ∞: never): the pause off, or
    /// the Carrier quiet for at least `manoeuvre_memory_s` (it does not manoeuvre), or just
    /// quiet again, within `manoeuvre_window_s` of its last manoeuvre (the quiet segment has
    /// only begun, so the stretch ends before the next manoeuvre of a Carrier that manoeuvres
    /// every few seconds).
    pub fn final_stretch_allowed(&self, since_manoeuvre_s: f64) -> bool {
        let p = &self.params;
        p.manoeuvre_pause_height_m == 0.0
            || since_manoeuvre_s >= p.manoeuvre_memory_s
            || since_manoeuvre_s > 0.0 && since_manoeuvre_s <= p.manoeuvre_window_s
    }

    /// Whether the Follower is in the final low stretch: in approach, started below the pause
    /// height.
    pub fn in_final_stretch(&self) -> bool {
        self.final_stretch
    }

    fn transition(&mut self, e_p: &Vec3, std_m: f64, since_manoeuvre_s: f64) {
        let r = e_p.x.hypot(e_p.y);
        let height = e_p.z;
        let allowed = self.final_stretch_allowed(since_manoeuvre_s);
        // NaN (unknown) counts as manoeuvring
        let manoeuvring = since_manoeuvre_s.is_nan() || since_manoeuvre_s <= 0.0;
        let p = &self.params;
        let h_p = p.manoeuvre_pause_height_m;
        let low = h_p > 0.0 && height <= h_p + PAUSE_TOLERANCE_M;
        match self.mode {
            Mode::Synchronize => {
                if !self.held && r <= p.r_m && height > 0.0 && (!low || allowed) {
                    self.mode = Mode::Approach;
                    self.mode_switches += 1;
                    self.final_stretch = low;
                }
            }
            Mode::Approach => {
                let below = height <= p.h_a;
                if h_p > 0.0 && height < h_p && !self.final_stretch && allowed {
                    self.final_stretch = true;
                }
                let pause = h_p > 0.0 && height < h_p && (manoeuvring || !self.final_stretch);
                if pause {
                    // The manoeuvre pause: back to synchronize at the pause height (a climb
                    // when below it); approach again when the final stretch is allowed.
                    self.sync_height_m = h_p;
                    self.mode = Mode::Synchronize;
                    self.mode_switches += 1;
                    self.final_stretch = false;
                } else if r >= p.r_t || (below && !self.commits(r, std_m)) {
                    self.final_stretch = false;
                    // Remark 2 (as in the experiments): hold the height reached, within
                    // [floor, h_s0] — never lower than the floor, never higher than the start.
                    self.sync_height_m = height.clamp(p.h_s_floor, p.h_s0);
                    self.mode = Mode::Synchronize;
                    self.mode_switches += 1;
                } else if below {
                    self.mode = Mode::Land;
                }
            }
            Mode::Land => {}
        }
    }

    /// Supervisor hold ("no further descent", docs/supervisor.md): force synchronize with h_s = the
    /// last known height above the deck (not below h_s_floor), and inhibit approach until
    /// [`Guidance::release`]. Before any valid update h_s is kept. No effect once landed.
    pub fn hold(&mut self) {
        self.hold_at_least(0.0);
    }

    /// A supervisor hold that climbs: as [`Guidance::hold`], with h_s also at least
    /// `min_height_m` above the deck (the go-around height): the synchronize law climbs there at
    /// most v_s, tracking the deck in the plane. A non-finite `min_height_m` is ignored.
    pub fn hold_at_least(&mut self, min_height_m: f64) {
        if self.mode == Mode::Land {
            return;
        }
        let min = if min_height_m.is_finite() {
            min_height_m.max(self.params.h_s_floor)
        } else {
            self.params.h_s_floor
        };
        if let Some(h) = self.last_height_m {
            self.sync_height_m = h.max(min);
        } else {
            self.sync_height_m = self.sync_height_m.max(min);
        }
        if self.mode == Mode::Approach {
            self.mode = Mode::Synchronize;
            self.mode_switches += 1;
        }
        self.final_stretch = false;
        self.held = true;
    }

    /// Ends a hold: the automaton may enter approach again (h_s stays where the hold put it).
    pub fn release(&mut self) {
        self.held = false;
    }

    fn neutral_output(&self) -> GuidanceOutput {
        GuidanceOutput {
            mode: self.mode,
            velocity_cmd_enu: Vec3::zeros(),
            gamma_enu: Vec3::zeros(),
            gamma_jacobian: Mat3::zeros(),
            carrier_velocity_enu: Vec3::zeros(),
            position_error_enu: Vec3::zeros(),
            sync_height_m: self.sync_height_m,
            mode_switches: self.mode_switches,
            held: self.held,
            heading_enu_rad: self.params.heading_enu_rad,
            valid: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deck() -> (Vec3, Vec3) {
        (Vec3::new(2.0, -1.0, 5.0), Vec3::zeros())
    }

    fn at(g: &mut Guidance, e_p: Vec3) -> GuidanceOutput {
        let (xt, vt) = deck();
        g.update(xt + e_p, xt, vt)
    }

    #[test]
    fn synchronize_tracks_h_s_and_enters_approach_inside_r_m() {
        // GIVEN the paper's parameters, Follower 1 m beside and 2.5 m above the deck.
        let mut g = Guidance::new(GuidanceParams::paper());
        let out = at(&mut g, Vec3::new(1.0, 0.0, 2.5));
        assert_eq!(out.mode, Mode::Synchronize);
        // THEN it is pushed towards the deck axis and down to h_s, speeds bounded by v_s.
        assert!(out.velocity_cmd_enu.x < 0.0 && out.velocity_cmd_enu.z < 0.0);
        assert!(out.velocity_cmd_enu.x.abs() < 1.0 && out.velocity_cmd_enu.z.abs() < 1.0);
        // Between r_m and r_t: still synchronize (hysteresis).
        assert_eq!(
            at(&mut g, Vec3::new(0.012, 0.0, 1.5)).mode,
            Mode::Synchronize
        );
        // Below the deck: never approach.
        assert_eq!(
            at(&mut g, Vec3::new(0.0, 0.0, -0.1)).mode,
            Mode::Synchronize
        );
        // Inside r_m and above the deck: approach.
        let out = at(&mut g, Vec3::new(0.006, 0.006, 1.5));
        assert_eq!(out.mode, Mode::Approach);
        assert_eq!(out.mode_switches, 1);
        // Between r_m and r_t: still approach (hysteresis).
        assert_eq!(at(&mut g, Vec3::new(0.0, 0.014, 1.2)).mode, Mode::Approach);
    }

    #[test]
    fn rendezvous_flies_over_the_carrier_at_its_height_and_never_lower() {
        let p = GuidanceParams::default();
        let h_r = p.rendezvous_height_m;
        let g = Guidance::new(p.clone());
        let (xt, _) = deck();
        let vt = Vec3::new(0.5, 0.0, 0.0);
        // 8 m west, 1 m above the deck: east at the bounded speed plus v_t, climbing
        let out = g.rendezvous(xt + Vec3::new(-8.0, 0.0, 1.0), xt, vt);
        assert!(out.valid && out.held && out.mode == Mode::Synchronize);
        let rel = out.velocity_cmd_enu - vt;
        assert!(rel.x > 0.9 * p.rendezvous_speed_m_s && rel.x < p.rendezvous_speed_m_s);
        assert!(out.velocity_cmd_enu.z > 0.0, "climbs to h_r");
        // Exactly over the deck inside r_m, at any height at or below h_r: never a descent
        for h in [0.2, 1.0, 2.0, h_r] {
            let out = g.rendezvous(xt + Vec3::new(0.001, 0.0, h), xt, Vec3::zeros());
            assert!(out.velocity_cmd_enu.z >= 0.0, "h = {h}: {out:?}");
            assert_eq!(out.mode, Mode::Synchronize);
        }
        // Above h_r: down to it, at most v_s
        let out = g.rendezvous(xt + Vec3::new(0.0, 0.0, h_r + 6.0), xt, Vec3::zeros());
        assert!(out.velocity_cmd_enu.z < 0.0 && out.velocity_cmd_enu.z >= -p.v_s);
        // The automaton did not move
        assert_eq!((g.mode(), g.mode_switches()), (Mode::Synchronize, 0));
        // Non-finite: the neutral output
        assert!(!g.rendezvous(Vec3::repeat(f64::NAN), xt, vt).valid);
    }

    #[test]
    fn fall_back_resets_h_s_to_height_with_floor() {
        let mut g = Guidance::new(GuidanceParams::paper());
        at(&mut g, Vec3::new(0.0, 0.0, 1.5));
        assert_eq!(g.mode(), Mode::Approach);
        // Leaves the approach cylinder at 0.8 m: synchronize at h_s = 0.8 m.
        let out = at(&mut g, Vec3::new(0.015, 0.0, 0.8));
        assert_eq!(out.mode, Mode::Synchronize);
        assert!((out.sync_height_m - 0.8).abs() < 1e-12);
        assert_eq!(out.mode_switches, 2);
        // At h_s the vertical command is the Carrier's (no climb, no descent).
        let out = at(&mut g, Vec3::new(0.05, 0.0, 0.8));
        assert!(out.velocity_cmd_enu.z.abs() < 1e-12);
        // Again approach, then leaves at 0.2 m (below the floor): h_s = floor 0.3 m.
        at(&mut g, Vec3::new(0.0, 0.0, 0.8));
        let out = at(&mut g, Vec3::new(0.0, -0.02, 0.2));
        assert_eq!((out.mode, out.sync_height_m), (Mode::Synchronize, 0.3)); // floor: exact
        // The Follower climbs back to the floor.
        assert!(out.velocity_cmd_enu.z > 0.0);
        // Leaving from above h_s0 resets to h_s0.
        at(&mut g, Vec3::new(0.0, 0.0, 0.3));
        at(&mut g, Vec3::new(0.0, 0.0, 3.0));
        let out = at(&mut g, Vec3::new(0.0, 0.5, 3.0));
        assert_eq!(out.sync_height_m, 1.5);
    }

    #[test]
    fn land_inside_r_t_below_h_a_is_terminal() {
        let mut g = Guidance::new(GuidanceParams::paper());
        at(&mut g, Vec3::new(0.0, 0.0, 1.0));
        // Below h_a but outside r_t: fall back, not land.
        assert_eq!(
            at(&mut g, Vec3::new(0.02, 0.0, 0.1)).mode,
            Mode::Synchronize
        );
        at(&mut g, Vec3::new(0.0, 0.0, 0.5));
        assert_eq!(at(&mut g, Vec3::new(0.0, 0.0, 0.16)).mode, Mode::Approach);
        let out = at(&mut g, Vec3::new(0.012, 0.0, 0.149));
        assert_eq!(out.mode, Mode::Land);
        assert_eq!(out.mode_switches, 3);
        // Terminal: whatever happens next, and hold does not undo it.
        assert_eq!(at(&mut g, Vec3::new(1.0, 1.0, 2.0)).mode, Mode::Land);
        g.hold();
        assert_eq!(at(&mut g, Vec3::new(1.0, 1.0, 2.0)).mode, Mode::Land);
    }

    #[test]
    fn land_commits_only_while_the_deck_position_is_known() {
        let p = GuidanceParams::default();
        let (xt, vt) = deck();
        let mut g = Guidance::new(p.clone());
        g.update_with_uncertainty(xt + Vec3::new(0.0, 0.0, 1.0), xt, vt, 0.03, f64::INFINITY);
        assert_eq!(g.mode(), Mode::Approach);
        // GIVEN below h_a, 2 cm off the axis: r + 3σ = 0.02 + 0.36 > 0.35 m
        let out =
            g.update_with_uncertainty(xt + Vec3::new(0.02, 0.0, 0.14), xt, vt, 0.12, f64::INFINITY);
        // THEN no disarm: back to synchronize, climbing to the floor
        assert_eq!(out.mode, Mode::Synchronize);
        assert_eq!(out.sync_height_m, p.h_s_floor);
        assert!(out.velocity_cmd_enu.z > 0.0);
        // WHEN the marker is seen again (σ = 0.03 m: 0.02 + 0.09 ≤ 0.35) THEN it lands
        g.update_with_uncertainty(xt + Vec3::new(0.0, 0.0, 0.5), xt, vt, 0.03, f64::INFINITY);
        let out =
            g.update_with_uncertainty(xt + Vec3::new(0.02, 0.0, 0.14), xt, vt, 0.03, f64::INFINITY);
        assert_eq!(out.mode, Mode::Land);
        // An unknown uncertainty never commits.
        assert!(!g.commits(0.0, f64::NAN) && !g.commits(0.0, f64::INFINITY));
        assert!(g.commits(0.04, 0.1) && !g.commits(0.06, 0.1));
    }

    #[test]
    fn approach_descent_speed_is_bounded_by_v_a() {
        // GIVEN the kinematic loop ė_p = u_v − v_t (e_v ≡ 0) in approach, from 1.5 m and from far
        // above, and a vertically moving Carrier.
        let p = GuidanceParams {
            r_t: 10.0,
            r_m: 5.0,
            ..GuidanceParams::paper()
        };
        for h0 in [1.5, 30.0] {
            let mut g = Guidance::new(p.clone());
            let mut x_f = Vec3::new(0.5, -0.3, h0);
            let mut max_descent: f64 = 0.0;
            let dt = 0.02;
            for k in 0..100_000 {
                let t = k as f64 * dt;
                let v_t = Vec3::new(0.3, 0.0, 0.2 * (0.5 * t).sin());
                let x_t = Vec3::new(0.3 * t, 0.0, -0.4 * (0.5 * t).cos());
                let out = g.update(x_f, x_t, v_t);
                if out.mode == Mode::Land {
                    break;
                }
                assert_eq!(out.mode, Mode::Approach);
                let rel = out.velocity_cmd_enu - v_t;
                max_descent = max_descent.max(-rel.z);
                x_f += out.velocity_cmd_enu * dt;
            }
            assert_eq!(g.mode(), Mode::Land, "h0 {h0}");
            // The bound is approached (saturated) but never exceeded.
            assert!(
                max_descent < p.v_a + 1e-12 && max_descent > 0.95 * p.v_a,
                "{max_descent}"
            );
        }
        // Below the deck in approach the climb is bounded by v_s, not v_a.
        let (g, _) = gamma(&p, Mode::Approach, 1.5, &Vec3::new(0.0, 0.0, -100.0));
        assert!((g.z + p.v_s).abs() < 1e-9);
    }

    #[test]
    fn jacobian_matches_finite_differences_in_both_modes() {
        let p = GuidanceParams::paper();
        for mode in [Mode::Synchronize, Mode::Approach] {
            for e in [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(0.01, -0.02, 0.3),
                Vec3::new(1.2, 0.4, 2.5),
                Vec3::new(-0.3, 2.0, -0.5),
            ] {
                let (_, j) = gamma(&p, mode, 0.9, &e);
                let h = 1e-6;
                for col in 0..3 {
                    let mut d = Vec3::zeros();
                    d[col] = h;
                    let fd = (gamma(&p, mode, 0.9, &(e + d)).0 - gamma(&p, mode, 0.9, &(e - d)).0)
                        / (2.0 * h);
                    assert!((fd - j.column(col)).norm() < 1e-7, "{mode:?} {e:?} {col}");
                }
            }
        }
        // At e_p = 0 in approach: J = diag(k⊥, k⊥, k3).
        let (_, j) = gamma(&p, Mode::Approach, 1.5, &Vec3::zeros());
        assert!((j - Mat3::from_diagonal(&Vec3::new(1.4, 1.4, 1.0))).norm() < 1e-12);
    }

    #[test]
    fn hold_stops_descent_and_inhibits_approach_until_release() {
        let mut g = Guidance::new(GuidanceParams::paper());
        at(&mut g, Vec3::new(0.0, 0.0, 1.5));
        at(&mut g, Vec3::new(0.0, 0.0, 0.9));
        assert_eq!(g.mode(), Mode::Approach);
        g.hold();
        let out = at(&mut g, Vec3::new(0.0, 0.0, 0.9));
        assert_eq!((out.mode, out.held), (Mode::Synchronize, true));
        assert!((out.sync_height_m - 0.9).abs() < 1e-12);
        assert!(out.velocity_cmd_enu.z.abs() < 1e-12);
        // Held: aligned, but no approach.
        assert_eq!(at(&mut g, Vec3::new(0.0, 0.0, 0.9)).mode, Mode::Synchronize);
        g.release();
        assert_eq!(at(&mut g, Vec3::new(0.0, 0.0, 0.9)).mode, Mode::Approach);
        // A hold low down goes to the floor.
        at(&mut g, Vec3::new(0.0, 0.0, 0.2));
        g.hold();
        assert_eq!(g.sync_height_m(), 0.3);
    }

    #[test]
    fn hold_at_least_climbs_to_the_go_around_height() {
        let mut g = Guidance::new(GuidanceParams::default());
        at(&mut g, Vec3::new(0.0, 0.0, 0.3));
        // GIVEN 0.3 m above the deck WHEN held at least 1.0 m THEN h_s = 1.0, climbing
        g.hold_at_least(1.0);
        let out = at(&mut g, Vec3::new(0.0, 0.0, 0.3));
        assert_eq!(
            (out.mode, out.sync_height_m, out.held),
            (Mode::Synchronize, 1.0, true)
        );
        assert!(out.velocity_cmd_enu.z > 0.0 && out.velocity_cmd_enu.z <= g.params().v_s);
        // Above it: hold the height reached
        let mut g = Guidance::new(GuidanceParams::default());
        at(&mut g, Vec3::new(0.0, 0.0, 1.4));
        g.hold_at_least(1.0);
        assert!((g.sync_height_m() - 1.4).abs() < 1e-12);
        // A non-finite height is ignored (the floor applies)
        let mut g = Guidance::new(GuidanceParams::default());
        at(&mut g, Vec3::new(0.0, 0.0, 0.2));
        g.hold_at_least(f64::NAN);
        assert_eq!(g.sync_height_m(), g.params().h_s_floor);
    }

    #[test]
    fn non_finite_inputs_give_a_neutral_output_and_keep_the_state() {
        let mut g = Guidance::new(GuidanceParams::paper());
        at(&mut g, Vec3::new(0.0, 0.0, 1.0));
        let (xt, vt) = deck();
        for (xf, xt, vt) in [
            (Vec3::new(f64::NAN, 0.0, 0.0), xt, vt),
            (xt, Vec3::new(0.0, f64::INFINITY, 0.0), vt),
            (xt, xt, Vec3::new(0.0, 0.0, f64::NAN)),
            (Vec3::new(0.0, 0.0, 1e308), Vec3::new(0.0, 0.0, -1e308), vt),
        ] {
            let out = g.update(xf, xt, vt);
            assert!(!out.valid);
            assert_eq!(out.mode, Mode::Approach);
            assert_eq!(out.velocity_cmd_enu, Vec3::zeros());
        }
        // Huge but finite: valid, bounded.
        let out = at(&mut g, Vec3::new(1e300, -1e300, 1e300));
        assert!(out.valid);
        assert!(
            out.gamma_enu
                .iter()
                .chain(out.gamma_jacobian.iter())
                .all(|c| c.is_finite())
        );
        assert!(out.gamma_enu.norm() <= 1.0 + 1.0);
    }

    /// One step `e_p` above a resting deck with the manoeuvre state `since_s`.
    fn at_since(g: &mut Guidance, e_p: Vec3, since_s: f64) -> GuidanceOutput {
        let (xt, vt) = deck();
        g.update_with_uncertainty(xt + e_p, xt, vt, 0.0, since_s)
    }

    #[test]
    fn a_manoeuvre_pauses_the_final_stretch_at_the_pause_height() {
        let p = GuidanceParams::default();
        let h_p = p.manoeuvre_pause_height_m;
        assert!(h_p > p.h_a);
        let quiet = f64::INFINITY;
        // GIVEN a Carrier that never manoeuvred: approach, and the final stretch starts
        let mut g = Guidance::new(p.clone());
        assert_eq!(
            at_since(&mut g, Vec3::new(0.0, 0.0, 1.0), quiet).mode,
            Mode::Approach
        );
        let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p - 0.1), quiet);
        assert_eq!(out.mode, Mode::Approach);
        assert!(g.in_final_stretch());
        // WHEN a manoeuvre is declared during the stretch THEN back to synchronize at h_p:
        // a climb
        let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p - 0.2), 0.0);
        assert_eq!(out.mode, Mode::Synchronize);
        assert_eq!(out.sync_height_m, h_p);
        assert!(out.velocity_cmd_enu.z > 0.0 && !g.in_final_stretch());
        // AND no approach while it lasts, over the deck axis at the pause height
        for _ in 0..3 {
            let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p), 0.0);
            assert_eq!(out.mode, Mode::Synchronize);
        }
        // WHEN quiet again (within the window) THEN the final stretch starts
        let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p), 0.5 * p.manoeuvre_window_s);
        assert_eq!(out.mode, Mode::Approach);
        assert!(g.in_final_stretch());
        // AND it goes on past the window while quiet, down to land
        let late = 0.5 * (p.manoeuvre_window_s + p.manoeuvre_memory_s);
        assert_eq!(
            at_since(&mut g, Vec3::new(0.0, 0.0, 0.3), late).mode,
            Mode::Approach
        );
        assert_eq!(
            at_since(&mut g, Vec3::new(0.0, 0.0, 0.1), late).mode,
            Mode::Land
        );
    }

    #[test]
    fn after_a_recent_manoeuvre_the_final_stretch_waits_for_the_next_quiet_start() {
        let p = GuidanceParams::default();
        let h_p = p.manoeuvre_pause_height_m;
        let late = 0.5 * (p.manoeuvre_window_s + p.manoeuvre_memory_s);
        // GIVEN a Carrier quiet again for longer than the window, not yet the memory
        let mut g = Guidance::new(p.clone());
        assert_eq!(
            at_since(&mut g, Vec3::new(0.0, 0.0, 1.0), late).mode,
            Mode::Approach
        );
        // THEN the approach stops at h_p instead of starting the final stretch
        let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p - 0.01), late);
        assert_eq!(out.mode, Mode::Synchronize);
        assert_eq!(out.sync_height_m, h_p);
        assert_eq!(
            at_since(&mut g, Vec3::new(0.0, 0.0, h_p), late).mode,
            Mode::Synchronize
        );
        // but above the pause height approach goes on: the wait is only for the last stretch
        let mut high = Guidance::new(p.clone());
        assert_eq!(
            at_since(&mut high, Vec3::new(0.0, 0.0, 1.0), late).mode,
            Mode::Approach
        );
        // WHEN the Carrier has been quiet for the memory THEN it is taken not to manoeuvre
        let out = at_since(&mut g, Vec3::new(0.0, 0.0, h_p), p.manoeuvre_memory_s);
        assert_eq!(out.mode, Mode::Approach);
        // A NaN manoeuvre age counts as manoeuvring.
        assert!(!g.final_stretch_allowed(f64::NAN) && !g.final_stretch_allowed(0.0));
        // The pause off (the paper preset): never waits.
        let mut off = Guidance::new(GuidanceParams::paper());
        assert_eq!(off.params().manoeuvre_pause_height_m, 0.0);
        at_since(&mut off, Vec3::new(0.0, 0.0, 1.0), 0.0);
        assert_eq!(
            at_since(&mut off, Vec3::new(0.0, 0.0, 0.2), 0.0).mode,
            Mode::Approach
        );
    }
}
