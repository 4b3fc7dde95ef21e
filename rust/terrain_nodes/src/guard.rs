//! Message callbacks no panic can stop. A panic while handling a message is a bug; if one
//! happens anyway it is logged as such with what was being handled, the message is dropped, and
//! the node goes on with the next one: its lock is taken back from the poisoning (else every
//! later message would panic on it and the node would never answer again).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Mutex, PoisonError};
use terrain_ros::bus::Level;
use terrain_ros::Bus;

/// Runs `f` on the node behind `node`, catching a panic (see the module docs).
pub fn call<T, B: Bus>(node: &Mutex<T>, bus: &B, what: &str, f: impl FnOnce(&mut T)) {
    let mut locked = node.lock().unwrap_or_else(PoisonError::into_inner);
    if let Err(p) = catch_unwind(AssertUnwindSafe(|| f(&mut locked))) {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        bus.log(
            Level::Error,
            &format!("bug: handling {what} panicked ({why}); that message is dropped and the node goes on"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::MemoryBus;

    #[test]
    fn a_panic_is_reported_and_the_next_message_is_handled() {
        let bus = MemoryBus::new();
        let node = Mutex::new(0u32);
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {})); // the test's own panic need not print
        call(&node, &bus, "an image", |n| {
            *n += 1;
            panic!("chunk_size must not be zero");
        });
        std::panic::set_hook(hook);
        call(&node, &bus, "an image", |n| *n += 1);
        assert_eq!(*node.lock().unwrap(), 2, "the lock was taken back and the second message handled");
        let logs = bus.logs();
        assert_eq!(logs.len(), 1);
        assert_eq!(logs[0].1, "bug: handling an image panicked (chunk_size must not be zero); that message is dropped and the node goes on");
    }
}
