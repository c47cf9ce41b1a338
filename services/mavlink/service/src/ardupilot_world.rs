//! The world of an ArduCopter SITL flight as remora's GroundTruth: the Follower from ArduPilot's
//! own simulator state (SIM_STATE: true attitude, position, velocity, body rates), the Carrier
//! from ArduPilot's ship (`SIM_SHIP_*`: the system-id-17 GLOBAL_POSITION_INT reports at 5 Hz,
//! propagated between them on the circle the same parameters define), touchdown from the
//! Follower's arming state (ArduCopter's land detector disarms it). Pure: times in, no I/O.
//!
//! Frames: ENU in metres from the SITL home (`arducopter --home`), converted as ArduPilot's
//! `Location` does (flat earth, 1e-7° of latitude = 0.011131884502145034 m, longitude scaled by
//! cos(latitude)). The ship drives clockwise (its heading grows) at `SIM_SHIP_SPEED` on a circle
//! of diameter `SIM_SHIP_PSIZE`, at the home altitude (the deck is the ground plane).

use remora_core::{Quat, Vec3};
use std::f64::consts::FRAC_PI_2;

/// The SITL home, the origin of the ENU frame, and its conversion (one for the bridge's Carrier
/// telemetry and this world).
pub use remora_mavlink::geo::{GeoOrigin as Origin, LOCATION_SCALING_FACTOR};

/// Below this height above the deck plane the Follower is on it, m (the SITL copter's body
/// origin rests a few centimetres above the ground).
pub const CONTACT_HEIGHT_M: f64 = 0.15;

/// The ship's parameters, as set on ArduPilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipParams {
    /// SIM_SHIP_SPEED, m/s.
    pub speed_m_s: f64,
    /// SIM_SHIP_PSIZE: diameter of the circle, m.
    pub path_diameter_m: f64,
    /// SIM_SHIP_DSIZE: deck radius, m.
    pub deck_radius_m: f64,
}

impl ShipParams {
    /// The ship of a scenario, whose Carrier must be a circle: speed = |omega|·radius, circle
    /// diameter = 2·radius, deck radius = `carrier.deck_radius`. The error names the key.
    pub fn of_scenario(s: &remora_config::Scenario) -> Result<Self, String> {
        let c = &s.carrier;
        if c.trajectory != remora_config::TrajectoryKind::Circle {
            return Err(format!(
                "carrier.trajectory: ArduPilot's ship drives a circle; must be \"circle\" with \
                 --autopilot ardupilot (got {:?})",
                c.trajectory
            ));
        }
        let (Some(radius), Some(omega)) = (c.radius, c.omega) else {
            return Err("carrier.radius and carrier.omega are required for a circle".into());
        };
        Ok(Self {
            speed_m_s: omega.abs() * radius,
            path_diameter_m: 2.0 * radius,
            deck_radius_m: c.deck_radius,
        })
    }
}

/// The Carrier deck at one time, ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeckState {
    pub position: Vec3,
    pub velocity: Vec3,
    pub acceleration: Vec3,
    /// Deck attitude (Carrier FLU → ENU): yaw only, the ship does not roll or pitch.
    pub attitude: Quat,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Report {
    at_ns: u64,
    position: Vec3,
    speed: f64,
    /// Compass heading, rad (0 north, clockwise).
    heading: f64,
}

/// The ship, from its reports, between them on its circle.
#[derive(Debug, Clone)]
pub struct ShipTrack {
    params: ShipParams,
    last: Option<Report>,
    reports: u64,
}

impl ShipTrack {
    pub fn new(params: ShipParams) -> Self {
        Self {
            params,
            last: None,
            reports: 0,
        }
    }

    /// Reports received so far.
    pub fn reports(&self) -> u64 {
        self.reports
    }

    /// A GLOBAL_POSITION_INT of the ship received at `at_ns`: position (ENU), velocity north and
    /// east (cm/s), heading (cdeg). Non-finite or absurd values are refused (`false`).
    pub fn report(
        &mut self,
        at_ns: u64,
        position: Vec3,
        vn_cm_s: i16,
        ve_cm_s: i16,
        hdg_cdeg: u16,
    ) -> bool {
        if !(position.iter().all(|v| v.is_finite()) && hdg_cdeg < 36000) {
            return false;
        }
        let speed = f64::from(vn_cm_s).hypot(f64::from(ve_cm_s)) / 100.0;
        self.last = Some(Report {
            at_ns,
            position,
            speed,
            heading: (f64::from(hdg_cdeg) / 100.0).to_radians(),
        });
        self.reports += 1;
        true
    }

    /// The deck at `now_ns`: at the ship's start (`start`, at rest, heading north) before the
    /// first report, else the last report advanced along the circle.
    pub fn at(&self, now_ns: u64, start: Vec3) -> DeckState {
        let Some(r) = self.last else {
            return deck(start, 0.0, 0.0, 0.0);
        };
        let radius = 0.5 * self.params.path_diameter_m;
        let dt = now_ns.saturating_sub(r.at_ns) as f64 * 1e-9;
        if radius <= 0.0 || r.speed <= 0.0 {
            return deck(r.position, r.heading, r.speed, 0.0);
        }
        // Clockwise: heading grows at v / R; the centre is to the right of the heading.
        let w = r.speed / radius;
        let right = r.heading + FRAC_PI_2;
        let centre = r.position + radius * Vec3::new(right.sin(), right.cos(), 0.0);
        let heading = r.heading + w * dt;
        let from_centre = heading - FRAC_PI_2;
        let position = centre + radius * Vec3::new(from_centre.sin(), from_centre.cos(), 0.0);
        deck(position, heading, r.speed, r.speed * w)
    }
}

/// Deck state at `position` moving at `speed` along compass `heading` (rad), turning right with
/// centripetal acceleration `accel`.
fn deck(position: Vec3, heading: f64, speed: f64, accel: f64) -> DeckState {
    let forward = Vec3::new(heading.sin(), heading.cos(), 0.0);
    let right = Vec3::new(heading.cos(), -heading.sin(), 0.0);
    DeckState {
        position,
        velocity: speed * forward,
        acceleration: accel * right,
        // ENU yaw (counter-clockwise from east) of a compass heading.
        attitude: Quat::from_euler_angles(0.0, 0.0, FRAC_PI_2 - heading),
    }
}

/// How the Follower met the deck plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Touchdown {
    None,
    /// Disarmed by ArduPilot on the deck disk.
    Deck,
    /// On the deck plane outside the disk.
    Ground,
}

/// Touchdown, decided once and then kept: `Deck` when ArduPilot disarmed the Follower (its land
/// detector) within the deck disk at the deck plane, having been armed in flight; `Ground` when
/// it reached the deck plane outside the disk, armed or not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TouchdownDetector {
    state: Touchdown,
    flew: bool,
}

impl Default for TouchdownDetector {
    fn default() -> Self {
        Self {
            state: Touchdown::None,
            flew: false,
        }
    }
}

impl TouchdownDetector {
    /// One observation: Follower and deck positions (ENU), deck radius, armed. Returns the
    /// touchdown so far.
    pub fn step(
        &mut self,
        follower: Vec3,
        deck: Vec3,
        deck_radius_m: f64,
        armed: bool,
    ) -> Touchdown {
        if self.state != Touchdown::None {
            return self.state;
        }
        let height = follower.z - deck.z;
        if armed && height > CONTACT_HEIGHT_M {
            self.flew = true;
        }
        if !self.flew {
            return self.state;
        }
        let offset = (follower.x - deck.x).hypot(follower.y - deck.y);
        if height <= CONTACT_HEIGHT_M {
            if offset > deck_radius_m {
                self.state = Touchdown::Ground;
            } else if !armed {
                self.state = Touchdown::Deck;
            }
        }
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_ship_is_propagated_clockwise_on_its_circle() {
        let params = ShipParams {
            speed_m_s: 0.25,
            path_diameter_m: 2.0,
            deck_radius_m: 0.5,
        };
        let mut s = ShipTrack::new(params);
        // Before any report: at the start, at rest, facing north (ENU yaw π/2).
        let d = s.at(0, Vec3::zeros());
        assert_eq!((d.position, d.velocity), (Vec3::zeros(), Vec3::zeros()));
        // At the origin heading north at 0.25 m/s: the centre is 1 m east.
        assert!(s.report(0, Vec3::zeros(), 25, 0, 0));
        assert!(!s.report(0, Vec3::new(f64::NAN, 0.0, 0.0), 25, 0, 0));
        let d = s.at(0, Vec3::zeros());
        assert!((d.velocity - Vec3::new(0.0, 0.25, 0.0)).norm() < 1e-12);
        assert!((d.acceleration - Vec3::new(0.0625, 0.0, 0.0)).norm() < 1e-12);
        // A quarter turn (π/2 / 0.25 rad/s = 2π s) later: at (1, 1), heading east.
        let quarter = (2.0 * std::f64::consts::PI * 1000.0) as u64 * MS;
        let d = s.at(quarter, Vec3::zeros());
        assert!(
            (d.position - Vec3::new(1.0, 1.0, 0.0)).norm() < 1e-3,
            "{}",
            d.position
        );
        assert!((d.velocity - Vec3::new(0.25, 0.0, 0.0)).norm() < 1e-3);
        let yaw = d.attitude.euler_angles().2;
        assert!(yaw.abs() < 1e-3, "east = ENU yaw 0, got {yaw}");
        // Radius is kept exactly: distance to the centre (1, 0) is 1 at any time.
        for k in 0..50 {
            let p = s.at(k * 317 * MS, Vec3::zeros()).position;
            assert!(((p - Vec3::new(1.0, 0.0, 0.0)).norm() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn touchdown_is_the_disarm_on_the_deck_or_any_contact_outside_it() {
        let deck = Vec3::zeros();
        // On the ground before the flight (disarmed, never flown): nothing.
        let mut t = TouchdownDetector::default();
        assert_eq!(
            t.step(Vec3::new(0.0, 0.0, 0.05), deck, 0.5, false),
            Touchdown::None
        );
        // Flies, comes down on the deck armed (land detector not yet done): nothing yet.
        assert_eq!(
            t.step(Vec3::new(0.0, 0.0, 1.5), deck, 0.5, true),
            Touchdown::None
        );
        assert_eq!(
            t.step(Vec3::new(0.1, 0.0, 0.05), deck, 0.5, true),
            Touchdown::None
        );
        // ArduPilot disarms: landed on the deck, and it stays so.
        assert_eq!(
            t.step(Vec3::new(0.1, 0.0, 0.05), deck, 0.5, false),
            Touchdown::Deck
        );
        assert_eq!(
            t.step(Vec3::new(3.0, 0.0, 0.05), deck, 0.5, false),
            Touchdown::Deck
        );
        // Down outside the disk, armed: ground.
        let mut t = TouchdownDetector::default();
        t.step(Vec3::new(0.0, 0.0, 1.5), deck, 0.5, true);
        assert_eq!(
            t.step(Vec3::new(0.6, 0.0, 0.1), deck, 0.5, true),
            Touchdown::Ground
        );
    }
}
