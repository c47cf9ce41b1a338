//! remora-estimator: the Carrier estimator (paper §IV, docs/estimator.md) as a pure library.
//!
//! A Kalman filter on the Carrier (deck) position and velocity in ENU, from ArUco marker
//! positions measured in the Follower's camera frame. Beyond the paper:
//! - **latency-exact fusion**: each measurement is fused at its capture time, against the
//!   Follower pose interpolated at that time from a history of Follower states; the estimate is
//!   predicted to "now" on request;
//! - a track **status** (initializing / tracking / coasting / lost), the age of the last accepted
//!   measurement, and counts of accepted and rejected measurements by reason;
//! - re-initialisation after loss or after a streak of gated-out measurements;
//! - motion models beside the paper's constant velocity, chosen by `estimator.model`
//!   ([`CarrierFilter`]): constant acceleration, a coordinated turn (EKF, turn rate in the
//!   state) and an IMM of constant velocity and coordinated turn (docs/estimator-models.md);
//! - the Carrier's own **telemetry** as a second source ([`telemetry`]): its own track, noise
//!   and latency, a bias relative to the marker, gates; the estimate when no marker track is
//!   usable.
//!
//! No clock, no I/O, no allocation per step: times are passed in (s, f64), matrices are
//! fixed-size, the history is a fixed-capacity ring.
//!
//! Use: [`CarrierFilter::new`] with [`EstimatorParams`] (or [`CarrierEstimator::new`] for the
//! paper's filter); `push_follower` for every Follower state; `fuse` for every marker
//! measurement; `estimate_at` at the publication rate and after every fusion.

mod carrier_filter;
mod estimator;
mod filter;
mod history;
mod model;
mod params;
pub mod telemetry;

pub use carrier_filter::{CaEstimator, CarrierFilter, CtEstimator, ImmEstimator};
pub use estimator::{
    CameraMount, CarrierEstimate, CarrierEstimator, Estimator, EstimatorStatus, Fused, InitReason,
    MarkerObservation, Rejection, RejectionCounts,
};
pub use filter::{Gaussian, Imm, ImmState, Kalman, Moments, PositionMeasurement, TrackFilter};
pub use history::{FOLLOWER_HISTORY_CAPACITY, FollowerHistory, FollowerSample, HistoryError};
pub use model::{
    ConstantAcceleration, ConstantVelocity, CoordinatedTurn, MotionModel, StraightWithTurnRate,
    TURN_RATE,
};
pub use params::{
    ConstantAccelerationParams, CoordinatedTurnParams, EstimatorParams, ImmParams, ModelKind,
};
