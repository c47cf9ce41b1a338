//! [`CarrierFilter`]: the estimator with the motion model chosen by `estimator.model`, behind
//! one type with the estimator's API, for the lockstep simulator and the estimator service.

use crate::estimator::{
    CameraMount, CarrierEstimate, Estimator, Fused, MarkerObservation, Rejection,
};
use crate::filter::{Imm, Kalman};
use crate::history::{FollowerSample, HistoryError};
use crate::model::{
    ConstantAcceleration, ConstantVelocity, CoordinatedTurn, StraightWithAcceleration,
    StraightWithTurnRate,
};
use crate::params::{EstimatorParams, ModelKind};
use remora_core::check::InvalidValues;

/// The constant-acceleration estimator, state [x, v, a].
pub type CaEstimator = Estimator<Kalman<ConstantAcceleration, 9>>;
/// The coordinated-turn EKF, state [x, v, ω].
pub type CtEstimator = Estimator<Kalman<CoordinatedTurn, 7>>;
/// The IMM of constant velocity and coordinated turn, state [x, v, ω] per mode.
pub type ImmEstimator = Estimator<Imm<StraightWithTurnRate, CoordinatedTurn, 7>>;
/// The IMM of constant velocity and constant acceleration, state [x, v, a] per mode.
pub type ImmCaEstimator = Estimator<Imm<StraightWithAcceleration, ConstantAcceleration, 9>>;

/// The Carrier estimator with the model of `params.model`. Every variant has the same
/// latency-exact fusion, gate, re-initialisation and status; only the prediction differs.
// The variants differ in size by their state (the IMM's is the largest); a filter is built once
// and stays in place, so boxing would only add an indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum CarrierFilter {
    /// The paper's constant velocity.
    Cv(crate::CarrierEstimator),
    /// Constant acceleration.
    Ca(CaEstimator),
    /// Coordinated turn (EKF).
    Ct(CtEstimator),
    /// IMM of CV and CT.
    Imm(ImmEstimator),
    /// IMM of CV and CA.
    ImmCa(ImmCaEstimator),
}

/// Calls `$body` with `$e` bound to the inner estimator, whatever the variant.
macro_rules! each {
    ($self:expr, $e:ident => $body:expr) => {
        match $self {
            CarrierFilter::Cv($e) => $body,
            CarrierFilter::Ca($e) => $body,
            CarrierFilter::Ct($e) => $body,
            CarrierFilter::Imm($e) => $body,
            CarrierFilter::ImmCa($e) => $body,
        }
    };
}

/// The constant-velocity model of `p`.
fn cv_model(p: &EstimatorParams) -> ConstantVelocity {
    ConstantVelocity {
        q_v: p.q_v,
        nominal_dt_s: p.nominal_dt_s(),
    }
}

/// The constant-acceleration model of `p`.
fn ca_model(p: &EstimatorParams) -> ConstantAcceleration {
    ConstantAcceleration {
        jerk_psd: p.ca.jerk_psd_m2_s5,
        initial_accel_var: p.ca.initial_accel_std_m_s2.powi(2),
    }
}

/// The coordinated-turn model of `p`.
fn ct_model(p: &EstimatorParams) -> CoordinatedTurn {
    CoordinatedTurn {
        accel_psd: p.ct.accel_psd_m2_s3,
        turn_rate_psd: p.ct.turn_rate_psd_rad2_s3,
        initial_turn_rate_var: p.ct.initial_turn_rate_std_rad_s.powi(2),
    }
}

impl CarrierFilter {
    /// The estimator `params.model` names, with that model's noise parameters. Refuses invalid
    /// parameters (keys as in [`EstimatorParams::validate`], without a section).
    pub fn new(params: EstimatorParams) -> Result<Self, InvalidValues> {
        Ok(match params.model {
            ModelKind::Cv => CarrierFilter::Cv(crate::CarrierEstimator::new(params)?),
            ModelKind::Ca => {
                let model = ca_model(&params);
                CarrierFilter::Ca(Estimator::with_model(params, model)?)
            }
            ModelKind::Ct => {
                let model = ct_model(&params);
                CarrierFilter::Ct(Estimator::with_model(params, model)?)
            }
            ModelKind::Imm => {
                let ct = ct_model(&params);
                let filter = Imm {
                    a: StraightWithTurnRate {
                        cv: cv_model(&params),
                        turn_rate_psd: ct.turn_rate_psd,
                        initial_turn_rate_var: ct.initial_turn_rate_var,
                    },
                    b: CoordinatedTurn {
                        accel_psd: params.imm.turn_accel_psd_m2_s3,
                        ..ct
                    },
                    transition_per_s: params.imm.transition_per_s,
                    initial_probabilities: params.imm.initial_probabilities,
                };
                CarrierFilter::Imm(Estimator::with_filter(params, filter)?)
            }
            ModelKind::ImmCa => {
                let ca = ca_model(&params);
                let filter = Imm {
                    a: StraightWithAcceleration {
                        cv: cv_model(&params),
                        accel_var: ca.initial_accel_var,
                    },
                    b: ca,
                    transition_per_s: params.imm.transition_per_s,
                    initial_probabilities: params.imm.initial_probabilities,
                };
                CarrierFilter::ImmCa(Estimator::with_filter(params, filter)?)
            }
        })
    }

    /// The model in use.
    pub fn model(&self) -> ModelKind {
        match self {
            CarrierFilter::Cv(_) => ModelKind::Cv,
            CarrierFilter::Ca(_) => ModelKind::Ca,
            CarrierFilter::Ct(_) => ModelKind::Ct,
            CarrierFilter::Imm(_) => ModelKind::Imm,
            CarrierFilter::ImmCa(_) => ModelKind::ImmCa,
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &EstimatorParams {
        each!(self, e => e.params())
    }

    /// The camera mounting and measurement model in use.
    pub fn camera(&self) -> &CameraMount {
        each!(self, e => e.camera())
    }

    /// Records a Follower state; see [`Estimator::push_follower`].
    pub fn push_follower(&mut self, sample: FollowerSample) -> Result<(), HistoryError> {
        each!(self, e => e.push_follower(sample))
    }

    /// Uses one marker measurement; see [`Estimator::fuse`].
    pub fn fuse(&mut self, m: &MarkerObservation) -> Result<Fused, Rejection> {
        each!(self, e => e.fuse(m))
    }

    /// The Carrier state predicted to `now_s`; see [`Estimator::estimate_at`].
    pub fn estimate_at(&self, now_s: f64) -> CarrierEstimate {
        each!(self, e => e.estimate_at(now_s))
    }

    /// Whether the manoeuvre detector declares the Carrier manoeuvring.
    pub fn manoeuvring(&self) -> bool {
        each!(self, e => e.manoeuvring())
    }

    /// Forgets the track; see [`Estimator::reset`].
    pub fn reset(&mut self) {
        each!(self, e => e.reset())
    }

    /// The estimated turn rate (rad/s, counter-clockwise seen from above) of the CT and IMM
    /// models (the IMM's mode-weighted value), if initialised.
    pub fn turn_rate_rad_s(&self) -> Option<f64> {
        use crate::model::TURN_RATE;
        match self {
            CarrierFilter::Ct(e) => e.state().map(|(_, s)| s.x[TURN_RATE]),
            CarrierFilter::Imm(e) => e.state().map(|(_, s)| s.combined().x[TURN_RATE]),
            _ => None,
        }
    }

    /// The IMM's mode probabilities ([CV, CT] or [CV, CA]) at the filter time, if this is an
    /// IMM and it is initialised.
    pub fn mode_probabilities(&self) -> Option<[f64; 2]> {
        match self {
            CarrierFilter::Imm(e) => e.state().map(|(_, s)| s.probabilities),
            CarrierFilter::ImmCa(e) => e.state().map(|(_, s)| s.probabilities),
            _ => None,
        }
    }
}
