//! Fixed-size samples: a stamping publisher that notifies, a subscriber with a listener.

use crate::qos::SubscriberOptions;
use crate::{BusError, Ipc, now_ns};
use iceoryx2::port::ReceiveError;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher as IoxPublisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::{IceoryxSend, ZeroCopySend};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use remora_msgs::Message;
use std::fmt::Debug;
use std::time::Duration;

/// Identity of one publisher port (iceoryx2's `UniquePublisherId`); a restarted process gets a
/// new one, so sequence numbers are tracked per publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PublisherId(pub u128);

/// Publishes `T` on one topic and wakes the topic's listeners.
#[derive(Debug)]
pub struct Publisher<T: Message> {
    service: String,
    publisher: IoxPublisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    seq: u64,
}

impl<T: Message> Publisher<T> {
    pub(crate) fn new(
        service: String,
        pubsub: &publish_subscribe::PortFactory<Ipc, T, ()>,
        events: &event::PortFactory<Ipc>,
    ) -> Result<Self, BusError> {
        let (publisher, notifier) =
            publisher_ports(&service, pubsub.publisher_builder().create(), events)?;
        Ok(Self {
            service,
            publisher,
            notifier,
            seq: 0,
        })
    }

    /// Sets `header.seq` (1, 2, 3, … per publisher) and `header.publish_ns` (now), sends the
    /// sample to every connected subscriber, then notifies their listeners. `stamp_ns` and
    /// `origin_ns` are the caller's. Returns the sequence number given. The sample is not
    /// validated here: consumers' [`crate::InputGate`]s do that.
    pub fn publish(&mut self, payload: T) -> Result<u64, BusError> {
        let seq = self.publish_quietly(payload)?;
        notify(&self.service, &self.notifier)?;
        Ok(seq)
    }

    /// As [`Publisher::publish`], but wakes no listener: for samples nobody acts on at once (a
    /// periodic prediction between two measurements), which consumers read on their own
    /// wake-ups (newest kept). Each listener wake-up is a context switch, often onto the other
    /// CPU; a sample that is not awaited should not cost one.
    pub fn publish_quietly(&mut self, payload: T) -> Result<u64, BusError> {
        let seq = self.seq + 1;
        self.send(payload, |payload| {
            let header = payload.header_mut();
            header.seq = seq;
            header.publish_ns = now_ns();
        })?;
        self.seq = seq;
        Ok(seq)
    }

    /// Sends `payload` with its header untouched (`seq`, `publish_ns` as given) and notifies:
    /// for log replay and fault-injection tests. Does not advance [`Publisher::last_seq`].
    pub fn publish_verbatim(&mut self, payload: T) -> Result<(), BusError> {
        self.send(payload, |_| {})?;
        notify(&self.service, &self.notifier)
    }

    /// Loans a slot, lets `stamp` edit `payload` (once the slot is held), writes and sends it.
    fn send(&mut self, mut payload: T, stamp: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| BusError::Loan {
                service: self.service.clone(),
                source,
            })?;
        stamp(&mut payload);
        sample
            .write_payload(payload)
            .send()
            .map_err(|source| BusError::Send {
                service: self.service.clone(),
                source,
            })?;
        Ok(())
    }

    /// Sequence number of the last sample published, 0 if none.
    pub fn last_seq(&self) -> u64 {
        self.seq
    }

    /// `remora/<namespace>/<topic>`.
    pub fn service_name(&self) -> &str {
        &self.service
    }

    /// This publisher's identity, as subscribers see it in [`Received::publisher`].
    pub fn id(&self) -> PublisherId {
        PublisherId(self.publisher.id().value())
    }
}

/// One received sample, copied out of shared memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received<T> {
    /// The sample as published (header stamped by the publisher).
    pub sample: T,
    /// Who published it.
    pub publisher: PublisherId,
    /// CLOCK_MONOTONIC ns when it was taken out of the buffer.
    pub received_ns: u64,
}

/// Receives `T` on one topic; its listener wakes a [`crate::Waiter`] when samples arrive.
#[derive(Debug)]
pub struct Subscriber<T: Message> {
    ports: SubscriberPorts<T, ()>,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn new(ports: SubscriberPorts<T, ()>) -> Self {
        Self { ports }
    }

    /// The oldest buffered sample, or `None` if the buffer is empty. Does not block.
    pub fn receive(&self) -> Result<Option<Received<T>>, BusError> {
        let sample = self.ports.subscriber.receive();
        let sample = sample.map_err(|e| self.ports.receive_error(e))?;
        Ok(sample.map(|s| Received {
            sample: *s.payload(),
            publisher: PublisherId(s.origin().value()),
            received_ns: now_ns(),
        }))
    }

    /// Calls `f` on every buffered sample, oldest first; returns how many.
    pub fn drain(&self, mut f: impl FnMut(Received<T>)) -> Result<usize, BusError> {
        let mut n = 0;
        while let Some(rx) = self.receive()? {
            f(rx);
            n += 1;
        }
        Ok(n)
    }

    /// Empties the buffer and returns the newest sample, if any.
    pub fn latest(&self) -> Result<Option<Received<T>>, BusError> {
        let mut last = None;
        self.drain(|rx| last = Some(rx))?;
        Ok(last)
    }

    subscriber_wait_methods!("<topic>");
}

/// `wait`, `service_name` and `listener` of a subscriber type with the field `ports`
/// ([`SubscriberPorts`]): [`Subscriber`] and [`crate::FrameSubscriber`] alike. `$topic`: the
/// topic in the docs.
macro_rules! subscriber_wait_methods {
    ($topic:literal) => {
        /// Blocks until a publisher notifies or `timeout` passes (for a service with a single
        /// input; several inputs: use a [`crate::Waiter`]). Consumes the pending notifications;
        /// returns whether there were any. Drain with `receive` afterwards.
        /// [`BusError::NotWakeable`] for a polled subscriber.
        pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
            crate::pubsub::wait(&self.ports.service, self.listener()?, timeout)
        }

        #[doc = concat!("`remora/<namespace>/", $topic, "`.")]
        pub fn service_name(&self) -> &str {
            &self.ports.service
        }

        /// The listener of the topic's event service; [`BusError::NotWakeable`] for a polled
        /// subscriber.
        pub fn listener(
            &self,
        ) -> Result<&iceoryx2::port::listener::Listener<crate::Ipc>, BusError> {
            crate::pubsub::listener_of(&self.ports.service, &self.ports.listener)
        }
    };
}
pub(crate) use subscriber_wait_methods;

/// The listener of a subscriber of `service`, [`BusError::NotWakeable`] if it is polled.
pub(crate) fn listener_of<'a>(
    service: &str,
    listener: &'a Option<Listener<Ipc>>,
) -> Result<&'a Listener<Ipc>, BusError> {
    listener.as_ref().ok_or_else(|| BusError::NotWakeable {
        service: service.to_owned(),
    })
}

/// A subscriber of `service` and the listener that wakes on its topic: the ports behind
/// [`Subscriber`] and [`crate::FrameSubscriber`] (fixed-size samples or frames).
#[derive(Debug)]
pub(crate) struct SubscriberPorts<P, H>
where
    P: Debug + IceoryxSend + ?Sized + 'static,
    H: Debug + ZeroCopySend,
{
    /// `remora/<namespace>/<topic>`.
    pub(crate) service: String,
    pub(crate) subscriber: IoxSubscriber<Ipc, P, H>,
    /// `None` for a polled subscriber ([`SubscriberOptions::polled`]).
    pub(crate) listener: Option<Listener<Ipc>>,
}

impl<P, H> SubscriberPorts<P, H>
where
    P: Debug + IceoryxSend + ?Sized + 'static,
    H: Debug + ZeroCopySend,
{
    /// Its listener (unless `options.wake` is false), then its subscriber. The listener comes
    /// first, so a notification sent between the two creations is not lost.
    pub(crate) fn create(
        service: String,
        pubsub: &publish_subscribe::PortFactory<Ipc, P, H>,
        events: &event::PortFactory<Ipc>,
        options: SubscriberOptions,
    ) -> Result<Self, BusError> {
        let listener =
            if options.wake {
                Some(events.listener_builder().create().map_err(|source| {
                    BusError::CreateListener {
                        service: service.clone(),
                        source,
                    }
                })?)
            } else {
                None
            };
        // history_request must be explicit: iceoryx2's default is the service's history size
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(options.buffer_size)
            .history_request(options.history)
            .create()
            .map_err(|source| BusError::CreateSubscriber {
                service: service.clone(),
                source,
            })?;
        Ok(Self {
            service,
            subscriber,
            listener,
        })
    }

    /// The error of a failed receive on this service.
    pub(crate) fn receive_error(&self, source: ReceiveError) -> BusError {
        BusError::Receive {
            service: self.service.clone(),
            source,
        }
    }
}

/// A publisher and the notifier that wakes its topic's listeners.
pub(crate) type PublisherPorts<P, H> = (IoxPublisher<Ipc, P, H>, Notifier<Ipc>);

/// A publisher (as its builder created it) and the notifier that wakes the topic's listeners.
pub(crate) fn publisher_ports<P, H>(
    service: &str,
    created: Result<IoxPublisher<Ipc, P, H>, PublisherCreateError>,
    events: &event::PortFactory<Ipc>,
) -> Result<PublisherPorts<P, H>, BusError>
where
    P: Debug + IceoryxSend + ?Sized + 'static,
    H: Debug + ZeroCopySend,
{
    let publisher = created.map_err(|source| BusError::CreatePublisher {
        service: service.to_owned(),
        source,
    })?;
    Ok((publisher, create_notifier(service, events)?))
}

/// The notifier that wakes the listeners of `service`.
pub(crate) fn create_notifier(
    service: &str,
    events: &event::PortFactory<Ipc>,
) -> Result<Notifier<Ipc>, BusError> {
    events
        .notifier_builder()
        .create()
        .map_err(|source| BusError::CreateNotifier {
            service: service.to_owned(),
            source,
        })
}

/// Wakes the listeners of `service`.
pub(crate) fn notify(service: &str, notifier: &Notifier<Ipc>) -> Result<(), BusError> {
    notifier
        .notify()
        .map(|_| ())
        .map_err(|source| BusError::Notify {
            service: service.to_owned(),
            source,
        })
}

/// Blocks on `listener` until notified or `timeout` passes; whether there were notifications.
pub(crate) fn wait(
    service: &str,
    listener: &Listener<Ipc>,
    timeout: Duration,
) -> Result<bool, BusError> {
    let n = listener
        .timed_wait(|_| {}, timeout)
        .map_err(|source| BusError::ListenerWait {
            service: service.to_owned(),
            source,
        })?;
    Ok(n > 0)
}
