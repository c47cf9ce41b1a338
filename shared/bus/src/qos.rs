//! Service-level settings (identical for every participant of a topic) and per-subscriber
//! options (chosen per input by each consumer).

/// Service-level settings of a publish-subscribe service. iceoryx2 fixes them when the first
/// participant creates the service and refuses later openers that require more, so remora
/// uses one constant per kind of topic, everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceQos {
    /// Largest buffer a subscriber may ask for, samples.
    pub subscriber_max_buffer_size: usize,
    /// Most samples a subscriber may hold (borrow) at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Most history samples a late subscriber may request.
    pub history_size: usize,
    /// Publishers at once (a restarted publisher briefly coexists with its dead predecessor).
    pub max_publishers: usize,
    /// Subscribers at once (consumers, recorder, supervisor, tools).
    pub max_subscribers: usize,
    /// Nodes that may open the service at once.
    pub max_nodes: usize,
}

/// Settings of every fixed-size sample topic. Memory per publisher is about
/// `max_subscribers × (buffer + borrowed) × size_of::<T>()` ≈ 16 × 66 × ≤ 264 B ≈ 280 KiB.
pub const SAMPLE_QOS: ServiceQos = ServiceQos {
    subscriber_max_buffer_size: 64,
    subscriber_max_borrowed_samples: 2,
    history_size: 1,
    max_publishers: 4,
    max_subscribers: 16,
    max_nodes: 32,
};

/// Settings of the camera-frame topic: small buffers (only the newest frame matters, and each
/// slot holds a whole image), few subscribers (vision, recorder, a viewer).
pub const FRAME_QOS: ServiceQos = ServiceQos {
    subscriber_max_buffer_size: 4,
    subscriber_max_borrowed_samples: 2,
    history_size: 0,
    max_publishers: 2,
    max_subscribers: 4,
    max_nodes: 8,
};

/// How one subscriber buffers its input. The buffer drops the oldest sample when full, so size
/// it for the longest stall the consumer may suffer at the topic's rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubscriberOptions {
    /// Samples buffered between two drains, 1..=`subscriber_max_buffer_size`.
    pub buffer_size: usize,
    /// Samples published before this subscriber connected that it wants delivered,
    /// 0..=`history_size`. iceoryx2 delivers them on the publisher's next send (not on
    /// connection), ahead of the new sample: the buffer must hold `history + 1`.
    pub history: usize,
    /// Whether the subscriber has a listener, i.e. can wake a [`crate::Waiter`]. Every
    /// listener costs the publisher one more wake-up per sample (a syscall and, on an idle
    /// core, an inter-processor interrupt, ≈ 9 µs each on the development VM, `cargo bench -p
    /// remora --bench transport`), paid before the listeners created after it are woken. An
    /// input read only when something else wakes the consumer is [`SubscriberOptions::polled`].
    pub wake: bool,
}

impl SubscriberOptions {
    /// Every sample of a stream, up to 16 buffered (80 ms of a 200 Hz FollowerState; 0.5 s of
    /// 30 Hz markers); no history (a stale past sample is useless to a control loop).
    /// This is the default.
    pub const fn stream() -> Self {
        Self {
            buffer_size: 16,
            history: 0,
            wake: true,
        }
    }

    /// Only the newest sample matters (commands, status, references read at the consumer's own
    /// rate): buffer 1, no history. (History would not help here: iceoryx2 delivers it on the
    /// publisher's next send, together with the new sample, and a buffer of 1 keeps the new.)
    pub const fn latest() -> Self {
        Self {
            buffer_size: 1,
            history: 0,
            wake: true,
        }
    }

    /// Nothing may be lost across stalls up to `buffer_size` samples (recorder, tests).
    pub const fn lossless(buffer_size: usize) -> Self {
        Self {
            buffer_size,
            history: 0,
            wake: true,
        }
    }

    /// Camera frames: 2 buffered (process the newest, drop older); no history.
    pub const fn frames() -> Self {
        Self {
            buffer_size: 2,
            history: 0,
            wake: true,
        }
    }

    /// The same buffering without a listener: the consumer drains it when another input or
    /// its own tick wakes it, and publishers do not spend a wake-up on it.
    pub const fn polled(self) -> Self {
        Self {
            wake: false,
            ..self
        }
    }

    pub(crate) fn check(&self, service: &str, qos: &ServiceQos) -> Result<(), crate::BusError> {
        let reason = if self.buffer_size == 0 {
            Some("buffer_size must be at least 1".to_owned())
        } else if self.buffer_size > qos.subscriber_max_buffer_size {
            Some(format!(
                "buffer_size {} exceeds the service maximum {}",
                self.buffer_size, qos.subscriber_max_buffer_size
            ))
        } else if self.history > qos.history_size {
            Some(format!(
                "history {} exceeds the service history size {}",
                self.history, qos.history_size
            ))
        } else {
            None
        };
        match reason {
            Some(reason) => Err(crate::BusError::InvalidOptions {
                service: service.to_owned(),
                reason,
            }),
            None => Ok(()),
        }
    }
}

impl Default for SubscriberOptions {
    fn default() -> Self {
        Self::stream()
    }
}
