//! remora-bus: thin, explicit glue over iceoryx2 shared by every remora service.
//!
//! ```text
//! Bus::open(namespace, node)      one iceoryx2 node (ipc), services "remora/<namespace>/<topic>"
//!   .publisher::<T>()             pub-sub + event service of the same name; publish() stamps
//!                                 header.seq / header.publish_ns, sends, then notifies
//!   .subscriber::<T>(options)     buffer and history chosen per topic by the caller
//!   .frame_publisher/subscriber   camera images: [u8] payload + FrameHeader user header
//! WaitSet / Waiter                wait on several subscribers + interval ticks / deadlines
//! InputGate                       per input: validate(), seq order, staleness, counters, age
//! Input                           a subscriber and its gate (opened from the graph by
//!                                 remora_config::ports::Ports)
//! now_ns()                        CLOCK_MONOTONIC ns, the clock of every header stamp
//! remove_dead_nodes()             reclaim /dev/shm + /tmp/iceoryx2 resources of dead processes
//! sd_notify::{ready, Watchdog}    systemd readiness / liveness (no-op outside systemd)
//! ```
//!
//! A service's loop, with the law kept pure and time injected:
//!
//! ```no_run
//! use remora_bus::{Bus, InputGate, SubscriberOptions, WaitSet, now_ns};
//! use remora_msgs::{FollowerState, RateThrustCommand, VelocityReference};
//! # fn main() -> Result<(), remora_bus::BusError> {
//! let bus = Bus::open("main", "control")?;
//! let states = bus.subscriber::<FollowerState>(SubscriberOptions::stream())?;
//! let refs = bus.subscriber::<VelocityReference>(SubscriberOptions::latest())?;
//! let mut commands = bus.publisher::<RateThrustCommand>()?;
//! let mut state_gate = InputGate::new("follower_state", 50_000_000);
//! let waitset = WaitSet::new()?;
//! let mut waiter = waitset.waiter();
//! let on_state = waiter.attach(&states)?;
//! let on_ref = waiter.attach(&refs)?;
//! loop {
//!     let wake = waiter.wait()?;
//!     if wake.shutdown_requested() { break; }
//!     if wake.fired(on_ref) { /* refs.latest()? … */ }
//!     if wake.fired(on_state) {
//!         while let Some(rx) = states.receive()? {
//!             if state_gate.admit(&rx, now_ns()).is_ok() { /* law.update(…); commands.publish(…)?; */ }
//!         }
//!     }
//! }
//! # Ok(()) }
//! ```
//!
//! What service authors must know (iceoryx2 0.10 behaviour, measured or read in its source):
//! - Every participant of a topic must open it with the same service-level settings
//!   ([`ServiceQos`]); remora-bus applies [`SAMPLE_QOS`] / [`FRAME_QOS`] everywhere so they agree.
//!   A service left over from an incompatible build refuses to open: run [`remove_dead_nodes`]
//!   or delete `/tmp/iceoryx2` + `/dev/shm/iox2_*` when no remora process runs.
//! - Buffers overflow by dropping the **oldest** sample (safe overflow, the publisher never
//!   blocks). Choose [`SubscriberOptions`] per topic: a late wake-up followed by a burst drops
//!   samples beyond the buffer size. iceoryx2's own default buffer is 2.
//! - A subscriber only receives samples sent after it connected, plus up to `history` older ones
//!   (delivered on the publisher's next send).
//! - After a wake-up, drain `receive()` until `None`: notifications coalesce.
//! - The first wait installs iceoryx2's SIGINT/SIGTERM handler: from then on those signals only
//!   set a flag, reported as [`Wake::shutdown_requested`]; a service must return from its loop.
//! - Drop every port before the process exits, or its node is left "dead" for the next process
//!   (or the supervisor's [`remove_dead_nodes`]) to clean.

mod bus;
mod clock;
mod error;
mod frames;
mod gate;
mod input;
mod names;
mod pubsub;
mod qos;
pub mod sd_notify;
pub mod stop;
mod wait;

pub use bus::{Bus, BusOptions, CleanupReport, remove_dead_nodes};
pub use clock::now_ns;
pub use error::BusError;
pub use frames::{Frame, FramePublisher, FramePublisherOptions, FrameSubscriber};
pub use gate::{GateCounters, InputGate, Rejection, RejectionLog};
pub use input::Input;
pub use names::{SERVICE_PREFIX, service_name, validate_name};
pub use pubsub::{Publisher, PublisherId, Received, Subscriber};
pub use qos::{FRAME_QOS, SAMPLE_QOS, ServiceQos, SubscriberOptions};
pub use wait::{WaitSet, Waiter, Wake, WakeSource, Wakeable};

/// The iceoryx2 crate, for what remora-bus does not wrap.
pub use iceoryx2;
/// The message crate, re-exported so that a service can depend on the bus alone.
pub use remora_msgs as msgs;

/// The iceoryx2 service flavour remora uses: inter-process, shared memory.
pub type Ipc = iceoryx2::prelude::ipc::Service;
