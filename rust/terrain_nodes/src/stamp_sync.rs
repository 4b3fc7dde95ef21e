//! Pairing messages by stamp, the way every node that joins two streams does it (as
//! message_filters' ExactTime policy and nav2's `ObservationBuffer`): pure bookkeeping, generic
//! over the stamp type, with no clock and no ROS, so the rules that make two replays of one bag
//! give the same maps are unit-tested here rather than only through a node.
//!
//! - [`Recent`]: the last few messages, found by exact stamp (clouds for depth, planes).
//! - [`Assembler`]: parts of one stamp arriving separately (the classifier's cost, confidence
//!   and novelty images), at most a few stamps incomplete at once.
//! - [`Ordered`]: complete frames waiting for their partner, kept in stamp order.
//! - [`KeepUp`]: whether a frame should still wait for its partner, counted in frames, never in
//!   seconds.

use std::collections::VecDeque;

/// The last `capacity` messages, oldest first; a new one past capacity pushes out the oldest.
#[derive(Debug, Clone)]
pub struct Recent<S, T> {
    capacity: usize,
    items: VecDeque<(S, T)>,
}

impl<S: Ord + Copy, T> Recent<S, T> {
    pub fn new(capacity: usize) -> Self {
        Recent { capacity: capacity.max(1), items: VecDeque::new() }
    }

    pub fn push(&mut self, stamp: S, item: T) {
        self.items.push_back((stamp, item));
        while self.items.len() > self.capacity {
            self.items.pop_front();
        }
    }

    /// The message of exactly `stamp` (the first to come, should one come twice).
    pub fn get(&self, stamp: S) -> Option<&T> {
        self.items.iter().find(|(s, _)| *s == stamp).map(|(_, t)| t)
    }

    /// The message of exactly `stamp`, else the newest (for inputs that rarely change, such as a
    /// camera's calibration, whose own message may not have come yet).
    pub fn at_or_newest(&self, stamp: S) -> Option<&T> {
        self.get(stamp).or_else(|| self.items.back().map(|(_, t)| t))
    }

    /// Oldest first, as they came.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = (S, &T)> {
        self.items.iter().map(|(s, t)| (*s, t))
    }

    /// Whether a message of `stamp` or later has come (its partner need not wait for it).
    pub fn has_at_or_after(&self, stamp: S) -> bool {
        self.items.iter().any(|(s, _)| *s >= stamp)
    }

    /// Forgets every message stamped `stamp` or later (a bag played again: those are of the
    /// last run; the ones before are this run's first).
    pub fn keep_before(&mut self, stamp: S) {
        self.items.retain(|(s, _)| *s < stamp);
    }
}

/// Parts of one stamp that arrive separately. At most `capacity` stamps are incomplete at once:
/// a stamp whose parts never all come is dropped, oldest first, when a newer one starts.
#[derive(Debug, Clone)]
pub struct Assembler<S, P> {
    capacity: usize,
    incomplete: VecDeque<(S, P)>,
    /// Stamps given up on since [`Assembler::given_up`] was last asked (counted, not lost
    /// silently: #39).
    given_up: Vec<(S, P)>,
}

impl<S: Ord + Copy, P> Assembler<S, P> {
    pub fn new(capacity: usize) -> Self {
        Assembler { capacity: capacity.max(1), incomplete: VecDeque::new(), given_up: Vec::new() }
    }

    /// The parts gathered so far for `stamp`, started with `start` if this is its first part.
    pub fn entry(&mut self, stamp: S, start: impl FnOnce() -> P) -> &mut P {
        let at = match self.incomplete.iter().position(|(s, _)| *s == stamp) {
            Some(i) => i,
            None => {
                self.incomplete.push_back((stamp, start()));
                while self.incomplete.len() > self.capacity {
                    self.given_up.extend(self.incomplete.pop_front());
                }
                self.incomplete.len() - 1
            }
        };
        &mut self.incomplete[at].1
    }

    /// The stamps whose parts never all came, pushed out by newer ones since the last call.
    pub fn given_up(&mut self) -> Vec<(S, P)> {
        std::mem::take(&mut self.given_up)
    }

    /// Takes `stamp`'s parts out (complete, or given up on).
    pub fn take(&mut self, stamp: S) -> Option<P> {
        let at = self.incomplete.iter().position(|(s, _)| *s == stamp)?;
        self.incomplete.remove(at).map(|(_, p)| p)
    }

    /// As [`Recent::keep_before`].
    pub fn keep_before(&mut self, stamp: S) {
        self.incomplete.retain(|(s, _)| *s < stamp);
    }
}

/// Complete frames waiting for their partner, in stamp order whatever order they came in; at
/// most `capacity`, the oldest handed back when a newer one would exceed it.
#[derive(Debug, Clone)]
pub struct Ordered<S, T> {
    capacity: usize,
    items: VecDeque<(S, T)>,
}

impl<S: Ord + Copy, T> Ordered<S, T> {
    pub fn new(capacity: usize) -> Self {
        Ordered { capacity: capacity.max(1), items: VecDeque::new() }
    }

    /// Inserts after every frame of an earlier or equal stamp; returns the frame pushed out, if
    /// any (the caller says why it was never used).
    #[must_use = "a frame pushed out was never used: report it"]
    pub fn insert(&mut self, stamp: S, item: T) -> Option<(S, T)> {
        let at = self.items.iter().position(|(s, _)| *s > stamp).unwrap_or(self.items.len());
        self.items.insert(at, (stamp, item));
        (self.items.len() > self.capacity).then(|| self.items.pop_front().expect("over capacity"))
    }

    pub fn contains(&self, stamp: S) -> bool {
        self.items.iter().any(|(s, _)| *s == stamp)
    }

    /// The oldest frame, if it is older than `stamp` (its partner came before it, or never).
    pub fn pop_older_than(&mut self, stamp: S) -> Option<(S, T)> {
        if self.items.front().is_some_and(|(s, _)| *s < stamp) {
            self.items.pop_front()
        } else {
            None
        }
    }

    /// The oldest frame, if it is of exactly `stamp`.
    pub fn pop_at(&mut self, stamp: S) -> Option<T> {
        if self.items.front().is_some_and(|(s, _)| *s == stamp) {
            self.items.pop_front().map(|(_, t)| t)
        } else {
            None
        }
    }

    /// Forgets every message stamped `stamp` or later (a bag played again: those are of the
    /// last run; the ones before are this run's first).
    pub fn keep_before(&mut self, stamp: S) {
        self.items.retain(|(s, _)| *s < stamp);
    }
}

/// Whether the primary stream (clouds) should wait for the secondary's frame (the classifier's)
/// of a stamp. Waiting pays only while the secondary keeps up; the rule is counted in frames so
/// that what is published does not depend on how fast the machine is:
///
/// - the secondary labels in order: once it has sent a later stamp, this one will not come;
/// - after more than twice `wait` primaries taken without a secondary frame, it counts as gone;
/// - it keeps up when every primary stamp of the last `window` taken that is older than its
///   newest frame got its frame.
#[derive(Debug, Clone)]
pub struct KeepUp<S> {
    wait: usize,
    window: usize,
    without_secondary: usize,
    taken: VecDeque<S>,
    secondary: VecDeque<S>,
}

impl<S: Ord + Copy> KeepUp<S> {
    /// `wait`: the most primaries held back for the secondary (0: never wait); `window`: how
    /// many recent primaries the keep-up rule looks at.
    pub fn new(wait: usize, window: usize) -> Self {
        KeepUp { wait, window: window.max(1), without_secondary: 0, taken: VecDeque::new(), secondary: VecDeque::new() }
    }

    pub fn set_wait(&mut self, wait: usize) {
        self.wait = wait;
    }

    /// A secondary frame of `stamp` is complete.
    pub fn secondary_came(&mut self, stamp: S) {
        self.without_secondary = 0;
        self.secondary.push_back(stamp);
        while self.secondary.len() > 2 * self.window {
            self.secondary.pop_front();
        }
    }

    /// Should a primary of `stamp` (whose frame is not here) wait, with `held` primaries held
    /// back so far including it?
    pub fn should_wait(&self, stamp: S, held: usize) -> bool {
        let newest = self.secondary.iter().max().copied();
        let keeping_up = self.taken.iter().all(|s| newest.is_none_or(|n| *s >= n) || self.secondary.contains(s));
        self.wait > 0
            && held <= self.wait
            && self.without_secondary <= 2 * self.wait
            && newest.is_none_or(|n| n < stamp)
            && keeping_up
    }

    /// A primary is taken (waited for or not), `with_secondary` if its frame was there.
    pub fn primary_taken(&mut self, with_secondary: bool) {
        self.without_secondary = if with_secondary { 0 } else { self.without_secondary.saturating_add(1) };
    }

    /// A primary of `stamp` was used (mapped); the keep-up rule looks at the last `window`.
    pub fn primary_used(&mut self, stamp: S) {
        self.taken.push_back(stamp);
        while self.taken.len() > self.window {
            self.taken.pop_front();
        }
    }

    /// As [`Recent::keep_before`]: the record starts again from this run's frames.
    pub fn keep_before(&mut self, stamp: S) {
        self.without_secondary = 0;
        self.taken.retain(|s| *s < stamp);
        self.secondary.retain(|s| *s < stamp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_keeps_the_last_few_by_exact_stamp() {
        let mut r = Recent::new(2);
        r.push(1, "a");
        r.push(2, "b");
        r.push(3, "c");
        assert_eq!((r.get(1), r.get(2), r.get(3)), (None, Some(&"b"), Some(&"c")));
        assert!(r.has_at_or_after(3) && !r.has_at_or_after(4));
        r.push(3, "again");
        assert_eq!(r.get(3), Some(&"c"), "the first of a stamp");
        assert_eq!(r.iter().rev().map(|(s, t)| (s, *t)).next(), Some((3, "again")));
        r.keep_before(3);
        assert!(r.get(3).is_none() && !r.has_at_or_after(0), "a bag played again from 3: what came of 3 is gone");
    }

    #[test]
    fn assembler_gathers_parts_and_drops_the_oldest_incomplete() {
        let mut a: Assembler<u32, Vec<char>> = Assembler::new(2);
        a.entry(10, Vec::new).push('c');
        a.entry(11, Vec::new).push('c');
        a.entry(10, Vec::new).push('n');
        assert_eq!(a.entry(10, Vec::new), &['c', 'n']);
        // A third stamp starts: the oldest incomplete one (10) goes.
        a.entry(12, Vec::new).push('c');
        assert_eq!(a.given_up(), vec![(10, vec!['c', 'n'])], "said, not lost silently");
        assert!(a.given_up().is_empty(), "said once");
        assert_eq!(a.take(10), None);
        assert_eq!(a.take(11), Some(vec!['c']));
        assert_eq!(a.take(11), None, "taken once");
    }

    #[test]
    fn ordered_sorts_by_stamp_and_hands_back_what_it_pushes_out() {
        let mut o = Ordered::new(3);
        assert!(o.insert(5, 'e').is_none());
        assert!(o.insert(3, 'c').is_none());
        assert!(o.insert(4, 'd').is_none());
        assert_eq!(o.insert(6, 'f'), Some((3, 'c')), "over capacity: the oldest comes back");
        assert!(o.contains(4) && !o.contains(3));
        assert_eq!(o.pop_at(5), None, "4 is first");
        assert_eq!(o.pop_older_than(5), Some((4, 'd')));
        assert_eq!(o.pop_older_than(5), None);
        assert_eq!(o.pop_at(5), Some('e'));
    }

    /// Maps of stamps 1..: a classifier that labels every frame, late.
    #[test]
    fn a_keeping_up_secondary_is_waited_for_until_the_hold_is_full() {
        let mut k = KeepUp::new(3, 10);
        assert!(k.should_wait(1, 1), "nothing heard yet: wait");
        assert!(k.should_wait(1, 3) && !k.should_wait(1, 4), "at most `wait` held back");
        k.secondary_came(1);
        assert!(!k.should_wait(1, 1), "its own frame came (labels in order: 1 is done)");
        assert!(k.should_wait(2, 1), "a later stamp may still come");
        assert!(!KeepUp::new(0, 10).should_wait(2, 1), "wait 0: never");
    }

    #[test]
    fn a_secondary_that_skipped_recent_stamps_is_not_waited_for_until_it_keeps_up() {
        let mut k = KeepUp::new(3, 4);
        // Stamps 1..=4 used; the secondary labelled only 1 and 4 (it skipped 2 and 3).
        for s in 1..=4 {
            k.primary_taken(s == 1 || s == 4);
            k.primary_used(s);
        }
        k.secondary_came(1);
        k.secondary_came(4);
        assert!(!k.should_wait(5, 1), "2 and 3 went without: not keeping up");
        // Four more stamps, each labelled: the skipped ones leave the window.
        for s in 5..=8 {
            k.secondary_came(s);
            k.primary_taken(true);
            k.primary_used(s);
        }
        assert!(k.should_wait(9, 1), "every recent stamp got its frame again");
    }

    #[test]
    fn a_silent_secondary_counts_as_gone_after_twice_the_wait() {
        let mut k = KeepUp::new(2, 10);
        for _ in 0..4 {
            k.primary_taken(false);
        }
        assert!(k.should_wait(9, 1), "four without: still within twice the wait");
        k.primary_taken(false);
        assert!(!k.should_wait(9, 1), "five without: gone");
        k.secondary_came(3);
        assert!(k.should_wait(9, 1), "it speaks again: waited for again");
        k.keep_before(0);
        assert!(k.should_wait(1, 1), "started over: as at start");
    }
}
