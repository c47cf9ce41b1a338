//! remora: the command line of the landing stack, its lockstep simulator and its reports.
//!
//! - [`lockstep`]: all layers as library calls on simulated time (Monte Carlo, regression,
//!   tuning); deterministic for a seed.
//! - [`report`]: the landing metrics of docs/simulation.md, per run and over a campaign.
//! - [`latency`], [`procstat`], [`flight`]: latency chain, CPU/memory and `remora report LOG`.

pub mod ardupilot;
pub mod envelope;
pub mod estimator_metrics;
pub mod flight;
pub mod landing;
pub mod latency;
pub mod lockstep;
pub mod procstat;
pub mod report;
pub mod sitl;
