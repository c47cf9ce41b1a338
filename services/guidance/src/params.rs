//! Parameters of the position layer. Defaults are what lands with vision and one marker (issue 12's
//! envelope campaigns, README "Landing envelope"); [`GuidanceParams::paper`] is the paper's preset
//! (section III-B, V), which the `paper-*` mocap scenarios pin. Fields the paper does not give are
//! chosen and justified on each field.

use remora_core::check::Checker;
use serde::{Deserialize, Serialize};

/// Position-layer parameters (config section `guidance`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceParams {
    /// k⊥: planar position gain, 1/s, > 0. Paper: 1.4.
    pub k_perp: f64,
    /// k3: vertical position gain, 1/s, > 0. Paper: 1.0. Default 2.0: the approach's descent
    /// speed σ(k3 e_p3) slows as k3·h near the deck, and with one marker the last ≈ 0.1 m
    /// above h_a are flown blind (Remark 9); k3 = 2 halves that blind time (the blind budget
    /// is ≈ 0.6–0.8 s). Hover wind 1.8 m/s² (30 runs): 0.46 landed at k3 = 1, 0.67 at 2.
    pub k3: f64,
    /// v_a: bound of the descent speed relative to the deck in approach, m/s, 0 < v_a < v_s.
    /// Paper: 0.3.
    pub v_a: f64,
    /// v_s: bound of the planar speed (relative to the Carrier) and of the vertical speed in
    /// synchronize and of the climb in approach, m/s, > 0. Paper: 1.0.
    pub v_s: f64,
    /// h_s(0): initial synchronisation height above the deck, m, ≥ h_s_floor. Paper: 1.5.
    pub h_s0: f64,
    /// h_a: height above the deck below which approach switches to land, m,
    /// 0 < h_a < h_s_floor. Paper: 0.15.
    pub h_a: f64,
    /// r_m: radius of the estimated ‖e⊥‖ under which synchronize switches to approach, m,
    /// 0 < r_m < r_t. Paper: 0.01 (circle). Default 0.05: with vision the estimated ‖e⊥‖
    /// while synchronised is a few centimetres (Table I bias and noise), and the paper's radii
    /// chatter (README "Landing radii with vision": TTL 15 s, 51 switches at p95).
    pub r_m: f64,
    /// r_t: radius of the estimated ‖e⊥‖ from which approach falls back to synchronize, m.
    /// Paper: 0.015. Default 0.08 (see r_m).
    pub r_t: f64,
    /// Lowest synchronisation height that a fall-back from approach (Remark 2's reset) or a
    /// supervisor hold may set, m, h_a < h_s_floor ≤ h_s0. Not in the paper.
    ///
    /// Default 0.5 m: a hold or fall-back low over the deck climbs back to where the 15 cm
    /// marker is in the QVGA image again with the Follower tilted or a few centimetres off the
    /// axis (it leaves the image below 0.17 m centred and level, ≈ 0.3 m off-centre or tilted),
    /// so the landing resumes instead of coasting to `Lost`. 4 Hz camera class (50 runs):
    /// 0.62 landed with 0.3 m, 0.96 with 0.5 m. The paper preset keeps 0.3 m = 2·h_a (the
    /// staircase of docs/simulation.md with the nested marker).
    pub h_s_floor: f64,
    /// Commit radius of the land decision, m, > 0 (not in the paper): below h_a, land mode
    /// (disarm) is entered only if the estimated ‖e⊥‖ plus 3σ of the estimated horizontal
    /// deck position stays within it; otherwise approach falls back to synchronize (climb to
    /// h_s_floor, where the marker is seen again) and retries. Default 0.35 m (the paper
    /// preset too; with σ = 0, motion capture, it never binds): it refuses a disarm after a
    /// blind stretch whose prediction has grown uncertain. README "Landing envelope", 2200
    /// runs of the envelope and held-out sets: 0.25 m (the deck radius) lands 2103, 0.35 m
    /// 2148, no check 2154, none crashes.
    pub commit_radius_m: f64,
    /// Constant heading set-point h_d, rad, ENU yaw (0 = body x towards east, counter-clockwise
    /// positive); passed through to the attitude layer. Finite.
    pub heading_enu_rad: f64,
    /// Rate at which the guidance service runs the law, Hz, > 0 (the law itself is static and
    /// takes no dt). docs/architecture.md: 50.
    pub rate_hz: f64,
    /// Rendezvous (not in the paper): with the Carrier known from its telemetry alone (no
    /// marker track), the Follower flies to this height above the predicted Carrier and holds
    /// it there until the marker is acquired; it never goes lower on telemetry alone, m,
    /// in [h_s0, 50]. Default 4.0: the QVGA image's narrow half-angle (23.4°) then covers
    /// ±1.7 m around the axis, the 1–2 m offset of a GNSS-grade telemetry with a filtered
    /// σ of ≈ 0.3 m, and a 0.5 m marker spans ≈ 35 px.
    pub rendezvous_height_m: f64,
    /// Bound of the planar speed of the rendezvous correction relative to the Carrier, m/s,
    /// in (0, 10] (the Carrier's own velocity is added). Default 1.5.
    pub rendezvous_speed_m_s: f64,
    /// Manoeuvre pause height above the deck, m (not in the paper). The final low stretch of
    /// the landing (approach below this height) starts only when
    /// [`crate::Guidance::final_stretch_allowed`]: the Carrier not declared manoeuvring by the
    /// estimator (`CarrierEstimate::manoeuvring`) for `manoeuvre_memory_s`, or quiet again
    /// for at most `manoeuvre_window_s`. Otherwise, and whenever a manoeuvre is declared
    /// during the stretch, approach falls back to synchronize at this height (a climb at most
    /// v_s when below it) and waits. A Follower low over the deck when the Carrier turns a
    /// corner tilts to follow it and loses the marker; waiting here for the start of a quiet
    /// segment lands within one leg. 0 disables the pause; otherwise in [h_s_floor, h_s0].
    /// Default 0.5 m = the default h_s_floor (the 15 cm marker stays in the QVGA image there
    /// with the Follower tilted or off the axis). The paper preset: 0.
    pub manoeuvre_pause_height_m: f64,
    /// s, > 0: a Carrier not declared manoeuvring for this long is taken not to manoeuvre, and
    /// the final stretch starts whenever the Follower gets there. Default 5 s (longer than a
    /// leg of the waypoint paths, 3.1 s, so a Carrier that turns every leg is waited for).
    pub manoeuvre_memory_s: f64,
    /// s, > 0, < `manoeuvre_memory_s`: a Carrier that manoeuvred within `manoeuvre_memory_s`
    /// lets the final stretch start only within this time after its last declared manoeuvre.
    /// Default 1.0 s.
    pub manoeuvre_window_s: f64,
}

impl Default for GuidanceParams {
    fn default() -> Self {
        Self {
            k3: 2.0,
            r_m: 0.05,
            r_t: 0.08,
            h_s_floor: 0.5,
            manoeuvre_pause_height_m: 0.6,
            ..Self::paper()
        }
    }
}

impl GuidanceParams {
    /// The paper's values (k3 = 1, r_m / r_t = 0.01 / 0.015 m; h_s_floor 0.3 m), the preset the `paper-*`
    /// motion-capture scenarios pin in their `[config]`; the rest as the defaults.
    pub fn paper() -> Self {
        Self {
            k_perp: 1.4,
            k3: 1.0,
            v_a: 0.3,
            v_s: 1.0,
            h_s0: 1.5,
            h_a: 0.15,
            r_m: 0.01,
            r_t: 0.015,
            h_s_floor: 0.3,
            commit_radius_m: 0.35,
            heading_enu_rad: 0.0,
            rate_hz: 50.0,
            rendezvous_height_m: 4.0,
            rendezvous_speed_m_s: 1.5,
            manoeuvre_pause_height_m: 0.0,
            manoeuvre_memory_s: 3.0,
            manoeuvre_window_s: 1.0,
        }
    }

    /// Records every invalid value in `c`, keyed by field name (the caller wraps the keys in a
    /// section, e.g. `c.section("guidance", |g| p.validate(g))`).
    pub fn validate(&self, c: &mut Checker) {
        c.positive("k_perp", self.k_perp);
        c.positive("k3", self.k3);
        c.positive("v_a", self.v_a);
        c.positive("v_s", self.v_s);
        c.positive("h_s0", self.h_s0);
        c.positive("h_a", self.h_a);
        c.positive("r_m", self.r_m);
        c.positive("r_t", self.r_t);
        c.positive("h_s_floor", self.h_s_floor);
        c.positive("commit_radius_m", self.commit_radius_m);
        c.finite("heading_enu_rad", &[self.heading_enu_rad]);
        c.positive("rate_hz", self.rate_hz);
        c.less_than("r_m", self.r_m, "r_t", self.r_t);
        c.less_than("v_a", self.v_a, "v_s", self.v_s);
        c.less_than("h_a", self.h_a, "h_s_floor", self.h_s_floor);
        c.in_range(
            "rendezvous_speed_m_s",
            self.rendezvous_speed_m_s,
            1e-3,
            10.0,
        );
        let lo = if self.h_s0.is_finite() {
            self.h_s0
        } else {
            0.0
        };
        c.in_range("rendezvous_height_m", self.rendezvous_height_m, lo, 50.0);
        c.positive("manoeuvre_memory_s", self.manoeuvre_memory_s);
        c.positive("manoeuvre_window_s", self.manoeuvre_window_s);
        c.less_than(
            "manoeuvre_window_s",
            self.manoeuvre_window_s,
            "manoeuvre_memory_s",
            self.manoeuvre_memory_s,
        );
        let pause = self.manoeuvre_pause_height_m;
        let pause_ok =
            pause == 0.0 || (pause.is_finite() && pause >= self.h_s_floor && pause <= self.h_s0);
        if !pause_ok {
            c.fail(
                "manoeuvre_pause_height_m",
                format!(
                    "must be 0 (off) or in [h_s_floor, h_s0] = [{}, {}] m (got {pause})",
                    self.h_s_floor, self.h_s0
                ),
            );
        }
        let floor_ok = matches!(
            self.h_s_floor.partial_cmp(&self.h_s0),
            Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
        );
        if !floor_ok {
            c.fail(
                "h_s_floor",
                format!("must be <= h_s0 = {} (got {})", self.h_s0, self.h_s_floor),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_the_paper_preset_are_valid() {
        for p in [GuidanceParams::default(), GuidanceParams::paper()] {
            let mut c = Checker::new();
            p.validate(&mut c);
            assert!(c.finish().is_ok());
        }
        let p = GuidanceParams::paper();
        assert_eq!((p.k_perp, p.k3, p.v_a, p.v_s), (1.4, 1.0, 0.3, 1.0));
        assert_eq!((p.h_s0, p.h_a, p.r_m, p.r_t), (1.5, 0.15, 0.01, 0.015));
        let d = GuidanceParams::default();
        assert_eq!((d.k3, d.r_m, d.r_t, d.h_s_floor), (2.0, 0.05, 0.08, 0.5));
        assert_eq!((d.k_perp, d.v_a, d.h_a), (p.k_perp, p.v_a, p.h_a));
    }

    #[test]
    fn validate_names_bad_keys() {
        let p = GuidanceParams {
            k_perp: -1.0,
            r_m: 0.2,
            v_a: 2.0,
            h_s_floor: 2.0,
            heading_enu_rad: f64::NAN,
            rendezvous_height_m: 1.0,
            rendezvous_speed_m_s: 0.0,
            manoeuvre_pause_height_m: 0.2,
            ..GuidanceParams::default()
        };
        let mut c = Checker::new();
        c.section("guidance", |g| p.validate(g));
        let err = c.finish().unwrap_err();
        let keys: Vec<&str> = err.0.iter().map(|e| e.key.as_str()).collect();
        for k in [
            "guidance.k_perp",
            "guidance.r_m",
            "guidance.v_a",
            "guidance.h_s_floor",
            "guidance.heading_enu_rad",
            "guidance.rendezvous_height_m",
            "guidance.rendezvous_speed_m_s",
            "guidance.manoeuvre_pause_height_m",
        ] {
            assert!(keys.contains(&k), "{k} missing from {keys:?}");
        }
        assert!(!keys.contains(&"guidance.k3"));
        // 0 is off; NaN and a height above h_s0 are refused too
        for (pause, ok) in [
            (0.0, true),
            (0.5, true),
            (1.5, true),
            (1.6, false),
            (f64::NAN, false),
        ] {
            let p = GuidanceParams {
                manoeuvre_pause_height_m: pause,
                ..GuidanceParams::default()
            };
            let mut c = Checker::new();
            p.validate(&mut c);
            assert_eq!(c.finish().is_ok(), ok, "{pause}");
        }
    }

    #[test]
    fn toml_defaults_and_unknown_keys() {
        let p: GuidanceParams = toml::from_str("r_m = 0.1\nr_t = 0.15\n").unwrap();
        assert_eq!(p.r_m, 0.1);
        assert_eq!(p.k_perp, 1.4);
        assert!(toml::from_str::<GuidanceParams>("r_mm = 0.1\n").is_err());
    }
}
