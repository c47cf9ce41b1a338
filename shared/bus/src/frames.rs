//! Camera frames: `[u8]` slices with a [`FrameHeader`] user header, zero-copy on the receiving
//! side.

use crate::pubsub::{
    PublisherId, SubscriberPorts, notify, publisher_ports, subscriber_wait_methods,
};
use crate::{BusError, Ipc, now_ns};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::prelude::AllocationStrategy;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use remora_msgs::FrameHeader;
use std::mem::MaybeUninit;
use std::time::Duration;

/// How a [`FramePublisher`] sizes its shared memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FramePublisherOptions {
    /// Largest frame payload, bytes (e.g. 640 × 480 for GRAY8 VGA). Fixed: a larger frame is
    /// refused with `LoanError::ExceedsMaxLoanSize`. Memory ≈ this × `FRAME_QOS`
    /// (4 subscribers × (4 + 2) + 2 ≈ 26 slots).
    pub max_frame_bytes: usize,
}

/// Publishes camera frames on `remora/<namespace>/camera_frame`.
#[derive(Debug)]
pub struct FramePublisher {
    service: String,
    publisher: IoxPublisher<Ipc, [u8], FrameHeader>,
    notifier: Notifier<Ipc>,
    max_frame_bytes: usize,
    seq: u64,
}

impl FramePublisher {
    pub(crate) fn new(
        service: String,
        pubsub: &publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>,
        events: &event::PortFactory<Ipc>,
        options: FramePublisherOptions,
    ) -> Result<Self, BusError> {
        if options.max_frame_bytes == 0 {
            return Err(BusError::InvalidOptions {
                service,
                reason: "max_frame_bytes must be at least 1".to_owned(),
            });
        }
        let created = pubsub
            .publisher_builder()
            .initial_max_slice_len(options.max_frame_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .create();
        let (publisher, notifier) = publisher_ports(&service, created, events)?;
        Ok(Self {
            service,
            publisher,
            notifier,
            max_frame_bytes: options.max_frame_bytes,
            seq: 0,
        })
    }

    /// Copies `pixels` into shared memory (loan_slice_uninit, write, send) with `header`, whose
    /// `header.seq`/`header.publish_ns` are stamped here, then notifies. The header is
    /// validated against `pixels.len()` first (a malformed frame is refused, not sent).
    pub fn publish(&mut self, header: FrameHeader, pixels: &[u8]) -> Result<u64, BusError> {
        let mut sample = self.loan(&header, pixels.len())?;
        let seq = self.stamp(sample.user_header_mut(), header);
        sample
            .write_from_slice(pixels)
            .send()
            .map_err(|source| BusError::Send {
                service: self.service.clone(),
                source,
            })?;
        self.sent(seq)
    }

    /// Renders straight into shared memory: loans `header.required_len()` bytes (zeroed),
    /// lets `fill` write the pixels, stamps and sends. For a renderer that can draw in place.
    pub fn publish_with(
        &mut self,
        header: FrameHeader,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<u64, BusError> {
        let mut sample = self
            .loan(&header, header.required_len())?
            .write_from_fn(|_| 0u8);
        fill(sample.payload_mut());
        let seq = self.stamp(sample.user_header_mut(), header);
        sample.send().map_err(|source| BusError::Send {
            service: self.service.clone(),
            source,
        })?;
        self.sent(seq)
    }

    /// Validates `header` against a payload of `len` bytes, then loans `len` bytes.
    fn loan(
        &self,
        header: &FrameHeader,
        len: usize,
    ) -> Result<SampleMutUninit<Ipc, [MaybeUninit<u8>], FrameHeader>, BusError> {
        header
            .validate_with_payload(len)
            .map_err(|source| BusError::InvalidFrame {
                service: self.service.clone(),
                source,
            })?;
        self.publisher
            .loan_slice_uninit(len)
            .map_err(|source| BusError::Loan {
                service: self.service.clone(),
                source,
            })
    }

    /// Writes `header` into the loaned sample's user header with the next `seq` and
    /// `publish_ns` (now); returns that `seq`.
    fn stamp(&self, user_header: &mut FrameHeader, header: FrameHeader) -> u64 {
        let seq = self.seq + 1;
        *user_header = header;
        user_header.header.seq = seq;
        user_header.header.publish_ns = now_ns();
        seq
    }

    /// After a send: `seq` is the last published, the listeners are woken.
    fn sent(&mut self, seq: u64) -> Result<u64, BusError> {
        self.seq = seq;
        notify(&self.service, &self.notifier)?;
        Ok(seq)
    }

    /// The largest frame this publisher accepts, bytes.
    pub fn max_frame_bytes(&self) -> usize {
        self.max_frame_bytes
    }

    /// Sequence number of the last frame published, 0 if none.
    pub fn last_seq(&self) -> u64 {
        self.seq
    }

    /// `remora/<namespace>/camera_frame`.
    pub fn service_name(&self) -> &str {
        &self.service
    }
}

/// A received frame, still in shared memory: reading it copies nothing. It occupies one of
/// the subscriber's `subscriber_max_borrowed_samples` (2) slots until dropped, so drop it when
/// done and never keep more than two.
#[derive(Debug)]
pub struct Frame {
    sample: Sample<Ipc, [u8], FrameHeader>,
    received_ns: u64,
}

impl Frame {
    /// The frame header as published.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }
    /// The pixel bytes, in shared memory.
    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }
    /// Who published it.
    pub fn publisher(&self) -> PublisherId {
        PublisherId(self.sample.origin().value())
    }
    /// CLOCK_MONOTONIC ns when it was taken out of the buffer.
    pub fn received_ns(&self) -> u64 {
        self.received_ns
    }
}

/// Receives camera frames; its listener wakes a [`crate::Waiter`].
#[derive(Debug)]
pub struct FrameSubscriber {
    ports: SubscriberPorts<[u8], FrameHeader>,
}

impl FrameSubscriber {
    pub(crate) fn new(ports: SubscriberPorts<[u8], FrameHeader>) -> Self {
        Self { ports }
    }

    /// The oldest buffered frame, or `None`. Does not block.
    pub fn receive(&self) -> Result<Option<Frame>, BusError> {
        let sample = self.ports.subscriber.receive();
        let sample = sample.map_err(|e| self.ports.receive_error(e))?;
        Ok(sample.map(|sample| Frame {
            sample,
            received_ns: now_ns(),
        }))
    }

    /// Empties the buffer and returns the newest frame (older ones are released).
    pub fn latest(&self) -> Result<Option<Frame>, BusError> {
        let mut last = None;
        while let Some(frame) = self.receive()? {
            last = Some(frame); // drops the previous one, freeing its slot
        }
        Ok(last)
    }

    subscriber_wait_methods!("camera_frame");
}
