//! How every node reports: a `diagnostic_msgs/DiagnosticStatus` on `/diagnostics` per input,
//! and a latched one-line `~status` for people whenever that line changes.

use terrain_ros::bus::Level;
use terrain_ros::msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::{Bus, BusError, Publisher};

pub const TOPIC_DIAGNOSTICS: &str = "/diagnostics";
pub const TOPIC_STATUS: &str = "~status";

pub struct Reporter {
    name: String,
    diagnostics: Box<dyn Publisher<DiagnosticArray>>,
    status: Box<dyn Publisher<RosString>>,
    last: String,
}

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
        })
    }

    /// A problem with one input: reported, and logged (WARN or ERROR by `level`) when the status
    /// line changes, so a fault that repeats every frame is logged once, not at the camera rate.
    pub fn problem<B: Bus>(&mut self, bus: &B, stamp: rosrust::Time, hardware_id: &str, level: i8, what: &str) {
        if self.report(bus, stamp, hardware_id, level, what, vec![]) {
            bus.log(if level >= DiagnosticStatus::ERROR { Level::Error } else { Level::Warn }, what);
        }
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
        values: Vec<KeyValue>,
    ) -> bool {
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
        if line == self.last {
            return false;
        }
        publish_or_log(bus, self.status.as_ref(), RosString { data: line.clone() });
        self.last = line;
        true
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
}
