//! [`Bus`] over rosrust: a real node talking to a real master. Call `rosrust::init` first.

use crate::bus::{Bus, BusError, Level, Publisher, Subscription};
use rosrust::Message;
use std::sync::Mutex;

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
        // rosrust wants Fn; callbacks of one subscriber run one at a time anyway.
        let callback = Mutex::new(callback);
        let sub = rosrust::subscribe(topic, queue, move |m: T| (callback.lock().unwrap())(m))
            .map_err(|e| BusError::Subscribe { topic: topic.into(), reason: e.to_string() })?;
        Ok(Subscription(Box::new(sub)))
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
