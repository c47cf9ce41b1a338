//! The Carrier: a trajectory of its deck centre (position, velocity and acceleration, all
//! analytic in t), a deck attitude (constant yaw plus a small roll/pitch wobble) and a deck disk.
//!
//! The deck is the disk of radius `deck_radius_m` centred on the Carrier position, in the plane
//! through that centre with normal R_deck e3. The marker is centred on the deck, its sides along
//! the deck's x and y axes.
//!
//! Trajectories (ENU, t in s from 0):
//! - `hover`: fixed at `center`.
//! - `line`: `start + velocity · t`.
//! - `circle`: θ = `phase` + `omega` t, x = c + r [cos θ, sin θ, 0]; phase 0 starts at
//!   [c_x + r, c_y, c_z], ω > 0 is counter-clockwise seen from above.
//! - `lemniscate`: the lemniscate of **Gerono** (a figure eight), θ = `omega` t,
//!   x = c + a [sin θ, sin θ cos θ, 0] = c + a [sin θ, ½ sin 2θ, 0]: starts at the centre heading
//!   north-east, spans ±a east–west and ±a/2 north–south, period 2π/ω.
//! - `waypoints`: the polyline through `points` at constant `speed`, stopping at the last point,
//!   with its corners smoothed by a causal moving average over `smoothing_s` seconds:
//!   x(t) = (1/T) ∫_{t−T}^{t} p(τ) dτ, p the sharp constant-speed path (p = first point before
//!   t = 0, last point after the end). Hence v(t) = (p(t) − p(t−T))/T is continuous, the
//!   acceleration is bounded (speed/T at the start and stop, ≈ |Δv|/T at a corner), the Carrier
//!   starts at rest exactly on the first point, and it arrives at rest exactly on the last point
//!   T s after the sharp path would have; corners are cut by a chord of about speed·T/4 and the
//!   acceleration is piecewise constant (it jumps at the vertex times t_i and t_i + T).
//!   `smoothing_s = 0` gives the sharp polyline: velocity jumps at the corners, acceleration
//!   reported 0 (the impulses are not represented).

use crate::v3;
use remora_core::check::Checker;
use remora_core::{Quat, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Path of the Carrier's deck centre. In a file: a table with `kind = "hover" | "line" |
/// "circle" | "lemniscate" | "waypoints"` and that kind's keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CarrierTrajectory {
    Hover {
        /// Deck centre, m, ENU.
        center: [f64; 3],
    },
    Line {
        /// Deck centre at t = 0, m, ENU.
        start: [f64; 3],
        /// Constant velocity, m/s, ENU.
        velocity: [f64; 3],
    },
    Circle {
        /// Centre of the circle, m, ENU (the circle is horizontal at height center[2]).
        center: [f64; 3],
        /// Radius, m, > 0.
        radius: f64,
        /// Angular rate, rad/s (> 0 counter-clockwise seen from above; 0 = parked on the circle).
        omega: f64,
        /// Initial phase, rad: 0 = [c_x + r, c_y, c_z], π/2 = [c_x, c_y + r, c_z]. Default 0.
        #[serde(default)]
        phase: f64,
    },
    Lemniscate {
        /// Centre (the crossing point), m, ENU.
        center: [f64; 3],
        /// Half the east–west extent a, m, > 0 (north–south extent is ±a/2).
        half_width: f64,
        /// Angular rate of the parameter, rad/s (period 2π/ω).
        omega: f64,
    },
    Waypoints {
        /// Vertices of the polyline, m, ENU; at least one.
        points: Vec<[f64; 3]>,
        /// Speed along the sharp polyline, m/s, > 0.
        speed: f64,
        /// Corner smoothing window T, s, ≥ 0. Default 1.0.
        #[serde(default = "default_smoothing_s")]
        smoothing_s: f64,
    },
}

fn default_smoothing_s() -> f64 {
    1.0
}

impl Default for CarrierTrajectory {
    /// Hovering at [0, 0, 1] m (the paper's Carrier height).
    fn default() -> Self {
        Self::Hover {
            center: [0.0, 0.0, 1.0],
        }
    }
}

/// Roll and pitch of the deck: roll(t) = A_r sin(2π f_r t), pitch(t) = A_p sin(2π f_p t).
/// Default 2° amplitudes at 0.3 / 0.23 Hz (incommensurate, so the deck never repeats a pose
/// exactly within a landing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeckWobble {
    /// Roll amplitude, rad, in [0, 0.5]. Default 0.0349 (2°).
    pub roll_amplitude_rad: f64,
    /// Pitch amplitude, rad, in [0, 0.5]. Default 0.0349 (2°).
    pub pitch_amplitude_rad: f64,
    /// Roll frequency, Hz, ≥ 0. Default 0.3.
    pub roll_frequency_hz: f64,
    /// Pitch frequency, Hz, ≥ 0. Default 0.23.
    pub pitch_frequency_hz: f64,
}

impl Default for DeckWobble {
    fn default() -> Self {
        Self {
            roll_amplitude_rad: 2.0_f64.to_radians(),
            pitch_amplitude_rad: 2.0_f64.to_radians(),
            roll_frequency_hz: 0.3,
            pitch_frequency_hz: 0.23,
        }
    }
}

/// Everything about the Carrier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarrierParams {
    /// Path of the deck centre. Default hover at [0, 0, 1] m.
    pub trajectory: CarrierTrajectory,
    /// Constant heading of the deck, rad (ENU yaw: 0 = deck x east, counter-clockwise). Default 0.
    pub yaw_rad: f64,
    /// Roll/pitch wobble of the deck.
    pub wobble: DeckWobble,
    /// Radius of the deck disk, m, > 0. Default 0.25.
    pub deck_radius_m: f64,
}

impl Default for CarrierParams {
    fn default() -> Self {
        Self {
            trajectory: CarrierTrajectory::default(),
            yaw_rad: 0.0,
            wobble: DeckWobble::default(),
            deck_radius_m: 0.25,
        }
    }
}

impl CarrierParams {
    pub fn validate(&self, c: &mut Checker) {
        c.section("trajectory", |c| match &self.trajectory {
            CarrierTrajectory::Hover { center } => c.finite("center", center),
            CarrierTrajectory::Line { start, velocity } => {
                c.finite("start", start);
                c.finite("velocity", velocity);
            }
            CarrierTrajectory::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                c.finite("center", center);
                c.positive("radius", *radius);
                c.finite("omega", &[*omega]);
                c.finite("phase", &[*phase]);
            }
            CarrierTrajectory::Lemniscate {
                center,
                half_width,
                omega,
            } => {
                c.finite("center", center);
                c.positive("half_width", *half_width);
                c.finite("omega", &[*omega]);
            }
            CarrierTrajectory::Waypoints {
                points,
                speed,
                smoothing_s,
            } => {
                if points.is_empty() {
                    c.fail("points", "must hold at least one point");
                }
                for (i, p) in points.iter().enumerate() {
                    c.finite(&format!("points[{i}]"), p);
                }
                c.positive("speed", *speed);
                c.non_negative("smoothing_s", *smoothing_s);
            }
        });
        c.finite("yaw_rad", &[self.yaw_rad]);
        c.section("wobble", |c| {
            c.in_range(
                "roll_amplitude_rad",
                self.wobble.roll_amplitude_rad,
                0.0,
                0.5,
            );
            c.in_range(
                "pitch_amplitude_rad",
                self.wobble.pitch_amplitude_rad,
                0.0,
                0.5,
            );
            c.non_negative("roll_frequency_hz", self.wobble.roll_frequency_hz);
            c.non_negative("pitch_frequency_hz", self.wobble.pitch_frequency_hz);
        });
        c.positive("deck_radius_m", self.deck_radius_m);
    }
}

/// The Carrier at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierState {
    /// Deck centre, m, ENU.
    pub position_m: Vec3,
    /// Velocity of the deck centre, m/s, ENU.
    pub velocity_m_s: Vec3,
    /// Acceleration of the deck centre, m/s², ENU.
    pub acceleration_m_s2: Vec3,
    /// Deck attitude: rotates deck-frame vectors into ENU (deck z = the deck normal, up).
    pub attitude: Quat,
}

#[derive(Debug, Clone)]
struct Polyline {
    /// Vertex positions (consecutive duplicates removed).
    points: Vec<Vec3>,
    /// Time at each vertex on the sharp path, s.
    times: Vec<f64>,
    /// ∫_0^{t_i} p(τ) dτ at each vertex, m·s.
    integrals: Vec<Vec3>,
    /// Velocity on segment i (from vertex i to i+1), m/s.
    velocities: Vec<Vec3>,
    smoothing_s: f64,
}

impl Polyline {
    fn new(points: &[[f64; 3]], speed: f64, smoothing_s: f64) -> Self {
        let mut pts: Vec<Vec3> = Vec::with_capacity(points.len());
        for p in points.iter().map(|p| v3(*p)) {
            if pts.last().is_none_or(|q| (p - q).norm() > 0.0) {
                pts.push(p);
            }
        }
        let mut times = vec![0.0];
        let mut integrals = vec![Vec3::zeros()];
        let mut velocities = Vec::new();
        for w in pts.windows(2) {
            let d = w[1] - w[0];
            let dt = d.norm() / speed;
            let i = times.len() - 1;
            times.push(times[i] + dt);
            integrals.push(integrals[i] + (w[0] + w[1]) * (0.5 * dt));
            velocities.push(d / dt);
        }
        Self {
            points: pts,
            times,
            integrals,
            velocities,
            smoothing_s,
        }
    }

    /// Segment index of τ on the sharp path: Some(i) if t_i ≤ τ < t_{i+1}.
    fn segment(&self, tau: f64) -> Option<usize> {
        let n = self.times.len();
        if tau < 0.0 || tau >= self.times[n - 1] {
            return None;
        }
        // first index with t > τ, minus one
        Some(self.times.partition_point(|t| *t <= tau) - 1)
    }

    fn sharp_position(&self, tau: f64) -> Vec3 {
        match self.segment(tau) {
            Some(i) => self.points[i] + self.velocities[i] * (tau - self.times[i]),
            None if tau < 0.0 => self.points[0],
            None => self.points[self.points.len() - 1],
        }
    }

    fn sharp_velocity(&self, tau: f64) -> Vec3 {
        self.segment(tau)
            .map_or(Vec3::zeros(), |i| self.velocities[i])
    }

    /// ∫_0^τ p.
    fn sharp_integral(&self, tau: f64) -> Vec3 {
        match self.segment(tau) {
            Some(i) => {
                let s = tau - self.times[i];
                self.integrals[i] + self.points[i] * s + self.velocities[i] * (0.5 * s * s)
            }
            None if tau < 0.0 => self.points[0] * tau,
            None => {
                let n = self.times.len() - 1;
                self.integrals[n] + self.points[n] * (tau - self.times[n])
            }
        }
    }

    fn kinematics(&self, t: f64) -> (Vec3, Vec3, Vec3) {
        let w = self.smoothing_s;
        if w <= 0.0 {
            return (
                self.sharp_position(t),
                self.sharp_velocity(t),
                Vec3::zeros(),
            );
        }
        let x = (self.sharp_integral(t) - self.sharp_integral(t - w)) / w;
        let v = (self.sharp_position(t) - self.sharp_position(t - w)) / w;
        let a = (self.sharp_velocity(t) - self.sharp_velocity(t - w)) / w;
        (x, v, a)
    }
}

#[derive(Debug, Clone)]
enum Path {
    Hover(Vec3),
    Line {
        start: Vec3,
        velocity: Vec3,
    },
    Circle {
        center: Vec3,
        radius: f64,
        omega: f64,
        phase: f64,
    },
    Lemniscate {
        center: Vec3,
        a: f64,
        omega: f64,
    },
    Waypoints(Polyline),
}

/// The Carrier, ready to be evaluated at any time (allocation only in [`Carrier::new`]).
#[derive(Debug, Clone)]
pub struct Carrier {
    path: Path,
    yaw_rad: f64,
    wobble: DeckWobble,
    deck_radius_m: f64,
}

impl Carrier {
    /// Builds the Carrier. `params` should have been validated.
    pub fn new(params: &CarrierParams) -> Self {
        let path = match &params.trajectory {
            CarrierTrajectory::Hover { center } => Path::Hover(v3(*center)),
            CarrierTrajectory::Line { start, velocity } => Path::Line {
                start: v3(*start),
                velocity: v3(*velocity),
            },
            CarrierTrajectory::Circle {
                center,
                radius,
                omega,
                phase,
            } => Path::Circle {
                center: v3(*center),
                radius: *radius,
                omega: *omega,
                phase: *phase,
            },
            CarrierTrajectory::Lemniscate {
                center,
                half_width,
                omega,
            } => Path::Lemniscate {
                center: v3(*center),
                a: *half_width,
                omega: *omega,
            },
            CarrierTrajectory::Waypoints {
                points,
                speed,
                smoothing_s,
            } => Path::Waypoints(Polyline::new(points, *speed, *smoothing_s)),
        };
        Self {
            path,
            yaw_rad: params.yaw_rad,
            wobble: params.wobble,
            deck_radius_m: params.deck_radius_m,
        }
    }

    /// Radius of the deck disk, m.
    pub fn deck_radius_m(&self) -> f64 {
        self.deck_radius_m
    }

    /// Height of the deck disk's lowest point at `t_s`, m (ENU z): the centre's height less
    /// what the wobble's tilt lowers its rim by.
    pub fn lowest_deck_point_m(&self, t_s: f64) -> f64 {
        let s = self.state(t_s);
        let normal = s.attitude * Vec3::z();
        let sin_tilt = (1.0 - normal.z * normal.z).max(0.0).sqrt();
        s.position_m.z - self.deck_radius_m * sin_tilt
    }

    /// Position, velocity and acceleration of the deck centre at `t_s` (ENU).
    pub fn kinematics(&self, t_s: f64) -> (Vec3, Vec3, Vec3) {
        match &self.path {
            Path::Hover(c) => (*c, Vec3::zeros(), Vec3::zeros()),
            Path::Line { start, velocity } => (start + velocity * t_s, *velocity, Vec3::zeros()),
            Path::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                let th = phase + omega * t_s;
                let (s, c) = th.sin_cos();
                (
                    center + Vec3::new(c, s, 0.0) * *radius,
                    Vec3::new(-s, c, 0.0) * (radius * omega),
                    Vec3::new(c, s, 0.0) * (-radius * omega * omega),
                )
            }
            Path::Lemniscate { center, a, omega } => {
                let th = omega * t_s;
                let (s, c) = th.sin_cos();
                let (s2, c2) = (2.0 * th).sin_cos();
                (
                    center + Vec3::new(s, 0.5 * s2, 0.0) * *a,
                    Vec3::new(c, c2, 0.0) * (a * omega),
                    Vec3::new(-s, -2.0 * s2, 0.0) * (a * omega * omega),
                )
            }
            Path::Waypoints(p) => p.kinematics(t_s),
        }
    }

    /// Deck attitude at `t_s`: R = Rz(yaw) Ry(pitch(t)) Rx(roll(t)).
    pub fn deck_attitude(&self, t_s: f64) -> Quat {
        let w = &self.wobble;
        let roll = w.roll_amplitude_rad * (TAU * w.roll_frequency_hz * t_s).sin();
        let pitch = w.pitch_amplitude_rad * (TAU * w.pitch_frequency_hz * t_s).sin();
        Quat::from_euler_angles(roll, pitch, self.yaw_rad)
    }

    /// The full Carrier state at `t_s`.
    pub fn state(&self, t_s: f64) -> CarrierState {
        let (position_m, velocity_m_s, acceleration_m_s2) = self.kinematics(t_s);
        CarrierState {
            position_m,
            velocity_m_s,
            acceleration_m_s2,
            attitude: self.deck_attitude(t_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn carrier(trajectory: CarrierTrajectory) -> Carrier {
        let p = CarrierParams {
            trajectory,
            ..Default::default()
        };
        let mut c = Checker::new();
        p.validate(&mut c);
        c.finish().unwrap();
        Carrier::new(&p)
    }

    /// Velocity and acceleration equal central differences of position and velocity.
    fn check_derivatives(c: &Carrier, times: impl Iterator<Item = f64>) {
        let h = 1e-5;
        for t in times {
            let (x, v, a) = c.kinematics(t);
            let (xp, vp, _) = c.kinematics(t + h);
            let (xm, vm, _) = c.kinematics(t - h);
            let v_fd = (xp - xm) / (2.0 * h);
            let a_fd = (vp - vm) / (2.0 * h);
            let scale = 1.0 + v.norm();
            assert!(
                (v - v_fd).norm() < 1e-6 * scale,
                "t {t}: v {v:?} fd {v_fd:?} x {x:?}"
            );
            assert!(
                (a - a_fd).norm() < 1e-5 * (1.0 + a.norm()),
                "t {t}: a {a:?} fd {a_fd:?}"
            );
        }
    }

    fn grid() -> impl Iterator<Item = f64> {
        (0..200).map(|k| 0.0137 + k as f64 * 0.1031)
    }

    #[test]
    fn hover_and_line_derivatives() {
        check_derivatives(
            &carrier(CarrierTrajectory::Hover {
                center: [1.0, 2.0, 3.0],
            }),
            grid(),
        );
        let line = carrier(CarrierTrajectory::Line {
            start: [0.0, 0.0, 1.0],
            velocity: [0.4, 0.0, 0.0],
        });
        check_derivatives(&line, grid());
        assert_eq!(line.kinematics(2.5).0, Vec3::new(1.0, 0.0, 1.0));
    }

    #[test]
    fn circle_derivatives_and_radius() {
        let c = carrier(CarrierTrajectory::Circle {
            center: [0.0, 0.0, 1.0],
            radius: 1.0,
            omega: 0.4,
            phase: 0.3,
        });
        check_derivatives(&c, grid());
        for t in grid() {
            let (x, v, a) = c.kinematics(t);
            assert!(((x - Vec3::new(0.0, 0.0, 1.0)).norm() - 1.0).abs() < 1e-12);
            assert!((v.norm() - 0.4).abs() < 1e-12);
            assert!((a.norm() - 0.16).abs() < 1e-12);
        }
    }

    #[test]
    fn circle_phase_convention() {
        let at = |phase: f64| {
            carrier(CarrierTrajectory::Circle {
                center: [0.5, -1.0, 1.0],
                radius: 1.0,
                omega: 0.25,
                phase,
            })
            .kinematics(0.0)
        };
        // phase 0 starts at [c_x + r, c_y, c_z], moving north (counter-clockwise)
        let (x, v, _) = at(0.0);
        assert!((x - Vec3::new(1.5, -1.0, 1.0)).norm() < 1e-12);
        assert!(v.x.abs() < 1e-12 && v.y > 0.0);
        // phase π/2 starts at [c_x, c_y + r, c_z], moving west
        let (x, v, _) = at(FRAC_PI_2);
        assert!((x - Vec3::new(0.5, 0.0, 1.0)).norm() < 1e-12, "{x:?}");
        assert!(v.x < 0.0 && v.y.abs() < 1e-12);
    }

    #[test]
    fn lemniscate_is_gerono() {
        let c = carrier(CarrierTrajectory::Lemniscate {
            center: [0.0, 0.0, 1.0],
            half_width: 2.0,
            omega: 0.5,
        });
        check_derivatives(&c, grid());
        let period = TAU / 0.5;
        // starts at the centre, at quarter period at the east tip, back at half period
        assert!((c.kinematics(0.0).0 - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!((c.kinematics(period / 4.0).0 - Vec3::new(2.0, 0.0, 1.0)).norm() < 1e-12);
        assert!((c.kinematics(period / 2.0).0 - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        // north–south extent ±a/2 at θ = π/4
        assert!((c.kinematics(period / 8.0).0.y - 1.0).abs() < 1e-12);
    }

    fn square() -> CarrierTrajectory {
        CarrierTrajectory::Waypoints {
            points: vec![
                [0.0, 0.0, 1.0],
                [2.0, 0.0, 1.0],
                [2.0, 2.0, 1.0],
                [2.0, 2.0, 1.0],
                [0.0, 2.0, 1.5],
            ],
            speed: 0.5,
            smoothing_s: 1.0,
        }
    }

    #[test]
    fn waypoints_derivatives_away_from_the_acceleration_jumps() {
        // The sharp vertex times are 0, 4, 8, 12.08 s; the acceleration jumps there and T = 1 s later.
        let c = carrier(square());
        let seg3 = (4.0f64 + 0.25).sqrt() / 0.5;
        let jumps = [0.0, 4.0, 8.0, 8.0 + seg3];
        let far = |t: f64| {
            jumps
                .iter()
                .all(|j| (t - j).abs() > 1e-3 && (t - j - 1.0).abs() > 1e-3)
        };
        check_derivatives(
            &c,
            (0..400)
                .map(|k| -1.0 + k as f64 * 0.0417)
                .filter(|t| far(*t)),
        );
        // velocity is continuous everywhere (checked across the jumps with a wider step)
        for j in jumps.iter().flat_map(|j| [*j, j + 1.0]) {
            let dv = (c.kinematics(j + 1e-9).1 - c.kinematics(j - 1e-9).1).norm();
            assert!(dv < 1e-6, "velocity jump {dv} at {j}");
        }
    }

    #[test]
    fn waypoints_start_and_stop_at_rest_on_the_end_points() {
        let c = carrier(square());
        let (x0, v0, _) = c.kinematics(0.0);
        assert!((x0 - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12 && v0.norm() < 1e-12);
        let seg3 = (4.0f64 + 0.25).sqrt() / 0.5;
        let end = 8.0 + seg3 + 1.0;
        for t in [end, end + 5.0] {
            let (x, v, a) = c.kinematics(t);
            assert!((x - Vec3::new(0.0, 2.0, 1.5)).norm() < 1e-9, "{x:?}");
            assert!(v.norm() < 1e-12 && a.norm() < 1e-12);
        }
        // mid-segment the speed is the configured one
        assert!((c.kinematics(2.5).1.norm() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn sharp_waypoints_and_a_single_point() {
        let sharp = carrier(CarrierTrajectory::Waypoints {
            points: vec![[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]],
            speed: 1.0,
            smoothing_s: 0.0,
        });
        assert!((sharp.kinematics(1.5).0 - Vec3::new(1.0, 0.5, 1.0)).norm() < 1e-12);
        assert_eq!(sharp.kinematics(1.5).1, Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(sharp.kinematics(3.0).0, Vec3::new(1.0, 1.0, 1.0));
        let one = carrier(CarrierTrajectory::Waypoints {
            points: vec![[1.0, 2.0, 3.0]],
            speed: 1.0,
            smoothing_s: 1.0,
        });
        assert_eq!(
            one.kinematics(7.0),
            (Vec3::new(1.0, 2.0, 3.0), Vec3::zeros(), Vec3::zeros())
        );
    }

    #[test]
    fn deck_wobble_amplitude_and_yaw() {
        let p = CarrierParams {
            yaw_rad: 0.5,
            ..Default::default()
        };
        let c = Carrier::new(&p);
        let mut max_tilt: f64 = 0.0;
        for k in 0..10_000 {
            let q = c.deck_attitude(k as f64 * 0.01);
            let n = q * Vec3::z();
            max_tilt = max_tilt.max(n.z.acos());
            let (_, _, yaw) = q.euler_angles();
            assert!((yaw - 0.5).abs() < 1e-9);
        }
        // both axes up to 2°: the normal tilts by at most ≈ 2.83°, and does reach more than 2°
        assert!(
            max_tilt < 2.9_f64.to_radians() && max_tilt > 2.0_f64.to_radians(),
            "{}",
            max_tilt.to_degrees()
        );
        let still = Carrier::new(&CarrierParams {
            wobble: DeckWobble {
                roll_amplitude_rad: 0.0,
                pitch_amplitude_rad: 0.0,
                ..Default::default()
            },
            ..Default::default()
        });
        assert_eq!(still.deck_attitude(3.3), Quat::identity());
    }

    #[test]
    fn trajectories_parse_from_toml() {
        let t: CarrierParams = toml::from_str(
            "deck_radius_m = 0.3\n[trajectory]\nkind = \"circle\"\ncenter = [0.0, 0.0, 1.0]\nradius = 1.0\nomega = 0.25\nphase = 1.5707963267948966\n",
        )
        .unwrap();
        assert!(
            matches!(t.trajectory, CarrierTrajectory::Circle { phase, .. } if (phase - FRAC_PI_2).abs() < 1e-15)
        );
        assert_eq!(t.deck_radius_m, 0.3);
        assert_eq!(t.wobble, DeckWobble::default());
        // unknown keys are refused, inside the trajectory too
        let bad = toml::from_str::<CarrierParams>(
            "[trajectory]\nkind = \"hover\"\ncenter = [0.0, 0.0, 1.0]\nradius = 2.0\n",
        );
        assert!(bad.unwrap_err().to_string().contains("radius"));
        assert!(toml::from_str::<CarrierParams>("deck_radius = 0.3\n").is_err());
        // waypoints default their smoothing
        let w: CarrierParams =
            toml::from_str("[trajectory]\nkind = \"waypoints\"\npoints = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]\nspeed = 0.5\n").unwrap();
        assert!(
            matches!(w.trajectory, CarrierTrajectory::Waypoints { smoothing_s, .. } if smoothing_s == 1.0)
        );
    }

    #[test]
    fn validation_names_the_keys() {
        let p = CarrierParams {
            trajectory: CarrierTrajectory::Waypoints {
                points: vec![[0.0, f64::NAN, 1.0]],
                speed: 0.0,
                smoothing_s: 1.0,
            },
            deck_radius_m: 0.0,
            ..Default::default()
        };
        let mut c = Checker::new();
        c.section("carrier", |c| p.validate(c));
        let text = c.finish().unwrap_err().to_string();
        for key in [
            "carrier.trajectory.points[0]",
            "carrier.trajectory.speed",
            "carrier.deck_radius_m",
        ] {
            assert!(text.contains(key), "{key} in {text}");
        }
    }
}
