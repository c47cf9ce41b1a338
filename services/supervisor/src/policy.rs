//! The flight policy: what remora asks of the autopilot and of guidance, from what it sees.
//! Pure: time and observations in, a decision out.

use remora_config::SupervisorParams;
use remora_msgs::{Header, SupervisorCommand, SupervisorState};

/// The Carrier estimator's status as the policy needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Track {
    Initializing,
    Tracking,
    Coasting,
    Lost,
    /// No marker track; the Carrier from its telemetry alone (guidance's rendezvous).
    Telemetry,
}

/// A fresh Carrier estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateView {
    pub status: Track,
    /// s since the capture of the last accepted marker measurement.
    pub measurement_age_s: f64,
    /// m, ENU: the estimated deck height.
    pub deck_height_m: f64,
    /// m: the larger of the two horizontal standard deviations of the estimated deck position
    /// (predicted to the estimate's time, so it grows while the marker is unseen); infinite if
    /// unknown.
    pub horizontal_std_m: f64,
}

impl EstimateView {
    /// Whether the estimate still grants a blind descent: 3σ of the predicted horizontal deck
    /// position within `limit_m` (`supervisor.blind_error_limit_m`).
    pub fn grants_blind_descent(&self, limit_m: f64) -> bool {
        3.0 * self.horizontal_std_m <= limit_m
    }
}

/// A fresh autopilot status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotView {
    pub offboard_active: bool,
    pub armed: bool,
    pub landed: bool,
}

/// What the policy sees at one tick. `None` = that stream is not fresh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observations {
    /// s, monotonic.
    pub now_s: f64,
    /// Every process of the graph is ready (first sample out).
    pub graph_ready: bool,
    pub estimate: Option<EstimateView>,
    /// m, ENU: the Follower's height.
    pub follower_height_m: Option<f64>,
    /// m: horizontal distance from the Follower to the estimated deck (fresh state and
    /// estimate, whatever its status), for the rendezvous arrival.
    pub carrier_horizontal_distance_m: Option<f64>,
    pub autopilot: Option<AutopilotView>,
    /// Guidance reports land mode.
    pub landing: bool,
    /// A flight-critical process is down for good (restart limit reached).
    pub process_lost: bool,
}

/// Where the flight is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the graph.
    Idle,
    /// Setpoints streaming, offboard requested, not yet engaged.
    Engaging,
    /// remora in control, holding position (no descent) until the marker is first acquired
    /// (an estimate tracking), at most `acquire_timeout_s`; with the Carrier's telemetry,
    /// guidance flies the rendezvous meanwhile, and the timeout counts from the arrival
    /// (within `rendezvous_arrival_radius_m`), the flight there bounded by
    /// `rendezvous_timeout_s`.
    Acquiring,
    /// remora in control, landing.
    InControl,
    /// remora in control, no descent (the marker unseen past `marker_hold_s` and the blind
    /// budget run out): guidance climbs at a bounded rate to `go_around_height_m` above the
    /// predicted deck (or stays higher), tracking the predicted Carrier in the plane, and the
    /// landing resumes once the marker is seen again. Entered below `go_around_height_m` it is
    /// a go-around, counted and bounded by `max_go_arounds`; every hold is bounded by
    /// `marker_abort_s` from the last marker capture.
    Holding,
    /// Climbing to the safe height before handing back.
    Aborting,
    /// Land mode reached; waiting for the disarm.
    Landing,
    /// Touched down and disarmed. Terminal.
    Landed,
    /// Control handed back to the autopilot (position hold). Terminal.
    HandedBack,
}

/// Why the flight left the nominal path (for the log and the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    MarkerLost,
    /// The marker was not acquired within `acquire_timeout_s` of offboard engaging (with
    /// telemetry: of the rendezvous arrival).
    NotAcquired,
    /// With telemetry, the Follower did not arrive over the Carrier within
    /// `rendezvous_timeout_s` of offboard engaging.
    RendezvousTimeout,
    /// The Carrier's telemetry was lost before the marker was acquired (held
    /// `telemetry_hold_s`, then handed back).
    TelemetryLost,
    OffboardRefused,
    AutopilotLeftOffboard,
    ProcessLost,
    AbortClimbDone,
    AbortClimbTimeout,
    /// The supervisor was stopped (Ctrl-C, end of a run) while in control.
    Shutdown,
}

impl Reason {
    /// The reason's name in reports (`outcome_reasons`), snake_case.
    pub fn name(self) -> &'static str {
        match self {
            Reason::MarkerLost => "marker_lost",
            Reason::NotAcquired => "not_acquired",
            Reason::RendezvousTimeout => "rendezvous_timeout",
            Reason::TelemetryLost => "telemetry_lost",
            Reason::OffboardRefused => "offboard_refused",
            Reason::AutopilotLeftOffboard => "autopilot_left_offboard",
            Reason::ProcessLost => "process_lost",
            Reason::AbortClimbDone => "abort_climb_done",
            Reason::AbortClimbTimeout => "abort_climb_timeout",
            Reason::Shutdown => "shutdown",
        }
    }
}

/// The decision of one tick: what SupervisorCommand carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub state: SupervisorState,
    pub request_offboard: bool,
    pub hold_descent: bool,
    pub abort: bool,
    /// m above the deck: in a hold in control, the height guidance climbs to
    /// (`go_around_height_m`); otherwise the abort climb's (`safe_height_m`).
    pub safe_height_m: f64,
}

impl Decision {
    /// The SupervisorCommand sample that carries this decision, stamped `stamp_ns`.
    pub fn command(&self, stamp_ns: u64) -> SupervisorCommand {
        SupervisorCommand::new(
            Header::stamped(stamp_ns, 0),
            self.state,
            self.request_offboard,
            self.hold_descent,
            self.abort,
            self.safe_height_m,
        )
    }
}

/// How long offboard may take to engage once requested, s.
pub const ENGAGE_TIMEOUT_S: f64 = 10.0;
/// Longest abort climb before handing back anyway, s.
pub const ABORT_CLIMB_TIMEOUT_S: f64 = 10.0;
/// The abort climb is done this close below the safe height, m.
pub const ABORT_HEIGHT_TOLERANCE_M: f64 = 0.1;

/// The policy's state.
#[derive(Debug, Clone)]
pub struct Policy {
    params: SupervisorParams,
    phase: Phase,
    since_s: f64,
    reason: Option<Reason>,
    /// Monotonic time (s) of the last marker capture seen through the estimate.
    last_capture_s: Option<f64>,
    last_deck_height_m: Option<f64>,
    holds: u32,
    /// Holds entered below `go_around_height_m` (go-arounds).
    go_arounds: u32,
    /// When the marker became expected, s: offboard requested, then the acquisition.
    engaged_s: Option<f64>,
    /// An estimate was seen tracking (the marker acquired) since the start.
    acquired: bool,
    /// While acquiring: when a telemetry estimate was last seen, s.
    telemetry_last_s: Option<f64>,
    /// While acquiring: when the Follower first came within `rendezvous_arrival_radius_m` of
    /// the telemetry's Carrier, s.
    arrived_s: Option<f64>,
}

impl Policy {
    pub fn new(params: SupervisorParams) -> Self {
        Self {
            params,
            phase: Phase::Idle,
            since_s: 0.0,
            reason: None,
            last_capture_s: None,
            last_deck_height_m: None,
            holds: 0,
            go_arounds: 0,
            engaged_s: None,
            acquired: false,
            telemetry_last_s: None,
            arrived_s: None,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn reason(&self) -> Option<Reason> {
        self.reason
    }

    /// Number of times a hold was entered.
    pub fn holds(&self) -> u32 {
        self.holds
    }

    /// Number of go-arounds flown (holds entered below `go_around_height_m`).
    pub fn go_arounds(&self) -> u32 {
        self.go_arounds
    }

    /// When the Follower arrived over the telemetry's Carrier (rendezvous), s.
    pub fn rendezvous_arrival_s(&self) -> Option<f64> {
        self.arrived_s
    }

    /// The last deck height seen, m ENU.
    pub fn last_deck_height_m(&self) -> Option<f64> {
        self.last_deck_height_m
    }

    /// True once the flight has ended (landed or handed back).
    pub fn finished(&self) -> bool {
        matches!(self.phase, Phase::Landed | Phase::HandedBack)
    }

    fn enter(&mut self, phase: Phase, now_s: f64) {
        if phase == Phase::Holding && self.phase != Phase::Holding {
            self.holds += 1;
        }
        self.phase = phase;
        self.since_s = now_s;
    }

    /// Hands control back now (shutdown), unless the flight already ended.
    pub fn shut_down(&mut self, now_s: f64) {
        if !self.finished() {
            self.hand_back(Reason::Shutdown, now_s);
        }
    }

    fn hand_back(&mut self, reason: Reason, now_s: f64) {
        self.reason.get_or_insert(reason);
        self.enter(Phase::HandedBack, now_s);
    }

    fn abort(&mut self, reason: Reason, now_s: f64) {
        self.reason.get_or_insert(reason);
        self.enter(Phase::Aborting, now_s);
    }

    /// Seconds since the last marker capture, or since offboard was requested if none was seen
    /// since (the marker is expected from the start of the landing).
    fn marker_age_s(&self, now_s: f64) -> f64 {
        let since = match (self.last_capture_s, self.engaged_s) {
            (Some(c), Some(e)) => c.max(e),
            (Some(c), None) => c,
            (None, Some(e)) => e,
            (None, None) => return f64::INFINITY,
        };
        (now_s - since).max(0.0)
    }

    /// One tick.
    pub fn step(&mut self, o: &Observations) -> Decision {
        let now = o.now_s;
        if let Some(e) = o.estimate {
            // A telemetry estimate carries no marker capture and no deck height to trust.
            let marker = !matches!(e.status, Track::Initializing | Track::Telemetry);
            if e.measurement_age_s.is_finite() && marker || e.status == Track::Tracking {
                let capture = now - e.measurement_age_s.max(0.0);
                self.last_capture_s = Some(self.last_capture_s.map_or(capture, |t| t.max(capture)));
            }
            if e.deck_height_m.is_finite() && marker {
                self.last_deck_height_m = Some(e.deck_height_m);
            }
        }
        let tracking = matches!(o.estimate.map(|e| e.status), Some(Track::Tracking));
        let marker_age = self.marker_age_s(now);
        let height_above_deck = match (o.follower_height_m, self.last_deck_height_m) {
            (Some(f), Some(d)) => Some(f - d),
            _ => None,
        };
        let in_offboard = o.autopilot.map(|a| a.offboard_active);
        let estimate_lost = matches!(o.estimate.map(|e| e.status), Some(Track::Lost));
        let p = &self.params;

        match self.phase {
            Phase::Idle => {
                if o.graph_ready {
                    self.engaged_s = Some(now);
                    self.enter(Phase::Engaging, now);
                }
            }
            Phase::Engaging => {
                if in_offboard == Some(true) {
                    if tracking || self.acquired {
                        self.acquired = true;
                        self.enter(Phase::InControl, now);
                    } else {
                        self.enter(Phase::Acquiring, now);
                    }
                } else if now - self.since_s > ENGAGE_TIMEOUT_S {
                    self.hand_back(Reason::OffboardRefused, now);
                }
            }
            Phase::Acquiring => {
                if o.process_lost {
                    self.abort(Reason::ProcessLost, now);
                } else if in_offboard == Some(false) {
                    self.hand_back(Reason::AutopilotLeftOffboard, now);
                } else if tracking {
                    // the marker is expected from now on
                    self.acquired = true;
                    self.engaged_s = Some(now);
                    self.enter(Phase::InControl, now);
                } else {
                    self.acquiring_without_marker(o, now);
                }
            }
            Phase::InControl | Phase::Holding => {
                if o.landing {
                    self.enter(Phase::Landing, now);
                } else if o.process_lost {
                    self.abort(Reason::ProcessLost, now);
                } else if in_offboard == Some(false) {
                    self.hand_back(Reason::AutopilotLeftOffboard, now);
                } else if marker_age > p.marker_abort_s
                    || estimate_lost && self.phase == Phase::InControl
                {
                    // Descending with the estimate declared lost (estimator.lost_after_s):
                    // abort at once. In a hold guidance climbs over the last known deck
                    // without an estimate, so the go-around runs to marker_abort_s.
                    self.abort(Reason::MarkerLost, now);
                } else {
                    // Unseen past marker_hold_s: descend on the prediction while its uncertainty
                    // grants it (Remark 9's blind descent), else hold: climb back to where
                    // the marker is seen again (a go-around when below go_around_height_m).
                    let budget = o
                        .estimate
                        .is_some_and(|e| e.grants_blind_descent(p.blind_error_limit_m));
                    let hold = marker_age > p.marker_hold_s && !budget;
                    let go_around = hold
                        && self.phase == Phase::InControl
                        && height_above_deck
                            .is_none_or(|h| h < p.go_around_height_m - ABORT_HEIGHT_TOLERANCE_M);
                    if go_around && self.go_arounds >= p.max_go_arounds {
                        self.abort(Reason::MarkerLost, now);
                    } else {
                        if go_around {
                            self.go_arounds += 1;
                        }
                        let next = if hold {
                            Phase::Holding
                        } else {
                            Phase::InControl
                        };
                        if next != self.phase {
                            self.enter(next, now);
                        }
                    }
                }
            }
            Phase::Aborting => {
                let climbed = height_above_deck
                    .is_some_and(|h| h >= p.safe_height_m - ABORT_HEIGHT_TOLERANCE_M);
                if in_offboard == Some(false) {
                    self.enter(Phase::HandedBack, now);
                } else if climbed {
                    self.reason = self.reason.or(Some(Reason::AbortClimbDone));
                    self.enter(Phase::HandedBack, now);
                } else if now - self.since_s > ABORT_CLIMB_TIMEOUT_S {
                    self.reason = self.reason.or(Some(Reason::AbortClimbTimeout));
                    self.enter(Phase::HandedBack, now);
                }
            }
            Phase::Landing => {
                if let Some(a) = o.autopilot
                    && (!a.armed || a.landed)
                {
                    self.enter(Phase::Landed, now);
                }
            }
            Phase::Landed | Phase::HandedBack => {}
        }
        self.decision()
    }

    /// Acquiring, the marker not tracked: the timeouts, with or without telemetry.
    fn acquiring_without_marker(&mut self, o: &Observations, now: f64) {
        let p = &self.params;
        let telemetry = matches!(o.estimate.map(|e| e.status), Some(Track::Telemetry));
        if telemetry {
            self.telemetry_last_s = Some(now);
            let near = o
                .carrier_horizontal_distance_m
                .is_some_and(|d| d <= p.rendezvous_arrival_radius_m);
            if near && self.arrived_s.is_none() {
                self.arrived_s = Some(now);
            }
        }
        let reason = match (self.telemetry_last_s, self.arrived_s) {
            // no telemetry ever: the marker is expected from offboard engaging
            (None, _) => (now - self.since_s > p.acquire_timeout_s).then_some(Reason::NotAcquired),
            (Some(last), _) if !telemetry && now - last > p.telemetry_hold_s => {
                Some(Reason::TelemetryLost)
            }
            (Some(_), Some(arrived)) => {
                (now - arrived > p.acquire_timeout_s).then_some(Reason::NotAcquired)
            }
            (Some(_), None) => {
                (now - self.since_s > p.rendezvous_timeout_s).then_some(Reason::RendezvousTimeout)
            }
        };
        if let Some(r) = reason {
            self.hand_back(r, now);
        }
    }

    /// The command for the current phase.
    pub fn decision(&self) -> Decision {
        let safe = match self.phase {
            Phase::Holding => self.params.go_around_height_m,
            _ => self.params.safe_height_m,
        };
        let d = |state, request_offboard, hold_descent, abort| Decision {
            state,
            request_offboard,
            hold_descent,
            abort,
            safe_height_m: safe,
        };
        match self.phase {
            // Standby without the offboard request: guidance and control run (holding, no
            // descent) so that setpoints stream before offboard is requested, as PX4 requires.
            Phase::Idle => d(SupervisorState::Standby, false, true, false),
            Phase::Engaging => d(SupervisorState::Standby, true, true, false),
            Phase::InControl | Phase::Landing => d(SupervisorState::Offboard, true, false, false),
            // Hold: guidance holds position without a usable estimate (no descent).
            Phase::Holding | Phase::Acquiring => d(SupervisorState::Hold, true, true, false),
            Phase::Aborting => d(SupervisorState::Abort, true, true, true),
            Phase::Landed => d(SupervisorState::Idle, false, true, false),
            Phase::HandedBack => d(SupervisorState::HandBack, false, true, false),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> SupervisorParams {
        SupervisorParams::default()
    }

    /// Everything nominal at `now_s`: graph ready, estimate tracking, autopilot in offboard.
    pub(super) fn obs(now_s: f64) -> Observations {
        Observations {
            now_s,
            graph_ready: true,
            estimate: Some(EstimateView {
                status: Track::Tracking,
                measurement_age_s: 0.03,
                deck_height_m: 1.0,
                horizontal_std_m: 0.03,
            }),
            follower_height_m: Some(2.5),
            carrier_horizontal_distance_m: Some(0.0),
            autopilot: Some(autopilot(true)),
            landing: false,
            process_lost: false,
        }
    }

    /// The autopilot armed in flight, in offboard or not.
    fn autopilot(offboard_active: bool) -> AutopilotView {
        AutopilotView {
            offboard_active,
            armed: true,
            landed: false,
        }
    }

    /// A policy engaged and in control at t = 1 s.
    fn in_control() -> Policy {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        o.autopilot = Some(autopilot(false));
        assert_eq!(p.step(&o).state, SupervisorState::Standby);
        assert!(p.decision().request_offboard && p.decision().hold_descent);
        p.step(&obs(1.0));
        assert_eq!(p.phase(), Phase::InControl);
        p
    }

    /// The marker unseen since `since_s`; the predicted deck position's σ grows as with the
    /// default estimator (0.03 m + 0.1 m/s · age), so the blind budget (3σ ≤ 0.25 m) runs out
    /// at an age of ≈ 0.53 s, just after the hold time.
    fn lose_marker(o: &mut Observations, since_s: f64) {
        let e = o.estimate.as_mut().unwrap();
        e.status = Track::Coasting;
        e.measurement_age_s = o.now_s - since_s;
        e.horizontal_std_m = 0.03 + 0.1 * e.measurement_age_s;
    }

    /// THEN with the marker unseen since `unseen_since_s`: a hold just after `marker_hold_s`,
    /// an abort just after `marker_abort_s`.
    fn holds_then_aborts(p: &mut Policy, o: &mut Observations, unseen_since_s: f64) {
        o.now_s = unseen_since_s + params().marker_hold_s + 0.1;
        assert!(p.step(o).hold_descent);
        o.now_s = unseen_since_s + params().marker_abort_s + 0.1;
        assert!(p.step(o).abort);
    }

    #[test]
    fn waits_for_the_graph_then_engages_then_lands() {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        o.graph_ready = false;
        let d = p.step(&o);
        assert_eq!(p.phase(), Phase::Idle);
        assert!(!d.request_offboard && d.hold_descent);
        let mut p = in_control();
        assert!(!p.decision().hold_descent);
        let mut o = obs(5.0);
        o.landing = true;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Landing);
        o.autopilot = Some(AutopilotView {
            offboard_active: true,
            armed: false,
            landed: true,
        });
        p.step(&o);
        assert!(p.finished() && p.phase() == Phase::Landed);
    }

    #[test]
    fn offboard_refused_hands_back() {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        o.autopilot = Some(autopilot(false));
        p.step(&o);
        o.now_s = ENGAGE_TIMEOUT_S + 0.1;
        assert_eq!(p.step(&o).state, SupervisorState::HandBack);
        assert_eq!(p.reason(), Some(Reason::OffboardRefused));
    }

    #[test]
    fn short_loss_holds_then_resumes() {
        let mut p = in_control();
        // GIVEN the marker unseen since t = 2 s
        let mut o = obs(2.3);
        lose_marker(&mut o, 2.0);
        // WHEN 0.3 s < hold time THEN descent continues (high above the deck)
        assert!(!p.step(&o).hold_descent);
        // WHEN 0.6 s > hold time THEN hold
        o.now_s = 2.6;
        lose_marker(&mut o, 2.0);
        let d = p.step(&o);
        assert!(d.hold_descent && d.state == SupervisorState::Hold && !d.abort);
        // WHEN reacquired THEN resume
        let d = p.step(&obs(2.9));
        assert!(!d.hold_descent && d.state == SupervisorState::Offboard);
        assert_eq!(p.holds(), 1);
    }

    #[test]
    fn an_estimate_declared_lost_while_descending_aborts_before_the_abort_time() {
        // GIVEN in control, the marker unseen for 2.1 s (< marker_abort_s = 3 s), the blind
        // budget still granted (the prediction's 3σ within the limit)
        let mut p = in_control();
        let mut o = obs(5.0);
        lose_marker(&mut o, 2.9);
        o.estimate.as_mut().unwrap().horizontal_std_m = 0.05;
        assert!(!p.step(&o).abort);
        assert_eq!(p.phase(), Phase::InControl);
        // WHEN the estimator declares the estimate lost
        o.estimate.as_mut().unwrap().status = Track::Lost;
        // THEN abort at once: no descent on a lost estimate
        let d = p.step(&o);
        assert!(d.abort && d.hold_descent && d.state == SupervisorState::Abort);
        assert_eq!(p.reason(), Some(Reason::MarkerLost));
    }

    #[test]
    fn a_loss_low_over_the_deck_is_a_go_around_that_resumes_the_landing() {
        let params = params();
        // GIVEN in control 0.3 m above the deck, the marker unseen since t = 2 s
        let mut p = in_control();
        let mut o = obs(2.6);
        o.follower_height_m = Some(1.3);
        lose_marker(&mut o, 2.0);
        // WHEN the blind budget has run out (3σ = 0.27 m > 0.25 m)
        let d = p.step(&o);
        // THEN a go-around: no descent, guidance told to climb to go_around_height_m
        assert_eq!(p.phase(), Phase::Holding);
        assert!(d.hold_descent && !d.abort && d.state == SupervisorState::Hold);
        assert_eq!(d.safe_height_m, params.go_around_height_m);
        assert_eq!((p.go_arounds(), p.holds()), (1, 1));
        // WHEN the estimate is declared lost during the climb, before marker_abort_s
        o.now_s = 4.5;
        o.follower_height_m = Some(1.8);
        lose_marker(&mut o, 2.0);
        o.estimate.as_mut().unwrap().status = Track::Lost;
        // THEN the go-around goes on (guidance climbs over the last deck without an estimate)
        assert!(!p.step(&o).abort);
        // WHEN the marker is seen again THEN the landing resumes, the go-around counted once
        let mut o = obs(4.7);
        o.follower_height_m = Some(2.0);
        let d = p.step(&o);
        assert_eq!(p.phase(), Phase::InControl);
        assert!(!d.hold_descent && d.safe_height_m == params.safe_height_m);
        assert_eq!(p.go_arounds(), 1);
        // AND a go-around that never sees the marker aborts at marker_abort_s
        let mut o = obs(5.5);
        o.follower_height_m = Some(1.3);
        lose_marker(&mut o, 4.8);
        assert_eq!(p.step(&o).state, SupervisorState::Hold);
        assert_eq!(p.go_arounds(), 2);
        o.now_s = 4.8 + params.marker_abort_s + 0.1;
        lose_marker(&mut o, 4.8);
        assert!(p.step(&o).abort);
        assert_eq!(p.reason(), Some(Reason::MarkerLost));
    }

    #[test]
    fn a_hold_high_above_the_deck_is_not_a_go_around() {
        // GIVEN the Follower 1.5 m above the deck (above go_around_height_m)
        let mut p = in_control();
        let mut o = obs(2.6);
        lose_marker(&mut o, 2.0);
        // THEN a hold, not counted as a go-around
        assert!(p.step(&o).hold_descent);
        assert_eq!((p.holds(), p.go_arounds()), (1, 0));
    }

    #[test]
    fn go_arounds_are_bounded_by_max_go_arounds() {
        let mut p = Policy::new(SupervisorParams {
            max_go_arounds: 2,
            ..params()
        });
        p.step(&obs(0.0));
        p.step(&obs(1.0));
        let mut t = 1.0;
        // GIVEN the marker lost low over the deck three times, seen again after each
        for k in 0..3 {
            t += 0.6;
            let mut o = obs(t);
            o.follower_height_m = Some(1.3);
            lose_marker(&mut o, t - 0.6);
            let d = p.step(&o);
            if k < 2 {
                // THEN the first two are go-arounds
                assert!(d.hold_descent && !d.abort, "go-around {k}");
                t += 0.1;
                p.step(&obs(t));
                assert_eq!(p.phase(), Phase::InControl);
            } else {
                // AND the third, beyond max_go_arounds, aborts
                assert!(d.abort && d.state == SupervisorState::Abort);
            }
        }
        assert_eq!(p.go_arounds(), 2);
        assert_eq!(p.reason(), Some(Reason::MarkerLost));
    }

    #[test]
    fn long_loss_aborts_climbs_and_hands_back() {
        let mut p = in_control();
        let mut o = obs(5.0);
        lose_marker(&mut o, 1.5);
        let d = p.step(&o);
        assert!(d.abort && d.hold_descent && d.state == SupervisorState::Abort);
        assert_eq!(p.reason(), Some(Reason::MarkerLost));
        // Still climbing: 2.0 m with the deck at 1.0 is 1.0 m above it, below the 1.5 m.
        o.now_s = 6.0;
        o.follower_height_m = Some(2.0);
        assert!(p.step(&o).abort);
        // Climbed.
        o.follower_height_m = Some(2.45);
        let d = p.step(&o);
        assert_eq!(d.state, SupervisorState::HandBack);
        assert!(!d.request_offboard && p.finished());
    }

    #[test]
    fn the_marker_is_expected_from_its_acquisition_not_before() {
        // GIVEN a slow camera: no estimate yet when offboard engages
        let mut p = Policy::new(params());
        let mut o = obs(10.0);
        o.estimate = None;
        p.step(&o);
        o.now_s = 10.3;
        // THEN position hold until the marker is acquired, no abort for a marker never seen
        let d = p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        assert!(d.state == SupervisorState::Hold && d.hold_descent && !d.abort);
        o.now_s = 10.0 + params().marker_abort_s + 1.0;
        assert_eq!(p.step(&o).state, SupervisorState::Hold);
        // WHEN acquired THEN in control, and the marker is expected from then on
        let acquired_s = o.now_s;
        let mut o = obs(acquired_s);
        assert_eq!(p.step(&o).state, SupervisorState::Offboard);
        o.estimate = None;
        holds_then_aborts(&mut p, &mut o, acquired_s);
    }

    /// A policy acquiring at t = 0.05 s on a telemetry estimate `distance_m` away.
    fn acquiring_on_telemetry(distance_m: f64) -> (Policy, Observations) {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        o.estimate = Some(EstimateView {
            status: Track::Telemetry,
            measurement_age_s: 0.0,
            deck_height_m: 1.0,
            horizontal_std_m: f64::INFINITY,
        });
        o.carrier_horizontal_distance_m = Some(distance_m);
        p.step(&o);
        o.now_s = 0.05;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        (p, o)
    }

    #[test]
    fn with_telemetry_the_acquisition_timeout_counts_from_the_rendezvous_arrival() {
        // GIVEN telemetry, the Carrier 8 m away for longer than acquire_timeout_s
        let (mut p, mut o) = acquiring_on_telemetry(8.0);
        let t_arrive = params().acquire_timeout_s + 10.0;
        o.now_s = t_arrive - 0.05;
        let d = p.step(&o);
        // THEN still acquiring (flying the rendezvous), no descent, no deck height from it
        assert_eq!(p.phase(), Phase::Acquiring);
        assert!(d.hold_descent && d.state == SupervisorState::Hold);
        assert_eq!(p.last_deck_height_m(), None);
        // WHEN it arrives THEN the acquisition timeout runs from the arrival
        o.now_s = t_arrive;
        o.carrier_horizontal_distance_m = Some(1.0);
        p.step(&o);
        assert_eq!(p.rendezvous_arrival_s(), Some(t_arrive));
        o.now_s = t_arrive + params().acquire_timeout_s;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        o.now_s += 0.1;
        p.step(&o);
        assert_eq!(p.reason(), Some(Reason::NotAcquired));
        assert!(p.finished());
    }

    #[test]
    fn with_telemetry_the_marker_acquired_hands_over_to_the_landing() {
        let (mut p, mut o) = acquiring_on_telemetry(0.5);
        o.now_s = 3.0;
        p.step(&o);
        o.now_s = 3.05;
        o.estimate = obs(3.05).estimate;
        let d = p.step(&o);
        assert_eq!(p.phase(), Phase::InControl);
        assert!(!d.hold_descent);
    }

    #[test]
    fn telemetry_lost_before_acquisition_holds_then_hands_back() {
        let (mut p, mut o) = acquiring_on_telemetry(4.0);
        // WHEN the telemetry stops (the estimate back to initializing)
        o.now_s = 5.0;
        p.step(&o);
        o.estimate.as_mut().unwrap().status = Track::Initializing;
        o.now_s = 5.0 + params().telemetry_hold_s;
        let d = p.step(&o);
        // THEN held for telemetry_hold_s, then handed back
        assert!(d.hold_descent && p.phase() == Phase::Acquiring);
        o.now_s += 0.1;
        p.step(&o);
        assert_eq!(p.reason(), Some(Reason::TelemetryLost));
        assert_eq!(Reason::TelemetryLost.name(), "telemetry_lost");
    }

    #[test]
    fn a_rendezvous_that_never_arrives_times_out() {
        let (mut p, mut o) = acquiring_on_telemetry(30.0);
        o.now_s = params().rendezvous_timeout_s;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        o.now_s += 0.1;
        p.step(&o);
        assert_eq!(p.reason(), Some(Reason::RendezvousTimeout));
        assert_eq!(Reason::RendezvousTimeout.name(), "rendezvous_timeout");
    }

    #[test]
    fn a_carrier_never_acquired_is_handed_back_after_the_timeout() {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        // GIVEN the estimator initializing (alive, no marker yet) from the start
        o.estimate = Some(EstimateView {
            status: Track::Initializing,
            measurement_age_s: 0.0,
            deck_height_m: 0.0,
            horizontal_std_m: f64::INFINITY,
        });
        p.step(&o);
        o.now_s = 0.05;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        // THEN holding, descent forbidden, up to the timeout
        o.now_s = params().acquire_timeout_s;
        let d = p.step(&o);
        assert!(d.hold_descent && d.state == SupervisorState::Hold);
        // an initializing estimate carries no deck height
        assert_eq!(p.last_deck_height_m(), None);
        // AND after it handed back, for NotAcquired
        o.now_s = params().acquire_timeout_s + 0.1;
        let d = p.step(&o);
        assert_eq!(d.state, SupervisorState::HandBack);
        assert!(!d.request_offboard && !d.abort && p.finished());
        assert_eq!(p.reason(), Some(Reason::NotAcquired));
        assert_eq!(Reason::NotAcquired.name(), "not_acquired");
    }

    #[test]
    fn leaving_offboard_while_acquiring_hands_back() {
        let mut p = Policy::new(params());
        let mut o = obs(0.0);
        o.estimate = None;
        p.step(&o);
        o.now_s = 0.05;
        p.step(&o);
        assert_eq!(p.phase(), Phase::Acquiring);
        o.autopilot = Some(autopilot(false));
        o.now_s = 0.1;
        assert_eq!(p.step(&o).state, SupervisorState::HandBack);
        assert_eq!(p.reason(), Some(Reason::AutopilotLeftOffboard));
    }

    #[test]
    fn a_dead_estimator_counts_as_a_lost_marker() {
        let mut p = in_control();
        let mut o = obs(1.0);
        p.step(&o);
        o.estimate = None;
        holds_then_aborts(&mut p, &mut o, 1.0);
    }

    #[test]
    fn blind_descent_goes_on_while_the_estimate_grants_it() {
        // GIVEN the marker unseen for 0.8 s (past the hold time), low over the deck
        let mut p = in_control();
        let mut o = obs(3.0);
        o.follower_height_m = Some(1.2);
        lose_marker(&mut o, 2.2);
        // WHEN the predicted deck position is still known to 3σ = 0.24 m ≤ 0.25 m
        o.estimate.as_mut().unwrap().horizontal_std_m = 0.08;
        // THEN the descent goes on, on the prediction (Remark 9)
        let d = p.step(&o);
        assert!(!d.hold_descent && d.state == SupervisorState::Offboard);
        // WHEN the uncertainty grows past the limit (the budget ran out above touchdown)
        o.now_s = 3.1;
        o.estimate.as_mut().unwrap().horizontal_std_m = 0.09;
        // THEN hold
        assert!(p.step(&o).hold_descent);
        // and a tighter limit refuses the first case too
        let mut p = Policy::new(SupervisorParams {
            blind_error_limit_m: 0.2,
            ..params()
        });
        p.step(&obs(0.0));
        p.step(&obs(1.0));
        o.now_s = 3.0;
        o.estimate.as_mut().unwrap().horizontal_std_m = 0.08;
        assert!(p.step(&o).hold_descent);
        // Before the hold time a short loss never holds, whatever the uncertainty.
        let mut p = in_control();
        let mut o = obs(3.0);
        lose_marker(&mut o, 2.8);
        o.estimate.as_mut().unwrap().horizontal_std_m = 1.0;
        assert!(!p.step(&o).hold_descent);
    }

    #[test]
    fn the_blind_budget_shrinks_with_the_covariance() {
        let view = |std| EstimateView {
            status: Track::Coasting,
            measurement_age_s: 1.0,
            deck_height_m: 1.0,
            horizontal_std_m: std,
        };
        let limit = SupervisorParams::default().blind_error_limit_m;
        assert!(view(0.05).grants_blind_descent(limit));
        assert!(view(limit / 3.0).grants_blind_descent(limit));
        assert!(!view(limit / 3.0 + 1e-6).grants_blind_descent(limit));
        assert!(!view(f64::INFINITY).grants_blind_descent(limit));
        assert!(!view(f64::NAN).grants_blind_descent(limit));
    }

    #[test]
    fn autopilot_failsafe_or_pilot_takeover_is_respected() {
        let mut p = in_control();
        let mut o = obs(3.0);
        o.autopilot = Some(autopilot(false));
        assert_eq!(p.step(&o).state, SupervisorState::HandBack);
        assert_eq!(p.reason(), Some(Reason::AutopilotLeftOffboard));
        // A stale status (link down) is not a hand back by itself.
        let mut p = in_control();
        o.autopilot = None;
        assert_eq!(p.step(&o).state, SupervisorState::Offboard);
    }

    #[test]
    fn a_lost_process_aborts() {
        let mut p = in_control();
        let mut o = obs(3.0);
        o.process_lost = true;
        assert!(p.step(&o).abort);
        assert_eq!(p.reason(), Some(Reason::ProcessLost));
    }
}

#[cfg(test)]
mod slow_camera_tests {
    use super::tests::obs;
    use super::*;

    #[test]
    fn an_initializing_estimate_at_the_start_is_not_a_lost_marker() {
        let mut p = Policy::new(SupervisorParams::default());
        let mut o = obs(0.0);
        o.estimate = None;
        p.step(&o);
        for (t, age) in [(0.05, 0.05), (0.10, 0.1)] {
            o.now_s = t;
            o.estimate = Some(EstimateView {
                status: Track::Initializing,
                measurement_age_s: age,
                deck_height_m: 1.0,
                horizontal_std_m: 0.1,
            });
            let d = p.step(&o);
            assert!(!d.abort, "t {t}: {:?} {:?}", p.phase(), p.reason());
        }
    }
}
