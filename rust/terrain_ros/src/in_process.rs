//! A [`Bus`] for several nodes' logic in one process, as a nodelet manager is in C++: a message
//! published by one stage reaches the others in the same process by reference (an `Arc`, no
//! serialisation; no copy for a stage that only reads it, [`Bus::subscribe_ref`], nor for its
//! last taker), each subscription on a worker thread of its own with a queue of its size that
//! drops the oldest message when full, as a ROS subscriber does.
//! Everything else goes through the outer bus (a real master: [`crate::RosBus`]):
//! - a topic published here is also advertised there, and a message goes out there only while
//!   someone there takes it (rviz, `rosbag record`), so an unwatched cloud is never serialised;
//! - a topic subscribed here that no stage here publishes (the camera, `/tf`, a goal) is
//!   taken from there once [`InProcessBus::bridge_inputs`] is called, after every stage is wired;
//! - logging and the clock are the outer bus's.

use crate::bus::{Bus, BusError, Level, Publisher, Subscription};
use crate::queue::{Queue, QueueGuard};
use rosrust::Message;
use std::any::Any;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, Weak};

type Payload = Arc<dyn Any + Send + Sync>;
/// Subscribes the outer bus to a topic on behalf of its local subscribers (typed when the first
/// of them subscribed).
type Bridge<B> = Box<dyn FnOnce(&B, Weak<Router<B>>) -> Result<Subscription, BusError> + Send>;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

struct Topic<B> {
    subscribers: Vec<Arc<Queue<Payload>>>,
    local_publishers: usize,
    /// The last message of a latched topic, for subscribers that come later.
    latched: Option<Payload>,
    bridge: Option<Bridge<B>>,
    /// The outer bus's publisher of this topic (an `OuterPublisher<T>`), shared by every local one.
    outer: Option<Payload>,
}

impl<B> Default for Topic<B> {
    fn default() -> Self {
        Topic { subscribers: Vec::new(), local_publishers: 0, latched: None, bridge: None, outer: None }
    }
}

struct Router<B> {
    topics: Mutex<HashMap<String, Topic<B>>>,
    outer: Mutex<B>,
    /// The outer bus's subscriptions of bridged inputs; `Some` once bridging began.
    bridged: Mutex<Option<Vec<Subscription>>>,
}

impl<B: Bus> Router<B> {
    fn outer(&self) -> B {
        lock(&self.outer).clone()
    }

    /// Hands `payload` to every live subscription of `topic` (and keeps it if latched).
    fn deliver(&self, topic: &str, payload: Payload, latched: bool) {
        let mut topics = lock(&self.topics);
        // Every topic delivered on was registered by its publisher or its bridged subscriber.
        let Some(t) = topics.get_mut(topic) else { return };
        t.subscribers.retain(|q| !q.is_closed());
        for q in &t.subscribers {
            q.push(payload.clone());
        }
        if latched {
            t.latched = Some(payload);
        }
    }

    fn has_local_subscribers(&self, topic: &str) -> bool {
        lock(&self.topics).get(topic).is_some_and(|t| t.subscribers.iter().any(|q| !q.is_closed()))
    }

    /// Subscribes the outer bus to `topic` if it is an input (no local publisher) not yet bridged.
    fn bridge(self: &Arc<Self>, topic: &str) -> Result<(), BusError> {
        let bridge = {
            let mut topics = lock(&self.topics);
            match topics.get_mut(topic) {
                Some(t) if t.local_publishers == 0 => t.bridge.take(),
                _ => None,
            }
        };
        if let Some(bridge) = bridge {
            let sub = bridge(&self.outer(), Arc::downgrade(self))?;
            lock(&self.bridged).get_or_insert_with(Vec::new).push(sub);
        }
        Ok(())
    }
}

/// The outer publisher of one topic, shared by its local publishers.
type OuterPublisher<T> = Mutex<Box<dyn Publisher<T>>>;

struct InProcessPublisher<T, B> {
    topic: String,
    latched: bool,
    router: Arc<Router<B>>,
    outer: Arc<OuterPublisher<T>>,
}

impl<T: Message, B: Bus> Publisher<T> for InProcessPublisher<T, B> {
    fn publish(&self, msg: T) -> Result<(), BusError> {
        // Only a message that goes both out and to a stage here is copied; the common case (no
        // one outside) costs one look at the topic, in `deliver`.
        {
            let outer = lock(&self.outer);
            if outer.has_subscribers() {
                if !(self.latched || self.router.has_local_subscribers(&self.topic)) {
                    return outer.publish(msg);
                }
                outer.publish(msg.clone())?;
            }
        }
        self.router.deliver(&self.topic, Arc::new(msg), self.latched);
        Ok(())
    }
    fn topic(&self) -> &str {
        &self.topic
    }
    fn has_subscribers(&self) -> bool {
        self.router.has_local_subscribers(&self.topic) || lock(&self.outer).has_subscribers()
    }
}

/// See the module's doc. Cloning it gives another handle on the same bus.
pub struct InProcessBus<B>(Arc<Router<B>>);

impl<B> Clone for InProcessBus<B> {
    fn clone(&self) -> Self {
        InProcessBus(self.0.clone())
    }
}

impl<B: Bus> InProcessBus<B> {
    /// A bus whose stages talk to the world through `outer`.
    pub fn new(outer: B) -> Self {
        InProcessBus(Arc::new(Router {
            topics: Mutex::new(HashMap::new()),
            outer: Mutex::new(outer),
            bridged: Mutex::new(None),
        }))
    }

    /// Takes every topic subscribed here that no stage here publishes from the outer bus, now and
    /// for subscriptions made later; returns those topics, sorted. Call it once every stage is
    /// wired: a topic bridged before its local publisher was advertised would arrive twice.
    pub fn bridge_inputs(&self) -> Result<Vec<String>, BusError> {
        lock(&self.0.bridged).get_or_insert_with(Vec::new);
        let mut inputs: Vec<String> = lock(&self.0.topics)
            .iter()
            .filter(|(_, t)| t.local_publishers == 0 && t.bridge.is_some())
            .map(|(name, _)| name.clone())
            .collect();
        inputs.sort();
        for topic in &inputs {
            self.0.bridge(topic)?;
        }
        Ok(inputs)
    }
}

impl<B: Bus> Bus for InProcessBus<B> {
    fn publisher<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        latched: bool,
    ) -> Result<Box<dyn Publisher<T>>, BusError> {
        let mut topics = lock(&self.0.topics);
        let t = topics.entry(topic.to_string()).or_default();
        let outer = match &t.outer {
            Some(shared) => shared.clone().downcast::<OuterPublisher<T>>().map_err(|_| BusError::Advertise {
                topic: topic.into(),
                reason: "already advertised in this process with another message type".into(),
            })?,
            None => {
                let outer: Arc<OuterPublisher<T>> =
                    Arc::new(Mutex::new(self.0.outer().publisher(topic, queue, latched)?));
                t.outer = Some(outer.clone());
                outer
            }
        };
        t.local_publishers += 1;
        Ok(Box::new(InProcessPublisher { topic: topic.to_string(), latched, router: self.0.clone(), outer }))
    }

    fn subscribe<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        mut callback: impl FnMut(T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        // The last taker of a message gets it without a copy.
        self.subscribe_shared(topic, queue, move |msg: Arc<T>| {
            callback(Arc::try_unwrap(msg).unwrap_or_else(|shared| (*shared).clone()))
        })
    }

    fn subscribe_ref<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        mut callback: impl FnMut(&T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        self.subscribe_shared(topic, queue, move |msg: Arc<T>| callback(&msg))
    }

    fn log(&self, level: Level, text: &str) {
        self.0.outer().log(level, text)
    }

    fn now(&self) -> rosrust::Time {
        self.0.outer().now()
    }
}

impl<B: Bus> InProcessBus<B> {
    /// A subscription whose worker hands `callback` each message as the `Arc` it was delivered in.
    fn subscribe_shared<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        mut callback: impl FnMut(Arc<T>) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        let q: Arc<Queue<Payload>> = Arc::new(Queue::new(queue));
        let (worker, router, name) = (q.clone(), Arc::downgrade(&self.0), topic.to_string());
        std::thread::Builder::new()
            .name(format!("sub {topic}"))
            .spawn(move || {
                while let Some(payload) = worker.pop() {
                    let Ok(msg) = payload.downcast::<T>() else { continue };
                    // Nodes guard their own callbacks (a bug is logged and the message dropped);
                    // this is the last line: a panic must not end the subscription for good.
                    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| callback(msg))).is_err() {
                        if let Some(r) = router.upgrade() {
                            r.outer().log(Level::Error, &format!("bug: a callback on {name} panicked; that message is dropped and the subscription goes on"));
                        }
                    }
                }
            })
            .map_err(|e| BusError::Subscribe { topic: topic.into(), reason: e.to_string() })?;
        let bridging = {
            let mut topics = lock(&self.0.topics);
            let t = topics.entry(topic.to_string()).or_default();
            if let Some(p) = &t.latched {
                q.push(p.clone());
            }
            t.subscribers.push(q.clone());
            if t.bridge.is_none() && t.local_publishers == 0 {
                let (name, size) = (topic.to_string(), queue);
                t.bridge = Some(Box::new(move |outer: &B, router: Weak<Router<B>>| {
                    let n = name.clone();
                    outer.subscribe::<T>(&name, size, move |m: T| {
                        if let Some(r) = router.upgrade() {
                            r.deliver(&n, Arc::new(m), false);
                        }
                    })
                }));
            }
            lock(&self.0.bridged).is_some()
        };
        if bridging {
            self.0.bridge(topic)?;
        }
        let dropped = q.dropped();
        Ok(Subscription::new(Box::new(QueueGuard(q)), dropped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::std_msgs::String as RosString;
    use crate::MemoryBus;
    use std::sync::mpsc;
    use std::time::Duration;

    fn s(text: &str) -> RosString {
        RosString { data: text.into() }
    }

    fn recv(rx: &mpsc::Receiver<String>) -> String {
        rx.recv_timeout(Duration::from_secs(5)).expect("a message within 5 s")
    }

    #[test]
    fn stages_talk_in_process_and_inputs_come_from_outside() {
        let outer = MemoryBus::new();
        let bus = InProcessBus::new(outer.clone());
        let (tx, rx) = mpsc::channel();
        // A stage: camera in, labels out.
        let labels = bus.publisher::<RosString>("/labels", 1, false).unwrap();
        let _stage = bus
            .subscribe("/camera", 5, move |m: RosString| labels.publish(s(&format!("labels of {}", m.data))).unwrap())
            .unwrap();
        // Another stage takes the labels.
        let _sink = bus.subscribe("/labels", 5, move |m: RosString| tx.send(m.data).unwrap()).unwrap();
        assert_eq!(bus.bridge_inputs().unwrap(), ["/camera"], "only the topic nobody here publishes is an input");
        outer.inject("/camera", s("frame 1"));
        outer.spin();
        assert_eq!(recv(&rx), "labels of frame 1");
        // The labels also went out (MemoryBus counts as watched), and the outer bus was never
        // asked for what the stages publish themselves.
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(outer.published::<RosString>("/labels").len(), 1);
    }

    #[test]
    fn readers_share_the_published_message_without_a_copy() {
        let bus = InProcessBus::new(MemoryBus::new());
        let (tx, rx) = mpsc::channel::<(&str, usize, usize)>();
        let out = bus.publisher::<RosString>("/cloud", 1, false).unwrap();
        let mut subs = Vec::new();
        for who in ["monitor", "ground"] {
            let tx = tx.clone();
            subs.push(
                bus.subscribe_ref("/cloud", 1, move |m: &RosString| {
                    tx.send((who, m.data.as_ptr() as usize, m.data.len())).unwrap();
                })
                .unwrap(),
            );
        }
        // A stage that takes its messages still gets every one, whole.
        subs.push(
            bus.subscribe("/cloud", 1, move |m: RosString| tx.send(("taker", 0, m.data.len())).unwrap()).unwrap(),
        );
        let msg = s(&"x".repeat(4096));
        let published = msg.data.as_ptr() as usize;
        out.publish(msg).unwrap();
        let mut got: Vec<_> = (0..3).map(|_| rx.recv_timeout(Duration::from_secs(5)).expect("all three")).collect();
        got.sort();
        assert_eq!(got, [("ground", published, 4096), ("monitor", published, 4096), ("taker", 0, 4096)]);
        drop(subs);
    }

    #[test]
    fn a_full_queue_drops_its_oldest_message_and_latched_ones_reach_late_subscribers() {
        let bus = InProcessBus::new(MemoryBus::new());
        let (tx, rx) = mpsc::channel();
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let out = bus.publisher::<RosString>("/t", 1, false).unwrap();
        let _slow = bus
            .subscribe("/t", 2, move |m: RosString| {
                gate_rx.recv().ok();
                tx.send(m.data).unwrap();
            })
            .unwrap();
        for k in 0..5 {
            out.publish(s(&k.to_string())).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
        for _ in 0..5 {
            gate_tx.send(()).ok();
        }
        // "0" was taken at once; of 1..4 a queue of 2 kept the newest two.
        let got: Vec<String> = (0..3).map(|_| recv(&rx)).collect();
        assert_eq!(got, ["0", "3", "4"]);
        assert_eq!(_slow.dropped().get(), 2, "the two it dropped are counted");
        let status = bus.publisher::<RosString>("/status", 1, true).unwrap();
        status.publish(s("ready")).unwrap();
        let (tx2, rx2) = mpsc::channel();
        let _late = bus.subscribe("/status", 1, move |m: RosString| tx2.send(m.data).unwrap()).unwrap();
        assert_eq!(recv(&rx2), "ready");
    }

    #[test]
    fn a_panicking_callback_is_logged_and_the_next_message_still_handled() {
        let outer = MemoryBus::new();
        let bus = InProcessBus::new(outer.clone());
        let (tx, rx) = mpsc::channel();
        let out = bus.publisher::<RosString>("/t", 1, false).unwrap();
        let _sub = bus
            .subscribe("/t", 5, move |m: RosString| {
                assert_ne!(m.data, "bad", "a bug");
                tx.send(m.data).unwrap();
            })
            .unwrap();
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        out.publish(s("bad")).unwrap();
        out.publish(s("good")).unwrap();
        let got = recv(&rx);
        std::panic::set_hook(hook);
        assert_eq!(got, "good");
        assert!(
            outer.logs().iter().any(|(l, t)| *l == Level::Error && t.contains("a callback on /t panicked")),
            "{:?}",
            outer.logs()
        );
    }

    #[test]
    fn a_dropped_subscription_stops_and_a_type_clash_is_refused() {
        let bus = InProcessBus::new(MemoryBus::new());
        let (tx, rx) = mpsc::channel();
        let out = bus.publisher::<RosString>("/t", 1, false).unwrap();
        let sub = bus.subscribe("/t", 1, move |m: RosString| tx.send(m.data).unwrap()).unwrap();
        out.publish(s("a")).unwrap();
        assert_eq!(recv(&rx), "a");
        drop(sub);
        out.publish(s("b")).unwrap();
        assert!(rx.recv_timeout(Duration::from_millis(200)).is_err(), "a dropped subscription got a message");
        use crate::msgs::std_msgs::Header;
        let clash = bus.publisher::<Header>("/t", 1, false);
        assert!(matches!(clash, Err(BusError::Advertise { .. })), "two types on one topic must be refused");
    }
}
