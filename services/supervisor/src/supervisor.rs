//! The supervisor loop, one for every place a flight is supervised: `remora-supervisor` (the
//! vehicle), `remora sitl` (which adds process management, fault injection and the observer)
//! and the lockstep simulator. It reads the samples of its inputs (`graph::SUPERVISOR.inputs`)
//! as they arrive, and at each tick returns the decision the SupervisorCommand carries.
//!
//! - **Freshness**: each input's newest valid sample and its arrival time (monotonic ns);
//!   stale streams are absent from the policy's view ([`Inputs::observations`]). Invalid
//!   samples are refused and counted ([`Supervisor::rejected`]).
//! - **Readiness**: a process of the graph is ready once its first output topic carried a
//!   sample (the rule of `remora_config::graph`); the graph is ready when every watched
//!   process is. The watched processes are those of the list given to [`Supervisor::new`]
//!   whose first output the supervisor reads.
//! - **Policy**: [`Policy`], stepped with the observations, readiness and `process_lost`.
//!
//! Time is injected (`now_ns`); nothing here reads a clock or a port.

use crate::monitor::{Inputs, Latest};
use crate::policy::{Decision, Policy};
use remora_config::graph::{self, ProcessSpec};
use remora_config::{InputLimits, SupervisorParams};
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, FollowerState, MarkerMeasurement, Message, RateThrustCommand,
    SupervisorCommand, VelocityReference,
};

/// The samples the supervisor reads: one variant per topic of `graph::SUPERVISOR.inputs`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    CarrierEstimate(CarrierEstimate),
    AutopilotStatus(AutopilotStatus),
    FollowerState(FollowerState),
    VelocityReference(VelocityReference),
    Marker(MarkerMeasurement),
    RateThrust(RateThrustCommand),
}

impl Sample {
    /// The topic this sample arrives on.
    pub fn topic(&self) -> &'static str {
        match self {
            Sample::CarrierEstimate(_) => CarrierEstimate::TOPIC,
            Sample::AutopilotStatus(_) => AutopilotStatus::TOPIC,
            Sample::FollowerState(_) => FollowerState::TOPIC,
            Sample::VelocityReference(_) => VelocityReference::TOPIC,
            Sample::Marker(_) => MarkerMeasurement::TOPIC,
            Sample::RateThrust(_) => RateThrustCommand::TOPIC,
        }
    }

    fn validate(&self) -> Result<(), remora_msgs::SampleError> {
        match self {
            Sample::CarrierEstimate(s) => s.validate(),
            Sample::AutopilotStatus(s) => s.validate(),
            Sample::FollowerState(s) => s.validate(),
            Sample::VelocityReference(s) => s.validate(),
            Sample::Marker(s) => s.validate(),
            Sample::RateThrust(s) => s.validate(),
        }
    }
}

/// The topics the supervisor reads, in `graph::SUPERVISOR.inputs` order.
pub fn input_topics() -> impl Iterator<Item = &'static str> {
    graph::SUPERVISOR.input_topics()
}

/// Whether the supervisor reads `topic`.
pub fn reads(topic: &str) -> bool {
    graph::SUPERVISOR.reads(topic)
}

/// Freshness, readiness and policy of one flight.
#[derive(Debug, Clone)]
pub struct Supervisor {
    policy: Policy,
    limits: InputLimits,
    inputs: Inputs,
    marker: Latest<MarkerMeasurement>,
    rate_thrust: Latest<RateThrustCommand>,
    /// (process, its readiness topic) for every watched process.
    watched: Vec<(&'static str, &'static str)>,
    rejected: u64,
    last: Decision,
}

impl Supervisor {
    /// `processes`: the graph being supervised (e.g. `graph::vehicle_processes()`); each one
    /// whose first output is an input of the supervisor is watched for readiness.
    pub fn new(params: SupervisorParams, limits: InputLimits, processes: &[ProcessSpec]) -> Self {
        let watched = processes
            .iter()
            .filter_map(|p| {
                let first = p.ready_topic()?;
                reads(first).then_some((p.name, first))
            })
            .collect();
        let policy = Policy::new(params);
        let last = policy.decision();
        Self {
            policy,
            limits,
            inputs: Inputs::default(),
            marker: Latest::default(),
            rate_thrust: Latest::default(),
            watched,
            rejected: 0,
            last,
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The newest valid samples of the policy's inputs.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    /// Samples refused as invalid.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Samples received on `topic` (0 for a topic the supervisor does not read).
    pub fn count(&self, topic: &str) -> u64 {
        match topic {
            remora_msgs::TOPIC_CARRIER_ESTIMATE => self.inputs.estimate.count,
            remora_msgs::TOPIC_AUTOPILOT_STATUS => self.inputs.status.count,
            remora_msgs::TOPIC_FOLLOWER_STATE => self.inputs.state.count,
            remora_msgs::TOPIC_VELOCITY_REFERENCE => self.inputs.reference.count,
            remora_msgs::TOPIC_MARKER => self.marker.count,
            remora_msgs::TOPIC_RATE_THRUST => self.rate_thrust.count,
            _ => 0,
        }
    }

    /// Arrival time (ns) of the newest sample on `topic`, 0 if none.
    pub fn last_arrival_ns(&self, topic: &str) -> u64 {
        match topic {
            remora_msgs::TOPIC_CARRIER_ESTIMATE => self.inputs.estimate.at_ns,
            remora_msgs::TOPIC_AUTOPILOT_STATUS => self.inputs.status.at_ns,
            remora_msgs::TOPIC_FOLLOWER_STATE => self.inputs.state.at_ns,
            remora_msgs::TOPIC_VELOCITY_REFERENCE => self.inputs.reference.at_ns,
            remora_msgs::TOPIC_MARKER => self.marker.at_ns,
            remora_msgs::TOPIC_RATE_THRUST => self.rate_thrust.at_ns,
            _ => 0,
        }
    }

    /// Takes one sample that arrived at `now_ns`; false (and counted) if it is invalid.
    pub fn receive(&mut self, sample: Sample, now_ns: u64) -> bool {
        if sample.validate().is_err() {
            self.rejected += 1;
            return false;
        }
        match sample {
            Sample::CarrierEstimate(s) => self.inputs.estimate.set(s, now_ns),
            Sample::AutopilotStatus(s) => self.inputs.status.set(s, now_ns),
            Sample::FollowerState(s) => self.inputs.state.set(s, now_ns),
            Sample::VelocityReference(s) => self.inputs.reference.set(s, now_ns),
            Sample::Marker(s) => self.marker.set(s, now_ns),
            Sample::RateThrust(s) => self.rate_thrust.set(s, now_ns),
        }
        true
    }

    /// Whether process `name` is ready (its first output seen); true for a process that is
    /// not watched.
    pub fn is_ready(&self, name: &str) -> bool {
        self.watched
            .iter()
            .filter(|(n, _)| *n == name)
            .all(|(_, topic)| self.count(topic) > 0)
    }

    /// The watched processes not ready yet, with the topic each is waiting for.
    pub fn not_ready(&self) -> Vec<(&'static str, &'static str)> {
        self.watched
            .iter()
            .copied()
            .filter(|(_, topic)| self.count(topic) == 0)
            .collect()
    }

    /// Every watched process is ready.
    pub fn graph_ready(&self) -> bool {
        self.not_ready().is_empty()
    }

    /// One tick at `now_ns`: the policy steps on the fresh inputs. `process_lost`: a
    /// flight-critical process is down for good (process management only).
    pub fn step(&mut self, now_ns: u64, process_lost: bool) -> Decision {
        let obs = self
            .inputs
            .observations(now_ns, &self.limits, self.graph_ready(), process_lost);
        self.last = self.policy.step(&obs);
        self.last
    }

    /// The command of the last decision, stamped `stamp_ns`.
    pub fn command(&self, stamp_ns: u64) -> SupervisorCommand {
        self.last.command(stamp_ns)
    }

    /// Stopped while in control: hand back (unless the flight already ended).
    pub fn shut_down(&mut self, now_ns: u64) {
        self.policy.shut_down(now_ns as f64 * 1e-9);
        self.last = self.policy.decision();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use remora_core::{Quat, Vec3};
    use remora_msgs::{CarrierStatus, Header};

    #[test]
    fn readiness_comes_from_the_graph() {
        let s = Supervisor::new(
            SupervisorParams::default(),
            InputLimits::default(),
            &graph::vehicle_processes(),
        );
        // every vehicle process with an output is watched, on its first output
        let mut waiting: Vec<_> = s.not_ready().into_iter().map(|(n, _)| n).collect();
        waiting.sort();
        assert_eq!(
            waiting,
            ["control", "estimator", "guidance", "mavlink", "vision"]
        );
        for p in graph::vehicle_processes() {
            if let Some(first) = p.ready_topic()
                && p.name != "supervisor"
            {
                assert!(
                    reads(first),
                    "the supervisor does not read {first}, so it cannot tell {} ready",
                    p.name
                );
            }
        }
    }

    #[test]
    fn a_process_is_ready_at_its_first_valid_sample_and_invalid_ones_are_counted() {
        let mut s = Supervisor::new(
            SupervisorParams::default(),
            InputLimits::default(),
            &[graph::MAVLINK, graph::ESTIMATOR],
        );
        assert!(!s.graph_ready());
        let state = FollowerState::new(
            Header::stamped(10, 0),
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::zeros(),
        );
        assert!(s.receive(Sample::FollowerState(state), 10));
        assert!(s.is_ready("mavlink") && !s.is_ready("estimator"));
        let mut bad = CarrierEstimate::new(
            Header::stamped(10, 0),
            CarrierStatus::Initializing,
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Vec3::zeros(),
            0.0,
            0,
            0,
        );
        let good = bad;
        bad.position_enu_m[0] = f64::NAN;
        assert!(!s.receive(Sample::CarrierEstimate(bad), 20));
        assert_eq!(s.rejected(), 1);
        assert!(!s.graph_ready());
        assert!(s.receive(Sample::CarrierEstimate(good), 30));
        assert!(s.graph_ready());
        assert_eq!(s.count(remora_msgs::TOPIC_CARRIER_ESTIMATE), 1);
    }
}
