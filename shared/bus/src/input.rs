//! One input of a service: its subscriber and the [`InputGate`] in front of it, so a sample is
//! never used before it was validated, ordered and found fresh.

use crate::pubsub::{Received, Subscriber};
use crate::wait::Wakeable;
use crate::{BusError, InputGate, Ipc, now_ns};
use iceoryx2::port::listener::Listener;
use remora_msgs::Message;
use std::cell::{Ref, RefCell};

/// A subscriber of `T` and its gate. Built by `remora_config::ports::Ports::input` from the
/// process's graph entry (buffering and age limit), or by hand with [`Input::new`].
/// Receiving takes `&self` (the gate is a `RefCell`), so an input can stay attached to a
/// [`crate::Waiter`] while it is read.
#[derive(Debug)]
pub struct Input<T: Message> {
    subscriber: Subscriber<T>,
    gate: RefCell<InputGate>,
}

impl<T: Message> Input<T> {
    pub fn new(subscriber: Subscriber<T>, gate: InputGate) -> Self {
        Self {
            subscriber,
            gate: RefCell::new(gate),
        }
    }

    /// The gate (counters, last admission, age limit).
    pub fn gate(&self) -> Ref<'_, InputGate> {
        self.gate.borrow()
    }

    /// The gate's age limit, ns.
    pub fn max_age_ns(&self) -> u64 {
        self.gate.borrow().max_age_ns()
    }

    /// The port itself.
    pub fn subscriber(&self) -> &Subscriber<T> {
        &self.subscriber
    }

    /// Empties the buffer; the newest sample if the gate admits it at `now_ns` (older buffered
    /// samples are skipped, not counted).
    pub fn latest(&self, now_ns: u64) -> Result<Option<Received<T>>, BusError> {
        Ok(self
            .subscriber
            .latest()?
            .filter(|rx| self.gate.borrow_mut().admit(rx, now_ns).is_ok()))
    }

    /// The oldest buffered sample the gate admits (each judged at its own receive time);
    /// refused ones are counted and skipped. `None` once the buffer is empty.
    pub fn next(&self) -> Result<Option<Received<T>>, BusError> {
        while let Some(rx) = self.subscriber.receive()? {
            if self.gate.borrow_mut().admit(&rx, now_ns()).is_ok() {
                return Ok(Some(rx));
            }
        }
        Ok(None)
    }

    /// The subscriber and its gate, apart (the Python extension's subscriber objects hold
    /// them as two fields).
    pub fn into_parts(self) -> (Subscriber<T>, InputGate) {
        (self.subscriber, self.gate.into_inner())
    }

    /// `remora/<namespace>/<topic>`.
    pub fn service_name(&self) -> &str {
        self.subscriber.service_name()
    }
}

impl<T: Message> Wakeable for Input<T> {
    fn listener(&self) -> Result<&Listener<Ipc>, BusError> {
        self.subscriber.listener()
    }
}
