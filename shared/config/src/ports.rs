//! A service's ports, opened from its entry in the process graph ([`crate::graph`]): the
//! buffering of each subscriber and the age limit of its gate come from the entry, the sample
//! type from the typed topic (`remora_msgs::topic`), so the code says only which port it takes.
//!
//! ```no_run
//! use remora_config::{Config, graph, ports::Ports};
//! use remora_msgs::topic;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = Config::default();
//! let bus = remora_bus::Bus::open("main", "control")?;
//! let mut ports = Ports::open(&bus, &graph::CONTROL, &config)?;
//! let states = ports.input(topic::FOLLOWER_STATE)?; // Input<FollowerState>: subscriber + gate
//! let references = ports.input(topic::VELOCITY_REFERENCE)?;
//! let statuses = ports.input(topic::AUTOPILOT_STATUS)?;
//! let commands = ports.output(topic::RATE_THRUST)?; // Publisher<RateThrustCommand>
//! ports.finish()?; // every port of graph::CONTROL is open
//! # Ok(()) }
//! ```
//!
//! A port the entry does not list, a topic of another type, a port of the entry left unopened
//! ([`Ports::finish`]) or an age key the configuration lacks is an error at start, naming the
//! process and the topic.

use crate::Config;
use crate::graph::{InPort, MaxAge, ProcessSpec};
use remora_bus::{
    Bus, BusError, FramePublisher, FramePublisherOptions, FrameSubscriber, Input, InputGate,
    Publisher,
};
use remora_msgs::{FrameHeader, Message, Topic};

/// Why a port could not be opened from the graph.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// The process's graph entry does not list this port.
    #[error(
        "{process}: {topic} is not an {direction} of its graph entry (shared/config/src/graph.rs)"
    )]
    NotInGraph {
        process: &'static str,
        topic: &'static str,
        direction: &'static str,
    },
    /// A port opened twice.
    #[error("{process}: {topic} opened twice")]
    Twice {
        process: &'static str,
        topic: &'static str,
    },
    /// Ports of the graph entry the process did not open.
    #[error("{process}: ports of its graph entry not opened: {topics:?}")]
    Unopened {
        process: &'static str,
        topics: Vec<&'static str>,
    },
    /// An input's age limit names a configuration value that is missing or not a positive
    /// number of seconds.
    #[error("{process}: {topic}: age limit {key}: {reason}")]
    Age {
        process: &'static str,
        topic: &'static str,
        key: &'static str,
        reason: String,
    },
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// Which ports of one graph entry were opened, and the age limits of its inputs: the
/// bookkeeping of [`Ports`], without the borrow of the bus (the Python extension keeps one next
/// to its own bus object). Each method takes the bus it opens the port on.
#[derive(Debug, Clone)]
pub struct PortBook {
    spec: ProcessSpec,
    /// Gate age limit of each input, ns (u64::MAX: unlimited).
    ages_ns: Vec<u64>,
    opened_in: Vec<bool>,
    opened_out: Vec<bool>,
}

impl PortBook {
    /// The ports of `spec`, none opened yet, with the age limits read from `config` now.
    pub fn new(spec: &ProcessSpec, config: &Config) -> Result<Self, PortError> {
        let ages_ns = spec
            .inputs
            .iter()
            .map(|p| max_age_ns(spec, p, config))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            spec: *spec,
            ages_ns,
            opened_in: vec![false; spec.inputs.len()],
            opened_out: vec![false; spec.outputs.len()],
        })
    }

    /// The graph entry.
    pub fn spec(&self) -> &ProcessSpec {
        &self.spec
    }

    /// The input on `topic`, opened on `bus`: a subscriber buffered as the entry says and its
    /// gate.
    pub fn input<T: Message>(&mut self, bus: &Bus, topic: Topic<T>) -> Result<Input<T>, PortError> {
        let i = self.take_input(topic.name, topic.type_name)?;
        let port = self.spec.inputs[i];
        let subscriber = bus.subscriber_on::<T>(topic.name, port.options)?;
        Ok(Input::new(
            subscriber,
            InputGate::new(topic.name, self.ages_ns[i]),
        ))
    }

    /// The camera-frame input (`topic::CAMERA_FRAME`), buffered as the entry says.
    pub fn frame_input(
        &mut self,
        bus: &Bus,
        topic: Topic<FrameHeader>,
    ) -> Result<FrameSubscriber, PortError> {
        let i = self.take_input(topic.name, topic.type_name)?;
        Ok(bus.frame_subscriber(self.spec.inputs[i].options)?)
    }

    /// The publisher of `topic`.
    pub fn output<T: Message>(
        &mut self,
        bus: &Bus,
        topic: Topic<T>,
    ) -> Result<Publisher<T>, PortError> {
        self.take_output(topic.name, topic.type_name)?;
        Ok(bus.publisher_on::<T>(topic.name)?)
    }

    /// The camera-frame publisher (`topic::CAMERA_FRAME`), frames up to `options`'
    /// `max_frame_bytes`.
    pub fn frame_output(
        &mut self,
        bus: &Bus,
        topic: Topic<FrameHeader>,
        options: FramePublisherOptions,
    ) -> Result<FramePublisher, PortError> {
        self.take_output(topic.name, topic.type_name)?;
        Ok(bus.frame_publisher(options)?)
    }

    /// The gate age limit of the input `topic`, ns (`None`: not an input, or unlimited).
    pub fn max_age_ns(&self, topic: &str) -> Option<u64> {
        let i = self
            .spec
            .inputs
            .iter()
            .position(|p| p.topic.name == topic)?;
        Some(self.ages_ns[i]).filter(|a| *a != u64::MAX)
    }

    /// Marks the output `topic` as opened by another node of this process.
    pub fn opened_elsewhere(&mut self, topic: &'static str) -> Result<(), PortError> {
        let i = self.spec.outputs.iter().position(|t| t.name == topic);
        let i = i.ok_or_else(|| self.not_in_graph(topic, "output"))?;
        self.mark_output(i, topic)
    }

    /// Checks that every port of the entry was opened.
    pub fn finish(&self) -> Result<(), PortError> {
        let unopened: Vec<&'static str> = self
            .spec
            .input_topics()
            .zip(&self.opened_in)
            .chain(self.spec.output_topics().zip(&self.opened_out))
            .filter(|(_, opened)| !**opened)
            .map(|(t, _)| t)
            .collect();
        if unopened.is_empty() {
            Ok(())
        } else {
            Err(PortError::Unopened {
                process: self.spec.name,
                topics: unopened,
            })
        }
    }

    fn not_in_graph(&self, topic: &'static str, direction: &'static str) -> PortError {
        PortError::NotInGraph {
            process: self.spec.name,
            topic,
            direction,
        }
    }

    fn take_input(
        &mut self,
        name: &'static str,
        type_name: &'static str,
    ) -> Result<usize, PortError> {
        let found = self
            .spec
            .inputs
            .iter()
            .position(|p| p.topic.name == name && p.topic.type_name == type_name);
        let i = found.ok_or_else(|| self.not_in_graph(name, "input"))?;
        if std::mem::replace(&mut self.opened_in[i], true) {
            return Err(PortError::Twice {
                process: self.spec.name,
                topic: name,
            });
        }
        Ok(i)
    }

    fn take_output(
        &mut self,
        name: &'static str,
        type_name: &'static str,
    ) -> Result<(), PortError> {
        let found = self
            .spec
            .outputs
            .iter()
            .position(|t| t.name == name && t.type_name == type_name);
        let i = found.ok_or_else(|| self.not_in_graph(name, "output"))?;
        self.mark_output(i, name)
    }

    fn mark_output(&mut self, i: usize, name: &'static str) -> Result<(), PortError> {
        if std::mem::replace(&mut self.opened_out[i], true) {
            return Err(PortError::Twice {
                process: self.spec.name,
                topic: name,
            });
        }
        Ok(())
    }
}

/// The ports of one process on one bus, taken one by one from its graph entry.
#[derive(Debug)]
pub struct Ports<'b> {
    bus: &'b Bus,
    book: PortBook,
}

impl<'b> Ports<'b> {
    /// The ports of `spec` on `bus`, with the age limits read from `config` now.
    pub fn open(bus: &'b Bus, spec: &ProcessSpec, config: &Config) -> Result<Self, PortError> {
        Ok(Self {
            bus,
            book: PortBook::new(spec, config)?,
        })
    }

    /// The input on `topic`: a subscriber buffered as the entry says and its gate.
    pub fn input<T: Message>(&mut self, topic: Topic<T>) -> Result<Input<T>, PortError> {
        self.book.input(self.bus, topic)
    }

    /// The camera-frame input (`topic::CAMERA_FRAME`), buffered as the entry says.
    pub fn frame_input(&mut self, topic: Topic<FrameHeader>) -> Result<FrameSubscriber, PortError> {
        self.book.frame_input(self.bus, topic)
    }

    /// The publisher of `topic`.
    pub fn output<T: Message>(&mut self, topic: Topic<T>) -> Result<Publisher<T>, PortError> {
        self.book.output(self.bus, topic)
    }

    /// The gate age limit of the input `topic`, ns (`None`: not an input, or unlimited).
    pub fn max_age_ns(&self, topic: Topic<impl Message>) -> Option<u64> {
        self.book.max_age_ns(topic.name)
    }

    /// Marks the output `topic` as opened by another node of this process (a thread with its
    /// own [`Bus`], which takes it from its own `Ports`).
    pub fn opened_elsewhere<T>(&mut self, topic: Topic<T>) -> Result<(), PortError> {
        self.book.opened_elsewhere(topic.name)
    }

    /// Checks that every port of the entry was opened.
    pub fn finish(self) -> Result<(), PortError> {
        self.book.finish()
    }
}

/// The gate age limit of `port`, ns; `u64::MAX` when unlimited.
pub fn max_age_ns(spec: &ProcessSpec, port: &InPort, config: &Config) -> Result<u64, PortError> {
    let err = |key, reason: String| PortError::Age {
        process: spec.name,
        topic: port.topic.name,
        key,
        reason,
    };
    let seconds = match port.max_age {
        MaxAge::Unlimited => return Ok(u64::MAX),
        MaxAge::Seconds(s) => s,
        MaxAge::Config(key) => config_seconds(config, key).map_err(|r| err(key, r))?,
    };
    if !(seconds > 0.0 && seconds.is_finite()) {
        return Err(err("(fixed)", format!("must be > 0 s (got {seconds})")));
    }
    Ok((seconds * 1e9).round() as u64)
}

/// The number at the dotted configuration key `key` (`inputs.marker_max_age_s`), s.
pub fn config_seconds(config: &Config, key: &str) -> Result<f64, String> {
    let root = toml::Value::try_from(config).map_err(|e| e.to_string())?;
    let mut v = &root;
    for part in key.split('.') {
        v = v
            .get(part)
            .ok_or_else(|| "no such configuration key".to_string())?;
    }
    let s = match v {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        other => return Err(format!("not a number of seconds ({other})")),
    };
    if s > 0.0 && s.is_finite() {
        Ok(s)
    } else {
        Err(format!("must be > 0 s (got {s})"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph;

    #[test]
    fn every_age_limit_of_the_graph_resolves_in_the_defaults_to_its_value() {
        let config = Config::default();
        for p in graph::all_processes() {
            for port in p.inputs {
                let ns = max_age_ns(&p, port, &config).unwrap();
                assert!(ns > 0, "{} {}", p.name, port.topic.name);
            }
        }
        let control = graph::CONTROL;
        let state = control
            .inputs
            .iter()
            .find(|p| p.topic.name == "follower_state");
        assert_eq!(
            max_age_ns(&control, state.unwrap(), &config).unwrap(),
            (config.inputs.follower_state_max_age_s * 1e9).round() as u64
        );
        // a changed value is what the gate gets
        let mut tuned = config.clone();
        tuned.inputs.follower_state_max_age_s = 0.2;
        assert_eq!(
            max_age_ns(&control, state.unwrap(), &tuned).unwrap(),
            200_000_000
        );
    }

    #[test]
    fn a_missing_or_non_numeric_key_is_named() {
        let config = Config::default();
        let e = config_seconds(&config, "inputs.no_such_max_age_s").unwrap_err();
        assert!(e.contains("no such configuration key"), "{e}");
        let e = config_seconds(&config, "vehicle.namespace").unwrap_err();
        assert!(e.contains("not a number"), "{e}");
        assert_eq!(
            config_seconds(&config, "mavlink.setpoint_timeout_s").unwrap(),
            config.mavlink.setpoint_timeout_s
        );
    }

    #[test]
    fn ports_open_only_what_the_entry_lists_and_all_of_it() {
        let config = Config::default();
        let ns = format!("ports-test-{}", std::process::id());
        let bus = Bus::open(&ns, "ports-test").unwrap();
        let mut ports = Ports::open(&bus, &graph::CONTROL, &config).unwrap();
        // control writes no marker and reads no carrier estimate
        let e = ports.output(remora_msgs::topic::MARKER).unwrap_err();
        assert!(
            matches!(
                e,
                PortError::NotInGraph {
                    direction: "output",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("control: marker"), "{e}");
        let e = ports
            .input(remora_msgs::topic::CARRIER_ESTIMATE)
            .unwrap_err();
        assert!(
            matches!(
                e,
                PortError::NotInGraph {
                    direction: "input",
                    ..
                }
            ),
            "{e}"
        );
        // the input comes with the entry's age limit
        let states = ports.input(remora_msgs::topic::FOLLOWER_STATE).unwrap();
        assert_eq!(
            states.max_age_ns(),
            (config.inputs.follower_state_max_age_s * 1e9).round() as u64
        );
        assert_eq!(states.gate().topic(), "follower_state");
        let e = ports.input(remora_msgs::topic::FOLLOWER_STATE).unwrap_err();
        assert!(matches!(e, PortError::Twice { .. }), "{e}");
        let _commands = ports.output(remora_msgs::topic::RATE_THRUST).unwrap();
        match ports.finish().unwrap_err() {
            PortError::Unopened { process, topics } => {
                assert_eq!(process, "control");
                assert_eq!(topics, ["velocity_reference", "autopilot_status"]);
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn a_sample_published_on_an_output_passes_the_gate_of_an_input() {
        use remora_core::{Quat, Vec3};
        use remora_msgs::{FollowerState, Header};
        let config = Config::default();
        let ns = format!("ports-test-io-{}", std::process::id());
        let bus = Bus::open(&ns, "ports-test").unwrap();
        let mut control = Ports::open(&bus, &graph::CONTROL, &config).unwrap();
        let states = control.input(remora_msgs::topic::FOLLOWER_STATE).unwrap();
        let mut bridge = Ports::open(&bus, &graph::MAVLINK, &config).unwrap();
        let mut out = bridge.output(remora_msgs::topic::FOLLOWER_STATE).unwrap();
        let now = remora_bus::now_ns();
        let fresh = FollowerState::new(
            Header::stamped(now, 0),
            &Vec3::zeros(),
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::zeros(),
        );
        let mut stale = fresh;
        stale.header.stamp_ns = now - 1_000_000_000; // 1 s old: beyond 0.05 s
        out.publish(stale).unwrap();
        out.publish(fresh).unwrap();
        let rx = states.next().unwrap().expect("the fresh state is admitted");
        assert_eq!(rx.sample.header.seq, 2);
        assert!(states.next().unwrap().is_none());
        assert_eq!(states.gate().counters().stale, 1);
        assert_eq!(states.gate().counters().accepted, 1);
    }
}
