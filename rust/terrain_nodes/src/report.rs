//! How every node reports: a `diagnostic_msgs/DiagnosticStatus` on `/diagnostics` per input,
//! and a latched one-line `~status` for people whenever that line changes.

use std::collections::BTreeMap;
use std::time::Instant;
use terrain_ros::bus::Level;
use terrain_ros::msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::{Bus, BusError, Dropped, Publisher, Subscription};

pub const TOPIC_DIAGNOSTICS: &str = "/diagnostics";
pub const TOPIC_STATUS: &str = "~status";

pub struct Reporter {
    name: String,
    diagnostics: Box<dyn Publisher<DiagnosticArray>>,
    status: Box<dyn Publisher<RosString>>,
    /// The last verdict's line, without the counts.
    last: String,
    /// The last status line published (the verdict and the counts).
    shown: String,
    /// The last problem logged (digits left out: the same fault with other numbers) and when.
    logged: Option<(String, Instant)>,
    /// What this node dropped or refused since it started, by kind (#39): on every diagnostic
    /// and on the status line.
    counts: BTreeMap<&'static str, u64>,
    /// Inputs whose full queue drops messages (the node was busy), by the kind they count as.
    watched: Vec<(&'static str, Dropped)>,
}

/// A problem that goes on is logged again after this long, not with every message [s].
const RELOG_AFTER_S: f64 = 10.0;

/// Publishes `msg`; a publisher that cannot send is logged (WARN) and the node goes on: an output
/// nobody can receive must not stop the inputs being handled.
pub fn publish_or_log<B: Bus, T>(bus: &B, publisher: &dyn Publisher<T>, msg: T) {
    if let Err(e) = publisher.publish(msg) {
        bus.log(Level::Warn, &e.to_string());
    }
}

pub fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue { key: key.into(), value: value.to_string() }
}

impl Reporter {
    /// `name` is the diagnostic's name, e.g. "terrain_nav: stereo".
    pub fn new<B: Bus>(bus: &B, name: &str) -> Result<Self, BusError> {
        Ok(Reporter {
            name: name.into(),
            diagnostics: bus.publisher(TOPIC_DIAGNOSTICS, 10, false)?,
            status: bus.publisher(TOPIC_STATUS, 1, true)?,
            last: String::new(),
            shown: String::new(),
            logged: None,
            counts: BTreeMap::new(),
            watched: Vec::new(),
        })
    }

    /// A problem with one input: reported, and logged (WARN or ERROR by `level`) when it is not
    /// the fault logged last or that was logged [`RELOG_AFTER_S`] ago, so a fault that repeats
    /// every frame is logged once in a while, not at the camera rate.
    pub fn problem<B: Bus>(&mut self, bus: &B, stamp: rosrust::Time, hardware_id: &str, level: i8, what: &str) {
        self.report(bus, stamp, hardware_id, level, what, vec![]);
        let fault: String = what.chars().filter(|c| !c.is_ascii_digit()).collect();
        let again = match &self.logged {
            Some((last, at)) => *last != fault || at.elapsed().as_secs_f64() >= RELOG_AFTER_S,
            None => true,
        };
        if again {
            bus.log(if level >= DiagnosticStatus::ERROR { Level::Error } else { Level::Warn }, what);
            self.logged = Some((fault, Instant::now()));
        }
    }

    /// One more input of `kind` dropped or refused (`unpaired_frames`, `refused_stamps`, …);
    /// the count goes out with every verdict from now on.
    pub fn count(&mut self, kind: &'static str) {
        *self.counts.entry(kind).or_default() += 1;
    }

    /// How many of `kind` were counted.
    pub fn counted(&self, kind: &str) -> u64 {
        self.all_counts().get(kind).copied().unwrap_or(0)
    }

    /// Counts what `subscription`'s queue drops as `kind` (`images_skipped`): it goes out with
    /// every verdict once it is not 0.
    pub fn watch(&mut self, kind: &'static str, subscription: &Subscription) {
        self.watched.push((kind, subscription.dropped()));
    }

    fn all_counts(&self) -> BTreeMap<&'static str, u64> {
        let mut all = self.counts.clone();
        // Frames the ROS transport skipped unread as over `~max_message_bytes`: this process's.
        let too_large = rosrust::refused_frames() as u64;
        if too_large > 0 {
            all.insert("messages_too_large", too_large);
        }
        for (kind, d) in &self.watched {
            let n = d.get();
            if n > 0 {
                *all.entry(kind).or_default() += n;
            }
        }
        all
    }

    /// Publishes one verdict; `level` is a `DiagnosticStatus` level (OK, WARN, ERROR). Returns
    /// whether the status line changed.
    pub fn report<B: Bus>(
        &mut self,
        bus: &B,
        stamp: rosrust::Time,
        hardware_id: &str,
        level: i8,
        message: &str,
        mut values: Vec<KeyValue>,
    ) -> bool {
        let counts = self.all_counts();
        values.extend(counts.iter().map(|(k, n)| kv(k, n)));
        let status = DiagnosticStatus {
            level,
            name: self.name.clone(),
            message: message.into(),
            hardware_id: hardware_id.into(),
            values,
        };
        let mut array = DiagnosticArray { status: vec![status], ..Default::default() };
        array.header.stamp = stamp;
        publish_or_log(bus, self.diagnostics.as_ref(), array);
        let line = format!("{}: {message}", ["OK", "WARN", "ERROR", "STALE"].get(level as usize).unwrap_or(&"?"));
        let shown = if counts.is_empty() {
            line.clone()
        } else {
            let counts: Vec<String> = counts.iter().map(|(k, n)| format!("{k} {n}")).collect();
            format!("{line} [since start: {}]", counts.join(", "))
        };
        if shown != self.shown {
            publish_or_log(bus, self.status.as_ref(), RosString { data: shown.clone() });
            self.shown = shown;
        }
        let changed = line != self.last;
        self.last = line;
        changed
    }
}

/// Logs a line only when it is not the fault logged last through it: for faults that repeat
/// with every message (a bad tf from one publisher, a stream of malformed clouds) and need
/// saying once. Lines that differ only in their digits (sizes, stamps) are the same fault.
#[derive(Default)]
pub struct LogOnChange(Option<String>);

impl LogOnChange {
    pub fn log<B: Bus>(&mut self, bus: &B, level: Level, line: String) {
        let fault: String = line.chars().filter(|c| !c.is_ascii_digit()).collect();
        if self.0.as_deref() != Some(fault.as_str()) {
            bus.log(level, &line);
            self.0 = Some(fault);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::MemoryBus;

    #[test]
    fn a_fault_is_logged_once_until_another_comes() {
        let bus = MemoryBus::new();
        let mut log = LogOnChange::default();
        for line in
            ["cloud of 3 points is short", "cloud of 12 points is short", "no x field", "cloud of 5 points is short"]
        {
            log.log(&bus, Level::Error, line.into());
        }
        let logged: Vec<String> = bus.logs().into_iter().map(|(_, l)| l).collect();
        assert_eq!(logged, ["cloud of 3 points is short", "no x field", "cloud of 5 points is short"]);
    }

    #[test]
    fn a_problem_is_logged_once_while_it_repeats_and_counts_go_out_with_every_verdict() {
        let bus = MemoryBus::new();
        let mut r = Reporter::new(&bus, "terrain_nav: test").unwrap();
        let t = rosrust::Time::from_seconds(5);
        for i in 0..20 {
            // The same fault with other numbers, a good frame between each.
            r.problem(&bus, t, "", DiagnosticStatus::WARN, &format!("frame {i} refused: stamped 0"));
            r.report(&bus, t, "", DiagnosticStatus::OK, "labelled", vec![]);
            r.count("refused_stamps");
        }
        r.problem(&bus, t, "", DiagnosticStatus::ERROR, "another fault");
        let logged: Vec<String> = bus.logs().into_iter().map(|(_, l)| l).collect();
        assert_eq!(logged, ["frame 0 refused: stamped 0", "another fault"]);
        assert_eq!(r.counted("refused_stamps"), 20);
        let diagnostics: Vec<DiagnosticArray> = bus.published("/diagnostics");
        let last = &diagnostics.last().unwrap().status[0];
        assert_eq!((last.values[0].key.as_str(), last.values[0].value.as_str()), ("refused_stamps", "20"));
        let status: Vec<RosString> = bus.published("~status");
        assert_eq!(status.last().unwrap().data, "ERROR: another fault [since start: refused_stamps 20]");
    }
}
