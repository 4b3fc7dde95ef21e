//! The graph of `launch/graph.launch` in one process (#15): each node's logic, unchanged, on
//! one bus, each seeing it as roslaunch would wire it (`terrain_ros::names::Named`, the launch
//! file's remaps), with `terrain_stereo` in place of Debian's `stereo_image_proc`. On an
//! `InProcessBus` over ROS this is the one-process node (`terrain_perception`): stages on
//! threads of their own, frames between them by reference. On a `MemoryBus` it is the offline
//! pipeline (`terrain_nav run --bag`): every frame is processed before the next is read, and the
//! maps depend on the bag alone.

use crate::node::Node;
use crate::node_table::{self, Row, Visit};
use crate::run::Retune;
use std::any::Any;
use std::collections::HashMap;
use terrain_ros::names::Named;
use terrain_ros::params::{ParamSource, ParamSpec, ParamValue, Params};
use terrain_ros::{Bus, Subscription};

/// One stage's parameters, of its node's own type behind `Any` (the table says which).
struct StageParams {
    name: &'static str,
    value: Box<dyn Any + Send>,
    clone: fn(&(dyn Any + Send)) -> Box<dyn Any + Send>,
}

/// Every stage's parameters, in graph order.
pub struct PipelineParams {
    stages: Vec<StageParams>,
}

impl Clone for PipelineParams {
    fn clone(&self) -> Self {
        PipelineParams { stages: self.stages.to_vec() }
    }
}

impl std::fmt::Debug for PipelineParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PipelineParams({})", self.stages.iter().map(|s| s.name).collect::<Vec<_>>().join(", "))
    }
}

impl Clone for StageParams {
    fn clone(&self) -> Self {
        StageParams { name: self.name, value: (self.clone)(self.value.as_ref()), clone: self.clone }
    }
}

impl PipelineParams {
    /// Node `N`'s parameters.
    pub fn of<N: Node>(&self) -> &N::Params {
        let s = self.stages.iter().find(|s| s.name == N::NAME).unwrap_or_else(|| panic!("{} is no stage", N::NAME));
        s.value.downcast_ref().expect("a stage's parameters are its node's")
    }
}

/// The stages in graph order, by their node names (`/terrain_classifier`) less the slash: each
/// reads its parameters under that name in the one-process node (`~terrain_classifier/model_path`).
pub fn stages() -> Vec<&'static str> {
    node_table::names()
}

/// Every stage's parameters as read, and every problem found (all of them, for one report).
pub struct ReadParams {
    pub params: Result<PipelineParams, Vec<String>>,
    /// `~<stage>/<name> = value (set|default): doc`, every stage's, in graph order.
    pub echo: Vec<String>,
    /// What each tunable stage declared, for live tuning: (stage, its specs).
    pub specs: Vec<(&'static str, Vec<ParamSpec>)>,
    /// Every parameter some stage reads, as `<stage>/<name>` (to tell a typo from a setting).
    pub known: Vec<String>,
}

impl PipelineParams {
    /// Every stage's parameters from `source`, each under its stage's name (see [`stages`]).
    /// Unset ones take their defaults, which are `graph.launch`'s too, so a ROS replay and the
    /// offline run map alike (`tests/offline_matches_ros.rs`).
    pub fn read(source: &dyn ParamSource) -> ReadParams {
        struct Reader<'a> {
            source: &'a dyn ParamSource,
            stages: Vec<StageParams>,
            echo: Vec<String>,
            errors: Vec<String>,
            specs: Vec<(&'static str, Vec<ParamSpec>, bool)>,
        }
        impl Visit for Reader<'_> {
            fn node<N: Node>(&mut self, row: Row) {
                let mut p = Params::scoped(self.source, &format!("{}/", row.name));
                let value = N::read(&mut p);
                self.specs.push((row.name, p.specs().to_vec(), !(row.tunable)().is_empty()));
                match p.finish() {
                    Ok(lines) => self.echo.extend(lines),
                    Err(e) => self.errors.extend(e.0),
                }
                let clone: fn(&(dyn Any + Send)) -> Box<dyn Any + Send> =
                    |v| Box::new(v.downcast_ref::<N::Params>().expect("its own parameters").clone());
                self.stages.push(StageParams { name: row.name, value: Box::new(value), clone });
            }
        }
        let mut r = Reader { source, stages: Vec::new(), echo: Vec::new(), errors: Vec::new(), specs: Vec::new() };
        node_table::graph(&mut r);
        let known =
            r.specs.iter().flat_map(|(stage, s, _)| s.iter().map(move |p| format!("{stage}/{}", p.name))).collect();
        let specs = r.specs.into_iter().filter(|(_, _, tunable)| *tunable).map(|(n, s, _)| (n, s)).collect();
        let params = if r.errors.is_empty() { Ok(PipelineParams { stages: r.stages }) } else { Err(r.errors) };
        ReadParams { params, echo: r.echo, specs, known }
    }

    /// Every stage's defaults with `classifier` values set (e.g. `model_path`, `backbone`); an
    /// invalid value is an error naming it.
    pub fn with_classifier(classifier: &[(&str, ParamValue)]) -> Result<PipelineParams, String> {
        let set: HashMap<String, ParamValue> =
            classifier.iter().map(|(k, v)| (format!("terrain_classifier/{k}"), v.clone())).collect();
        PipelineParams::read(&set).params.map_err(|e| e.join("; "))
    }
}

/// A tunable stage's way of taking new parameters: its [`Retune`] of its own parameter type,
/// behind `Any` (see [`Tuned`]).
pub struct StageRetune {
    pub stage: &'static str,
    retune: Box<dyn Any + Send>,
}

/// What serves a stage's live tuning, given its [`Retune`]: the one process's dynamic_reconfigure
/// servers (`crate::terrain_perception`).
pub trait Tuned {
    fn tuned<N: Node>(&mut self, row: Row, retune: Retune<N::Params>);
}

/// Hands each stage's retune in `retunes` to `serve`, with its node's type.
pub fn serve_retunes(retunes: Vec<StageRetune>, serve: &mut impl Tuned) {
    struct Each<'a, T> {
        retunes: Vec<StageRetune>,
        serve: &'a mut T,
    }
    impl<T: Tuned> Visit for Each<'_, T> {
        fn node<N: Node>(&mut self, row: Row) {
            if let Some(i) = self.retunes.iter().position(|r| r.stage == row.name) {
                let r = self.retunes.remove(i);
                let retune =
                    *r.retune.downcast::<Retune<N::Params>>().expect("a stage's retune takes its node's parameters");
                self.serve.tuned::<N>(row, retune);
            }
        }
    }
    node_table::graph(&mut Each { retunes, serve });
}

/// The running stages: keep it alive, and [`Pipeline::tick`] it as time passes (the motor
/// sends commands at its own rate, as its binary does).
pub struct Pipeline {
    _subscriptions: Vec<Subscription>,
    ticks: Vec<Box<dyn FnMut(rosrust::Time) + Send>>,
    /// Taken by a process that serves live tuning (the one-process node).
    pub retunes: Option<Vec<StageRetune>>,
}

impl Pipeline {
    /// The stages' clocked work due at `now` (the motor's command).
    pub fn tick(&mut self, now: rosrust::Time) {
        for t in &mut self.ticks {
            t(now);
        }
    }
}

/// Starts every stage of the table on `bus`, the camera's topics under `camera` (e.g. `/stereo`),
/// each seeing the bus as roslaunch would wire it (its name, its namespace, its remaps).
pub fn start<B: Bus>(bus: &B, camera: &str, p: PipelineParams) -> Result<Pipeline, String> {
    struct Starter<'a, B> {
        bus: &'a B,
        camera: &'a str,
        params: Vec<StageParams>,
        started: Pipeline,
        failed: Option<String>,
    }
    impl<B: Bus> Visit for Starter<'_, B> {
        fn node<N: Node>(&mut self, row: Row) {
            if self.failed.is_some() {
                return;
            }
            let Some(i) = self.params.iter().position(|s| s.name == row.name) else {
                self.failed = Some(format!("{}: no parameters read", row.name));
                return;
            };
            let params = *self.params.remove(i).value.downcast::<N::Params>().expect("its own parameters");
            let remaps = row.remaps_for(self.camera);
            let remaps: Vec<(&str, &str)> = remaps.iter().map(|(f, t)| (*f, t.as_str())).collect();
            let named = Named::new(self.bus.clone(), &row.global_name(self.camera), &remaps);
            match N::start(&named, params) {
                Ok(running) => {
                    self.started._subscriptions.extend(running.subscriptions);
                    self.started.ticks.extend(running.tick);
                    if let Some(retune) = running.retune {
                        let retune: Box<dyn Any + Send> = Box::new(retune);
                        self.started.retunes.get_or_insert_with(Vec::new).push(StageRetune { stage: row.name, retune });
                    }
                }
                Err(e) => self.failed = Some(format!("{}: {e}", row.name)),
            }
        }
    }
    let started = Pipeline { _subscriptions: Vec::new(), ticks: Vec::new(), retunes: None };
    let mut s = Starter { bus, camera, params: p.stages, started, failed: None };
    node_table::graph(&mut s);
    match s.failed {
        Some(e) => Err(e),
        None => Ok(s.started),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_stage_reads_its_parameters_under_its_name_and_every_problem_is_reported() {
        let set: HashMap<String, ParamValue> = [
            ("terrain_costmap/size_m", ParamValue::Float(20.0)),
            ("terrain_classifier/threads", ParamValue::Int(2)),
            ("terrain_stereo/max_depth_m", ParamValue::Float(9.0)),
            // Another stage's name: no stage reads it.
            ("size_m", ParamValue::Float(3.0)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let read = PipelineParams::read(&set);
        let p = read.params.unwrap();
        assert_eq!(
            (
                p.of::<crate::terrain_costmap::TerrainCostmap>().size_m,
                p.of::<crate::terrain_classifier::TerrainClassifier>().threads,
                p.of::<crate::terrain_stereo::TerrainStereo>().max_depth_m
            ),
            (20.0, 2, 9.0)
        );
        assert!(read.echo.iter().any(|l| l.starts_with("~terrain_costmap/size_m = 20 (set)")), "{:?}", read.echo);
        assert!(read.echo.iter().any(|l| l.starts_with("~terrain_planner/")), "every stage is echoed");
        let tunable: Vec<&str> = read.specs.iter().map(|(s, _)| *s).collect();
        assert_eq!(tunable, ["terrain_classifier", "terrain_costmap", "terrain_motor"]);

        let bad: HashMap<String, ParamValue> = [
            ("terrain_motor/max_speed_mps", ParamValue::Float(-1.0)),
            ("terrain_costmap/size_m", ParamValue::Str("big".into())),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let errors = PipelineParams::read(&bad).params.err().unwrap();
        assert_eq!(errors.len(), 2, "{errors:?}");
        assert!(errors.iter().any(|e| e.starts_with("~terrain_motor/max_speed_mps = -1 is outside")), "{errors:?}");
        assert!(errors.iter().any(|e| e.starts_with("~terrain_costmap/size_m must be a number")), "{errors:?}");
    }
}
