//! The world: Follower + Carrier + wind + contacts, advanced on simulated time.
//!
//! [`World::step`]`(dt, command, armed)` holds the command for `dt` s and integrates in
//! `ceil(dt · physics_rate_hz)` equal sub-steps (a lockstep simulator calls it with
//! dt = 1/physics_rate_hz; a real-time process may call it with whatever elapsed). Per sub-step:
//! the Follower is integrated under the current wind, then the wind and the time advance, then
//! contacts are checked.
//!
//! Contacts (the Follower is a point, its centre of mass; no landing-gear height):
//! - **Touchdown**: its height above the deck plane (along the deck normal, relative to the
//!   moving, tilting deck) goes from > 0 to ≤ 0 during a sub-step and the crossing point —
//!   interpolated linearly within the sub-step in the deck frame — lies within `deck_radius_m`
//!   of the deck centre. Crossing the plane outside the disk is no contact: it falls past.
//! - **GroundContact**: its height z ≤ 0 (the ground plane, a crash) while airborne.
//!
//! Both are reported once, by the `step` in which they happen, and are terminal: after a
//! touchdown the Follower rides on the deck (rigidly attached at the touchdown point with its
//! touchdown attitude relative to the deck; velocity = the deck centre's; body rates 0), after a
//! ground contact it lies still where it hit. The thrust lag keeps running (so the truth shows
//! what the motors do) but moves nothing. Lift-off again is not modelled: the caller normally
//! ends the run at the event.

use crate::carrier::{Carrier, CarrierParams, CarrierState};
use crate::follower::{Follower, FollowerParams, FollowerState, RateThrustCommand};
use crate::wind::{Wind, WindParams};
use crate::{stream, stream_rng};
use remora_core::check::{Checker, InvalidValues};
use remora_core::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Parameters of the world (camera apart: see [`crate::CameraModelParams`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldParams {
    /// Largest integration step is 1/physics_rate_hz, Hz, in [10, 100 000]. Default 500
    /// (docs/simulation.md).
    pub physics_rate_hz: f64,
    pub follower: FollowerParams,
    pub carrier: CarrierParams,
    pub wind: WindParams,
}

impl Default for WorldParams {
    fn default() -> Self {
        Self {
            physics_rate_hz: 500.0,
            follower: FollowerParams::default(),
            carrier: CarrierParams::default(),
            wind: WindParams::default(),
        }
    }
}

impl WorldParams {
    /// Records every invalid value, keys `physics_rate_hz`, `follower.*`, `carrier.*`, `wind.*`
    /// (under the caller's section).
    pub fn validate(&self, c: &mut Checker) {
        c.in_range("physics_rate_hz", self.physics_rate_hz, 10.0, 100_000.0);
        c.section("follower", |c| self.follower.validate(c));
        c.section("carrier", |c| self.carrier.validate(c));
        c.section("wind", |c| self.wind.validate(c));
    }
}

/// Where the Follower is, as far as contacts go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactState {
    /// Flying (or falling).
    Airborne,
    /// Touched down on the deck; rides on it.
    OnDeck,
    /// Hit the ground.
    Crashed,
}

/// The Follower came down onto the deck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touchdown {
    /// Time of the crossing (interpolated within the sub-step), s.
    pub t_s: f64,
    /// Distance of the touchdown point from the deck centre, in the deck plane, m.
    pub offset_m: f64,
    /// Touchdown point in deck coordinates (x, y), m (deck axes: yaw `yaw_rad` plus wobble).
    pub offset_deck_m: [f64; 2],
    /// Whether the Follower was still armed (the guidance disarms at h_a before touching).
    pub armed: bool,
    /// Follower velocity relative to the deck along the deck normal, m/s (negative: moving
    /// down onto the deck; its magnitude is the impact speed).
    pub vertical_speed_m_s: f64,
    /// Follower velocity relative to the deck centre, m/s, ENU.
    pub relative_velocity_m_s: Vec3,
}

/// The Follower hit the ground plane z = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundContact {
    /// Time of the step in which it happened, s.
    pub t_s: f64,
    /// Where, m, ENU (z ≤ 0: the end of that step).
    pub position_m: Vec3,
    /// Velocity at impact, m/s, ENU.
    pub velocity_m_s: Vec3,
    /// Whether it was still armed.
    pub armed: bool,
}

/// What [`World::step`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactEvent {
    Touchdown(Touchdown),
    GroundContact(GroundContact),
}

/// Everything true about the world at one instant (what metrics and the sim camera read).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Simulated time, s from 0.
    pub time_s: f64,
    /// Follower centre of mass, m, ENU.
    pub follower_position_m: Vec3,
    /// Follower velocity, m/s, ENU.
    pub follower_velocity_m_s: Vec3,
    /// Follower attitude, FLU → ENU.
    pub follower_attitude: Quat,
    /// Follower body rate, rad/s, FLU.
    pub follower_body_rate_flu_rad_s: Vec3,
    /// Delivered collective thrust, N.
    pub follower_thrust_n: f64,
    /// The `armed` flag of the last step (false before the first).
    pub follower_armed: bool,
    /// Deck centre, m, ENU.
    pub carrier_position_m: Vec3,
    /// Deck centre velocity, m/s, ENU.
    pub carrier_velocity_m_s: Vec3,
    /// Deck centre acceleration, m/s², ENU.
    pub carrier_acceleration_m_s2: Vec3,
    /// Deck attitude, deck frame → ENU (deck z = normal).
    pub deck_attitude: Quat,
    /// Deck disk radius, m.
    pub deck_radius_m: f64,
    /// Disturbance acceleration acting now (wind), m/s², ENU.
    pub wind_m_s2: Vec3,
    /// Contact state.
    pub contact: ContactState,
}

impl GroundTruth {
    /// e_p = x_f − x_t, m, ENU.
    pub fn relative_position_m(&self) -> Vec3 {
        self.follower_position_m - self.carrier_position_m
    }

    /// ‖e⊥‖: horizontal (ENU x, y) distance of the Follower from the deck centre, m.
    pub fn horizontal_offset_m(&self) -> f64 {
        self.relative_position_m().xy().norm()
    }

    /// Height of the Follower above the deck plane, along the deck normal, m.
    pub fn height_above_deck_m(&self) -> f64 {
        (self.deck_attitude * Vec3::z()).dot(&self.relative_position_m())
    }
}

/// The world.
#[derive(Debug, Clone)]
pub struct World {
    max_step_s: f64,
    follower: Follower,
    carrier: Carrier,
    wind: Wind,
    time_s: f64,
    carrier_now: CarrierState,
    armed: bool,
    contact: ContactState,
    /// On deck: touchdown point in deck coordinates, and attitude relative to the deck.
    deck_point: Vec3,
    deck_relative_attitude: Quat,
}

fn state_is_finite(s: &FollowerState) -> bool {
    let q = s.attitude.quaternion().coords;
    s.position_m
        .iter()
        .chain(s.velocity_m_s.iter())
        .chain(s.body_rate_flu_rad_s.iter())
        .chain(q.iter())
        .all(|x| x.is_finite())
        && s.thrust_n.is_finite()
}

impl World {
    /// A world at t = 0 with the Follower in `initial`, the wind seeded from (`seed`,
    /// [`stream::WIND`]). Refuses invalid parameters (keys relative to the world section; the
    /// initial state is checked as `initial`).
    pub fn new(
        params: &WorldParams,
        initial: FollowerState,
        seed: u64,
    ) -> Result<Self, InvalidValues> {
        let mut c = Checker::new();
        params.validate(&mut c);
        if !state_is_finite(&initial) {
            c.fail(
                "initial",
                "every component of the Follower's initial state must be finite",
            );
        }
        c.finish()?;
        let carrier = Carrier::new(&params.carrier);
        let carrier_now = carrier.state(0.0);
        Ok(Self {
            max_step_s: 1.0 / params.physics_rate_hz,
            follower: Follower::new(params.follower, initial),
            carrier,
            wind: Wind::new(&params.wind, stream_rng(seed, stream::WIND)),
            time_s: 0.0,
            carrier_now,
            armed: false,
            contact: ContactState::Airborne,
            deck_point: Vec3::zeros(),
            deck_relative_attitude: Quat::identity(),
        })
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn contact(&self) -> ContactState {
        self.contact
    }

    pub fn follower(&self) -> &Follower {
        &self.follower
    }

    pub fn carrier(&self) -> &Carrier {
        &self.carrier
    }

    /// Advances the world by `dt` s holding `command` and `armed` (see the module doc). Returns
    /// the contact event that happened during this call, if any. `dt` ≤ 0 or not finite: nothing
    /// happens.
    pub fn step(
        &mut self,
        dt: f64,
        command: &RateThrustCommand,
        armed: bool,
    ) -> Option<ContactEvent> {
        if !(dt.is_finite() && dt > 0.0) {
            return None;
        }
        self.armed = armed;
        let n = ((dt / self.max_step_s) - 1e-9).ceil().max(1.0);
        let h = dt / n;
        let mut event = None;
        for _ in 0..n as u64 {
            if let Some(e) = self.substep(h, command, armed) {
                event.get_or_insert(e);
            }
        }
        event
    }

    fn substep(
        &mut self,
        h: f64,
        command: &RateThrustCommand,
        armed: bool,
    ) -> Option<ContactEvent> {
        let before = *self.follower.state();
        let carrier_before = self.carrier_now;
        match self.contact {
            ContactState::Airborne => {
                let wind = self.wind.acceleration_m_s2();
                self.follower.step(h, command, armed, &wind);
            }
            ContactState::OnDeck | ContactState::Crashed => {
                self.follower.step_actuators(h, command, armed)
            }
        }
        self.wind.step(h);
        self.time_s += h;
        self.carrier_now = self.carrier.state(self.time_s);

        match self.contact {
            ContactState::Airborne => self.detect_contact(&before, &carrier_before, h, armed),
            ContactState::OnDeck => {
                self.ride_deck();
                None
            }
            ContactState::Crashed => {
                let mut s = *self.follower.state();
                s.position_m = before.position_m;
                s.velocity_m_s = Vec3::zeros();
                s.body_rate_flu_rad_s = Vec3::zeros();
                self.follower.set_state(s);
                None
            }
        }
    }

    fn detect_contact(
        &mut self,
        before: &FollowerState,
        carrier_before: &CarrierState,
        h: f64,
        armed: bool,
    ) -> Option<ContactEvent> {
        let after = *self.follower.state();
        let c = self.carrier_now;
        // positions in deck coordinates (z = height above the deck plane)
        let r0 = carrier_before
            .attitude
            .inverse_transform_vector(&(before.position_m - carrier_before.position_m));
        let r1 = c
            .attitude
            .inverse_transform_vector(&(after.position_m - c.position_m));
        if r0.z > 0.0 && r1.z <= 0.0 {
            let s = r0.z / (r0.z - r1.z);
            let p = r0 + (r1 - r0) * s;
            let offset = p.xy().norm();
            if offset <= self.carrier.deck_radius_m() {
                let rel_v = after.velocity_m_s - c.velocity_m_s;
                self.contact = ContactState::OnDeck;
                self.deck_point = Vec3::new(p.x, p.y, 0.0);
                self.deck_relative_attitude = c.attitude.inverse() * after.attitude;
                self.ride_deck();
                return Some(ContactEvent::Touchdown(Touchdown {
                    t_s: self.time_s - h + s * h,
                    offset_m: offset,
                    offset_deck_m: [p.x, p.y],
                    armed,
                    vertical_speed_m_s: (c.attitude * Vec3::z()).dot(&rel_v),
                    relative_velocity_m_s: rel_v,
                }));
            }
        }
        if after.position_m.z <= 0.0 {
            self.contact = ContactState::Crashed;
            let mut s = after;
            s.velocity_m_s = Vec3::zeros();
            s.body_rate_flu_rad_s = Vec3::zeros();
            self.follower.set_state(s);
            return Some(ContactEvent::GroundContact(GroundContact {
                t_s: self.time_s,
                position_m: after.position_m,
                velocity_m_s: after.velocity_m_s,
                armed,
            }));
        }
        None
    }

    fn ride_deck(&mut self) {
        let c = self.carrier_now;
        let mut s = *self.follower.state();
        s.position_m = c.position_m + c.attitude * self.deck_point;
        s.velocity_m_s = c.velocity_m_s;
        s.attitude = c.attitude * self.deck_relative_attitude;
        s.body_rate_flu_rad_s = Vec3::zeros();
        self.follower.set_state(s);
    }

    /// The truth now.
    pub fn truth(&self) -> GroundTruth {
        let f = self.follower.state();
        let c = &self.carrier_now;
        GroundTruth {
            time_s: self.time_s,
            follower_position_m: f.position_m,
            follower_velocity_m_s: f.velocity_m_s,
            follower_attitude: f.attitude,
            follower_body_rate_flu_rad_s: f.body_rate_flu_rad_s,
            follower_thrust_n: f.thrust_n,
            follower_armed: self.armed,
            carrier_position_m: c.position_m,
            carrier_velocity_m_s: c.velocity_m_s,
            carrier_acceleration_m_s2: c.acceleration_m_s2,
            deck_attitude: c.attitude,
            deck_radius_m: self.carrier.deck_radius_m(),
            wind_m_s2: self.wind.acceleration_m_s2(),
            contact: self.contact,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::carrier::{CarrierTrajectory, DeckWobble};
    use remora_core::GRAVITY_M_S2;

    const DT: f64 = 0.002;

    fn params(trajectory: CarrierTrajectory, wobble: bool) -> WorldParams {
        let mut p = WorldParams::default();
        p.carrier.trajectory = trajectory;
        if !wobble {
            p.carrier.wobble = DeckWobble {
                roll_amplitude_rad: 0.0,
                pitch_amplitude_rad: 0.0,
                ..Default::default()
            };
        }
        p
    }

    /// Runs disarmed until an event or `t_max`.
    fn drop_from(world: &mut World, t_max: f64) -> Option<ContactEvent> {
        let cmd = RateThrustCommand::default();
        while world.time_s() < t_max {
            if let Some(e) = world.step(DT, &cmd, false) {
                return Some(e);
            }
        }
        None
    }

    #[test]
    fn drop_inside_the_disk_touches_down() {
        // GIVEN a hovering deck at 1 m and the Follower 0.15 m above it, 0.1 m east of centre
        let p = params(
            CarrierTrajectory::Hover {
                center: [0.0, 0.0, 1.0],
            },
            false,
        );
        let mut w = World::new(&p, FollowerState::at_rest(Vec3::new(0.1, 0.0, 1.15)), 1).unwrap();
        // WHEN it is dropped (disarmed)
        let e = drop_from(&mut w, 2.0);
        // THEN it touches down at the fall time √(2h/g), 0.1 m off centre, disarmed, at √(2gh)
        let Some(ContactEvent::Touchdown(td)) = e else {
            panic!("{e:?}")
        };
        let t_fall = (2.0 * 0.15 / GRAVITY_M_S2).sqrt();
        assert!((td.t_s - t_fall).abs() < 2.0 * DT, "{} vs {t_fall}", td.t_s);
        assert!((td.offset_m - 0.1).abs() < 1e-9);
        assert!(!td.armed);
        assert!(
            (td.vertical_speed_m_s + (2.0 * GRAVITY_M_S2 * 0.15).sqrt()).abs() < 0.02,
            "{}",
            td.vertical_speed_m_s
        );
        assert_eq!(w.contact(), ContactState::OnDeck);
        // AND afterwards it rides on the deck, no further event
        assert_eq!(drop_from(&mut w, 3.0), None);
        let t = w.truth();
        assert!(t.height_above_deck_m().abs() < 1e-12 && t.follower_velocity_m_s.norm() < 1e-12);
        assert_eq!(t.contact, ContactState::OnDeck);
    }

    #[test]
    fn drop_outside_the_disk_falls_past_to_the_ground() {
        // GIVEN the Follower 0.3 m east of the centre of a 0.25 m deck
        let p = params(
            CarrierTrajectory::Hover {
                center: [0.0, 0.0, 1.0],
            },
            false,
        );
        let mut w = World::new(&p, FollowerState::at_rest(Vec3::new(0.3, 0.0, 1.15)), 1).unwrap();
        // WHEN dropped
        let e = drop_from(&mut w, 5.0);
        // THEN it crosses the deck plane without contact and hits the ground after √(2·1.15/g)
        let Some(ContactEvent::GroundContact(g)) = e else {
            panic!("{e:?}")
        };
        assert!(
            (g.t_s - (2.0 * 1.15 / GRAVITY_M_S2).sqrt()).abs() < 2.0 * DT,
            "{}",
            g.t_s
        );
        assert!(g.position_m.z <= 0.0 && g.velocity_m_s.z < -4.0);
        assert_eq!(w.contact(), ContactState::Crashed);
        assert_eq!(drop_from(&mut w, 6.0), None);
        assert_eq!(w.truth().follower_velocity_m_s, Vec3::zeros());
    }

    #[test]
    fn touchdown_on_a_moving_tilted_deck_is_relative_to_the_deck() {
        // GIVEN a deck on a line at 0.4 m/s east, wobbling, and a Follower flying with it
        // 0.2 m above the centre (same velocity), then disarmed
        let p = params(
            CarrierTrajectory::Line {
                start: [0.0, 0.0, 1.0],
                velocity: [0.4, 0.0, 0.0],
            },
            true,
        );
        let mut s = FollowerState::at_rest(Vec3::new(0.0, 0.0, 1.2));
        s.velocity_m_s = Vec3::new(0.4, 0.0, 0.0);
        let mut w = World::new(&p, s, 1).unwrap();
        let e = drop_from(&mut w, 2.0);
        // THEN it lands near the centre (drag 0.1/s slows it slightly relative to the deck)
        let Some(ContactEvent::Touchdown(td)) = e else {
            panic!("{e:?}")
        };
        assert!(td.offset_m < 0.02, "{td:?}");
        assert!(td.relative_velocity_m_s.x < 0.0);
        // AND it then moves with the deck
        drop_from(&mut w, 3.0);
        let t = w.truth();
        assert!((t.follower_velocity_m_s - Vec3::new(0.4, 0.0, 0.0)).norm() < 1e-12);
        assert!(t.height_above_deck_m().abs() < 1e-12);
        assert!((t.relative_position_m().xy().norm() - td.offset_m).abs() < 0.01);
    }

    #[test]
    fn the_deck_rising_into_the_follower_is_a_touchdown() {
        // GIVEN a deck climbing at 1 m/s under a Follower hovering 0.5 m above it
        let p = params(
            CarrierTrajectory::Line {
                start: [0.0, 0.0, 1.0],
                velocity: [0.0, 0.0, 1.0],
            },
            false,
        );
        let mut fp = p.clone();
        fp.follower.linear_drag_per_s = 0.0;
        let s = FollowerState::hovering(Vec3::new(0.0, 0.0, 1.5), &fp.follower);
        let mut w = World::new(&fp, s, 1).unwrap();
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust_n: fp.follower.hover_thrust_n(),
        };
        let mut ev = None;
        while ev.is_none() && w.time_s() < 2.0 {
            ev = w.step(DT, &cmd, true);
        }
        let Some(ContactEvent::Touchdown(td)) = ev else {
            panic!("{ev:?}")
        };
        assert!(
            (td.t_s - 0.5).abs() < 1e-6 && td.armed && (td.vertical_speed_m_s + 1.0).abs() < 1e-9,
            "{td:?}"
        );
    }

    #[test]
    fn hovering_world_stays_put_and_large_steps_are_substepped() {
        let mut p = params(
            CarrierTrajectory::Hover {
                center: [0.0, 0.0, 1.0],
            },
            true,
        );
        p.follower.linear_drag_per_s = 0.0;
        let x0 = Vec3::new(0.0, 0.5, 2.5);
        let mut w = World::new(&p, FollowerState::hovering(x0, &p.follower), 1).unwrap();
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::zeros(),
            thrust_n: p.follower.hover_thrust_n(),
        };
        // one call of 1 s = 500 sub-steps
        assert_eq!(w.step(1.0, &cmd, true), None);
        let t = w.truth();
        assert!((t.time_s - 1.0).abs() < 1e-12);
        assert!((t.follower_position_m - x0).norm() < 1e-9);
        assert!(t.follower_armed && t.contact == ContactState::Airborne);
        assert_eq!(t.deck_radius_m, 0.25);
    }

    #[test]
    fn same_seed_same_world_with_gusts() {
        let mut p = params(
            CarrierTrajectory::Circle {
                center: [0.0, 0.0, 1.0],
                radius: 1.0,
                omega: 0.4,
                phase: 0.0,
            },
            true,
        );
        p.wind.gust_std_m_s2 = [0.5, 0.5, 0.2];
        p.wind.mean_m_s2 = [0.3, 0.0, 0.0];
        let s = FollowerState::hovering(Vec3::new(0.0, 0.75, 2.5), &p.follower);
        let cmd = RateThrustCommand {
            body_rate_flu_rad_s: Vec3::new(0.01, 0.0, 0.0),
            thrust_n: 9.9,
        };
        let run = |seed| {
            let mut w = World::new(&p, s, seed).unwrap();
            for _ in 0..1000 {
                w.step(DT, &cmd, true);
            }
            w.truth()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5).follower_position_m, run(6).follower_position_m);
    }

    #[test]
    fn invalid_parameters_are_refused_with_their_keys() {
        let mut p = WorldParams {
            physics_rate_hz: 0.0,
            ..Default::default()
        };
        p.follower.mass_kg = -1.0;
        let err =
            World::new(&p, FollowerState::at_rest(Vec3::new(0.0, 0.0, f64::NAN)), 0).unwrap_err();
        let text = err.to_string();
        for key in ["physics_rate_hz", "follower.mass_kg", "initial"] {
            assert!(text.contains(key), "{key}: {text}");
        }
    }

    #[test]
    fn world_params_parse_from_toml() {
        let p: WorldParams = toml::from_str(
            "physics_rate_hz = 1000.0\n[follower]\nmass_kg = 1.5\n[wind]\nmean_m_s2 = [1.0, 0.0, 0.0]\n[carrier.trajectory]\nkind = \"line\"\nstart = [0.0, 0.0, 1.0]\nvelocity = [0.4, 0.0, 0.0]\n",
        )
        .unwrap();
        assert_eq!(p.physics_rate_hz, 1000.0);
        assert_eq!(p.follower.mass_kg, 1.5);
        assert_eq!(p.follower.rate_time_constant_s, 0.03);
        assert!(toml::from_str::<WorldParams>("[follower]\nmass = 1.5\n").is_err());
    }
}
