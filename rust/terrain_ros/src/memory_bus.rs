//! An in-process bus for testing node logic without a rosmaster. Published messages are queued
//! and delivered by [`MemoryBus::spin`], like callbacks on a ROS spinner, so a callback may
//! publish without re-entering itself. Every publication and log line is kept for assertions.

use crate::bus::{Bus, BusError, Level, Publisher, Subscription};
use rosrust::Message;
use std::any::Any;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

type Payload = Arc<dyn Any + Send + Sync>;
type Callback = Box<dyn FnMut(&Payload) + Send>;

#[derive(Default)]
struct Inner {
    subscribers: HashMap<String, Vec<Callback>>,
    pending: VecDeque<(String, Payload)>,
    published: HashMap<String, Vec<Payload>>,
    latched: HashMap<String, Payload>,
    logs: Vec<(Level, String)>,
    now: rosrust::Time,
}

#[derive(Clone, Default)]
pub struct MemoryBus(Arc<Mutex<Inner>>);

struct MemoryPublisher {
    bus: MemoryBus,
    topic: String,
    latched: bool,
}

impl<T: Message> Publisher<T> for MemoryPublisher {
    fn publish(&self, msg: T) -> Result<(), BusError> {
        let payload: Payload = Arc::new(msg);
        let mut inner = self.bus.0.lock().unwrap();
        inner.published.entry(self.topic.clone()).or_default().push(payload.clone());
        if self.latched {
            inner.latched.insert(self.topic.clone(), payload.clone());
        }
        inner.pending.push_back((self.topic.clone(), payload));
        Ok(())
    }
    fn topic(&self) -> &str {
        &self.topic
    }
}

impl MemoryBus {
    pub fn new() -> Self {
        Self::default()
    }

    /// Queues a message on `topic` as if another node had published it.
    pub fn inject<T: Message>(&self, topic: &str, msg: T) {
        self.0.lock().unwrap().pending.push_back((topic.to_string(), Arc::new(msg)));
    }

    /// Delivers queued messages (and whatever the callbacks publish) until none are left.
    pub fn spin(&self) {
        loop {
            let (topic, payload, mut callbacks) = {
                let mut inner = self.0.lock().unwrap();
                let Some((topic, payload)) = inner.pending.pop_front() else { return };
                let callbacks = inner.subscribers.remove(&topic).unwrap_or_default();
                (topic, payload, callbacks)
            };
            for cb in callbacks.iter_mut() {
                cb(&payload);
            }
            let mut inner = self.0.lock().unwrap();
            let added = inner.subscribers.remove(&topic).unwrap_or_default();
            callbacks.extend(added);
            inner.subscribers.insert(topic, callbacks);
        }
    }

    /// Every message of type `T` published on `topic`, oldest first.
    pub fn published<T: Message>(&self, topic: &str) -> Vec<T> {
        let inner = self.0.lock().unwrap();
        inner
            .published
            .get(topic)
            .map(|v| v.iter().filter_map(|p| p.downcast_ref::<T>().cloned()).collect())
            .unwrap_or_default()
    }

    /// Takes every message of type `T` published on `topic` so far, oldest first, and forgets
    /// what else was published, so a long run keeps only what its caller takes.
    pub fn drain_published<T: Message>(&self, topic: &str) -> Vec<T> {
        let taken = self.0.lock().unwrap().published.remove(topic).unwrap_or_default();
        taken.iter().filter_map(|p| p.downcast_ref::<T>().cloned()).collect()
    }

    /// How many messages were published on `topic` since it was last drained or forgotten
    /// (for counting large messages without copying them).
    pub fn published_count(&self, topic: &str) -> usize {
        self.0.lock().unwrap().published.get(topic).map_or(0, Vec::len)
    }

    /// Forgets every publication kept for [`Self::published`] (latched messages stay latched).
    pub fn forget_published(&self) {
        self.0.lock().unwrap().published.clear();
    }

    /// Sets the clock nodes read with [`Bus::now`] (starts at 0, like sim time before `/clock`).
    pub fn set_now(&self, seconds: f64) {
        self.0.lock().unwrap().now = rosrust::Time::from_nanos((seconds * 1e9).round() as i64);
    }

    pub fn logs(&self) -> Vec<(Level, String)> {
        self.0.lock().unwrap().logs.clone()
    }

    /// Takes the log lines kept so far, so a long run does not keep them all.
    pub fn drain_logs(&self) -> Vec<(Level, String)> {
        std::mem::take(&mut self.0.lock().unwrap().logs)
    }
}

impl Bus for MemoryBus {
    fn publisher<T: Message>(
        &self,
        topic: &str,
        _queue: usize,
        latched: bool,
    ) -> Result<Box<dyn Publisher<T>>, BusError> {
        Ok(Box::new(MemoryPublisher { bus: self.clone(), topic: topic.to_string(), latched }))
    }

    fn subscribe<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        mut callback: impl FnMut(T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        self.subscribe_ref(topic, queue, move |m: &T| callback(m.clone()))
    }

    fn subscribe_ref<T: Message>(
        &self,
        topic: &str,
        _queue: usize,
        mut callback: impl FnMut(&T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        let cb: Callback = Box::new(move |p: &Payload| {
            if let Some(m) = p.downcast_ref::<T>() {
                callback(m);
            }
        });
        let mut inner = self.0.lock().unwrap();
        if let Some(p) = inner.latched.get(topic).cloned() {
            inner.pending.push_back((topic.to_string(), p));
        }
        inner.subscribers.entry(topic.to_string()).or_default().push(cb);
        Ok(Subscription::new(Box::new(()), Default::default()))
    }

    fn log(&self, level: Level, text: &str) {
        self.0.lock().unwrap().logs.push((level, text.to_string()));
    }

    fn now(&self) -> rosrust::Time {
        self.0.lock().unwrap().now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::std_msgs::String as RosString;

    fn s(text: &str) -> RosString {
        RosString { data: text.into() }
    }

    #[test]
    fn delivers_in_order_and_lets_callbacks_publish() {
        let bus = MemoryBus::new();
        let echo = bus.publisher::<RosString>("out", 1, false).unwrap();
        let _sub =
            bus.subscribe("in", 1, move |m: RosString| echo.publish(s(&format!("echo {}", m.data))).unwrap()).unwrap();
        bus.inject("in", s("a"));
        bus.inject("in", s("b"));
        bus.spin();
        let out: Vec<_> = bus.published::<RosString>("out").into_iter().map(|m| m.data).collect();
        assert_eq!(out, ["echo a", "echo b"]);
    }

    #[test]
    fn latched_topics_reach_late_subscribers() {
        let bus = MemoryBus::new();
        let p = bus.publisher::<RosString>("status", 1, true).unwrap();
        p.publish(s("ready")).unwrap();
        bus.spin();
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        let _sub = bus.subscribe("status", 1, move |m: RosString| g.lock().unwrap().push(m.data)).unwrap();
        bus.spin();
        assert_eq!(*got.lock().unwrap(), ["ready"]);
    }
}
