//! ROS parameters, declared in one place per node with a default, a unit-bearing doc line and a
//! validity check; read once at start-up, all errors reported together, and echoed so the log
//! shows exactly what the node runs with.

use std::collections::HashMap;
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Int(i) => write!(f, "{i}"),
            ParamValue::Float(x) => write!(f, "{x}"),
            ParamValue::Str(s) => write!(f, "{s:?}"),
        }
    }
}

/// Where parameter values come from: the ROS parameter server, or a map in tests.
pub trait ParamSource {
    /// The value of the node-private parameter `name` (`~name` on ROS), if it is set.
    fn get(&self, name: &str) -> Option<ParamValue>;
}

impl ParamSource for HashMap<String, ParamValue> {
    fn get(&self, name: &str) -> Option<ParamValue> {
        HashMap::get(self, name).cloned()
    }
}

/// The node's private parameters on the ROS parameter server (call `rosrust::init` first).
pub struct RosParams;

impl ParamSource for RosParams {
    fn get(&self, name: &str) -> Option<ParamValue> {
        use xml_rpc::Value;
        match rosrust::param(&format!("~{name}"))?.get_raw().ok()? {
            Value::Bool(b) => Some(ParamValue::Bool(b)),
            Value::Int(i) => Some(ParamValue::Int(i as i64)),
            Value::Double(x) => Some(ParamValue::Float(x)),
            Value::String(s) => Some(ParamValue::Str(s)),
            other => Some(ParamValue::Str(format!("{other:?}"))),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("invalid parameters:\n  {}", .0.join("\n  "))]
pub struct ParamError(pub Vec<String>);

/// One parameter as declared and read: what live tuning ([`crate::reconfigure`]) describes to
/// its clients, from the same declaration that read it at start-up.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub doc: String,
    pub default: ParamValue,
    /// The value in force (the default where none was set).
    pub value: ParamValue,
    /// The allowed range of a number (inclusive).
    pub range: Option<(f64, f64)>,
}

/// Reads a node's parameters one by one, collecting the echo and every error.
pub struct Params<'a> {
    source: &'a dyn ParamSource,
    /// Prepended to every name looked up, echoed and reported (`terrain_classifier/`).
    prefix: String,
    echo: Vec<String>,
    errors: Vec<String>,
    specs: Vec<ParamSpec>,
}

impl<'a> Params<'a> {
    pub fn new(source: &'a dyn ParamSource) -> Self {
        Params::scoped(source, "")
    }

    /// Reads the parameters under `prefix` (`terrain_classifier/`: `~terrain_classifier/model_path`),
    /// for a stage of a process that runs several; each is declared under its own name.
    pub fn scoped(source: &'a dyn ParamSource, prefix: &str) -> Self {
        Params { source, prefix: prefix.to_string(), echo: Vec::new(), errors: Vec::new(), specs: Vec::new() }
    }

    /// The value set for `name`, if any.
    fn get(&self, name: &str) -> Option<ParamValue> {
        self.source.get(&format!("{}{name}", self.prefix))
    }

    /// Echoes a parameter read (`set`: given rather than defaulted) and declares it.
    fn record(
        &mut self,
        name: &str,
        doc: &str,
        default: ParamValue,
        value: ParamValue,
        set: bool,
        range: Option<(f64, f64)>,
    ) {
        let origin = if set { "set" } else { "default" };
        self.echo.push(format!("~{}{name} = {value} ({origin}): {doc}", self.prefix));
        self.specs.push(ParamSpec { name: name.into(), doc: doc.into(), default, value, range });
    }

    /// Every parameter read so far, in the order read.
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// A float; an integer value is accepted (YAML `1` for `1.0`). `valid` names the allowed range.
    pub fn f64(&mut self, name: &str, default: f64, doc: &str, valid: (f64, f64)) -> f64 {
        let (lo, hi) = valid;
        let value = match self.get(name) {
            None => None,
            Some(ParamValue::Float(x)) => Some(x),
            Some(ParamValue::Int(i)) => Some(i as f64),
            Some(other) => {
                self.errors.push(format!("~{}{name} must be a number, got {other}", self.prefix));
                None
            }
        };
        let v = value.unwrap_or(default);
        if value.is_some() && !(v.is_finite() && v >= lo && v <= hi) {
            self.errors.push(format!("~{}{name} = {v} is outside [{lo}, {hi}]: {doc}", self.prefix));
        }
        self.record(name, doc, ParamValue::Float(default), ParamValue::Float(v), value.is_some(), Some(valid));
        v
    }

    pub fn i64(&mut self, name: &str, default: i64, doc: &str, valid: (i64, i64)) -> i64 {
        let (lo, hi) = valid;
        let value = match self.get(name) {
            None => None,
            Some(ParamValue::Int(i)) => Some(i),
            Some(other) => {
                self.errors.push(format!("~{}{name} must be an integer, got {other}", self.prefix));
                None
            }
        };
        let v = value.unwrap_or(default);
        if value.is_some() && !(lo..=hi).contains(&v) {
            self.errors.push(format!("~{}{name} = {v} is outside [{lo}, {hi}]: {doc}", self.prefix));
        }
        self.record(
            name,
            doc,
            ParamValue::Int(default),
            ParamValue::Int(v),
            value.is_some(),
            Some((lo as f64, hi as f64)),
        );
        v
    }

    pub fn bool(&mut self, name: &str, default: bool, doc: &str) -> bool {
        let value = match self.get(name) {
            None => None,
            Some(ParamValue::Bool(b)) => Some(b),
            Some(other) => {
                self.errors.push(format!("~{}{name} must be true or false, got {other}", self.prefix));
                None
            }
        };
        let v = value.unwrap_or(default);
        self.record(name, doc, ParamValue::Bool(default), ParamValue::Bool(v), value.is_some(), None);
        v
    }

    pub fn string(&mut self, name: &str, default: &str, doc: &str) -> String {
        let value = match self.get(name) {
            None => None,
            Some(ParamValue::Str(s)) => Some(s),
            Some(other) => {
                self.errors.push(format!("~{}{name} must be a string, got {other}", self.prefix));
                None
            }
        };
        let v = value.clone().unwrap_or_else(|| default.to_string());
        self.record(name, doc, ParamValue::Str(default.into()), ParamValue::Str(v.clone()), value.is_some(), None);
        v
    }

    /// Records a problem found after reading (a value that parses but does not make sense).
    pub fn invalid(&mut self, problem: String) {
        self.errors.push(problem);
    }

    /// The echo lines (one per parameter) if everything was valid, else every error at once.
    pub fn finish(self) -> Result<Vec<String>, ParamError> {
        if self.errors.is_empty() {
            Ok(self.echo)
        } else {
            Err(ParamError(self.errors))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src(pairs: &[(&str, ParamValue)]) -> HashMap<String, ParamValue> {
        pairs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
    }

    #[test]
    fn defaults_are_echoed_and_set_values_used() {
        let s = src(&[("rate_hz", ParamValue::Int(5))]);
        let mut p = Params::new(&s);
        assert_eq!(p.f64("rate_hz", 10.0, "output rate [Hz]", (0.1, 100.0)), 5.0);
        assert_eq!(p.string("frame", "odom", "map frame"), "odom");
        let echo = p.finish().unwrap();
        assert_eq!(echo[0], "~rate_hz = 5 (set): output rate [Hz]");
        assert_eq!(echo[1], "~frame = \"odom\" (default): map frame");
    }

    #[test]
    fn every_bad_value_is_reported() {
        let s = src(&[
            ("rate_hz", ParamValue::Float(-1.0)),
            ("enabled", ParamValue::Str("yes".into())),
            ("n", ParamValue::Float(2.5)),
        ]);
        let mut p = Params::new(&s);
        p.f64("rate_hz", 10.0, "output rate [Hz]", (0.1, 100.0));
        p.bool("enabled", true, "switch");
        p.i64("n", 3, "count", (1, 10));
        let err = p.finish().unwrap_err();
        assert_eq!(err.0.len(), 3, "{err}");
        assert!(err.to_string().contains("~rate_hz = -1 is outside [0.1, 100]"), "{err}");
        assert!(err.to_string().contains("~enabled must be true or false"), "{err}");
        assert!(err.to_string().contains("~n must be an integer, got 2.5"), "{err}");
    }

    #[test]
    fn a_scoped_reader_reads_echoes_and_reports_under_its_prefix() {
        let s = src(&[("terrain_costmap/size_m", ParamValue::Float(20.0)), ("size_m", ParamValue::Float(1.0))]);
        let mut p = Params::scoped(&s, "terrain_costmap/");
        assert_eq!(p.f64("size_m", 15.0, "map side [m]", (1.0, 100.0)), 20.0);
        assert_eq!(p.specs()[0].name, "size_m", "declared under its own name, for live tuning");
        assert_eq!(p.finish().unwrap()[0], "~terrain_costmap/size_m = 20 (set): map side [m]");
        let bad = src(&[("terrain_costmap/size_m", ParamValue::Float(0.0))]);
        let mut p = Params::scoped(&bad, "terrain_costmap/");
        p.f64("size_m", 15.0, "map side [m]", (1.0, 100.0));
        assert!(p.finish().unwrap_err().to_string().contains("~terrain_costmap/size_m = 0 is outside"));
    }
}
