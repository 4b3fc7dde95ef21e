//! Live tuning (dynamic_reconfigure's model, without its code generator): a node names which of
//! its parameters may change while it runs; a change is validated by the very function that read
//! the parameters at start-up (so ranges, units and cross-checks are the same ones), and either
//! all of a request takes effect or none of it does.
//!
//! The descriptions clients see (type, range, default, doc line) come from that same read (see
//! [`crate::params::ParamSpec`]): nothing is declared twice. [`crate::reconfigure_server`] speaks
//! the protocol on a real master; this part knows no ROS and is tested without one.

use crate::params::{ParamSource, ParamSpec, ParamValue, Params};
use std::collections::HashMap;

/// Reads a node's parameters from a source (the node's own `read`, e.g. `CostmapParams::read`).
pub type ReadParams<P> = Box<dyn Fn(&mut Params) -> P + Send>;

/// One accepted change, for the log: `~name = new (was old)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    pub name: String,
    pub old: ParamValue,
    pub new: ParamValue,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "~{} = {} (was {})", self.name, self.new, self.old)
    }
}

/// A node's live-tunable parameters and every parameter's value in force.
pub struct Tuning<P> {
    read: ReadParams<P>,
    /// Every parameter the node read, with the value in force: re-reading these gives the
    /// parameters the node runs with now (start-up values plus accepted changes).
    values: HashMap<String, ParamValue>,
    /// The tunable ones, in the order the node declares them, each with its value in force.
    tunable: Vec<ParamSpec>,
}

impl<P> Tuning<P> {
    /// `specs`: what the start-up read declared ([`Params::specs`]); `names`: the tunable ones
    /// (numbers and switches; a name not among `specs` is a programming error, reported).
    pub fn new(read: ReadParams<P>, specs: &[ParamSpec], names: &[&str]) -> Result<Self, String> {
        let values = specs.iter().map(|s| (s.name.clone(), s.value.clone())).collect();
        let mut tunable = Vec::new();
        for name in names {
            let spec = specs
                .iter()
                .find(|s| s.name == *name)
                .ok_or_else(|| format!("~{name} is named tunable but the node reads no such parameter"))?;
            if matches!(spec.value, ParamValue::Str(_)) {
                return Err(format!("~{name} is a string: only numbers and switches are tunable live"));
            }
            tunable.push(spec.clone());
        }
        Ok(Tuning { read, values, tunable })
    }

    /// The tunable parameters, each with its value in force.
    pub fn tunables(&self) -> &[ParamSpec] {
        &self.tunable
    }

    /// Applies `changes` if every one is to a tunable parameter and the node's read accepts the
    /// result; returns the parameters to run with and what changed (a value set to what it
    /// already was is no change). Otherwise nothing changes and every problem is returned.
    pub fn set(&mut self, changes: &[(String, ParamValue)]) -> Result<(P, Vec<Change>), Vec<String>> {
        let mut errors = Vec::new();
        let mut overlay = self.values.clone();
        for (name, value) in changes {
            match self.tunable.iter().find(|s| s.name == *name) {
                Some(spec) => {
                    overlay.insert(name.clone(), coerce(value, &spec.value));
                }
                None => {
                    let known: Vec<&str> = self.tunable.iter().map(|s| s.name.as_str()).collect();
                    errors
                        .push(format!("~{name} cannot be changed while the node runs (tunable: {})", known.join(", ")));
                }
            }
        }
        let mut params = Params::new(&overlay as &dyn ParamSource);
        let p = (self.read)(&mut params);
        if let Err(e) = params.finish() {
            errors.extend(e.0);
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let mut changed = Vec::new();
        for spec in &mut self.tunable {
            let new = &overlay[&spec.name];
            if *new != spec.value {
                changed.push(Change { name: spec.name.clone(), old: spec.value.clone(), new: new.clone() });
                spec.value = new.clone();
            }
        }
        self.values = overlay;
        Ok((p, changed))
    }
}

/// dynamic_reconfigure carries a double as a double and an int as an int, but a hand-made
/// request may send `1` for `1.0`: a whole number for a float parameter is taken as that float.
fn coerce(value: &ParamValue, like: &ParamValue) -> ParamValue {
    match (value, like) {
        (ParamValue::Int(i), ParamValue::Float(_)) => ParamValue::Float(*i as f64),
        _ => value.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq)]
    struct Limits {
        speed_mps: f64,
        turn_radps: f64,
        frame: String,
    }

    fn read(p: &mut Params) -> Limits {
        let speed_mps = p.f64("speed_mps", 0.5, "forward limit [m/s]", (0.0, 2.0));
        let turn_radps = p.f64("turn_radps", 1.0, "turn limit [rad/s]", (0.0, 3.0));
        if turn_radps < speed_mps {
            p.invalid(format!("~turn_radps = {turn_radps} is below ~speed_mps = {speed_mps}"));
        }
        Limits { speed_mps, turn_radps, frame: p.string("frame", "odom", "frame") }
    }

    fn tuning() -> Tuning<Limits> {
        let start: HashMap<String, ParamValue> = [("frame".to_string(), ParamValue::Str("map".into()))].into();
        let mut p = Params::new(&start);
        read(&mut p);
        Tuning::new(Box::new(read), p.specs(), &["speed_mps", "turn_radps"]).unwrap()
    }

    #[test]
    fn a_valid_change_takes_effect_with_the_rest_kept() {
        let mut t = tuning();
        let (p, changed) = t.set(&[("speed_mps".into(), ParamValue::Int(1))]).unwrap();
        assert_eq!(p, Limits { speed_mps: 1.0, turn_radps: 1.0, frame: "map".into() });
        assert_eq!(
            changed,
            [Change { name: "speed_mps".into(), old: ParamValue::Float(0.5), new: ParamValue::Float(1.0) }]
        );
        assert_eq!(changed[0].to_string(), "~speed_mps = 1 (was 0.5)");
        assert_eq!(t.tunables()[0].value, ParamValue::Float(1.0));
        assert_eq!(t.tunables()[0].default, ParamValue::Float(0.5));
        // Setting a value it already has is no change.
        assert!(t.set(&[("speed_mps".into(), ParamValue::Float(1.0))]).unwrap().1.is_empty());
    }

    #[test]
    fn a_bad_request_changes_nothing_and_names_every_problem() {
        let mut t = tuning();
        let err = t
            .set(&[("speed_mps".into(), ParamValue::Float(9.0)), ("frame".into(), ParamValue::Str("x".into()))])
            .unwrap_err();
        assert_eq!(err.len(), 3, "{err:?}");
        assert!(
            err[0].contains("~frame cannot be changed while the node runs (tunable: speed_mps, turn_radps)"),
            "{err:?}"
        );
        assert!(err.iter().any(|e| e.contains("~speed_mps = 9 is outside [0, 2]")), "{err:?}");
        // The node's own cross-check runs too: 9 m/s would exceed the turn limit.
        assert!(err.iter().any(|e| e.contains("below ~speed_mps")), "{err:?}");
        assert!(t.set(&[("speed_mps".into(), ParamValue::Bool(true))]).unwrap_err()[0].contains("must be a number"));
        assert_eq!(t.tunables()[0].value, ParamValue::Float(0.5), "nothing changed");
        // A NaN is out of every range.
        assert!(t.set(&[("turn_radps".into(), ParamValue::Float(f64::NAN))]).is_err());
    }

    #[test]
    fn only_numbers_and_switches_that_the_node_reads_are_tunable() {
        let unset: HashMap<String, ParamValue> = HashMap::new();
        let mut p = Params::new(&unset);
        read(&mut p);
        assert!(Tuning::new(Box::new(read), p.specs(), &["frame"]).err().unwrap().contains("string"));
        assert!(Tuning::new(Box::new(read), p.specs(), &["nope"]).err().unwrap().contains("no such parameter"));
    }
}
