//! The dynamic_reconfigure protocol over rosrust, for a node's [`Tuning`]: the latched
//! `~parameter_descriptions` and `~parameter_updates` topics and the `~set_parameters` service,
//! as `rqt_reconfigure` and `rosrun dynamic_reconfigure dynparam` expect them. Accepted values
//! are also written back to the parameter server (as dynamic_reconfigure's own servers do), so
//! `rosparam get` tells the truth. Call `rosrust::init` first.

use crate::bus::BusError;
use crate::msgs::dynamic_reconfigure::{
    BoolParameter, Config, ConfigDescription, DoubleParameter, Group, GroupState, IntParameter, ParamDescription,
    Reconfigure, ReconfigureReq, ReconfigureRes, StrParameter,
};
use crate::params::{ParamSpec, ParamValue};
use crate::reconfigure::Tuning;
use std::sync::{Arc, Mutex};

const TOPIC_DESCRIPTIONS: &str = "parameter_descriptions";
const TOPIC_UPDATES: &str = "parameter_updates";
const SERVICE_SET: &str = "set_parameters";

/// Serves the node's live tuning while it is kept alive.
pub struct ReconfigureServer {
    _service: rosrust::Service,
    _descriptions: rosrust::Publisher<ConfigDescription>,
    _updates: Arc<rosrust::Publisher<Config>>,
}

/// Serves `tuning`; each accepted request's parameters go to `apply` (the node's logic) before
/// the reply, so a client that saw its change acknowledged sees it in the node's next output.
pub fn serve<P: 'static>(
    tuning: Tuning<P>,
    apply: impl Fn(P) + Send + Sync + 'static,
) -> Result<ReconfigureServer, BusError> {
    serve_in("~", tuning, apply)
}

/// [`serve`] under the namespace `ns` instead of the node's own (`~terrain_costmap/`: one stage
/// of a process that runs several, tuned with `dynparam set /<node>/terrain_costmap ...`); the
/// values are written back under the same namespace.
pub fn serve_in<P: 'static>(
    ns: &str,
    tuning: Tuning<P>,
    apply: impl Fn(P) + Send + Sync + 'static,
) -> Result<ReconfigureServer, BusError> {
    let (topic_descriptions, topic_updates, service_set) =
        (format!("{ns}{TOPIC_DESCRIPTIONS}"), format!("{ns}{TOPIC_UPDATES}"), format!("{ns}{SERVICE_SET}"));
    let ns = ns.to_string();
    let advertise =
        |topic: &str, e: rosrust::error::Error| BusError::Advertise { topic: topic.into(), reason: e.to_string() };
    let mut descriptions =
        rosrust::publish::<ConfigDescription>(&topic_descriptions, 1).map_err(|e| advertise(&topic_descriptions, e))?;
    descriptions.set_latching(true);
    let mut updates = rosrust::publish::<Config>(&topic_updates, 1).map_err(|e| advertise(&topic_updates, e))?;
    updates.set_latching(true);
    let publish_error =
        |topic: &str, e: rosrust::error::Error| BusError::Publish { topic: topic.into(), reason: e.to_string() };
    descriptions.send(description(tuning.tunables())).map_err(|e| publish_error(&topic_descriptions, e))?;
    updates.send(config(tuning.tunables(), |s| s.value.clone())).map_err(|e| publish_error(&topic_updates, e))?;
    let updates = Arc::new(updates);
    // One request at a time: each is validated against the values the one before it left.
    let (tuning, out) = (Mutex::new(tuning), updates.clone());
    let service = rosrust::service::<Reconfigure, _>(&service_set, move |req: ReconfigureReq| {
        let mut tuning = tuning.lock().unwrap_or_else(|p| p.into_inner());
        match tuning.set(&requested(&req.config)) {
            Ok((params, changed)) => {
                apply(params);
                for c in &changed {
                    if let Some(p) = rosrust::param(&format!("{ns}{}", c.name)) {
                        let written = match &c.new {
                            ParamValue::Float(x) => p.set(x),
                            ParamValue::Int(i) => p.set(&(*i as i32)),
                            ParamValue::Bool(b) => p.set(b),
                            ParamValue::Str(s) => p.set(s),
                        };
                        if let Err(e) = written {
                            rosrust::ros_warn!(
                                "reconfigured {ns}{} but could not write it to the parameter server: {e}",
                                c.name
                            );
                        }
                    }
                }
                if !changed.is_empty() {
                    let lines: Vec<String> = changed.iter().map(|c| c.to_string()).collect();
                    rosrust::ros_info!("reconfigured: {}", lines.join(", "));
                }
                let now = config(tuning.tunables(), |s| s.value.clone());
                if let Err(e) = out.send(now.clone()) {
                    rosrust::ros_warn!("cannot publish {topic_updates}: {e}");
                }
                Ok(ReconfigureRes { config: now })
            }
            Err(problems) => {
                rosrust::ros_err!("reconfiguration refused, nothing changed:\n  {}", problems.join("\n  "));
                Err(format!("refused: {}", problems.join("; ")))
            }
        }
    })
    .map_err(|e| BusError::Advertise { topic: service_set.clone(), reason: e.to_string() })?;
    Ok(ReconfigureServer { _service: service, _descriptions: descriptions, _updates: updates })
}

/// The values a request names, whatever their kind (groups are not used by terrain_nav).
fn requested(c: &Config) -> Vec<(String, ParamValue)> {
    let bools = c.bools.iter().map(|b| (b.name.clone(), ParamValue::Bool(b.value)));
    let ints = c.ints.iter().map(|i| (i.name.clone(), ParamValue::Int(i.value as i64)));
    let strs = c.strs.iter().map(|s| (s.name.clone(), ParamValue::Str(s.value.clone())));
    let doubles = c.doubles.iter().map(|d| (d.name.clone(), ParamValue::Float(d.value)));
    bools.chain(ints).chain(strs).chain(doubles).collect()
}

/// dynamic_reconfigure's clients rebuild their tree from group 0: every parameter sits in it.
fn default_group_state() -> GroupState {
    GroupState { name: "Default".into(), state: true, id: 0, parent: 0 }
}

/// A `Config` holding, for each spec, the value `pick` chooses (current, default, min or max).
fn config(specs: &[ParamSpec], pick: impl Fn(&ParamSpec) -> ParamValue) -> Config {
    let mut c = Config { groups: vec![default_group_state()], ..Default::default() };
    for s in specs {
        let name = s.name.clone();
        match pick(s) {
            ParamValue::Bool(value) => c.bools.push(BoolParameter { name, value }),
            ParamValue::Int(i) => {
                c.ints.push(IntParameter { name, value: i.clamp(i32::MIN as i64, i32::MAX as i64) as i32 })
            }
            ParamValue::Float(value) => c.doubles.push(DoubleParameter { name, value }),
            ParamValue::Str(value) => c.strs.push(StrParameter { name, value }),
        }
    }
    c
}

fn type_name(v: &ParamValue) -> &'static str {
    match v {
        ParamValue::Bool(_) => "bool",
        ParamValue::Int(_) => "int",
        ParamValue::Float(_) => "double",
        ParamValue::Str(_) => "str",
    }
}

/// The end `end` (0: min, 1: max) of a spec's range, in its own kind (a switch is false..true).
fn bound(s: &ParamSpec, end: usize) -> ParamValue {
    let (lo, hi) = s.range.unwrap_or((0.0, 1.0));
    let x = if end == 0 { lo } else { hi };
    match s.value {
        ParamValue::Bool(_) => ParamValue::Bool(end == 1),
        ParamValue::Int(_) => ParamValue::Int(x as i64),
        ParamValue::Float(_) => ParamValue::Float(x),
        ParamValue::Str(_) => ParamValue::Str(String::new()),
    }
}

fn description(specs: &[ParamSpec]) -> ConfigDescription {
    let parameters = specs
        .iter()
        .map(|s| ParamDescription {
            name: s.name.clone(),
            type_: type_name(&s.value).into(),
            level: 0,
            description: s.doc.clone(),
            edit_method: String::new(),
        })
        .collect();
    ConfigDescription {
        groups: vec![Group { name: "Default".into(), type_: String::new(), parameters, parent: 0, id: 0 }],
        max: config(specs, |s| bound(s, 1)),
        min: config(specs, |s| bound(s, 0)),
        dflt: config(specs, |s| s.default.clone()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, value: ParamValue, range: Option<(f64, f64)>) -> ParamSpec {
        ParamSpec { name: name.into(), doc: format!("{name} doc"), default: value.clone(), value, range }
    }

    #[test]
    fn descriptions_carry_kind_range_default_and_doc_in_group_zero() {
        let specs = [
            spec("height_m", ParamValue::Float(0.15), Some((0.01, 5.0))),
            spec("n", ParamValue::Int(3), Some((1.0, 1e12))),
            spec("on", ParamValue::Bool(true), None),
        ];
        let d = description(&specs);
        assert_eq!(d.groups.len(), 1);
        assert_eq!((d.groups[0].id, d.groups[0].name.as_str()), (0, "Default"));
        let types: Vec<&str> = d.groups[0].parameters.iter().map(|p| p.type_.as_str()).collect();
        assert_eq!(types, ["double", "int", "bool"]);
        assert_eq!(d.groups[0].parameters[0].description, "height_m doc");
        assert_eq!((d.min.doubles[0].value, d.max.doubles[0].value, d.dflt.doubles[0].value), (0.01, 5.0, 0.15));
        assert_eq!(d.max.ints[0].value, i32::MAX, "an int range wider than int32 is clamped");
        assert_eq!((d.min.bools[0].value, d.max.bools[0].value), (false, true));
        assert_eq!(d.dflt.groups, [default_group_state()]);
    }

    #[test]
    fn a_request_is_read_whatever_its_kinds() {
        let c = Config {
            doubles: vec![DoubleParameter { name: "a".into(), value: 0.5 }],
            ints: vec![IntParameter { name: "b".into(), value: -2 }],
            bools: vec![BoolParameter { name: "c".into(), value: true }],
            ..Default::default()
        };
        assert_eq!(
            requested(&c),
            [
                ("c".into(), ParamValue::Bool(true)),
                ("b".into(), ParamValue::Int(-2)),
                ("a".into(), ParamValue::Float(0.5))
            ]
        );
    }
}
