//! The landing metrics of one flight (docs/simulation.md), accumulated from ground truth as the flight
//! goes. The lockstep simulator, `remora sitl` and `remora report LOG` feed the same observer, so
//! the three report the same quantities with the same definitions.

use crate::estimator_metrics::EstimatorMetrics;
use crate::report::{Outcome, RunMetrics, Running};
use remora_core::Vec3;
use remora_guidance::Mode;

/// How the Follower met the deck or the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Contact {
    /// Touched the deck disk; `offset_m` from its centre; `armed` at that moment.
    Deck { offset_m: f64, armed: bool },
    /// Anything else: the ground, or below the deck plane outside the disk.
    Ground,
}

/// Accumulates one flight's metrics. Times are the flight's own clock, s, 0 = landing start.
#[derive(Debug, Clone)]
pub struct LandingObserver {
    duration_s: f64,
    land_time_s: Option<f64>,
    final_inplane_m: Option<f64>,
    inplane: Running,
    last_mode: Option<Mode>,
    switches: u32,
    max_rate: f64,
    max_descent: f64,
    contact: Option<(f64, Contact)>,
    aborted: bool,
    go_arounds: u32,
    /// The supervisor's reason for ending the flight (`Reason::name`), if it gave one.
    reason: Option<&'static str>,
    end_time_s: f64,
    estimator: EstimatorMetrics,
    estimator_used: bool,
}

impl LandingObserver {
    /// `estimator_period_s`: the estimator's nominal period (for the velocity lag).
    pub fn new(duration_s: f64, estimator_period_s: f64) -> Self {
        Self {
            duration_s,
            land_time_s: None,
            final_inplane_m: None,
            inplane: Running::default(),
            last_mode: None,
            switches: 0,
            max_rate: 0.0,
            max_descent: 0.0,
            contact: None,
            aborted: false,
            go_arounds: 0,
            reason: None,
            end_time_s: 0.0,
            estimator: EstimatorMetrics::new(estimator_period_s, duration_s),
            estimator_used: false,
        }
    }

    /// A guidance step at `t_s` in `mode`, with the true relative position e_p = x_f − x_t
    /// (ENU) at that time. Samples before t = 0 (not yet in control) are ignored.
    pub fn guidance(&mut self, t_s: f64, mode: Mode, true_relative_m: Vec3) {
        if t_s < 0.0 || self.land_time_s.is_some() {
            return;
        }
        let r = true_relative_m.x.hypot(true_relative_m.y);
        self.inplane.push(r);
        if let Some(last) = self.last_mode {
            let sync_approach = |m: Mode| matches!(m, Mode::Synchronize | Mode::Approach);
            if last != mode && sync_approach(last) && sync_approach(mode) {
                self.switches += 1;
            }
        }
        self.last_mode = Some(mode);
        if mode == Mode::Land {
            self.land_time_s = Some(t_s);
            self.final_inplane_m = Some(r);
        }
        self.end_time_s = self.end_time_s.max(t_s);
    }

    /// The true vertical velocity of the Follower relative to the deck, m/s (before land mode).
    pub fn relative_vertical_velocity(&mut self, t_s: f64, v_rel_z_m_s: f64) {
        if t_s >= 0.0 && self.land_time_s.is_none() && v_rel_z_m_s.is_finite() {
            self.max_descent = self.max_descent.max(-v_rel_z_m_s);
        }
    }

    /// A body-rate command was sent, rad/s (norm).
    pub fn body_rate_command(&mut self, norm_rad_s: f64) {
        if norm_rad_s.is_finite() {
            self.max_rate = self.max_rate.max(norm_rad_s);
        }
    }

    /// A Carrier estimate at `t_s`: `Some((position, velocity))` while tracking, `None` when the
    /// estimate is not usable (breaks the velocity-lag series).
    pub fn estimate(
        &mut self,
        estimate: Option<(Vec3, Vec3)>,
        true_position: Vec3,
        true_velocity: Vec3,
    ) {
        self.estimator_used = true;
        match estimate {
            Some((p, v)) => self.estimator.push(p, v, true_position, true_velocity),
            None => self.estimator.gap(),
        }
    }

    /// A GroundTruth sample of the graph (SITL, or a flight log): the flight's clock, the
    /// vertical velocity relative to the deck, and contact. Samples before the landing start
    /// (world time 0, frozen until offboard engages) are ignored.
    pub fn ground_truth(&mut self, t: &remora_msgs::GroundTruth) {
        let ts = t.sim_time_s;
        if ts <= 0.0 {
            return;
        }
        self.time(ts);
        self.relative_vertical_velocity(
            ts,
            t.follower_velocity_enu_m_s[2] - t.carrier_velocity_enu_m_s[2],
        );
        match t.contact() {
            Some(remora_msgs::Contact::Deck) => {
                let dx = t.follower_position_enu_m[0] - t.carrier_position_enu_m[0];
                let dy = t.follower_position_enu_m[1] - t.carrier_position_enu_m[1];
                self.contact(
                    ts,
                    Contact::Deck {
                        offset_m: dx.hypot(dy),
                        armed: t.armed != 0,
                    },
                );
            }
            Some(remora_msgs::Contact::Ground) => self.contact(ts, Contact::Ground),
            _ => {}
        }
    }

    /// A VelocityReference of the graph with the newest GroundTruth before it: the guidance step
    /// in its mode at the true relative position. Returns what was recorded, `(t_s, mode, e_p)`,
    /// `None` before the landing start or for a reference without a valid mode.
    pub fn velocity_reference(
        &mut self,
        v: &remora_msgs::VelocityReference,
        t: &remora_msgs::GroundTruth,
    ) -> Option<(f64, Mode, Vec3)> {
        let mode = v.mode()?;
        if t.sim_time_s <= 0.0 {
            return None;
        }
        let rel = Vec3::from(t.follower_position_enu_m) - Vec3::from(t.carrier_position_enu_m);
        let mode = Mode::from_u8(mode as u8).unwrap_or(Mode::Synchronize);
        self.guidance(t.sim_time_s, mode, rel);
        Some((t.sim_time_s, mode, rel))
    }

    /// A CarrierEstimate of the graph with the newest GroundTruth before it (estimator error and
    /// velocity lag; a non-tracking estimate breaks the series). Ignored before the landing
    /// start; returns whether it was used.
    pub fn carrier_estimate(
        &mut self,
        e: &remora_msgs::CarrierEstimate,
        t: &remora_msgs::GroundTruth,
    ) -> bool {
        if t.sim_time_s <= 0.0 {
            return false;
        }
        let tracking = e.status() == Some(remora_msgs::CarrierStatus::Tracking);
        self.estimate(
            tracking.then(|| (Vec3::from(e.position_enu_m), Vec3::from(e.velocity_enu_m_s))),
            Vec3::from(t.carrier_position_enu_m),
            Vec3::from(t.carrier_velocity_enu_m_s),
        );
        true
    }

    /// The first contact ends the flight.
    pub fn contact(&mut self, t_s: f64, contact: Contact) {
        if self.contact.is_none() {
            self.contact = Some((t_s, contact));
            self.end_time_s = self.end_time_s.max(t_s);
        }
    }

    /// The supervisor aborted the landing (and handed back), for `reason` (`Reason::name`,
    /// e.g. "marker_lost", "not_acquired"; None if it gave none).
    pub fn aborted(&mut self, t_s: f64, reason: Option<&'static str>) {
        self.aborted = true;
        self.reason = self.reason.or(reason);
        self.end_time_s = self.end_time_s.max(t_s);
    }

    /// The supervisor's go-around count at the end of the flight.
    pub fn go_arounds(&mut self, n: u32) {
        self.go_arounds = n;
    }

    /// The time the flight was observed to, s.
    pub fn time(&mut self, t_s: f64) {
        self.end_time_s = self.end_time_s.max(t_s);
    }

    pub fn land_time_s(&self) -> Option<f64> {
        self.land_time_s
    }

    pub fn has_contact(&self) -> bool {
        self.contact.is_some()
    }

    /// The metrics. Outcome: landed = land mode within the duration, then a disarmed touchdown
    /// on the deck; crashed = any other contact; aborted = handed back without contact;
    /// timeout = none of these.
    pub fn finish(&self, seed: u64) -> RunMetrics {
        let (outcome, touchdown_offset_m) = match self.contact {
            Some((_, Contact::Deck { offset_m, armed })) => {
                let landed = !armed && self.land_time_s.is_some_and(|t| t <= self.duration_s);
                (
                    if landed {
                        Outcome::Landed
                    } else {
                        Outcome::Crashed
                    },
                    Some(offset_m),
                )
            }
            Some((_, Contact::Ground)) => (Outcome::Crashed, None),
            None if self.aborted => (Outcome::Aborted, None),
            None => (Outcome::Timeout, None),
        };
        let reason = match outcome {
            Outcome::Aborted => self.reason.unwrap_or("aborted"),
            Outcome::Landed => "landed",
            Outcome::Crashed => "crashed",
            Outcome::Timeout => "timeout",
        };
        RunMetrics {
            seed,
            outcome,
            reason,
            success: outcome == Outcome::Landed,
            ttl_s: self.land_time_s,
            final_inplane_error_m: self.final_inplane_m,
            inplane_error_mean_m: self.inplane.mean(),
            inplane_error_std_m: self.inplane.std(),
            mode_switches: self.switches,
            go_arounds: self.go_arounds,
            touchdown_offset_m,
            estimator: if self.estimator_used {
                self.estimator.finish()
            } else {
                None
            },
            max_body_rate_cmd_rad_s: self.max_rate,
            max_descent_speed_m_s: self.max_descent,
            end_time_s: self.end_time_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_landing_is_counted_as_one() {
        let mut o = LandingObserver::new(40.0, 0.01);
        o.guidance(0.0, Mode::Synchronize, Vec3::new(0.0, -0.25, 1.5));
        o.guidance(1.0, Mode::Approach, Vec3::new(0.0, -0.01, 1.4));
        o.guidance(1.5, Mode::Synchronize, Vec3::new(0.0, -0.09, 1.3));
        o.guidance(2.0, Mode::Approach, Vec3::new(0.0, -0.01, 1.2));
        o.guidance(6.0, Mode::Land, Vec3::new(0.02, 0.0, 0.15));
        o.guidance(6.1, Mode::Land, Vec3::new(0.5, 0.0, 0.10));
        o.contact(
            6.2,
            Contact::Deck {
                offset_m: 0.03,
                armed: false,
            },
        );
        let m = o.finish(1);
        assert_eq!(m.outcome, Outcome::Landed);
        assert_eq!(m.ttl_s, Some(6.0));
        assert_eq!(m.final_inplane_error_m, Some(0.02));
        assert_eq!(m.mode_switches, 3);
        // Samples after land mode are not part of the landing's in-plane statistics.
        assert!((m.inplane_error_mean_m - (0.25 + 0.01 + 0.09 + 0.01 + 0.02) / 5.0).abs() < 1e-12);
    }

    #[test]
    fn armed_or_late_touchdowns_and_ground_are_crashes() {
        let mut o = LandingObserver::new(40.0, 0.01);
        o.contact(
            3.0,
            Contact::Deck {
                offset_m: 0.1,
                armed: true,
            },
        );
        assert_eq!(o.finish(1).outcome, Outcome::Crashed);
        let mut o = LandingObserver::new(5.0, 0.01);
        o.guidance(6.0, Mode::Land, Vec3::zeros());
        o.contact(
            6.2,
            Contact::Deck {
                offset_m: 0.0,
                armed: false,
            },
        );
        assert_eq!(o.finish(1).outcome, Outcome::Crashed);
        let mut o = LandingObserver::new(40.0, 0.01);
        o.contact(3.0, Contact::Ground);
        assert_eq!(o.finish(1).outcome, Outcome::Crashed);
    }

    #[test]
    fn abort_and_timeout() {
        let mut o = LandingObserver::new(40.0, 0.01);
        o.aborted(12.0, Some("not_acquired"));
        assert_eq!(o.finish(1).outcome, Outcome::Aborted);
        assert_eq!(o.finish(1).reason, "not_acquired");
        assert_eq!(
            LandingObserver::new(40.0, 0.01).finish(1).outcome,
            Outcome::Timeout
        );
    }
}
