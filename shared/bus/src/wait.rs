//! Waiting on several inputs at once (iceoryx2 WaitSet): subscribers' listeners, interval
//! ticks and per-input deadlines, so a service sleeps until something happens.

use crate::frames::FrameSubscriber;
use crate::pubsub::Subscriber;
use crate::{BusError, Ipc};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{CallbackProgression, WaitSetAttachmentId, WaitSetBuilder, WaitSetGuard};
use iceoryx2::waitset::WaitSetRunResult;
use remora_msgs::Message;
use std::time::Duration;

/// Anything a [`Waiter`] can wake on: something with a listener.
pub trait Wakeable {
    /// The listener notified when new data is available ([`BusError::NotWakeable`] if none).
    fn listener(&self) -> Result<&Listener<Ipc>, BusError>;
}

impl<T: Message> Wakeable for Subscriber<T> {
    fn listener(&self) -> Result<&Listener<Ipc>, BusError> {
        Subscriber::listener(self)
    }
}

impl Wakeable for FrameSubscriber {
    fn listener(&self) -> Result<&Listener<Ipc>, BusError> {
        FrameSubscriber::listener(self)
    }
}

impl Wakeable for Listener<Ipc> {
    fn listener(&self) -> Result<&Listener<Ipc>, BusError> {
        Ok(self)
    }
}

/// Owns the iceoryx2 WaitSet; [`WaitSet::waiter`] borrows it to attach inputs. Create it after
/// the subscribers it will wait on (they must outlive the [`Waiter`]).
#[derive(Debug)]
pub struct WaitSet {
    inner: iceoryx2::waitset::WaitSet<Ipc>,
}

impl WaitSet {
    /// A WaitSet that reports SIGINT/SIGTERM as [`Wake::shutdown_requested`].
    pub fn new() -> Result<Self, BusError> {
        let inner = WaitSetBuilder::new()
            .create::<Ipc>()
            .map_err(BusError::WaitSetCreate)?;
        Ok(Self { inner })
    }

    /// An empty waiter on this WaitSet.
    pub fn waiter<'w, 'a>(&'w self) -> Waiter<'w, 'a> {
        Waiter {
            waitset: &self.inner,
            entries: Vec::new(),
        }
    }
}

/// Handle of one attachment, to ask a [`Wake`] whether it fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WakeSource(u8);

enum Entry<'w, 'a> {
    /// A listener, attached as notification or deadline.
    Input(WaitSetGuard<'w, 'a, Ipc>, &'a Listener<Ipc>),
    /// An interval (iceoryx2 types its guard with a `'static` attachment lifetime).
    Tick(WaitSetGuard<'w, 'static, Ipc>),
}

/// Inputs, ticks and deadlines attached to one [`WaitSet`].
pub struct Waiter<'w, 'a> {
    waitset: &'w iceoryx2::waitset::WaitSet<Ipc>,
    entries: Vec<Entry<'w, 'a>>,
}

impl core::fmt::Debug for Waiter<'_, '_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Waiter")
            .field("attachments", &self.entries.len())
            .finish()
    }
}

/// What ended one [`Waiter::wait`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Wake {
    fired: u64,
    missed: u64,
    shutdown: bool,
}

impl Wake {
    /// `source` has new data (a subscriber was notified) or its interval elapsed.
    pub fn fired(&self, source: WakeSource) -> bool {
        self.fired & (1 << source.0) != 0
    }
    /// `source`, attached with a deadline, received nothing within it.
    pub fn missed_deadline(&self, source: WakeSource) -> bool {
        self.missed & (1 << source.0) != 0
    }
    /// SIGINT or SIGTERM was received: the service should leave its loop and drop its ports.
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown
    }
    /// Nothing fired (only possible with [`Waiter::wait_timeout`]).
    pub fn timed_out(&self) -> bool {
        self.fired == 0 && self.missed == 0 && !self.shutdown
    }
}

impl<'w, 'a> Waiter<'w, 'a> {
    /// Most attachments per waiter.
    pub const CAPACITY: usize = 64;

    fn check_capacity(&self) -> Result<(), BusError> {
        if self.entries.len() >= Self::CAPACITY {
            return Err(BusError::TooManyAttachments(Self::CAPACITY));
        }
        Ok(())
    }

    fn push(&mut self, entry: Entry<'w, 'a>) -> WakeSource {
        self.entries.push(entry);
        WakeSource((self.entries.len() - 1) as u8)
    }

    /// Wakes when `source` is notified (new samples).
    pub fn attach(&mut self, source: &'a impl Wakeable) -> Result<WakeSource, BusError> {
        self.check_capacity()?;
        let listener = source.listener()?;
        let guard = self
            .waitset
            .attach_notification(listener)
            .map_err(BusError::WaitSetAttach)?;
        Ok(self.push(Entry::Input(guard, listener)))
    }

    /// Wakes when `source` is notified, and reports [`Wake::missed_deadline`] when it stays
    /// silent for `deadline` (reset by every notification): liveness without polling.
    pub fn attach_with_deadline(
        &mut self,
        source: &'a impl Wakeable,
        deadline: Duration,
    ) -> Result<WakeSource, BusError> {
        self.check_capacity()?;
        let listener = source.listener()?;
        let guard = self
            .waitset
            .attach_deadline(listener, deadline)
            .map_err(BusError::WaitSetAttach)?;
        Ok(self.push(Entry::Input(guard, listener)))
    }

    /// Fires every `interval` (a periodic task's tick: drift-free, paced by the WaitSet).
    pub fn every(&mut self, interval: Duration) -> Result<WakeSource, BusError> {
        self.check_capacity()?;
        let guard = self
            .waitset
            .attach_interval(interval)
            .map_err(BusError::WaitSetAttach)?;
        Ok(self.push(Entry::Tick(guard)))
    }

    /// Blocks until at least one attachment fires (or a termination signal). Pending
    /// notifications of fired subscribers are consumed here; the caller then drains each
    /// fired subscriber with `receive()` until `None`.
    pub fn wait(&self) -> Result<Wake, BusError> {
        self.wait_impl(Duration::MAX)
    }

    /// Like [`Waiter::wait`], but returns after `timeout` at the latest
    /// ([`Wake::timed_out`] then says nothing happened).
    pub fn wait_timeout(&self, timeout: Duration) -> Result<Wake, BusError> {
        self.wait_impl(timeout)
    }

    fn wait_impl(&self, timeout: Duration) -> Result<Wake, BusError> {
        let mut wake = Wake::default();
        let on_event = |id: WaitSetAttachmentId<Ipc>| {
            for (i, entry) in self.entries.iter().enumerate() {
                match entry {
                    Entry::Input(guard, listener) => {
                        if id.has_event_from(guard) {
                            wake.fired |= 1 << i;
                            // consume the notifications, else the WaitSet wakes again at
                            // once; an error here resurfaces on the next receive
                            let _ = listener.try_wait(|_| {});
                        } else if id.has_missed_deadline(guard) {
                            wake.missed |= 1 << i;
                        }
                    }
                    Entry::Tick(guard) => {
                        if id.has_event_from(guard) {
                            wake.fired |= 1 << i;
                        }
                    }
                }
            }
            CallbackProgression::Continue
        };
        let result = self
            .waitset
            .wait_and_process_once_with_timeout(on_event, timeout)
            .map_err(BusError::WaitSetRun)?;
        if matches!(
            result,
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest
        ) {
            wake.shutdown = true;
        }
        Ok(wake)
    }
}
