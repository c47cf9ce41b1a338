//! The Carrier's own telemetry as its autopilot would send it (GNSS grade): fixes of the true
//! Carrier position and velocity at `rate_hz`, each with white noise per axis and a constant
//! offset (`bias_m`), lost with probability `dropout_prob`, delivered `latency_s` after their
//! time of validity. Reads the [`GroundTruth`] once per physics step; writes
//! [`TelemetrySample`]s (ENU, the world frame, which is the Follower's local frame here).
//!
//! Randomness: its own stream ([`crate::stream::TELEMETRY`]), so adding telemetry to a
//! scenario does not change its wind or camera draws.

use crate::delivery::{InFlight, RateClock, deliver_due};
use crate::world::GroundTruth;
use crate::{stream, stream_rng, v3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use remora_core::Vec3;
use remora_core::check::Checker;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The telemetry model's parameters (scenario `[carrier.telemetry]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryParams {
    /// Fixes per second, Hz, in [0.1, 100]. Default 5.
    pub rate_hz: f64,
    /// Time of validity → delivery, s, in [0, 2]. Default 0.2.
    pub latency_s: f64,
    /// White noise on the position, per ENU axis, m, in [0, 20]. Default 1.0.
    pub position_std_m: f64,
    /// Constant offset of the reported position, ENU, m, each in [-50, 50]. Default 0.
    pub bias_m: [f64; 3],
    /// White noise on the velocity, per ENU axis, m/s, in [0, 10]. Default 0.1.
    pub velocity_std_m_s: f64,
    /// Probability that a fix is lost, in [0, 1]. Default 0.
    pub dropout_prob: f64,
}

impl Default for TelemetryParams {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            latency_s: 0.2,
            position_std_m: 1.0,
            bias_m: [0.0; 3],
            velocity_std_m_s: 0.1,
            dropout_prob: 0.0,
        }
    }
}

impl TelemetryParams {
    /// Checks every field; keys are the field names.
    pub fn validate(&self, c: &mut Checker) {
        c.in_range("rate_hz", self.rate_hz, 0.1, 100.0);
        c.in_range("latency_s", self.latency_s, 0.0, 2.0);
        c.in_range("position_std_m", self.position_std_m, 0.0, 20.0);
        for b in self.bias_m {
            c.in_range("bias_m", b, -50.0, 50.0);
        }
        c.in_range("velocity_std_m_s", self.velocity_std_m_s, 0.0, 10.0);
        c.in_range("dropout_prob", self.dropout_prob, 0.0, 1.0);
    }
}

/// One fix as delivered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetrySample {
    /// Time of validity, s.
    pub valid_t_s: f64,
    /// Delivery time, s.
    pub deliver_t_s: f64,
    /// Reported Carrier position, ENU, m.
    pub position_m: Vec3,
    /// Reported Carrier velocity, ENU, m/s.
    pub velocity_m_s: Vec3,
}

impl InFlight for TelemetrySample {
    fn deliver_t_s(&self) -> f64 {
        self.deliver_t_s
    }
}

/// The telemetry source with its generator and the fixes in flight.
#[derive(Debug, Clone)]
pub struct TelemetryModel {
    params: TelemetryParams,
    fix_clock: RateClock,
    rng: ChaCha8Rng,
    in_flight: VecDeque<TelemetrySample>,
}

impl TelemetryModel {
    /// A source drawing from (`seed`, [`stream::TELEMETRY`]). `params` should be valid.
    pub fn new(params: &TelemetryParams, seed: u64) -> Self {
        Self {
            params: *params,
            fix_clock: RateClock::default(),
            rng: stream_rng(seed, stream::TELEMETRY),
            in_flight: VecDeque::new(),
        }
    }

    /// Call once per physics step with the current truth; returns the fix delivered now, if
    /// any.
    pub fn sample(&mut self, truth: &GroundTruth) -> Option<TelemetrySample> {
        let t = truth.time_s;
        if self.fix_clock.due(t, self.params.rate_hz) {
            let u: f64 = self.rng.random();
            let mut n = || -> f64 { self.rng.sample(StandardNormal) };
            let np = Vec3::new(n(), n(), n());
            let nv = Vec3::new(n(), n(), n());
            if u >= self.params.dropout_prob {
                self.in_flight.push_back(TelemetrySample {
                    valid_t_s: t,
                    deliver_t_s: t + self.params.latency_s,
                    position_m: truth.carrier_position_m
                        + v3(self.params.bias_m)
                        + np * self.params.position_std_m,
                    velocity_m_s: truth.carrier_velocity_m_s + nv * self.params.velocity_std_m_s,
                });
            }
        }
        deliver_due(&mut self.in_flight, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FollowerState, World, WorldParams};

    #[test]
    fn fixes_come_at_the_rate_late_by_the_latency_with_the_bias_and_noise() {
        let params = TelemetryParams {
            bias_m: [1.5, -1.0, 0.5],
            ..Default::default()
        };
        let world_params = WorldParams::default();
        let start = FollowerState::hovering(Vec3::new(5.0, 0.0, 5.0), &world_params.follower);
        let mut world = World::new(&world_params, start, 1).unwrap();
        let mut tm = TelemetryModel::new(&params, 1);
        let dt = 1.0 / world_params.physics_rate_hz;
        let mut fixes = Vec::new();
        for _ in 0..(100.0 / dt) as usize {
            let truth = world.truth();
            if let Some(f) = tm.sample(&truth) {
                assert!((truth.time_s - f.valid_t_s - 0.2).abs() < 1e-6);
                fixes.push(f);
            }
            world.step(
                dt,
                &crate::RateThrustCommand::from_specific_thrust(
                    Vec3::zeros(),
                    remora_core::GRAVITY_M_S2,
                    world_params.follower.mass_kg,
                ),
                true,
            );
        }
        assert!((fixes.len() as i64 - 499).abs() <= 1, "{}", fixes.len());
        // the hover Carrier (the default trajectory) is still: the mean offset is the bias
        let carrier = world.truth().carrier_position_m;
        let mean = fixes.iter().map(|f| f.position_m - carrier).sum::<Vec3>() / fixes.len() as f64;
        assert!((mean - Vec3::new(1.5, -1.0, 0.5)).norm() < 0.2, "{mean}");
        let var = fixes
            .iter()
            .map(|f| (f.position_m - carrier - mean).x.powi(2))
            .sum::<f64>()
            / fixes.len() as f64;
        assert!((var.sqrt() - 1.0).abs() < 0.1, "σ {}", var.sqrt());
    }

    #[test]
    fn dropouts_lose_fixes_and_params_are_checked() {
        let params = TelemetryParams {
            dropout_prob: 1.0,
            ..Default::default()
        };
        let mut tm = TelemetryModel::new(&params, 3);
        let world_params = WorldParams::default();
        let start = FollowerState::hovering(Vec3::new(0.0, 0.0, 5.0), &world_params.follower);
        let world = World::new(&world_params, start, 1).unwrap();
        let mut truth = world.truth();
        for k in 0..5000 {
            truth.time_s = k as f64 * 0.002;
            assert!(tm.sample(&truth).is_none());
        }
        let bad = TelemetryParams {
            rate_hz: 0.0,
            bias_m: [0.0, 99.0, 0.0],
            dropout_prob: 1.5,
            ..Default::default()
        };
        let mut c = Checker::new();
        bad.validate(&mut c);
        let msg = c.finish().unwrap_err().to_string();
        assert!(msg.contains("rate_hz: must be in [0.1, 100]"), "{msg}");
        assert!(
            msg.contains("bias_m: must be in [-50, 50] (got 99)"),
            "{msg}"
        );
        assert!(msg.contains("dropout_prob: must be in [0, 1]"), "{msg}");
    }
}
