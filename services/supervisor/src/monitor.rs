//! What the supervisor watches: the latest sample of each input with its arrival time, and the
//! policy's [`Observations`] built from the fresh ones. Shared by `remora sitl` and the
//! `remora-supervisor` service.

use crate::policy::{AutopilotView, EstimateView, Observations, Track};
use remora_config::InputLimits;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, CarrierStatus, FollowerState, GuidanceMode, LandedState,
    VelocityReference,
};

/// The latest sample of a topic, when it arrived (monotonic ns) and how many arrived.
#[derive(Debug, Clone, Copy)]
pub struct Latest<T> {
    pub value: Option<T>,
    pub at_ns: u64,
    pub count: u64,
}

impl<T: Copy> Default for Latest<T> {
    fn default() -> Self {
        Self {
            value: None,
            at_ns: 0,
            count: 0,
        }
    }
}

impl<T: Copy> Latest<T> {
    pub fn set(&mut self, value: T, now_ns: u64) {
        self.value = Some(value);
        self.at_ns = now_ns;
        self.count += 1;
    }

    /// The value if it arrived at most `max_age_s` ago.
    pub fn fresh(&self, now_ns: u64, max_age_s: f64) -> Option<T> {
        self.value
            .filter(|_| now_ns.saturating_sub(self.at_ns) as f64 * 1e-9 <= max_age_s)
    }
}

/// The estimator's status as the policy sees it.
pub fn track(status: Option<CarrierStatus>) -> Track {
    match status {
        Some(CarrierStatus::Tracking) => Track::Tracking,
        Some(CarrierStatus::Coasting) => Track::Coasting,
        Some(CarrierStatus::Lost) => Track::Lost,
        Some(CarrierStatus::Telemetry) => Track::Telemetry,
        _ => Track::Initializing,
    }
}

/// The inputs of the policy.
#[derive(Debug, Clone, Copy, Default)]
pub struct Inputs {
    pub estimate: Latest<CarrierEstimate>,
    pub state: Latest<FollowerState>,
    pub status: Latest<AutopilotStatus>,
    pub reference: Latest<VelocityReference>,
}

impl Inputs {
    /// The policy's view at `now_ns`: stale streams are absent, never assumed fresh.
    pub fn observations(
        &self,
        now_ns: u64,
        limits: &InputLimits,
        graph_ready: bool,
        process_lost: bool,
    ) -> Observations {
        Observations {
            now_s: now_ns as f64 * 1e-9,
            graph_ready,
            estimate: self
                .estimate
                .fresh(now_ns, limits.carrier_estimate_max_age_s)
                .map(|e| EstimateView {
                    status: track(e.status()),
                    // The estimate's age plus its own age since it was stamped.
                    measurement_age_s: e.last_measurement_age_s
                        + now_ns.saturating_sub(e.header.stamp_ns) as f64 * 1e-9,
                    deck_height_m: e.position_enu_m[2],
                    // An initializing (no marker yet: its numbers are zeros) or lost estimate
                    // grants no blind descent whatever its σ says.
                    horizontal_std_m: match e.status() {
                        Some(CarrierStatus::Tracking | CarrierStatus::Coasting) => {
                            e.position_std_m[0].max(e.position_std_m[1])
                        }
                        _ => f64::INFINITY,
                    },
                }),
            // The Follower's height is only used to end an abort climb or to forbid blind
            // descent: a few state periods of staleness are tolerated.
            follower_height_m: self
                .state
                .fresh(now_ns, limits.follower_state_max_age_s * 4.0)
                .map(|s| s.position_enu_m[2]),
            carrier_horizontal_distance_m: match (
                self.state
                    .fresh(now_ns, limits.follower_state_max_age_s * 4.0),
                self.estimate
                    .fresh(now_ns, limits.carrier_estimate_max_age_s),
            ) {
                (Some(s), Some(e)) if e.status() != Some(CarrierStatus::Initializing) => {
                    let d = s.position() - e.position();
                    Some(d.x.hypot(d.y))
                }
                _ => None,
            },
            autopilot: self
                .status
                .fresh(now_ns, limits.autopilot_status_max_age_s)
                .filter(|s| s.link_alive != 0)
                .map(|s| AutopilotView {
                    offboard_active: s.offboard_active != 0,
                    armed: s.armed != 0,
                    landed: s.landed == LandedState::OnGround as u8,
                }),
            landing: self.reference.value.and_then(|r| r.mode()) == Some(GuidanceMode::Land),
            process_lost,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_msgs::Header;

    #[test]
    fn stale_inputs_are_absent() {
        let limits = InputLimits::default();
        let mut inputs = Inputs::default();
        let e = CarrierEstimate {
            header: Header::stamped(1_000_000_000, 0),
            ..tracking_estimate()
        };
        inputs.estimate.set(e, 1_000_000_000);
        let fresh = inputs.observations(1_050_000_000, &limits, true, false);
        assert!(fresh.estimate.is_some());
        assert!((fresh.estimate.unwrap().measurement_age_s - 0.05).abs() < 1e-9);
        let stale = inputs.observations(2_000_000_000, &limits, true, false);
        assert!(stale.estimate.is_none());
        assert!(stale.autopilot.is_none() && stale.follower_height_m.is_none());
    }

    /// A tracking estimate at the origin, at rest.
    fn tracking_estimate() -> CarrierEstimate {
        let o = remora_core::Vec3::zeros();
        let tracking = remora_msgs::CarrierStatus::Tracking;
        CarrierEstimate::new(Header::stamped(0, 0), tracking, &o, &o, &o, &o, 0.0, 0, 0)
    }
}
