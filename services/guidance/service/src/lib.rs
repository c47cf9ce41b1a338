//! The guidance process's decisions, kept out of `main.rs` so they can be tested without a bus:
//! when to publish a VelocityReference, what it is (the position layer, the position hold
//! without a usable estimate, or the abort climb), and how the samples of the graph map onto
//! [`remora_guidance::Guidance`].
//!
//! Time is injected (`now_ns`, CLOCK_MONOTONIC ns); nothing here reads a clock or a port.

use remora_core::{Mat3, Vec3};
use remora_guidance::{Guidance, GuidanceOutput, GuidanceParams, Mode};
use remora_msgs::{
    CarrierEstimate, CarrierStatus, FollowerState, GuidanceMode, Header, SupervisorCommand,
    SupervisorState, VelocityReference,
};

/// Climb speed of the abort reference, m/s (never above the guidance's v_s).
pub const ABORT_CLIMB_M_S: f64 = 0.5;

/// The newest admitted sample of an input, and whether it is still fresh.
#[derive(Debug, Clone, Copy)]
pub struct Latest<T> {
    sample: Option<T>,
    stamp_ns: u64,
    max_age_ns: u64,
}

impl<T: Copy> Latest<T> {
    /// Nothing yet; samples older than `max_age_ns` (by their `stamp_ns`) are not fresh.
    pub fn new(max_age_ns: u64) -> Self {
        Self {
            sample: None,
            stamp_ns: 0,
            max_age_ns,
        }
    }

    /// Keeps `sample` (stamped `stamp_ns`) as the newest.
    pub fn set(&mut self, sample: T, stamp_ns: u64) {
        self.sample = Some(sample);
        self.stamp_ns = stamp_ns;
    }

    /// The newest sample if its stamp is no older than the maximum age at `now_ns`.
    pub fn fresh(&self, now_ns: u64) -> Option<&T> {
        self.sample
            .as_ref()
            .filter(|_| now_ns.saturating_sub(self.stamp_ns) <= self.max_age_ns)
    }
}

/// Why nothing is published this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Silence {
    /// No fresh SupervisorCommand.
    NoCommand,
    /// The supervisor is idle or has handed control back.
    NotCommanded,
    /// No fresh FollowerState.
    NoFollowerState,
}

/// Why guidance holds position instead of steering by the Carrier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoEstimate {
    /// No fresh CarrierEstimate.
    Missing,
    /// The estimate is initializing (no marker acquired yet) or lost.
    Unusable,
}

/// What guidance does this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Publish nothing.
    Silent(Silence),
    /// Run the position layer; `hold`: no further descent ([`Guidance::hold`]).
    Track { hold: bool },
    /// No usable estimate: hold position (u_v = 0, [`hold_reference`]), the automaton held.
    HoldPosition(NoEstimate),
    /// The Carrier known from its telemetry alone (status `Telemetry`): fly over it at the
    /// rendezvous height ([`Guidance::rendezvous`]), the automaton held (no approach).
    Rendezvous,
    /// Climb away from the deck ([`abort_reference`]), estimate or not.
    Abort,
}

/// The decision from the fresh inputs (`None` = missing or stale).
///
/// Publishes only for a supervisor state Standby, Offboard, Hold or Abort and a fresh Follower
/// state. Outside an abort it tracks a fresh estimate that is tracking or coasting, flies the
/// rendezvous on a telemetry estimate (whatever the hold: it never descends below the
/// rendezvous height, and the hold stays on the automaton), and without either holds position: a Carrier not yet in view (the supervisor's acquisition), a
/// stale or lost estimate (which the supervisor turns into a hold or an abort). Holding
/// position keeps the setpoint stream the autopilot needs to stay in offboard, so the
/// supervisor, not the autopilot's setpoint-loss failsafe, decides what follows; silence
/// would hand the decision to the autopilot's failsafe (land or return, as configured
/// there). An abort is the state Abort or the `abort` flag; a hold is the state Hold or the
/// `hold_descent` flag.
pub fn decide(
    command: Option<&SupervisorCommand>,
    follower: Option<&FollowerState>,
    estimate: Option<&CarrierEstimate>,
) -> Decision {
    let Some(command) = command else {
        return Decision::Silent(Silence::NoCommand);
    };
    let state = command.state();
    if !matches!(
        state,
        Some(
            SupervisorState::Standby
                | SupervisorState::Offboard
                | SupervisorState::Hold
                | SupervisorState::Abort
        )
    ) {
        return Decision::Silent(Silence::NotCommanded);
    }
    if follower.is_none() {
        return Decision::Silent(Silence::NoFollowerState);
    }
    if state == Some(SupervisorState::Abort) || command.aborts() {
        return Decision::Abort;
    }
    let Some(estimate) = estimate else {
        return Decision::HoldPosition(NoEstimate::Missing);
    };
    if estimate.status() == Some(CarrierStatus::Telemetry) {
        return Decision::Rendezvous;
    }
    if !usable(estimate) {
        return Decision::HoldPosition(NoEstimate::Unusable);
    }
    Decision::Track {
        hold: command.holds_descent() || state == Some(SupervisorState::Hold),
    }
}

/// Tracking or coasting: an estimate guidance may steer by.
pub fn usable(estimate: &CarrierEstimate) -> bool {
    matches!(
        estimate.status(),
        Some(CarrierStatus::Tracking | CarrierStatus::Coasting)
    )
}

/// The abort reference: climb straight up at min(v_s, [`ABORT_CLIMB_M_S`]) until the Follower
/// is `safe_height_m` above the last known deck height, then hold (u_v = 0). Without any known
/// deck height it holds. Mode synchronize, γ = −u_v (u_v = v_t − γ with v_t = 0), J = 0, v_t = 0.
/// `follower_z_m`, `deck_z_m`: ENU heights, m.
pub fn abort_reference(
    params: &GuidanceParams,
    follower_z_m: f64,
    deck_z_m: Option<f64>,
    safe_height_m: f64,
) -> GuidanceOutput {
    let height = deck_z_m.map(|d| follower_z_m - d);
    let climb = match height {
        Some(h) if h.is_finite() && h < safe_height_m => params.v_s.min(ABORT_CLIMB_M_S),
        _ => 0.0,
    };
    let u_v = Vec3::new(0.0, 0.0, climb);
    GuidanceOutput {
        mode: Mode::Synchronize,
        velocity_cmd_enu: u_v,
        gamma_enu: -u_v,
        gamma_jacobian: Mat3::zeros(),
        carrier_velocity_enu: Vec3::zeros(),
        position_error_enu: Vec3::new(0.0, 0.0, height.filter(|h| h.is_finite()).unwrap_or(0.0)),
        sync_height_m: safe_height_m,
        mode_switches: 0,
        held: true,
        heading_enu_rad: params.heading_enu_rad,
        valid: true,
    }
}

/// The position hold without a usable estimate: u_v = 0 (no descent, no horizontal motion
/// commanded), mode synchronize, γ = 0, J = 0, v_t = 0; the position error is unknown (0) and
/// h_s is the supervisor's safe height.
pub fn hold_reference(params: &GuidanceParams, safe_height_m: f64) -> GuidanceOutput {
    GuidanceOutput {
        mode: Mode::Synchronize,
        velocity_cmd_enu: Vec3::zeros(),
        gamma_enu: Vec3::zeros(),
        gamma_jacobian: Mat3::zeros(),
        carrier_velocity_enu: Vec3::zeros(),
        position_error_enu: Vec3::zeros(),
        sync_height_m: safe_height_m,
        mode_switches: 0,
        held: true,
        heading_enu_rad: params.heading_enu_rad,
        valid: true,
    }
}

/// The Carrier position predicted from the estimate's stamp to `t_ns` at the estimated
/// velocity (the estimate is ≤ `carrier_estimate_max_age_s` older than the Follower state).
pub fn carrier_position_at(estimate: &CarrierEstimate, t_ns: u64) -> Vec3 {
    let dt_s = (t_ns as f64 - estimate.header.stamp_ns as f64) * 1e-9;
    estimate.position() + estimate.velocity() * dt_s
}

/// The sample of a guidance step: stamp = the Follower state's, origin = the estimate's.
pub fn to_message(out: &GuidanceOutput, stamp_ns: u64, origin_ns: u64) -> VelocityReference {
    let mode = match out.mode {
        Mode::Synchronize => GuidanceMode::Synchronize,
        Mode::Approach => GuidanceMode::Approach,
        Mode::Land => GuidanceMode::Land,
    };
    VelocityReference::new(
        Header::stamped(stamp_ns, origin_ns),
        mode,
        &out.velocity_cmd_enu,
        &out.gamma_enu,
        &out.gamma_jacobian,
        &out.carrier_velocity_enu,
        &out.position_error_enu,
        out.sync_height_m.max(0.0),
    )
}

/// The position layer with the supervisor's hold/abort applied, and the last known deck.
#[derive(Debug, Clone)]
pub struct GuidanceService {
    guidance: Guidance,
    /// Deck height (ENU z, m) and origin_ns of the last usable estimate.
    last_deck: Option<(f64, u64)>,
    aborting: bool,
    /// Capture (`origin_ns`) of the newest estimate a step has used, 0 before any.
    last_origin_ns: u64,
    /// Deck height (ENU z, m) of the last estimate with a marker fix (`Tracking`).
    last_fix_deck_z: Option<f64>,
    /// During a go-around (the supervisor's `Hold` in control): the deck height the climb is
    /// referred to, ENU z, m — the highest of the predicted deck and the last fixed deck seen
    /// since the go-around began. It only rises, so a deck climbing under the Follower lifts the
    /// reference and a prediction that sinks cannot lower it. `None` outside a go-around.
    go_around_deck_z: Option<f64>,
    /// `header.stamp_ns` of the newest estimate that declared the Carrier manoeuvring.
    last_manoeuvre_ns: Option<u64>,
}

impl GuidanceService {
    pub fn new(params: GuidanceParams) -> Self {
        Self {
            guidance: Guidance::new(params),
            last_deck: None,
            aborting: false,
            last_origin_ns: 0,
            last_fix_deck_z: None,
            go_around_deck_z: None,
            last_manoeuvre_ns: None,
        }
    }

    /// s from the newest manoeuvring estimate to `t_ns`: 0 while the estimator declares the
    /// Carrier manoeuvring (`estimate` manoeuvring), infinite if it never did.
    pub fn since_manoeuvre_s(&self, estimate: &CarrierEstimate, t_ns: u64) -> f64 {
        if estimate.is_manoeuvring() {
            return 0.0;
        }
        self.last_manoeuvre_ns
            .map_or(f64::INFINITY, |m| t_ns.saturating_sub(m) as f64 * 1e-9)
    }

    /// The deck height a go-around climbs over (see the field), `None` outside a go-around.
    pub fn go_around_deck_z(&self) -> Option<f64> {
        self.go_around_deck_z
    }

    /// Raises the go-around's deck reference to at least `deck_z` and the last fixed deck.
    fn raise_go_around_deck(&mut self, deck_z: f64) {
        let mut z = self.go_around_deck_z.unwrap_or(f64::NEG_INFINITY);
        for c in [Some(deck_z), self.last_fix_deck_z].into_iter().flatten() {
            if c.is_finite() {
                z = z.max(c);
            }
        }
        self.go_around_deck_z = z.is_finite().then_some(z);
    }

    /// Whether `estimate` carries a capture no step has used yet: guidance then steps at once,
    /// without waiting for its tick (the estimator publishes right after each fusion).
    pub fn is_new_capture(&self, estimate: &CarrierEstimate) -> bool {
        let origin = estimate.header.origin_ns;
        origin != 0 && origin != self.last_origin_ns
    }

    pub fn guidance(&self) -> &Guidance {
        &self.guidance
    }

    /// Whether the last published step was an abort.
    pub fn is_aborting(&self) -> bool {
        self.aborting
    }

    /// Remembers the deck height of a usable estimate (for the abort climb).
    pub fn note_estimate(&mut self, estimate: &CarrierEstimate) {
        if usable(estimate) {
            self.last_deck = Some((estimate.position_enu_m[2], estimate.header.origin_ns));
        }
        if estimate.status() == Some(CarrierStatus::Tracking)
            && estimate.position_enu_m[2].is_finite()
        {
            self.last_fix_deck_z = Some(estimate.position_enu_m[2]);
        }
        if usable(estimate) && estimate.is_manoeuvring() {
            let t = estimate.header.stamp_ns;
            self.last_manoeuvre_ns = Some(self.last_manoeuvre_ns.map_or(t, |m| m.max(t)));
        }
    }

    /// One tick: the reference to publish, if any. Inputs are the fresh ones (`None` = missing
    /// or stale).
    pub fn step(
        &mut self,
        command: Option<&SupervisorCommand>,
        follower: Option<&FollowerState>,
        estimate: Option<&CarrierEstimate>,
    ) -> (Decision, Option<VelocityReference>) {
        if let Some(e) = estimate {
            self.note_estimate(e);
            self.last_origin_ns = e.header.origin_ns;
        }
        let decision = decide(command, follower, estimate);
        let out = match (decision, command, follower) {
            (Decision::Track { hold }, Some(c), Some(f)) => {
                let e = estimate.expect("decide() tracks only with an estimate");
                if hold && !self.guidance.is_held() {
                    if c.state() == Some(SupervisorState::Hold) {
                        // the supervisor's hold in control: climb to its height (go-around)
                        self.guidance.hold_at_least(c.safe_height_m);
                    } else {
                        self.guidance.hold();
                    }
                } else if !hold && self.guidance.is_held() {
                    self.guidance.release();
                }
                self.aborting = false;
                let mut x_t = carrier_position_at(e, f.header.stamp_ns);
                let mut v_t = e.velocity();
                if hold && c.state() == Some(SupervisorState::Hold) {
                    // A go-around: refer the climb to a deck that never sinks (the highest of
                    // the prediction and the last fix so far) and never follow the predicted
                    // deck down, so a deck climbing under the Follower cannot meet it.
                    self.raise_go_around_deck(x_t.z);
                    if let Some(z) = self.go_around_deck_z {
                        x_t.z = z;
                    }
                    v_t.z = v_t.z.max(0.0);
                } else {
                    self.go_around_deck_z = None;
                }
                let std = e.position_std_m[0].max(e.position_std_m[1]);
                let since = self.since_manoeuvre_s(e, f.header.stamp_ns);
                let out = self
                    .guidance
                    .update_with_uncertainty(f.position(), x_t, v_t, std, since);
                // A non-finite input gives the law's neutral output: publish nothing then.
                out.valid
                    .then(|| to_message(&out, f.header.stamp_ns, e.header.origin_ns))
            }
            (Decision::HoldPosition(_), Some(c), Some(f)) => {
                if !self.guidance.is_held() {
                    // back to synchronize, no approach until the supervisor releases it
                    self.guidance.hold();
                }
                self.aborting = false;
                let out = match self.last_deck {
                    // A hold (go-around) after the estimate went unusable: climb straight up
                    // to the hold's height above the highest deck known (the last usable
                    // estimate, the last fix, the go-around's reference), as the abort climb does.
                    Some((deck_z, _)) if c.state() == Some(SupervisorState::Hold) => {
                        self.raise_go_around_deck(deck_z);
                        abort_reference(
                            self.guidance.params(),
                            f.position_enu_m[2],
                            self.go_around_deck_z.or(Some(deck_z)),
                            c.safe_height_m,
                        )
                    }
                    _ => hold_reference(self.guidance.params(), c.safe_height_m),
                };
                Some(to_message(&out, f.header.stamp_ns, 0))
            }
            (Decision::Rendezvous, Some(_), Some(f)) => {
                let e = estimate.expect("decide() flies the rendezvous only with an estimate");
                if !self.guidance.is_held() {
                    // no approach until the marker is tracked and the supervisor releases it
                    self.guidance.hold();
                }
                self.aborting = false;
                let x_t = carrier_position_at(e, f.header.stamp_ns);
                let out = self.guidance.rendezvous(f.position(), x_t, e.velocity());
                out.valid.then(|| to_message(&out, f.header.stamp_ns, 0))
            }
            (Decision::Abort, Some(c), Some(f)) => {
                if !self.aborting && !self.guidance.is_held() {
                    // back to synchronize, no approach until released
                    self.guidance.hold();
                }
                self.aborting = true;
                // over the highest deck known: a go-around's reference may be above the last one
                let deck_z = match (self.last_deck.map(|(z, _)| z), self.go_around_deck_z) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    (a, b) => a.or(b),
                };
                let out = abort_reference(
                    self.guidance.params(),
                    f.position_enu_m[2],
                    deck_z,
                    c.safe_height_m,
                );
                let origin = self.last_deck.map_or(0, |(_, o)| o);
                Some(to_message(&out, f.header.stamp_ns, origin))
            }
            _ => None,
        };
        (decision, out.filter(|m| m.validate().is_ok()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::Quat;

    const MS: u64 = 1_000_000;

    fn command(state: SupervisorState, hold: bool, abort: bool) -> SupervisorCommand {
        SupervisorCommand::new(Header::stamped(100 * MS, 0), state, true, hold, abort, 1.5)
    }

    fn follower(stamp_ns: u64, position: Vec3) -> FollowerState {
        FollowerState::new(
            Header::stamped(stamp_ns, 0),
            &position,
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::zeros(),
        )
    }

    fn estimate(stamp_ns: u64, status: CarrierStatus, position: Vec3, v: Vec3) -> CarrierEstimate {
        CarrierEstimate::new(
            Header::stamped(stamp_ns, stamp_ns - 40 * MS),
            status,
            &position,
            &v,
            &Vec3::repeat(0.01),
            &Vec3::repeat(0.01),
            0.04,
            10,
            0,
        )
    }

    #[test]
    fn a_telemetry_estimate_flies_the_rendezvous_under_a_hold_and_never_approaches() {
        // GIVEN the supervisor holding (acquiring) and a telemetry estimate 7 m east
        let mut g = GuidanceService::new(GuidanceParams::default());
        let h_r = GuidanceParams::default().rendezvous_height_m;
        let c = command(SupervisorState::Hold, true, false);
        let carrier = Vec3::new(7.0, 0.0, 1.0);
        for k in 0..3u64 {
            let t = (200 + k * 20) * MS;
            let e = estimate(t, CarrierStatus::Telemetry, carrier, Vec3::zeros());
            assert_eq!(
                decide(Some(&c), None, Some(&e)),
                Decision::Silent(Silence::NoFollowerState)
            );
            let f = follower(t, Vec3::new(0.0, 0.0, 2.5));
            let (d, r) = g.step(Some(&c), Some(&f), Some(&e));
            // THEN rendezvous: towards the Carrier, climbing to h_r above it, synchronize
            assert_eq!(d, Decision::Rendezvous);
            let r = r.expect("a reference");
            assert_eq!(r.mode(), Some(GuidanceMode::Synchronize));
            assert!(r.velocity_ref_enu_m_s[0] > 1.0 && r.velocity_ref_enu_m_s[2] > 0.0);
            assert_eq!(r.hold_height_m, h_r);
        }
        // AND right over it, below h_r, with the supervisor releasing the hold: no approach
        let c = command(SupervisorState::Offboard, false, false);
        let t = 400 * MS;
        let e = estimate(t, CarrierStatus::Telemetry, carrier, Vec3::zeros());
        let f = follower(t, carrier + Vec3::new(0.0, 0.0, 1.0));
        let (d, r) = g.step(Some(&c), Some(&f), Some(&e));
        assert_eq!(d, Decision::Rendezvous);
        assert!(
            r.unwrap().velocity_ref_enu_m_s[2] > 0.0,
            "climbs back to h_r"
        );
        assert_eq!(g.guidance().mode(), remora_guidance::Mode::Synchronize);
        // AND an abort still wins
        let a = command(SupervisorState::Abort, true, true);
        assert_eq!(decide(Some(&a), Some(&f), Some(&e)), Decision::Abort);
    }

    #[test]
    fn latest_is_fresh_only_within_its_age() {
        let mut l = Latest::<u32>::new(10 * MS);
        assert!(l.fresh(0).is_none());
        l.set(7, 100 * MS);
        assert_eq!(l.fresh(110 * MS), Some(&7));
        assert!(l.fresh(111 * MS).is_none());
    }

    #[test]
    fn publishes_only_when_commanded_with_fresh_state_and_usable_estimate() {
        let f = follower(100 * MS, Vec3::new(0.0, 0.0, 2.0));
        let e = estimate(
            100 * MS,
            CarrierStatus::Tracking,
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let off = command(SupervisorState::Offboard, false, false);
        // GIVEN no supervisor command THEN silence, whatever else is fresh
        assert_eq!(
            decide(None, Some(&f), Some(&e)),
            Decision::Silent(Silence::NoCommand)
        );
        // GIVEN an idle or handed-back supervisor THEN silence
        for s in [SupervisorState::Idle, SupervisorState::HandBack] {
            assert_eq!(
                decide(Some(&command(s, false, false)), Some(&f), Some(&e)),
                Decision::Silent(Silence::NotCommanded)
            );
        }
        assert_eq!(
            decide(Some(&off), None, Some(&e)),
            Decision::Silent(Silence::NoFollowerState)
        );
        // GIVEN no usable estimate THEN hold position
        assert_eq!(
            decide(Some(&off), Some(&f), None),
            Decision::HoldPosition(NoEstimate::Missing)
        );
        for s in [CarrierStatus::Initializing, CarrierStatus::Lost] {
            let e = estimate(100 * MS, s, Vec3::zeros(), Vec3::zeros());
            assert_eq!(
                decide(Some(&off), Some(&f), Some(&e)),
                Decision::HoldPosition(NoEstimate::Unusable)
            );
        }
        let coasting = estimate(
            100 * MS,
            CarrierStatus::Coasting,
            Vec3::zeros(),
            Vec3::zeros(),
        );
        for s in [SupervisorState::Standby, SupervisorState::Offboard] {
            assert_eq!(
                decide(Some(&command(s, false, false)), Some(&f), Some(&coasting)),
                Decision::Track { hold: false }
            );
        }
        // hold by flag or by state
        assert_eq!(
            decide(
                Some(&command(SupervisorState::Offboard, true, false)),
                Some(&f),
                Some(&e)
            ),
            Decision::Track { hold: true }
        );
        assert_eq!(
            decide(
                Some(&command(SupervisorState::Hold, false, false)),
                Some(&f),
                Some(&e)
            ),
            Decision::Track { hold: true }
        );
        // abort by state or by flag, with a lost estimate or none at all
        let lost = estimate(100 * MS, CarrierStatus::Lost, Vec3::zeros(), Vec3::zeros());
        assert_eq!(
            decide(
                Some(&command(SupervisorState::Abort, false, false)),
                Some(&f),
                None
            ),
            Decision::Abort
        );
        assert_eq!(
            decide(
                Some(&command(SupervisorState::Offboard, false, true)),
                Some(&f),
                Some(&lost)
            ),
            Decision::Abort
        );
        // but never without a Follower state
        assert_eq!(
            decide(
                Some(&command(SupervisorState::Abort, false, true)),
                None,
                None
            ),
            Decision::Silent(Silence::NoFollowerState)
        );
    }

    #[test]
    fn abort_climbs_until_safe_height_above_the_last_deck_then_holds() {
        let p = GuidanceParams::default();
        // GIVEN the deck last seen at z = 1 m, safe height 1.5 m
        // WHEN the Follower is 0.4 m above it THEN climb at min(v_s, 0.5)
        let out = abort_reference(&p, 1.4, Some(1.0), 1.5);
        assert_eq!(out.velocity_cmd_enu, Vec3::new(0.0, 0.0, 0.5));
        assert_eq!(out.gamma_enu, -out.velocity_cmd_enu);
        assert_eq!(out.gamma_jacobian, Mat3::zeros());
        assert_eq!(out.carrier_velocity_enu, Vec3::zeros());
        assert_eq!(out.mode, Mode::Synchronize);
        assert!((out.position_error_enu.z - 0.4).abs() < 1e-12);
        // AND a slower v_s bounds the climb
        let slow = GuidanceParams {
            v_s: 0.2,
            ..GuidanceParams::default()
        };
        assert_eq!(
            abort_reference(&slow, 1.4, Some(1.0), 1.5)
                .velocity_cmd_enu
                .z,
            0.2
        );
        // WHEN at or above the safe height THEN hold: u_v = 0
        for z in [2.5, 3.0] {
            let out = abort_reference(&p, z, Some(1.0), 1.5);
            assert_eq!(out.velocity_cmd_enu, Vec3::zeros());
            assert_eq!(out.gamma_enu, Vec3::zeros());
        }
        // WHEN no deck was ever seen THEN hold
        assert_eq!(
            abort_reference(&p, 0.5, None, 1.5).velocity_cmd_enu,
            Vec3::zeros()
        );
        // AND the sample is valid
        assert!(to_message(&out, 5, 3).validate().is_ok());
    }

    #[test]
    fn without_a_usable_estimate_it_holds_position_and_never_descends() {
        let mut s = GuidanceService::new(GuidanceParams::default());
        let f = follower(100 * MS, Vec3::new(1.0, 0.0, 3.0));
        let init = estimate(
            100 * MS,
            CarrierStatus::Initializing,
            Vec3::zeros(),
            Vec3::zeros(),
        );
        // GIVEN the acquisition (supervisor Hold, the estimator initializing: no marker yet)
        for (state, e) in [
            (SupervisorState::Hold, Some(&init)),
            (SupervisorState::Standby, None),
            (SupervisorState::Offboard, Some(&init)),
        ] {
            let (d, msg) = s.step(Some(&command(state, true, false)), Some(&f), e);
            assert!(matches!(d, Decision::HoldPosition(_)), "{d:?}");
            // THEN u_v = 0: no descent, no motion, a valid sample without an origin
            let msg = msg.expect("a hold reference");
            assert!(msg.validate().is_ok());
            assert_eq!(msg.velocity_ref(), Vec3::zeros());
            assert_eq!(msg.gamma(), Vec3::zeros());
            assert_eq!(msg.mode(), Some(GuidanceMode::Synchronize));
            assert_eq!(msg.header.stamp_ns, f.header.stamp_ns);
            assert_eq!(msg.header.origin_ns, 0);
            assert!(s.guidance().is_held());
        }
        // WHEN the marker is acquired THEN it steers by the estimate again
        let e = estimate(
            100 * MS,
            CarrierStatus::Tracking,
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::zeros(),
        );
        let (d, msg) = s.step(
            Some(&command(SupervisorState::Offboard, false, false)),
            Some(&f),
            Some(&e),
        );
        assert_eq!(d, Decision::Track { hold: false });
        assert!(msg.unwrap().velocity_ref().x < 0.0);
    }

    #[test]
    fn a_go_around_climbs_to_the_hold_height_with_or_without_an_estimate() {
        let mut s = GuidanceService::new(GuidanceParams::default());
        // GIVEN approaching 0.3 m above a deck at z = 1 m
        let f = follower(100 * MS, Vec3::new(0.0, 0.0, 1.3));
        let e = estimate(
            100 * MS,
            CarrierStatus::Coasting,
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::zeros(),
        );
        let go_around = |stamp| {
            SupervisorCommand::new(
                Header::stamped(stamp, 0),
                SupervisorState::Hold,
                true,
                true,
                false,
                1.0,
            )
        };
        s.step(
            Some(&command(SupervisorState::Offboard, false, false)),
            Some(&f),
            Some(&e),
        );
        // WHEN the supervisor holds at 1.0 m (a go-around) on a coasting estimate
        let (d, msg) = s.step(Some(&go_around(100 * MS)), Some(&f), Some(&e));
        assert_eq!(d, Decision::Track { hold: true });
        // THEN h_s = 1.0 m and the law climbs
        assert_eq!(s.guidance().sync_height_m(), 1.0);
        assert!(msg.unwrap().velocity_ref().z > 0.0);
        // WHEN the estimate is lost THEN it still climbs over the last known deck
        let lost = estimate(
            120 * MS,
            CarrierStatus::Lost,
            Vec3::new(5.0, 0.0, 3.0),
            Vec3::zeros(),
        );
        let f = follower(120 * MS, Vec3::new(0.0, 0.0, 1.5));
        let (d, msg) = s.step(Some(&go_around(120 * MS)), Some(&f), Some(&lost));
        assert!(matches!(d, Decision::HoldPosition(_)));
        let v = msg.unwrap().velocity_ref();
        assert!(v.z > 0.0 && v.x == 0.0 && v.y == 0.0, "{v:?}");
        // AND stops at the hold height
        let f = follower(140 * MS, Vec3::new(0.0, 0.0, 2.05));
        let (_, msg) = s.step(Some(&go_around(140 * MS)), Some(&f), Some(&lost));
        assert_eq!(msg.unwrap().velocity_ref(), Vec3::zeros());
        // AND a hold of a Standby supervisor keeps the height reached (no climb)
        let mut s = GuidanceService::new(GuidanceParams::default());
        let f = follower(100 * MS, Vec3::new(0.0, 0.0, 1.8));
        s.step(
            Some(&command(SupervisorState::Offboard, false, false)),
            Some(&f),
            Some(&e),
        );
        s.step(
            Some(&command(SupervisorState::Standby, true, false)),
            Some(&f),
            Some(&e),
        );
        assert!((s.guidance().sync_height_m() - 0.8).abs() < 1e-9);
    }

    #[test]
    fn a_deck_climbing_under_a_go_around_lifts_the_commanded_height() {
        let mut s = GuidanceService::new(GuidanceParams::default());
        let go_around = command(SupervisorState::Hold, true, false);
        let vz = |msg: Option<VelocityReference>| msg.expect("a reference").velocity_ref().z;
        // GIVEN landing 0.2 m above a deck fixed at z = 1.0 m
        let fix = estimate(100 * MS, CarrierStatus::Tracking, Vec3::z(), Vec3::zeros());
        let f = follower(100 * MS, Vec3::new(0.0, 0.0, 1.2));
        s.step(
            Some(&command(SupervisorState::Offboard, false, false)),
            Some(&f),
            Some(&fix),
        );
        // WHEN the marker is lost and the go-around begins on a prediction that sinks
        let sinking = Vec3::new(0.0, 0.0, -0.5);
        let e = estimate(
            120 * MS,
            CarrierStatus::Coasting,
            Vec3::new(0.0, 0.0, 0.9),
            sinking,
        );
        let f = follower(120 * MS, Vec3::new(0.0, 0.0, 1.2));
        let (d, msg) = s.step(Some(&go_around), Some(&f), Some(&e));
        assert_eq!(d, Decision::Track { hold: true });
        // THEN it climbs over the last fixed deck, not the sinking prediction
        assert_eq!(s.go_around_deck_z(), Some(1.0));
        let climb_over_fix = vz(msg);
        assert!(climb_over_fix > 0.0, "{climb_over_fix}");
        // WHEN a fix shows the deck has climbed to 1.15 m (under the Follower)
        let e = estimate(
            140 * MS,
            CarrierStatus::Tracking,
            Vec3::new(0.0, 0.0, 1.15),
            Vec3::new(0.0, 0.0, 0.3),
        );
        let (_, msg) = s.step(Some(&go_around), Some(&f), Some(&e));
        // THEN the reference rises with it and the climb is faster
        assert_eq!(s.go_around_deck_z(), Some(1.15));
        let climb_over_climbing_deck = vz(msg);
        assert!(
            climb_over_climbing_deck > climb_over_fix,
            "{climb_over_climbing_deck} vs {climb_over_fix}"
        );
        // WHEN the prediction sinks again, THEN the reference stays and it never descends
        for k in 0..5u64 {
            let t = (160 + 20 * k) * MS;
            let e = estimate(
                t,
                CarrierStatus::Coasting,
                Vec3::new(0.0, 0.0, 0.8),
                sinking,
            );
            let f = follower(t, Vec3::new(0.0, 0.0, 1.2 + 0.1 * k as f64));
            let (d, msg) = s.step(Some(&go_around), Some(&f), Some(&e));
            assert_eq!(s.go_around_deck_z(), Some(1.15), "{d:?}");
            assert!(vz(msg) > 0.0, "k = {k}: {d:?}");
        }
        // AND an estimate lost: the straight climb refers to that same deck
        let lost = estimate(300 * MS, CarrierStatus::Lost, Vec3::zeros(), Vec3::zeros());
        let f = follower(300 * MS, Vec3::new(0.0, 0.0, 1.2 + 1.0));
        let (_, msg) = s.step(Some(&go_around), Some(&f), Some(&lost));
        let msg = msg.expect("a reference");
        assert!(
            msg.velocity_ref().z > 0.0,
            "1.05 m above 1.15 m, below 1.5 m"
        );
        // AND released, the landing refers to the estimate again
        let (_, _) = s.step(
            Some(&command(SupervisorState::Offboard, false, false)),
            Some(&f),
            Some(&fix),
        );
        assert_eq!(s.go_around_deck_z(), None);
    }

    #[test]
    fn tracks_with_the_law_carries_origin_and_stamps_from_the_state() {
        let mut s = GuidanceService::new(GuidanceParams::default());
        let f = follower(100 * MS, Vec3::new(1.0, 0.0, 3.0));
        let e = estimate(
            95 * MS,
            CarrierStatus::Tracking,
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::x(),
        );
        let c = command(SupervisorState::Offboard, false, false);
        assert!(s.is_new_capture(&e));
        let (d, msg) = s.step(Some(&c), Some(&f), Some(&e));
        assert!(!s.is_new_capture(&e), "a step used that capture");
        assert_eq!(d, Decision::Track { hold: false });
        let msg = msg.unwrap();
        assert_eq!(msg.header.stamp_ns, 100 * MS);
        assert_eq!(msg.header.origin_ns, e.header.origin_ns);
        assert_eq!(msg.mode(), Some(GuidanceMode::Synchronize));
        // e_p with the Carrier predicted 5 ms ahead at 1 m/s east
        assert!((msg.position_error().x - (1.0 - 0.005)).abs() < 1e-9);
        // the law: towards the deck (west) and down to h_s
        assert!(msg.velocity_ref().x < 1.0 && msg.velocity_ref().z < 0.0);
        // WHEN the supervisor holds THEN the automaton is held, and released afterwards
        let hold = command(SupervisorState::Offboard, true, false);
        s.step(Some(&hold), Some(&f), Some(&e));
        assert!(s.guidance().is_held());
        s.step(Some(&c), Some(&f), Some(&e));
        assert!(!s.guidance().is_held());
        // WHEN it aborts without an estimate THEN climb from the last known deck (z = 1 m)
        let low = follower(200 * MS, Vec3::new(1.0, 0.0, 1.3));
        let abort = command(SupervisorState::Abort, false, true);
        let (d, msg) = s.step(Some(&abort), Some(&low), None);
        assert_eq!(d, Decision::Abort);
        let msg = msg.unwrap();
        assert_eq!(msg.velocity_ref(), Vec3::new(0.0, 0.0, 0.5));
        assert_eq!(msg.header.origin_ns, e.header.origin_ns);
        assert!(s.is_aborting());
        // WHEN the command goes stale THEN silence
        let (d, msg) = s.step(None, Some(&low), None);
        assert_eq!(d, Decision::Silent(Silence::NoCommand));
        assert!(msg.is_none());
    }

    #[test]
    fn the_service_measures_the_time_since_the_last_manoeuvring_estimate() {
        let p = GuidanceParams::default();
        let h_p = p.manoeuvre_pause_height_m;
        let mut s = GuidanceService::new(p.clone());
        let deck = Vec3::new(0.0, 0.0, 1.0);
        let quiet = |t| estimate(t, CarrierStatus::Tracking, deck, Vec3::zeros());
        let turning = |t| quiet(t).with_manoeuvre(8.0, 30.0, true);
        let go = command(SupervisorState::Offboard, false, false);
        // GIVEN never a manoeuvre: infinite
        assert_eq!(
            s.since_manoeuvre_s(&quiet(100 * MS), 100 * MS),
            f64::INFINITY
        );
        // WHEN an estimate declares one THEN 0, and then the time since it
        let f = follower(200 * MS, deck + Vec3::new(0.0, 0.0, h_p + 0.3));
        s.step(Some(&go), Some(&f), Some(&turning(200 * MS)));
        assert_eq!(s.since_manoeuvre_s(&turning(200 * MS), 200 * MS), 0.0);
        assert!((s.since_manoeuvre_s(&quiet(700 * MS), 700 * MS) - 0.5).abs() < 1e-9);
        // AND in approach over the deck, the Carrier quiet for longer than the window but not
        // the memory: the final stretch waits at the pause height (a climb from below it)
        let t = 200 * MS + ((p.manoeuvre_window_s + 0.5) * 1e9) as u64;
        let f = follower(t, deck + Vec3::new(0.0, 0.0, h_p - 0.05));
        let (_, msg) = s.step(Some(&go), Some(&f), Some(&quiet(t)));
        let msg = msg.unwrap();
        assert_eq!(msg.mode(), Some(GuidanceMode::Synchronize));
        assert!(msg.velocity_ref().z > 0.0 && msg.hold_height_m == h_p);
        // AND a new manoeuvre that ends starts the window: approach again from the pause height
        let t2 = t + 100 * MS;
        let f = follower(t2, deck + Vec3::new(0.0, 0.0, h_p));
        s.step(Some(&go), Some(&f), Some(&turning(t2)));
        let t3 = t2 + 300 * MS;
        let f = follower(t3, deck + Vec3::new(0.0, 0.0, h_p));
        let (_, msg) = s.step(Some(&go), Some(&f), Some(&quiet(t3)));
        assert_eq!(msg.unwrap().mode(), Some(GuidanceMode::Approach));
        assert!(s.guidance().in_final_stretch());
    }
}
