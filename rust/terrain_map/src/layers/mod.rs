//! Cost-map layers, as nav2_costmap_2d's `Layer` plugins: each one small pass over the map's
//! costs, one per file, chosen by name (the cost map node's `~layers`) from [`REGISTRY`].
//!
//! A stack starts every cell [`UNKNOWN`] and runs its layers in order. Evidence layers
//! ([`fusion`], [`stereo_only`]) overwrite the cells they decide, as nav2's
//! `updateWithOverwrite`; [`inflation`] raises cells near lethal ones, as its inflation layer.
//! The default stack, `fusion,inflation`, is the paper's map; `stereo_only,inflation` is its
//! stereo-only baseline.
//!
//! To add a layer: a file here with a unit struct implementing [`CostLayer`], and its entry in
//! [`REGISTRY`]. A layer declares the parameters it reads ([`CostLayer::params`]): the cost map
//! node reads each as `~<name>` with the declared default, range and doc, serves the tunable ones
//! live, and hands their values to every layer ([`LayerParams::values`]). Layers are stateless:
//! what they read comes from the grid and [`LayerParams`], so live tuning needs no rebuilding.

pub mod fusion;
pub mod inflation;
pub mod stereo_only;

use crate::fusion::FusionParams;
use crate::inflate::InflationParams;
use crate::rolling_grid::RollingGrid;
use std::collections::BTreeMap;
use terrain_core::cost::UNKNOWN;

/// A parameter a layer reads: the cost map node declares it as `~<name>` with this default,
/// range and doc (units in both), and serves it live when `tunable`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayerParam {
    pub name: &'static str,
    pub default: f64,
    pub range: (f64, f64),
    pub doc: &'static str,
    pub tunable: bool,
}

/// The values of the layers' parameters, by name; one not set has its declared default.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LayerValues(BTreeMap<&'static str, f64>);

impl LayerValues {
    pub fn set(&mut self, name: &'static str, value: f64) {
        self.0.insert(name, value);
    }

    /// The value of `name`, a parameter some registered layer declares.
    pub fn get(&self, name: &str) -> f64 {
        self.0.get(name).copied().unwrap_or_else(|| {
            declared().iter().find(|d| d.name == name).unwrap_or_else(|| panic!("no layer declares {name}")).default
        })
    }
}

/// Every parameter the registered layers declare, each once, in registry order (two layers
/// may read one parameter, declared alike: the stereo-only height).
pub fn declared() -> Vec<LayerParam> {
    let mut all: Vec<LayerParam> = Vec::new();
    for p in REGISTRY.iter().flat_map(|l| l.params()) {
        if !all.iter().any(|q| q.name == p.name) {
            all.push(*p);
        }
    }
    all
}

/// What every layer may read besides the grid: the values of the declared parameters, and the
/// built-in layers' typed views of them.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerParams {
    pub fusion: FusionParams,
    pub inflation: InflationParams,
    pub values: LayerValues,
}

impl LayerParams {
    pub fn from_values(values: LayerValues) -> LayerParams {
        let fusion = FusionParams {
            stereo_obstacle_height_m: values.get(fusion::STEREO_OBSTACLE_HEIGHT.name) as f32,
            override_height_m: values.get(fusion::OVERRIDE_HEIGHT.name) as f32,
            min_confidence: values.get(fusion::MIN_CONFIDENCE.name) as f32,
            untaught_cost: values.get(fusion::UNTAUGHT_COST.name).round() as i8,
        };
        let inflation = InflationParams {
            inscribed_radius_m: values.get(inflation::ROBOT_HALF_WIDTH.name),
            inflation_radius_m: values.get(inflation::INFLATION_RADIUS.name),
            cost_scaling: values.get(inflation::COST_SCALING.name),
        };
        LayerParams { fusion, inflation, values }
    }
}

impl Default for LayerParams {
    /// Every declared parameter at its default.
    fn default() -> Self {
        LayerParams::from_values(LayerValues::default())
    }
}

/// One pass over the map's costs.
pub trait CostLayer: Send + Sync {
    /// The name `~layers` selects it by.
    fn name(&self) -> &'static str;
    /// One line for the node's documentation and errors.
    fn doc(&self) -> &'static str;
    /// The parameters it reads (from [`LayerParams`]).
    fn params(&self) -> &'static [LayerParam] {
        &[]
    }
    /// Updates `costs` (costmap_2d scale, one per cell of `grid.geometry`, row-major).
    fn update(&self, grid: &RollingGrid, p: &LayerParams, costs: &mut Vec<i8>);
}

/// Every layer, by name.
pub const REGISTRY: &[&dyn CostLayer] = &[&fusion::Fusion, &stereo_only::StereoOnly, &inflation::Inflation];

/// Every layer as `name (what it does)`, `, `-separated: the `~layers` parameter's documentation.
pub fn describe() -> String {
    REGISTRY.iter().map(|l| format!("{} ({})", l.name(), l.doc())).collect::<Vec<_>>().join(", ")
}

/// The layer called `name`.
pub fn by_name(name: &str) -> Result<&'static dyn CostLayer, String> {
    REGISTRY
        .iter()
        .copied()
        .find(|l| l.name() == name)
        .ok_or_else(|| format!("unknown cost-map layer {name:?}; known: {}", describe()))
}

/// Layers run in order over one map.
#[derive(Clone)]
pub struct LayerStack(Vec<&'static dyn CostLayer>);

impl LayerStack {
    /// The stack named by a comma-separated list (`"fusion,inflation"`): every name known, none
    /// twice, at least one.
    pub fn parse(names: &str) -> Result<LayerStack, String> {
        let names: Vec<&str> = names.split(',').map(str::trim).filter(|n| !n.is_empty()).collect();
        if names.is_empty() {
            return Err("the layer list is empty: name at least one layer".into());
        }
        let mut layers: Vec<&'static dyn CostLayer> = Vec::new();
        for n in names {
            let layer = by_name(n)?;
            if layers.iter().any(|l| l.name() == n) {
                return Err(format!("cost-map layer {n:?} is named twice"));
            }
            layers.push(layer);
        }
        Ok(LayerStack(layers))
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|l| l.name()).collect()
    }

    /// The costs of `grid` after every layer, from all [`UNKNOWN`].
    pub fn costs(&self, grid: &RollingGrid, p: &LayerParams) -> Vec<i8> {
        let mut costs = vec![UNKNOWN; grid.cells.len()];
        for layer in &self.0 {
            layer.update(grid, p, &mut costs);
        }
        costs
    }
}

impl std::fmt::Debug for LayerStack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LayerStack({})", self.names().join(","))
    }
}

impl PartialEq for LayerStack {
    fn eq(&self, other: &Self) -> bool {
        self.names() == other.names()
    }
}

/// Overwrites `costs` with `decided` wherever `decided` is known (nav2's `updateWithOverwrite`,
/// which leaves cells a layer has no opinion on as they were).
fn overwrite_known(costs: &mut [i8], decided: &[i8]) {
    for (c, &d) in costs.iter_mut().zip(decided) {
        if d != UNKNOWN {
            *c = d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::CellEvidence;
    use terrain_core::cost::{FREE, INSCRIBED, LETHAL};

    /// A 3 m map at 10 cm/cell: one 30 cm box two metres out, flat ground around it seen by
    /// stereo, and the classifier calling a flat patch obstacle (a puddle).
    fn scene() -> RollingGrid {
        let mut g = RollingGrid::new(3.0, 0.1, 0.0, 0.0);
        for (i, c) in g.cells.iter_mut().enumerate() {
            let (x, y) = (i % 30, i / 30);
            let stereo = if (x, y) == (25, 15) || (x, y) == (25, 16) { 0.30 } else { 0.0 };
            *c = CellEvidence { stereo_height_m: (x > 5).then_some(stereo), classifier: None };
            if (10..12).contains(&x) && (10..12).contains(&y) {
                c.classifier = Some(crate::fusion::ClassifierVote::class(100, 0.9));
            }
        }
        g
    }

    #[test]
    fn the_default_stack_is_the_papers_map() {
        let g = scene();
        let p = LayerParams::default();
        let stack = LayerStack::parse("fusion, inflation").unwrap();
        assert_eq!(stack.names(), ["fusion", "inflation"]);
        let costs = stack.costs(&g, &p);
        let fused = g.costs(&p.fusion).0;
        assert_eq!(costs, crate::inflate::inflate(&fused, &g.geometry, &p.inflation));
        // The puddle is lethal on the paper's map, the box too; unseen ground stays unknown.
        assert_eq!((costs[10 * 30 + 10], costs[15 * 30 + 25], costs[15 * 30 + 2]), (LETHAL, LETHAL, UNKNOWN));
        // The next cell beside the box is inscribed (the robot's half-width: 15 cm).
        assert_eq!(costs[15 * 30 + 24], INSCRIBED);
    }

    #[test]
    fn the_stereo_only_baseline_misses_the_puddle() {
        let g = scene();
        let p = LayerParams::default();
        let costs = LayerStack::parse("stereo_only").unwrap().costs(&g, &p);
        assert_eq!((costs[10 * 30 + 10], costs[15 * 30 + 25], costs[15 * 30 + 2]), (FREE, LETHAL, UNKNOWN));
    }

    #[test]
    fn a_later_evidence_layer_overwrites_only_what_it_decides() {
        let mut g = scene();
        // A cell only the classifier saw: the stereo-only layer has no opinion there.
        g.cells[3] =
            CellEvidence { stereo_height_m: None, classifier: Some(crate::fusion::ClassifierVote::class(100, 0.9)) };
        let costs = LayerStack::parse("fusion,stereo_only").unwrap().costs(&g, &LayerParams::default());
        assert_eq!(costs[3], LETHAL);
        assert_eq!(costs[10 * 30 + 10], FREE, "stereo saw the puddle's cell, so it overwrote it");
    }

    #[test]
    fn layers_declare_their_parameters_once_and_alike() {
        let names: Vec<&str> = declared().iter().map(|d| d.name).collect();
        assert_eq!(
            names,
            [
                "stereo_obstacle_height_m",
                "override_height_m",
                "min_confidence",
                "untaught_cost",
                "robot_half_width_m",
                "inflation_radius_m",
                "cost_scaling_factor"
            ]
        );
        // A parameter two layers read is declared the same by both.
        for p in REGISTRY.iter().flat_map(|l| l.params()) {
            assert_eq!(declared().iter().find(|d| d.name == p.name), Some(p));
        }
        for d in declared() {
            assert!(d.range.0 <= d.default && d.default <= d.range.1, "{}'s default is outside its range", d.name);
        }
        // The defaults are the paper's map's.
        let p = LayerParams::default();
        assert_eq!((p.fusion.stereo_obstacle_height_m, p.fusion.override_height_m), (0.04, 0.15));
        assert_eq!((p.inflation.inscribed_radius_m, p.inflation.inflation_radius_m), (0.15, 0.6));
        let mut v = LayerValues::default();
        v.set("robot_half_width_m", 0.3);
        assert_eq!(LayerParams::from_values(v).inflation.inscribed_radius_m, 0.3);
    }

    #[test]
    fn bad_stacks_say_what_is_wrong() {
        assert!(LayerStack::parse("").unwrap_err().contains("empty"));
        let e = LayerStack::parse("fusion,lidar").unwrap_err();
        assert!(e.contains("\"lidar\"") && e.contains("stereo_only"), "{e}");
        assert!(LayerStack::parse("inflation,inflation").unwrap_err().contains("twice"));
    }
}
