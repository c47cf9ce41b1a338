//! The Follower's recent states, so that a camera measurement is fused against the Follower pose
//! at its capture time, not the pose at the time it arrives.
//!
//! A fixed-capacity ring of [`FOLLOWER_HISTORY_CAPACITY`] samples in strictly increasing time;
//! interpolation is linear in position and velocity and a slerp in attitude. A time outside the
//! history is an error, never a silently clamped pose.

use remora_core::{Quat, Vec3};
use std::fmt;

/// Samples kept (≥ 1.28 s at a 200 Hz Follower state rate).
pub const FOLLOWER_HISTORY_CAPACITY: usize = 256;

/// One Follower state from its autopilot (docs/frames.md, the paper's Assumption 1.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerSample {
    /// Time of validity (s, the host's monotonic clock).
    pub t_s: f64,
    /// Position of the body origin, ENU (m).
    pub position_enu_m: Vec3,
    /// Velocity, ENU (m/s).
    pub velocity_enu_m_s: Vec3,
    /// Attitude R_f: rotates body (FLU) vectors into ENU.
    pub attitude: Quat,
}

impl FollowerSample {
    /// True when every number is finite.
    pub fn is_finite(&self) -> bool {
        self.t_s.is_finite()
            && self.position_enu_m.iter().all(|v| v.is_finite())
            && self.velocity_enu_m_s.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
    }

    const ZERO: FollowerSample = FollowerSample {
        t_s: 0.0,
        position_enu_m: Vec3::new(0.0, 0.0, 0.0),
        velocity_enu_m_s: Vec3::new(0.0, 0.0, 0.0),
        attitude: Quat::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
    };
}

/// Why no Follower pose can be given for a time, or why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HistoryError {
    /// No Follower state received yet.
    Empty,
    /// The time lies before the oldest sample kept, or more than `follower_history_s` before
    /// the newest one.
    TooOld {
        /// Requested time (s).
        t_s: f64,
        /// Oldest time that can be served (s).
        oldest_s: f64,
    },
    /// The time lies more than `follower_max_extrapolation_s` after the newest sample.
    InFuture {
        /// Requested time (s).
        t_s: f64,
        /// Newest sample's time (s).
        newest_s: f64,
    },
    /// A pushed sample (or a requested time) has a non-finite number, or a degenerate attitude
    /// quaternion (norm < 0.5).
    NonFinite,
    /// A pushed sample is not strictly after the newest one (duplicate or out of order).
    NotIncreasing {
        /// The pushed sample's time (s).
        t_s: f64,
        /// Newest sample's time (s).
        newest_s: f64,
    },
}

impl fmt::Display for HistoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HistoryError::Empty => write!(f, "no Follower state received yet"),
            HistoryError::TooOld { t_s, oldest_s } => {
                write!(
                    f,
                    "t = {t_s} s is older than the Follower history (oldest {oldest_s} s)"
                )
            }
            HistoryError::InFuture { t_s, newest_s } => write!(
                f,
                "t = {t_s} s is after the newest Follower state ({newest_s} s) beyond the \
                 extrapolation limit"
            ),
            HistoryError::NonFinite => write!(f, "non-finite Follower state or time"),
            HistoryError::NotIncreasing { t_s, newest_s } => write!(
                f,
                "Follower state at {t_s} s is not after the newest one ({newest_s} s)"
            ),
        }
    }
}

impl std::error::Error for HistoryError {}

/// Fixed-capacity ring of Follower states, oldest overwritten first. No allocation.
#[derive(Debug, Clone)]
pub struct FollowerHistory {
    samples: [FollowerSample; FOLLOWER_HISTORY_CAPACITY],
    /// Index of the oldest sample.
    head: usize,
    len: usize,
    /// Largest age (s) below the newest sample served.
    max_age_s: f64,
    /// Largest extrapolation (s) after the newest sample served.
    max_extrapolation_s: f64,
}

impl FollowerHistory {
    /// An empty history serving times in [newest − `max_age_s`, newest + `max_extrapolation_s`]
    /// (and never before the oldest sample kept).
    pub fn new(max_age_s: f64, max_extrapolation_s: f64) -> Self {
        Self {
            samples: [FollowerSample::ZERO; FOLLOWER_HISTORY_CAPACITY],
            head: 0,
            len: 0,
            max_age_s,
            max_extrapolation_s,
        }
    }

    /// Number of samples kept.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no sample is kept.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// The `i`-th sample, oldest first (`i < len`).
    fn get(&self, i: usize) -> &FollowerSample {
        &self.samples[(self.head + i) % FOLLOWER_HISTORY_CAPACITY]
    }

    /// The newest sample.
    pub fn newest(&self) -> Option<&FollowerSample> {
        (self.len > 0).then(|| self.get(self.len - 1))
    }

    /// The oldest sample.
    pub fn oldest(&self) -> Option<&FollowerSample> {
        (self.len > 0).then(|| self.get(0))
    }

    /// Appends a sample; refuses a non-finite one or one not strictly after the newest. The
    /// attitude is renormalised.
    pub fn push(&mut self, sample: FollowerSample) -> Result<(), HistoryError> {
        if !sample.is_finite() || sample.attitude.coords.norm() < 0.5 {
            return Err(HistoryError::NonFinite);
        }
        if let Some(newest) = self.newest()
            && sample.t_s <= newest.t_s
        {
            return Err(HistoryError::NotIncreasing {
                t_s: sample.t_s,
                newest_s: newest.t_s,
            });
        }
        let sample = FollowerSample {
            attitude: Quat::new_normalize(sample.attitude.into_inner()),
            ..sample
        };
        if self.len < FOLLOWER_HISTORY_CAPACITY {
            let i = (self.head + self.len) % FOLLOWER_HISTORY_CAPACITY;
            self.samples[i] = sample;
            self.len += 1;
        } else {
            self.samples[self.head] = sample;
            self.head = (self.head + 1) % FOLLOWER_HISTORY_CAPACITY;
        }
        Ok(())
    }

    /// The Follower state at `t_s`: interpolated between the two samples around it (linear
    /// position and velocity, slerp attitude), or extrapolated a little past the newest sample
    /// (position along its velocity, velocity and attitude held).
    pub fn at(&self, t_s: f64) -> Result<FollowerSample, HistoryError> {
        if !t_s.is_finite() {
            return Err(HistoryError::NonFinite);
        }
        let (Some(oldest), Some(newest)) = (self.oldest(), self.newest()) else {
            return Err(HistoryError::Empty);
        };
        let oldest_s = oldest.t_s.max(newest.t_s - self.max_age_s);
        if t_s < oldest_s {
            return Err(HistoryError::TooOld { t_s, oldest_s });
        }
        if t_s >= newest.t_s {
            let ahead = t_s - newest.t_s;
            if ahead > self.max_extrapolation_s {
                return Err(HistoryError::InFuture {
                    t_s,
                    newest_s: newest.t_s,
                });
            }
            return Ok(FollowerSample {
                t_s,
                position_enu_m: newest.position_enu_m + newest.velocity_enu_m_s * ahead,
                ..*newest
            });
        }
        // Binary search for the last sample at or before t (exists: oldest.t ≤ t < newest.t).
        let (mut lo, mut hi) = (0, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.get(mid).t_s <= t_s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (a, b) = (self.get(lo), self.get(hi));
        let s = (t_s - a.t_s) / (b.t_s - a.t_s);
        Ok(FollowerSample {
            t_s,
            position_enu_m: a.position_enu_m.lerp(&b.position_enu_m, s),
            velocity_enu_m_s: a.velocity_enu_m_s.lerp(&b.velocity_enu_m_s, s),
            attitude: slerp(&a.attitude, &b.attitude, s),
        })
    }
}

/// Shortest-path slerp, exact for a constant body rate between the two samples and well defined
/// for nearly equal attitudes (where nalgebra's `try_slerp` gives up).
fn slerp(a: &Quat, b: &Quat, s: f64) -> Quat {
    // Body-frame increment a⁻¹ b; `scaled_axis` takes the shortest rotation (angle ≤ π).
    let delta = a.inverse() * b;
    a * Quat::from_scaled_axis(delta.scaled_axis() * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Follower on a straight line, constant body rate about a fixed axis.
    fn truth(t: f64) -> FollowerSample {
        let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
        FollowerSample {
            t_s: t,
            position_enu_m: Vec3::new(1.0, -2.0, 3.0) + Vec3::new(0.5, 0.2, -0.1) * t,
            velocity_enu_m_s: Vec3::new(0.5, 0.2, -0.1) + Vec3::new(0.1, 0.0, 0.3) * t,
            attitude: Quat::from_euler_angles(0.1, -0.2, 0.3)
                * Quat::from_scaled_axis(axis * (0.9 * t)),
        }
    }

    fn filled(n: usize, dt: f64) -> FollowerHistory {
        let mut h = FollowerHistory::new(10.0, 0.01);
        for i in 0..n {
            h.push(truth(i as f64 * dt)).unwrap();
        }
        h
    }

    #[test]
    fn interpolation_is_exact_on_linear_motion_and_constant_rate() {
        // GIVEN samples of linear motion and constant-rate rotation at irregular-free 200 Hz
        let h = filled(100, 0.005);
        // WHEN queried between samples
        for k in 0..400 {
            let t = 0.0001 + k as f64 * 0.00123;
            let got = h.at(t).unwrap();
            let want = truth(t);
            // THEN position, velocity and attitude are the truth's
            assert!(
                (got.position_enu_m - want.position_enu_m).norm() < 1e-12,
                "t={t}"
            );
            assert!((got.velocity_enu_m_s - want.velocity_enu_m_s).norm() < 1e-12);
            assert!(got.attitude.angle_to(&want.attitude) < 1e-9, "t={t}");
            assert_eq!(got.t_s, t);
        }
        // AND a sample time returns that sample exactly
        let got = h.at(0.25).unwrap();
        assert!((got.position_enu_m - truth(0.25).position_enu_m).norm() < 1e-12);
    }

    #[test]
    fn ring_overwrites_oldest_and_keeps_order() {
        // GIVEN more samples than capacity
        let h = filled(FOLLOWER_HISTORY_CAPACITY + 44, 0.005);
        // THEN the oldest kept is sample 44 and interpolation still works near both ends
        assert_eq!(h.len(), FOLLOWER_HISTORY_CAPACITY);
        assert!((h.oldest().unwrap().t_s - 44.0 * 0.005).abs() < 1e-12);
        assert!(matches!(h.at(0.1), Err(HistoryError::TooOld { .. })));
        let t = 44.0 * 0.005 + 0.0021;
        assert!((h.at(t).unwrap().position_enu_m - truth(t).position_enu_m).norm() < 1e-12);
        let t = (FOLLOWER_HISTORY_CAPACITY + 43) as f64 * 0.005 - 0.0007;
        assert!((h.at(t).unwrap().position_enu_m - truth(t).position_enu_m).norm() < 1e-12);
    }

    #[test]
    fn out_of_range_times_are_errors() {
        // GIVEN an empty history
        let mut h = FollowerHistory::new(0.2, 0.01);
        // THEN any time is an error
        assert_eq!(h.at(0.0), Err(HistoryError::Empty));
        // GIVEN samples over [0, 0.5] s, serving 0.2 s back and 0.01 s ahead
        for i in 0..=100 {
            h.push(truth(i as f64 * 0.005)).unwrap();
        }
        // THEN too old, too far ahead and NaN are errors
        assert!(matches!(h.at(0.29), Err(HistoryError::TooOld { .. })));
        assert!(matches!(h.at(0.52), Err(HistoryError::InFuture { .. })));
        assert_eq!(h.at(f64::NAN), Err(HistoryError::NonFinite));
        // AND a little ahead is extrapolated along the newest velocity, attitude held
        let newest = truth(0.5);
        let got = h.at(0.505).unwrap();
        let want = newest.position_enu_m + newest.velocity_enu_m_s * 0.005;
        assert!((got.position_enu_m - want).norm() < 1e-12);
        assert_eq!(got.attitude, newest.attitude);
        assert!(h.at(0.31).is_ok());
    }

    #[test]
    fn bad_samples_are_refused() {
        // GIVEN a history with one sample
        let mut h = FollowerHistory::new(1.0, 0.01);
        h.push(truth(1.0)).unwrap();
        // THEN a non-finite, a duplicate and an older sample are refused, nothing is stored
        let mut bad = truth(2.0);
        bad.position_enu_m.y = f64::NAN;
        assert_eq!(h.push(bad), Err(HistoryError::NonFinite));
        assert!(matches!(
            h.push(truth(1.0)),
            Err(HistoryError::NotIncreasing { .. })
        ));
        assert!(matches!(
            h.push(truth(0.5)),
            Err(HistoryError::NotIncreasing { .. })
        ));
        assert_eq!(h.len(), 1);
    }

    #[test]
    fn slerp_takes_the_short_way_and_handles_equal_attitudes() {
        // GIVEN two attitudes 0.2 rad apart, the second with a flipped quaternion sign
        let a = Quat::from_euler_angles(0.0, 0.0, 1.0);
        let b = Quat::from_euler_angles(0.0, 0.0, 1.2);
        let b_neg = Quat::new_unchecked(-b.into_inner());
        // THEN the midpoint is at 1.1 rad either way
        let want = Quat::from_euler_angles(0.0, 0.0, 1.1);
        assert!(slerp(&a, &b_neg, 0.5).angle_to(&want) < 1e-12);
        assert!(slerp(&a, &a, 0.3).angle_to(&a) < 1e-15);
    }
}
