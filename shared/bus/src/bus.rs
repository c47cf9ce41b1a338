//! The node of one process, and the factory of its ports.

use crate::frames::{FramePublisher, FramePublisherOptions, FrameSubscriber};
use crate::pubsub::{Publisher, Subscriber, SubscriberPorts};
use crate::qos::{FRAME_QOS, SAMPLE_QOS, ServiceQos, SubscriberOptions};
use crate::{BusError, Ipc, names};
use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::prelude::{
    CallbackProgression, FilePath, IceoryxSend, LogLevel, NodeName, SemanticString, ServiceName,
    ZeroCopySend, set_log_level_from_env_or,
};
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use remora_msgs::{FrameHeader, Message, TOPIC_CAMERA_FRAME};
use std::fmt::Debug;
use std::path::PathBuf;

/// How to open a [`Bus`].
#[derive(Debug, Clone, PartialEq)]
pub struct BusOptions {
    /// Namespace, `[a-z0-9_-]{1,64}`: services are `remora/<namespace>/<topic>`, so two
    /// vehicles (or two tests) on one host never see each other.
    pub namespace: String,
    /// iceoryx2 node name (shown by `iox2 node list`), ≤ 128 bytes; the service's name.
    pub node_name: String,
    /// iceoryx2 config file (TOML). `None` (default): iceoryx2's built-in defaults, passed
    /// explicitly, so no config file is searched for and no "No config file was loaded"
    /// warning is printed. Every process of one graph must use the same config.
    pub iceoryx2_config: Option<PathBuf>,
    /// iceoryx2 log level unless the `IOX2_LOG_LEVEL` environment variable says otherwise.
    /// Default [`LogLevel::Warn`] (iceoryx2's own default, Info, is chatty).
    pub log_level: LogLevel,
}

impl BusOptions {
    /// Options with the defaults above.
    pub fn new(namespace: &str, node_name: &str) -> Self {
        Self {
            namespace: namespace.to_owned(),
            node_name: node_name.to_owned(),
            iceoryx2_config: None,
            log_level: LogLevel::Warn,
        }
    }
}

/// One process's connection to the graph: an iceoryx2 ipc node plus the namespace.
/// Create one per process, keep it alive as long as any port, drop it last.
#[derive(Debug)]
pub struct Bus {
    node: Node<Ipc>,
    namespace: String,
}

impl Bus {
    /// Opens the bus in `namespace` as node `node_name`, with [`BusOptions::new`] defaults.
    pub fn open(namespace: &str, node_name: &str) -> Result<Self, BusError> {
        Self::open_with(&BusOptions::new(namespace, node_name))
    }

    /// Opens the bus with explicit options. Sets the process-wide iceoryx2 log level.
    /// Creating the node also cleans up the resources of dead nodes (iceoryx2 default).
    pub fn open_with(options: &BusOptions) -> Result<Self, BusError> {
        names::validate_name("namespace", &options.namespace)?;
        set_log_level_from_env_or(options.log_level);
        let config = load_config(options.iceoryx2_config.as_ref())?;
        let name = NodeName::new(&options.node_name).map_err(|_| BusError::InvalidName {
            what: "node name",
            value: options.node_name.clone(),
            reason: "must be 1..=128 bytes of UTF-8",
        })?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<Ipc>()
            .map_err(|source| BusError::Node {
                name: options.node_name.clone(),
                source,
            })?;
        Ok(Self {
            node,
            namespace: options.namespace.clone(),
        })
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// `remora/<namespace>/<topic>`.
    pub fn service_name(&self, topic: &str) -> Result<String, BusError> {
        names::service_name(&self.namespace, topic)
    }

    /// The iceoryx2 node, for what remora-bus does not wrap.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// The iceoryx2 config this bus uses.
    pub fn config(&self) -> &Config {
        self.node.config()
    }

    /// A publisher of `T` on its default topic `T::TOPIC`.
    pub fn publisher<T: Message>(&self) -> Result<Publisher<T>, BusError> {
        self.publisher_on(T::TOPIC)
    }

    /// A publisher of `T` on another topic (same type, e.g. a second estimator under test).
    pub fn publisher_on<T: Message>(&self, topic: &str) -> Result<Publisher<T>, BusError> {
        let service = self.service_name(topic)?;
        let pubsub = self.open_pubsub::<T>(&service)?;
        let events = self.open_event(&service)?;
        Publisher::new(service, &pubsub, &events)
    }

    /// A subscriber of `T` on its default topic `T::TOPIC`.
    pub fn subscriber<T: Message>(
        &self,
        options: SubscriberOptions,
    ) -> Result<Subscriber<T>, BusError> {
        self.subscriber_on(T::TOPIC, options)
    }

    /// A subscriber of `T` on another topic.
    pub fn subscriber_on<T: Message>(
        &self,
        topic: &str,
        options: SubscriberOptions,
    ) -> Result<Subscriber<T>, BusError> {
        let service = self.service_name(topic)?;
        options.check(&service, &SAMPLE_QOS)?;
        let pubsub = self.open_pubsub::<T>(&service)?;
        let events = self.open_event(&service)?;
        let ports = SubscriberPorts::create(service, &pubsub, &events, options)?;
        Ok(Subscriber::new(ports))
    }

    /// The camera-frame publisher on [`TOPIC_CAMERA_FRAME`].
    pub fn frame_publisher(
        &self,
        options: FramePublisherOptions,
    ) -> Result<FramePublisher, BusError> {
        let service = self.service_name(TOPIC_CAMERA_FRAME)?;
        let pubsub = self.open_frames(&service)?;
        let events = self.open_event(&service)?;
        FramePublisher::new(service, &pubsub, &events, options)
    }

    /// A camera-frame subscriber on [`TOPIC_CAMERA_FRAME`] (see [`SubscriberOptions::frames`]).
    pub fn frame_subscriber(
        &self,
        options: SubscriberOptions,
    ) -> Result<FrameSubscriber, BusError> {
        let service = self.service_name(TOPIC_CAMERA_FRAME)?;
        options.check(&service, &FRAME_QOS)?;
        let pubsub = self.open_frames(&service)?;
        let events = self.open_event(&service)?;
        let ports = SubscriberPorts::create(service, &pubsub, &events, options)?;
        Ok(FrameSubscriber::new(ports))
    }

    /// Removes the resources of every dead node (any namespace) now; see [`remove_dead_nodes`].
    pub fn cleanup_dead_nodes(&self) -> Result<CleanupReport, BusError> {
        remove_dead_nodes(self.config())
    }

    fn service(&self, service: &str) -> Result<ServiceName, BusError> {
        ServiceName::new(service).map_err(|_| BusError::InvalidName {
            what: "service name",
            value: service.to_owned(),
            reason: "rejected by iceoryx2",
        })
    }

    fn open_pubsub<T: Message>(
        &self,
        service: &str,
    ) -> Result<publish_subscribe::PortFactory<Ipc, T, ()>, BusError> {
        let builder = self
            .node
            .service_builder(&self.service(service)?)
            .publish_subscribe::<T>();
        with_qos(builder, &SAMPLE_QOS)
            .open_or_create()
            .map_err(|source| BusError::OpenPubSub {
                service: service.to_owned(),
                source,
            })
    }

    fn open_frames(
        &self,
        service: &str,
    ) -> Result<publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>, BusError> {
        let builder = self
            .node
            .service_builder(&self.service(service)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>();
        with_qos(builder, &FRAME_QOS)
            .open_or_create()
            .map_err(|source| BusError::OpenPubSub {
                service: service.to_owned(),
                source,
            })
    }

    fn open_event(&self, service: &str) -> Result<event::PortFactory<Ipc>, BusError> {
        self.node
            .service_builder(&self.service(service)?)
            .event()
            .open_or_create()
            .map_err(|source| BusError::OpenEvent {
                service: service.to_owned(),
                source,
            })
    }
}

/// A publish-subscribe service builder with remora's QoS `q` (safe overflow: a slow subscriber
/// loses its oldest samples, never blocks a publisher).
fn with_qos<P, H>(builder: PubSubBuilder<P, H, Ipc>, q: &ServiceQos) -> PubSubBuilder<P, H, Ipc>
where
    P: Debug + IceoryxSend + ?Sized,
    H: Debug + ZeroCopySend,
{
    builder
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .history_size(q.history_size)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
}

fn load_config(path: Option<&PathBuf>) -> Result<Config, BusError> {
    let Some(path) = path else {
        return Ok(Config::default());
    };
    let invalid = |source| BusError::Config {
        path: path.clone(),
        source,
    };
    let file = path
        .to_str()
        .and_then(|p| FilePath::new(p.as_bytes()).ok())
        .ok_or_else(|| invalid(iceoryx2::config::ConfigCreationError::ConfigFileDoesNotExist))?;
    Config::from_file(&file).map_err(invalid)
}

/// How long [`remove_dead_nodes`] waits for another process cleaning the same dead node.
const CLEANUP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// What one [`remove_dead_nodes`] pass found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Nodes whose process is alive.
    pub alive: usize,
    /// Nodes whose process died without cleaning up.
    pub dead: usize,
    /// Dead nodes whose resources this pass removed (or found already removed).
    pub removed: usize,
    /// Dead nodes that could not be removed (permissions, another iceoryx2 version, another
    /// cleaner still busy after 1 s).
    pub failed: usize,
    /// Nodes that are inaccessible or in an undefined state.
    pub other: usize,
}

/// Lists every iceoryx2 node under `config` and removes the stale resources (shared memory in
/// /dev/shm, files in /tmp/iceoryx2) of the dead ones: the supervisor's pass before it starts
/// the graph, when every process of a previous run died (SIGKILL, power loss), since iceoryx2
/// only cleans dead nodes when a new node is created or a service is opened.
/// Use `Config::default()` unless the graph runs with an explicit iceoryx2 config.
pub fn remove_dead_nodes(config: &Config) -> Result<CleanupReport, BusError> {
    use iceoryx2::node::NodeCleanupFailure;
    let mut report = CleanupReport::default();
    Node::<Ipc>::list(config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => {
                report.dead += 1;
                // blocking: if another process is cleaning this node, wait for it to finish
                match view.blocking_remove_stale_resources(CLEANUP_WAIT) {
                    Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {
                        report.removed += 1
                    }
                    Err(_) => report.failed += 1,
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.other += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(BusError::NodeList)?;
    Ok(report)
}
