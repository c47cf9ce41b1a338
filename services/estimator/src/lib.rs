//! remora-estimator: the Carrier estimator (paper §IV, DESIGN.md §5) as a pure library.
//!
//! A Kalman filter on the Carrier (deck) position and velocity in ENU, from ArUco marker
//! positions measured in the Follower's camera frame. Beyond the paper:
//! - **latency-exact fusion**: each measurement is fused at its capture time, against the
//!   Follower pose interpolated at that time from a history of Follower states; the estimate is
//!   predicted to "now" on request;
//! - a track **status** (initializing / tracking / coasting / lost), the age of the last accepted
//!   measurement, and counts of accepted and rejected measurements by reason;
//! - re-initialisation after loss or after a streak of gated-out measurements;
//! - the motion model behind a trait ([`MotionModel`]), so richer models can sit beside the
//!   paper's constant-velocity one.
//!
//! No clock, no I/O, no allocation per step: times are passed in (s, f64), matrices are
//! fixed-size, the history is a fixed-capacity ring.
//!
//! Use: [`CarrierEstimator::new`] with [`EstimatorParams`]; [`Estimator::push_follower`] for
//! every Follower state; [`Estimator::fuse`] for every marker measurement;
//! [`Estimator::estimate_at`] at the publication rate and after every fusion.

mod estimator;
mod history;
mod model;
mod params;

pub use estimator::{
    CameraMount, CarrierEstimate, CarrierEstimator, Estimator, EstimatorStatus, Fused, InitReason,
    MarkerObservation, Rejection, RejectionCounts,
};
pub use history::{FOLLOWER_HISTORY_CAPACITY, FollowerHistory, FollowerSample, HistoryError};
pub use model::{ConstantVelocity, MotionModel};
pub use params::EstimatorParams;
