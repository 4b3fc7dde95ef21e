//! A subscription's queue as a ROS subscriber has one: at most its size waiting, the oldest
//! dropped when full. Here every drop is counted ([`Dropped`]), so a node can say how many
//! frames it skipped (#39) instead of losing them without a word as rosrust's queue does.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// How many messages a subscription's full queue dropped so far; cloned, it reads the same count.
#[derive(Clone, Debug, Default)]
pub struct Dropped(Arc<AtomicU64>);

impl Dropped {
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Filled by publishers (or the ROS transport), emptied by the subscription's worker thread.
pub(crate) struct Queue<P> {
    state: Mutex<QueueState<P>>,
    ready: Condvar,
    /// At most this many messages wait [messages]; the oldest goes first when full.
    capacity: usize,
    dropped: Dropped,
}

struct QueueState<P> {
    waiting: VecDeque<P>,
    closed: bool,
}

impl<P> Queue<P> {
    pub(crate) fn new(capacity: usize) -> Self {
        Queue {
            state: Mutex::new(QueueState { waiting: VecDeque::new(), closed: false }),
            ready: Condvar::new(),
            capacity: capacity.max(1),
            dropped: Dropped::default(),
        }
    }

    pub(crate) fn push(&self, p: P) {
        let mut s = lock(&self.state);
        while s.waiting.len() >= self.capacity {
            s.waiting.pop_front();
            self.dropped.0.fetch_add(1, Ordering::Relaxed);
        }
        s.waiting.push_back(p);
        self.ready.notify_one();
    }

    /// The next message, or `None` once the subscription is dropped.
    pub(crate) fn pop(&self) -> Option<P> {
        let mut s = lock(&self.state);
        loop {
            if s.closed {
                return None;
            }
            if let Some(p) = s.waiting.pop_front() {
                return Some(p);
            }
            s = self.ready.wait(s).unwrap_or_else(PoisonError::into_inner);
        }
    }

    pub(crate) fn close(&self) {
        lock(&self.state).closed = true;
        self.ready.notify_all();
    }

    pub(crate) fn is_closed(&self) -> bool {
        lock(&self.state).closed
    }

    pub(crate) fn dropped(&self) -> Dropped {
        self.dropped.clone()
    }
}

/// Dropping it stops the subscription's worker (after the callback it may be running).
pub(crate) struct QueueGuard<P>(pub(crate) Arc<Queue<P>>);

impl<P> Drop for QueueGuard<P> {
    fn drop(&mut self) {
        self.0.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_the_oldest_and_counts_it() {
        let q = Queue::new(2);
        let seen = q.dropped();
        for i in 0..5 {
            q.push(i);
        }
        assert_eq!(seen.get(), 3);
        assert_eq!((q.pop(), q.pop()), (Some(3), Some(4)));
        q.close();
        assert_eq!(q.pop(), None);
    }
}
