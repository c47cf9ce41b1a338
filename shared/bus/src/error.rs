//! The one error type of remora-bus: a variant per failure, each naming the service involved.

use iceoryx2::config::ConfigCreationError;
use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};
use remora_msgs::SampleError;
use std::path::PathBuf;

/// Everything that can fail in remora-bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A namespace, topic or node name is not acceptable.
    #[error("invalid {what} {value:?}: {reason}")]
    InvalidName {
        what: &'static str,
        value: String,
        reason: &'static str,
    },
    /// Subscriber or frame options exceed what the topic's [`crate::ServiceQos`] supports.
    #[error("invalid options for {service}: {reason}")]
    InvalidOptions { service: String, reason: String },
    /// The iceoryx2 configuration file could not be loaded.
    #[error("cannot load iceoryx2 config {path:?}: {source}")]
    Config {
        path: PathBuf,
        source: ConfigCreationError,
    },
    /// The iceoryx2 node could not be created (permissions, /dev/shm, …).
    #[error("cannot create iceoryx2 node {name:?}: {source}")]
    Node {
        name: String,
        source: NodeCreationFailure,
    },
    /// The publish-subscribe service could not be opened or created; `IncompatibleTypes` means
    /// the other side uses another type name, size or alignment (or another user header),
    /// `DoesNotSupport…` a service created with other [`crate::ServiceQos`].
    #[error("cannot open publish-subscribe service {service:?}: {source}")]
    OpenPubSub {
        service: String,
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service of the same name could not be opened or created.
    #[error("cannot open event service {service:?}: {source}")]
    OpenEvent {
        service: String,
        source: EventOpenOrCreateError,
    },
    /// The publisher port could not be created (e.g. more than `max_publishers`).
    #[error("cannot create publisher on {service:?}: {source}")]
    CreatePublisher {
        service: String,
        source: PublisherCreateError,
    },
    /// The subscriber port could not be created (e.g. more than `max_subscribers`).
    #[error("cannot create subscriber on {service:?}: {source}")]
    CreateSubscriber {
        service: String,
        source: SubscriberCreateError,
    },
    /// The notifier port could not be created.
    #[error("cannot create notifier on {service:?}: {source}")]
    CreateNotifier {
        service: String,
        source: NotifierCreateError,
    },
    /// The listener port could not be created.
    #[error("cannot create listener on {service:?}: {source}")]
    CreateListener {
        service: String,
        source: ListenerCreateError,
    },
    /// No sample could be loaned (all loaned, or a frame larger than the publisher's maximum).
    #[error("cannot loan a sample on {service:?}: {source}")]
    Loan { service: String, source: LoanError },
    /// The sample could not be sent.
    #[error("cannot send on {service:?}: {source}")]
    Send { service: String, source: SendError },
    /// The sample was sent but the listeners could not be notified.
    #[error("cannot notify listeners of {service:?}: {source}")]
    Notify {
        service: String,
        source: NotifierNotifyError,
    },
    /// Receiving failed.
    #[error("cannot receive on {service:?}: {source}")]
    Receive {
        service: String,
        source: ReceiveError,
    },
    /// Waiting on a listener failed.
    #[error("cannot wait on the listener of {service:?}: {source}")]
    ListenerWait {
        service: String,
        source: ListenerWaitError,
    },
    /// A frame to publish does not match its header (size, stride, format).
    #[error("invalid frame for {service:?}: {source}")]
    InvalidFrame {
        service: String,
        source: SampleError,
    },
    /// The WaitSet could not be created.
    #[error("cannot create WaitSet: {0}")]
    WaitSetCreate(WaitSetCreateError),
    /// Something could not be attached to the WaitSet.
    #[error("cannot attach to WaitSet: {0}")]
    WaitSetAttach(WaitSetAttachmentError),
    /// A subscriber created with [`crate::SubscriberOptions::polled`] has no listener.
    #[error("{service}: a polled subscriber (no listener) cannot be waited on")]
    NotWakeable { service: String },
    /// More than [`crate::Waiter::CAPACITY`] attachments.
    #[error("a Waiter holds at most {0} attachments")]
    TooManyAttachments(usize),
    /// Waiting on the WaitSet failed.
    #[error("WaitSet wait failed: {0}")]
    WaitSetRun(WaitSetRunError),
    /// Listing the nodes (for dead-node cleanup) failed.
    #[error("cannot list iceoryx2 nodes: {0}")]
    NodeList(NodeListFailure),
}
