//! [`Bus`] over rosrust: a real node talking to a real master. Call `rosrust::init` first.

use crate::bus::{Bus, BusError, Level, Publisher, Subscription};
use crate::queue::{Queue, QueueGuard};
use rosrust::Message;
use std::sync::Arc;

/// How many more messages rosrust's queue of a subscription holds than ours [messages].
const TRANSPORT_SLACK: usize = 4;

#[derive(Clone, Copy, Default)]
pub struct RosBus;

struct RosPublisher<T: Message> {
    inner: rosrust::Publisher<T>,
    topic: String,
    latched: bool,
}

impl<T: Message> Publisher<T> for RosPublisher<T> {
    fn publish(&self, msg: T) -> Result<(), BusError> {
        // rosrust serialises every message it is given, subscribers or not; one nobody is
        // connected for now would be lost anyway (a latched one is kept for later ones).
        if !self.has_subscribers() {
            return Ok(());
        }
        self.inner.send(msg).map_err(|e| BusError::Publish { topic: self.topic.clone(), reason: e.to_string() })
    }
    fn topic(&self) -> &str {
        &self.topic
    }
    fn has_subscribers(&self) -> bool {
        self.latched || self.inner.subscriber_count() > 0
    }
}

impl Bus for RosBus {
    fn publisher<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        latched: bool,
    ) -> Result<Box<dyn Publisher<T>>, BusError> {
        let mut inner = rosrust::publish::<T>(topic, queue)
            .map_err(|e| BusError::Advertise { topic: topic.into(), reason: e.to_string() })?;
        inner.set_latching(latched);
        Ok(Box::new(RosPublisher { inner, topic: topic.to_string(), latched }))
    }

    fn subscribe<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        callback: impl FnMut(T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        // rosrust's own queue drops without a count; here its callback only hands each message
        // to a queue of the size asked for, which counts what it drops, and a worker of ours
        // runs the node's callback. rosrust's queue, a few more deep, is then never the one
        // full (it holds what waits to be deserialised, not what waits for the node).
        let q = Arc::new(Queue::new(queue));
        let (worker, mut callback, name) = (q.clone(), callback, topic.to_string());
        std::thread::Builder::new()
            .name(format!("sub {topic}"))
            .spawn(move || {
                while let Some(m) = worker.pop() {
                    // Nodes guard their own callbacks; this is the last line, as in one process:
                    // a panic must not end the subscription for good.
                    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| callback(m))).is_err() {
                        rosrust::ros_err!(
                            "bug: a callback on {} panicked; that message is dropped and the subscription goes on",
                            name
                        );
                    }
                }
            })
            .map_err(|e| BusError::Subscribe { topic: topic.into(), reason: e.to_string() })?;
        // The worker ends with the guard, whether or not rosrust takes the subscription.
        let guard = QueueGuard(q.clone());
        let feed = q.clone();
        let sub = rosrust::subscribe(topic, queue.saturating_add(TRANSPORT_SLACK), move |m: T| feed.push(m))
            .map_err(|e| BusError::Subscribe { topic: topic.into(), reason: e.to_string() })?;
        Ok(Subscription::new(Box::new((sub, guard)), q.dropped()))
    }

    fn now(&self) -> rosrust::Time {
        rosrust::now()
    }

    fn log(&self, level: Level, text: &str) {
        match level {
            Level::Info => {
                rosrust::ros_info!("{}", text);
            }
            Level::Warn => {
                rosrust::ros_warn!("{}", text);
            }
            Level::Error => {
                rosrust::ros_err!("{}", text);
            }
        }
    }
}
