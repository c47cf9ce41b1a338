//! The control process's decisions, kept out of `main.rs` so they can be tested without a bus:
//! which FollowerState is answered, with which dt, when the controller is reset, and how the
//! samples of the graph map onto [`remora_control::Controller`].
//!
//! Time is injected (`now_ns`, CLOCK_MONOTONIC ns); nothing here reads a clock or a port.

use remora_control::{ControlParams, Controller, ControllerInputs};
use remora_guidance::Mode;
use remora_msgs::{
    FollowerState, GuidanceMode, Header, Message, RateThrustCommand, VelocityReference,
};

/// Longest step the law integrates, s: a longer gap between two Follower states (a stalled
/// stream) is integrated as this much.
pub const MAX_DT_S: f64 = 0.05;
/// Step of the first state after a reset or of a state not newer than the previous one, s (one
/// period of the nominal 200 Hz stream).
pub const DEFAULT_DT_S: f64 = 0.005;

/// dt between the previous state's stamp (if any) and this one's, s, in (0, [`MAX_DT_S`]].
pub fn step_dt(previous_ns: Option<u64>, stamp_ns: u64) -> f64 {
    match previous_ns {
        Some(p) if stamp_ns > p => ((stamp_ns - p) as f64 * 1e-9).min(MAX_DT_S),
        _ => DEFAULT_DT_S,
    }
}

/// The law's reference from a VelocityReference sample; `None` if the sample is invalid.
pub fn law_reference(r: &VelocityReference) -> Option<remora_control::VelocityReference> {
    r.validate().ok()?;
    let mode = match r.mode()? {
        GuidanceMode::Synchronize => Mode::Synchronize,
        GuidanceMode::Approach => Mode::Approach,
        GuidanceMode::Land => Mode::Land,
    };
    let out = remora_control::VelocityReference {
        velocity_cmd_enu: r.velocity_ref(),
        gamma_enu: r.gamma(),
        gamma_jacobian: r.jacobian(),
        carrier_velocity_enu: r.carrier_velocity(),
        mode,
    };
    out.is_finite().then_some(out)
}

/// `sample` if its `stamp_ns` is no older than `max_age_ns` at `now_ns`.
pub fn fresh<T: Message>(sample: Option<&T>, now_ns: u64, max_age_ns: u64) -> Option<&T> {
    sample.filter(|s| now_ns.saturating_sub(s.header().stamp_ns) <= max_age_ns)
}

/// What happened to one Follower state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepOutcome {
    /// A command was produced; `adapting`: the autopilot is in offboard and the controller's
    /// state carries over to the next step.
    Command {
        command: RateThrustCommand,
        adapting: bool,
    },
    /// No fresh valid reference: nothing to publish, the controller was reset.
    NoReference,
}

/// The inner loop around [`Controller`].
#[derive(Debug, Clone)]
pub struct ControlService {
    controller: Controller,
    heading_enu_rad: f64,
    previous_stamp_ns: Option<u64>,
    /// The state the last command answered and the capture (`origin_ns`) that command carried.
    answered: Option<(FollowerState, u64)>,
}

impl ControlService {
    /// From reset. `heading_enu_rad`: the guidance's heading set-point h_d.
    pub fn new(params: ControlParams, heading_enu_rad: f64) -> Self {
        Self {
            controller: Controller::new(params),
            heading_enu_rad,
            previous_stamp_ns: None,
            answered: None,
        }
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Answers one admitted Follower state. `reference`: the newest admitted reference if it is
    /// still fresh (`None` otherwise); `offboard`: a fresh AutopilotStatus says offboard.
    ///
    /// Without a reference: reset, publish nothing (a resumed stream starts from the safe
    /// state, no wind-up). Not in offboard: reset before every step, so commands flow (PX4
    /// needs the stream before it engages offboard) but nothing adapts.
    pub fn on_state(
        &mut self,
        state: &FollowerState,
        reference: Option<&VelocityReference>,
        offboard: bool,
    ) -> StepOutcome {
        let stamp_ns = state.header.stamp_ns;
        let dt = step_dt(self.previous_stamp_ns, stamp_ns);
        let law_ref = reference.and_then(|r| law_reference(r).map(|l| (r, l)));
        let Some((reference, law_ref)) = law_ref else {
            self.controller.reset();
            self.previous_stamp_ns = None;
            self.answered = None;
            return StepOutcome::NoReference;
        };
        self.previous_stamp_ns = Some(stamp_ns);
        self.answered = Some((*state, reference.header.origin_ns));
        let command = self.command(state, reference, law_ref, offboard, dt, stamp_ns);
        StepOutcome::Command {
            command,
            adapting: offboard,
        }
    }

    /// Answers the last answered state once more, at once, with a reference that carries a
    /// capture the last command did not: a new camera measurement then reaches the autopilot
    /// without waiting up to one state period (5 ms) for the next state. The law steps with
    /// dt = 0, so its state does not advance (only the output is re-evaluated) and the next
    /// state's dt is still measured from the state answered. Stamped 1 ns after that state:
    /// the stream's stamps stay strictly increasing (the bridge sends only newer commands),
    /// and latency profiling, which joins commands to states by stamp, does not count a
    /// re-evaluation as an answer. `None` if no state was answered since the last reset, if
    /// that state is older than `max_state_age_ns` at `now_ns`, or if the reference is invalid
    /// or carries no new capture.
    pub fn on_new_capture(
        &mut self,
        reference: &VelocityReference,
        offboard: bool,
        now_ns: u64,
        max_state_age_ns: u64,
    ) -> Option<RateThrustCommand> {
        let (state, origin) = self.answered?;
        let capture = reference.header.origin_ns;
        let stamp_ns = state.header.stamp_ns;
        if capture == 0 || capture == origin || now_ns.saturating_sub(stamp_ns) > max_state_age_ns {
            return None;
        }
        let law_ref = law_reference(reference)?;
        self.answered = Some((state, capture));
        Some(self.command(&state, reference, law_ref, offboard, 0.0, stamp_ns + 1))
    }

    /// One step of the law on `state` and the command it gives, stamped `stamp_ns`.
    fn command(
        &mut self,
        state: &FollowerState,
        reference: &VelocityReference,
        law_ref: remora_control::VelocityReference,
        offboard: bool,
        dt: f64,
        stamp_ns: u64,
    ) -> RateThrustCommand {
        if !offboard {
            self.controller.reset();
        }
        let out = self.controller.step(
            &ControllerInputs {
                follower_velocity_enu: state.velocity(),
                follower_attitude: state.attitude(),
                reference: law_ref,
                heading_enu_rad: self.heading_enu_rad,
            },
            dt,
        );
        let mode = reference.mode().unwrap_or(GuidanceMode::Synchronize);
        RateThrustCommand::new(
            Header::stamped(stamp_ns, reference.header.origin_ns),
            mode,
            &out.body_rate_flu_rad_s,
            out.thrust_specific_m_s2,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::{Mat3, Quat, Vec3};

    const MS: u64 = 1_000_000;

    fn state(stamp_ns: u64, velocity: Vec3) -> FollowerState {
        FollowerState::new(
            Header::stamped(stamp_ns, 0),
            &Vec3::new(0.0, 0.0, 2.0),
            &velocity,
            &Quat::identity(),
            &Vec3::zeros(),
        )
    }

    fn reference(u_v: Vec3, mode: GuidanceMode) -> VelocityReference {
        VelocityReference::new(
            Header::stamped(90 * MS, 60 * MS),
            mode,
            &u_v,
            &(-u_v),
            &Mat3::identity(),
            &Vec3::zeros(),
            &Vec3::new(0.1, 0.0, 1.0),
            1.5,
        )
    }

    #[test]
    fn freshness_by_stamp() {
        let r = reference(Vec3::zeros(), GuidanceMode::Synchronize); // stamped 90 ms
        assert!(fresh(Some(&r), 100 * MS, 10 * MS).is_some());
        assert!(fresh(Some(&r), 101 * MS, 10 * MS).is_none());
        assert!(fresh::<VelocityReference>(None, 0, 10 * MS).is_none());
    }

    #[test]
    fn dt_comes_from_consecutive_stamps_and_is_clamped() {
        assert_eq!(step_dt(None, 5 * MS), DEFAULT_DT_S);
        assert!((step_dt(Some(5 * MS), 10 * MS) - 0.005).abs() < 1e-15);
        assert_eq!(step_dt(Some(5 * MS), 500 * MS), MAX_DT_S);
        // same or older stamp: never 0 or negative
        assert_eq!(step_dt(Some(5 * MS), 5 * MS), DEFAULT_DT_S);
        assert_eq!(step_dt(Some(5 * MS), 4 * MS), DEFAULT_DT_S);
    }

    #[test]
    fn answers_with_stamps_mode_and_finite_bounded_command() {
        let params = ControlParams::default();
        let mut s = ControlService::new(params.clone(), 0.0);
        let r = reference(Vec3::new(-0.3, 0.0, -0.2), GuidanceMode::Approach);
        let StepOutcome::Command { command, adapting } =
            s.on_state(&state(100 * MS, Vec3::zeros()), Some(&r), true)
        else {
            panic!("no command");
        };
        assert!(adapting);
        assert!(command.validate().is_ok());
        assert_eq!(command.header.stamp_ns, 100 * MS);
        assert_eq!(command.header.origin_ns, 60 * MS);
        assert_eq!(command.mode(), Some(GuidanceMode::Approach));
        assert!(command.body_rate().norm() <= params.max_body_rate_rad_s + 1e-9);
        assert!(command.thrust_specific_m_s2 > 0.0);
    }

    #[test]
    fn a_new_capture_is_answered_at_once_without_advancing_the_law() {
        let params = ControlParams::default();
        let r1 = reference(Vec3::new(0.3, 0.0, 0.0), GuidanceMode::Synchronize); // capture 60 ms
        let mut r2 = reference(Vec3::new(-0.2, 0.1, -0.1), GuidanceMode::Approach);
        r2.header.origin_ns = 70 * MS;
        let mut a = ControlService::new(params.clone(), 0.0);
        let mut b = ControlService::new(params.clone(), 0.0);
        // nothing answered yet: nothing to re-answer
        assert_eq!(a.on_new_capture(&r2, true, 100 * MS, 50 * MS), None);
        for s in [&mut a, &mut b] {
            for k in 0..20 {
                s.on_state(
                    &state(5 * MS * k, Vec3::new(0.1, 0.0, 0.0)),
                    Some(&r1),
                    true,
                );
            }
        }
        let last = 5 * MS * 19;
        // GIVEN A re-answers the last state with the new capture
        let c = a
            .on_new_capture(&r2, true, last + MS, 50 * MS)
            .expect("a new capture is answered");
        assert_eq!(
            c.header.stamp_ns,
            last + 1,
            "1 ns after the state it re-answers"
        );
        assert_eq!(c.header.origin_ns, 70 * MS);
        assert_eq!(c.mode(), Some(GuidanceMode::Approach));
        assert!(c.validate().is_ok());
        assert!(c.body_rate().norm() <= params.max_body_rate_rad_s + 1e-9);
        // once per capture, an origin-less reference never
        assert_eq!(a.on_new_capture(&r2, true, last + MS, 50 * MS), None);
        let mut r0 = r2;
        r0.header.origin_ns = 0;
        assert_eq!(b.on_new_capture(&r0, true, last + MS, 50 * MS), None);
        // WHEN both step on the next state with the new reference THEN they agree: the
        // re-evaluation (dt = 0) advanced nothing, and the next dt is still one state period
        let next = state(last + 5 * MS, Vec3::new(0.1, 0.0, 0.0));
        let ca = a.on_state(&next, Some(&r2), true);
        let cb = b.on_state(&next, Some(&r2), true);
        assert_eq!(ca, cb);
        assert_eq!(
            a.controller().last().disturbance_estimate_enu,
            b.controller().last().disturbance_estimate_enu
        );
        // a state older than the limit is not re-answered
        let mut r3 = r2;
        r3.header.origin_ns = 80 * MS;
        assert_eq!(
            a.on_new_capture(&r3, true, last + 5 * MS + 51 * MS, 50 * MS),
            None
        );
        // and after a reset (no reference) neither
        assert_eq!(
            a.on_state(&state(last + 10 * MS, Vec3::zeros()), None, true),
            StepOutcome::NoReference
        );
        assert_eq!(a.on_new_capture(&r3, true, last + 10 * MS, 50 * MS), None);
    }

    #[test]
    fn no_reference_means_no_command_and_a_reset_controller() {
        let mut s = ControlService::new(ControlParams::default(), 0.0);
        let r = reference(Vec3::new(1.0, 0.0, 0.0), GuidanceMode::Synchronize);
        // GIVEN a stream in offboard that adapts for a while against a persistent error
        for k in 0..100 {
            s.on_state(&state(100 * MS + k * 5 * MS, Vec3::zeros()), Some(&r), true);
        }
        assert!(s.controller().last().disturbance_estimate_enu.norm() > 0.0);
        // WHEN the reference disappears THEN nothing is published
        assert_eq!(
            s.on_state(&state(700 * MS, Vec3::zeros()), None, true),
            StepOutcome::NoReference
        );
        // AND an invalid reference counts as none
        let mut bad = r;
        bad.velocity_ref_enu_m_s[0] = f64::NAN;
        assert_eq!(
            s.on_state(&state(705 * MS, Vec3::zeros()), Some(&bad), true),
            StepOutcome::NoReference
        );
        // AND the resumed stream starts from reset: the first step equals a fresh controller's
        let mut fresh = ControlService::new(ControlParams::default(), 0.0);
        let a = s.on_state(&state(800 * MS, Vec3::zeros()), Some(&r), true);
        let b = fresh.on_state(&state(800 * MS, Vec3::zeros()), Some(&r), true);
        assert_eq!(a, b);
    }

    #[test]
    fn outside_offboard_commands_flow_but_nothing_adapts() {
        let mut s = ControlService::new(ControlParams::default(), 0.0);
        let r = reference(Vec3::new(1.0, 0.0, 0.0), GuidanceMode::Synchronize);
        let mut outs = Vec::new();
        for k in 0..50 {
            match s.on_state(
                &state(100 * MS + k * 5 * MS, Vec3::zeros()),
                Some(&r),
                false,
            ) {
                StepOutcome::Command { command, adapting } => {
                    assert!(!adapting);
                    outs.push(command);
                }
                StepOutcome::NoReference => panic!("a reference was given"),
            }
        }
        // every step starts from reset: same inputs, same command (stamps aside)
        let body = |c: &RateThrustCommand| (c.body_rate_flu_rad_s, c.thrust_specific_m_s2);
        assert!(outs.windows(2).all(|w| body(&w[0]) == body(&w[1])));
    }
}
