//! The publish/subscribe surface every node's logic uses. Nodes take `impl Bus`, so the same
//! code runs against a real master ([`crate::RosBus`]) and in tests ([`crate::MemoryBus`]).

use crate::queue::Dropped;
use rosrust::Message;

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("cannot advertise {topic}: {reason}")]
    Advertise { topic: String, reason: String },
    #[error("cannot subscribe to {topic}: {reason}")]
    Subscribe { topic: String, reason: String },
    #[error("cannot publish on {topic}: {reason}")]
    Publish { topic: String, reason: String },
}

/// A handle that publishes one message type on one topic.
pub trait Publisher<T>: Send {
    fn publish(&self, msg: T) -> Result<(), BusError>;
    fn topic(&self) -> &str;
    /// Whether a message published now would reach anyone: a node may skip building a costly
    /// one nobody takes (an overlay with rviz closed). True unless the bus knows better.
    fn has_subscribers(&self) -> bool {
        true
    }
}

/// Keeps a subscription alive; dropping it unsubscribes.
pub struct Subscription {
    _alive: Box<dyn Send>,
    dropped: Dropped,
}

impl Subscription {
    pub(crate) fn new(alive: Box<dyn Send>, dropped: Dropped) -> Self {
        Subscription { _alive: alive, dropped }
    }

    /// Messages its full queue dropped (the node was busy): a node reports them as skipped.
    pub fn dropped(&self) -> Dropped {
        self.dropped.clone()
    }
}

/// Log severity, mapped to rosout levels by the ROS implementation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

pub trait Bus: Clone + Send + 'static {
    /// `latched`: late subscribers get the last message (for status topics).
    fn publisher<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        latched: bool,
    ) -> Result<Box<dyn Publisher<T>>, BusError>;
    fn subscribe<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        callback: impl FnMut(T) + Send + 'static,
    ) -> Result<Subscription, BusError>;
    /// As [`Bus::subscribe`], for a callback that only reads each message: where a message is
    /// shared by several subscribers in one process (a stereo cloud: the monitor's and the
    /// ground fit's), each reads the one copy instead of taking a copy of its own.
    fn subscribe_ref<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        mut callback: impl FnMut(&T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        self.subscribe(topic, queue, move |m: T| callback(&m))
    }
    /// Logs through the node's logger (rosout on ROS), so tests can assert on what a user sees.
    fn log(&self, level: Level, text: &str);
    /// The node's clock: ROS time (sim time from `/clock` under `use_sim_time`).
    fn now(&self) -> rosrust::Time;
}
