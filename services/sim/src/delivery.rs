//! The clock of the simulated sensors (camera model, Carrier telemetry): samples taken at a
//! fixed rate on the physics steps and delivered, in order, after their latency.

use std::collections::VecDeque;

/// Tolerance of the sample-time comparisons, s (physics steps are not exact multiples).
pub(crate) const TIME_EPS_S: f64 = 1e-9;

/// The next sample index of a fixed-rate source: sample k is due at k / rate.
#[derive(Debug, Clone, Default)]
pub(crate) struct RateClock {
    next: u64,
}

impl RateClock {
    /// Whether a sample is due at `t_s` at `rate_hz`; if so, the next one is the first after
    /// `t_s` (steps longer than the period skip samples rather than bunch them).
    pub(crate) fn due(&mut self, t_s: f64, rate_hz: f64) -> bool {
        if t_s + TIME_EPS_S >= self.next as f64 / rate_hz {
            self.next = ((t_s + TIME_EPS_S) * rate_hz).floor() as u64 + 1;
            true
        } else {
            false
        }
    }
}

/// A sample in flight, delivered at its `deliver_t_s`.
pub(crate) trait InFlight {
    fn deliver_t_s(&self) -> f64;
}

/// The oldest sample in flight if it is due at `t_s`.
pub(crate) fn deliver_due<T: InFlight>(in_flight: &mut VecDeque<T>, t_s: f64) -> Option<T> {
    if in_flight
        .front()
        .is_some_and(|m| m.deliver_t_s() <= t_s + TIME_EPS_S)
    {
        in_flight.pop_front()
    } else {
        None
    }
}
