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
//! the `layers!` line that makes [`REGISTRY`] (which also declares its module). A layer
//! declares the parameters it reads ([`CostLayer::params`]): the cost map node reads each as
//! `~<name>` with the declared default, range and doc, serves the tunable ones live, and hands
//! their values to every layer ([`LayerParams::values`]). It also declares the
//! window it changes ([`CostLayer::bounds`], nav2's `updateBounds`): given the cells whose
//! input changed, the cells whose cost may change. A map kept between frames ([`KeptCosts`],
//! nav2's master grid) is then redone only there ([`LayerStack::update`]), to the byte what
//! redoing all of it gives. Layers are stateless: what they read comes from the grid and
//! [`LayerParams`], so live tuning needs no rebuilding (a change of parameters redoes the map).

use crate::cell_window::{CellWindow, Changes};
use crate::fusion::FusionParams;
use crate::inflate::InflationParams;
use crate::rolling_grid::{shift, GridGeometry, RollingGrid};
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
    /// The cells whose cost it may change when what it reads changed within `changed` (the
    /// grid's evidence, or the layers' below it): nav2's `updateBounds`. The default is for a
    /// layer that decides each cell from that cell alone; one that reads neighbours grows the
    /// window by their reach.
    fn bounds(&self, changed: CellWindow, _grid: &RollingGrid, _p: &LayerParams) -> CellWindow {
        changed
    }
    /// Updates `costs` (costmap_2d scale, one per cell of `grid.geometry`, row-major) within
    /// `window` (nav2's `updateCosts`), where it holds `below` on the call: what the layers
    /// below made, every cell of which it may read.
    fn update(&self, grid: &RollingGrid, p: &LayerParams, window: CellWindow, below: &[i8], costs: &mut [i8]);
}

/// Declares the layers, once: each entry `module::Layer` is a layer's module (its file in this
/// folder) and its place in [`REGISTRY`], so a new layer is its file and one entry.
macro_rules! layers {
    ($($module:ident :: $layer:ident),* $(,)?) => {
        $(pub mod $module;)*

        /// Every layer, by name.
        pub const REGISTRY: &[&dyn CostLayer] = &[$(&$module::$layer),*];
    };
}

layers!(fusion::Fusion, stereo_only::StereoOnly, inflation::Inflation);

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
        let mut made = self.fresh(grid);
        self.redo(grid, p, CellWindow::whole(&grid.geometry), &mut made);
        made.pop().expect("a stack has a layer")
    }

    /// What the stack starts from (all [`UNKNOWN`]), then what each layer made, for `grid`.
    fn fresh(&self, grid: &RollingGrid) -> Vec<Vec<i8>> {
        vec![vec![UNKNOWN; grid.cells.len()]; self.0.len() + 1]
    }

    /// The costs of `grid`, `map`'s kept ones redone where `changes` (the grid's since `map` was
    /// last made) say, as nav2 updates its master grid: moved with the grid, then each changed
    /// window grown by every layer's [`CostLayer::bounds`] and the layers run over it in order.
    /// Equal to [`Self::costs`]: a cell outside every grown window is one no layer would decide
    /// differently, and each layer's own output is kept, so one that reads beyond its window
    /// reads what the layers below made. A map made with other parameters, layers or grid is
    /// made afresh.
    pub fn update<'m>(
        &self,
        grid: &RollingGrid,
        p: &LayerParams,
        changes: &Changes,
        map: &'m mut KeptCosts,
    ) -> &'m [i8] {
        let g = grid.geometry;
        let names = self.names();
        let kept = map.made_by.len() == self.0.len() + 1
            && map.made.as_ref().is_some_and(|made| {
                let (sx, sy) = (changes.shift.0 as f64 * g.resolution_m, changes.shift.1 as f64 * g.resolution_m);
                made.params == *p
                    && made.layers == names
                    && (made.geometry.width, made.geometry.height, made.geometry.resolution_m)
                        == (g.width, g.height, g.resolution_m)
                    && (made.geometry.origin_x_m + sx - g.origin_x_m).abs() < 1e-6 * g.resolution_m.max(1.0)
                    && (made.geometry.origin_y_m + sy - g.origin_y_m).abs() < 1e-6 * g.resolution_m.max(1.0)
            });
        if kept {
            for layer in &mut map.made_by[1..] {
                shift(layer, UNKNOWN, (g.width, g.height), changes.shift);
            }
            for changed in changes.windows() {
                self.redo(grid, p, changed, &mut map.made_by);
            }
        } else {
            map.made_by = self.fresh(grid);
            self.redo(grid, p, CellWindow::whole(&g), &mut map.made_by);
        }
        map.made = Some(Made { params: p.clone(), layers: names, geometry: g });
        map.made_by.last().expect("a stack has a layer")
    }

    /// Redoes, layer by layer, the cells every layer may change because of `changed`: in
    /// `made[k + 1]`, what layer `k` makes of `made[k]` (`made[0]`: all [`UNKNOWN`]).
    fn redo(&self, grid: &RollingGrid, p: &LayerParams, changed: CellWindow, made: &mut [Vec<i8>]) {
        let window = self.0.iter().fold(changed, |w, layer| layer.bounds(w, grid, p));
        if window.is_empty() {
            return;
        }
        let g = &grid.geometry;
        for (k, layer) in self.0.iter().enumerate() {
            let (done, rest) = made.split_at_mut(k + 1);
            let (below, costs) = (&done[k], &mut rest[0]);
            for (y, row) in window.rows_of(costs, g) {
                row.copy_from_slice(&below[y * g.width + window.x0..y * g.width + window.x1]);
            }
            layer.update(grid, p, window, below, costs);
        }
    }
}

/// A stack's map kept between frames (nav2's master grid), for [`LayerStack::update`]: what
/// each layer made.
#[derive(Debug, Clone, Default)]
pub struct KeptCosts {
    made_by: Vec<Vec<i8>>,
    made: Option<Made>,
}

/// What a [`KeptCosts`] was made with.
#[derive(Debug, Clone)]
struct Made {
    params: LayerParams,
    layers: Vec<&'static str>,
    geometry: GridGeometry,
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

/// Overwrites `costs` within `window` with `decide(cell)` wherever that is known (nav2's
/// `updateWithOverwrite`, which leaves cells a layer has no opinion on as they were).
fn overwrite_known(costs: &mut [i8], window: CellWindow, g: &GridGeometry, decide: impl Fn(usize) -> i8) {
    for (y, row) in window.rows_of(costs, g) {
        for (x, c) in (window.x0..).zip(row) {
            let d = decide(y * g.width + x);
            if d != UNKNOWN {
                *c = d;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::{CellEvidence, ClassifierVote};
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

    /// A 4 m map at 10 cm/cell evolving frame by frame: blobs of stereo heights and classifier
    /// votes (some lethal, some untaught) added near a wandering robot, which moves the window
    /// by a few cells now and then; the parameters retuned once.
    #[test]
    fn a_kept_map_redone_where_it_changed_equals_the_map_made_afresh() {
        const FRAMES: usize = 400;
        let mut rng = terrain_core::rng::Rng::new(36);
        let stacks = [
            "fusion,inflation",
            "stereo_only,inflation",
            "fusion",
            "fusion,stereo_only",
            "inflation,fusion",
            "fusion,inflation,stereo_only",
        ];
        for stack in stacks {
            let stack = LayerStack::parse(stack).unwrap();
            let (mut x, mut y) = (0.0, 0.0);
            let mut g = RollingGrid::new(4.0, 0.1, x, y);
            let (mut kept, mut p) = (KeptCosts::default(), LayerParams::default());
            let mut redone_cells = 0;
            for frame in 0..FRAMES {
                if frame % 7 == 3 {
                    x += rng.uniform(-0.35, 0.35);
                    y += rng.uniform(-0.35, 0.35);
                    g.recenter(x, y);
                }
                if frame == FRAMES / 2 {
                    let mut v = LayerValues::default();
                    v.set("robot_half_width_m", 0.25);
                    v.set("override_height_m", 0.1);
                    p = LayerParams::from_values(v);
                }
                // A few points within a few cells, near the middle of the odom frame where the
                // robot wanders, so cells gather votes and heights over frames (a lone tall cell
                // beside an earlier one turns the isolated-cell check: what fusion's bounds
                // must reach).
                let (bx, by) = (rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8));
                for _ in 0..1 + rng.below(4) {
                    let (px, py) = (bx + rng.uniform(-0.15, 0.15), by + rng.uniform(-0.15, 0.15));
                    let range_m = rng.uniform(0.5, 3.0);
                    match rng.below(6) {
                        0 => g.add_vote(px, py, ClassifierVote::class(100, rng.uniform(0.5, 1.0) as f32), range_m),
                        1 => g.add_vote(px, py, ClassifierVote::untaught(0.9), range_m),
                        2 => g.add_vote(px, py, ClassifierVote::class(0, rng.uniform(0.5, 1.0) as f32), range_m),
                        3 => g.add_stereo(px, py, rng.uniform(-0.05, 0.1) as f32, range_m),
                        _ => g.add_stereo(px, py, rng.uniform(0.1, 0.4) as f32, range_m),
                    }
                }
                let changes = g.take_changes();
                redone_cells += changes
                    .windows()
                    .map(|w| stack.0.iter().fold(w, |w, l| l.bounds(w, &g, &p)))
                    .map(|w| (w.x1 - w.x0) * (w.y1 - w.y0))
                    .sum::<usize>();
                let fresh = stack.costs(&g, &p);
                assert_eq!(stack.update(&g, &p, &changes, &mut kept), fresh.as_slice(), "{stack:?}, frame {frame}");
            }
            // Nothing changed: nothing redone, the same map.
            let fresh = stack.costs(&g, &p);
            let none = g.take_changes();
            assert_eq!(none.windows().count(), 0);
            assert_eq!(stack.update(&g, &p, &none, &mut kept), fresh.as_slice());
            // The windows are the point: far fewer cells redone than whole maps.
            assert!(redone_cells < FRAMES * 1600 / 2, "{stack:?} redid {redone_cells} cells");
        }
    }

    #[test]
    fn each_layer_declares_the_cells_a_change_reaches() {
        let g = RollingGrid::new(3.0, 0.1, 0.0, 0.0);
        let p = LayerParams::default();
        let one = CellWindow::cell(15 * 30 + 15, &g.geometry);
        let bounds = |name: &str| by_name(name).unwrap().bounds(one, &g, &p);
        assert_eq!(bounds("stereo_only"), one);
        // The isolated-cell check reads the 8 neighbours.
        assert_eq!(bounds("fusion"), one.grown(1, &g.geometry));
        // Inflation reaches 60 cm: 6 cells.
        assert_eq!(bounds("inflation"), one.grown(6, &g.geometry));
    }

    #[test]
    fn bad_stacks_say_what_is_wrong() {
        assert!(LayerStack::parse("").unwrap_err().contains("empty"));
        let e = LayerStack::parse("fusion,lidar").unwrap_err();
        assert!(e.contains("\"lidar\"") && e.contains("stereo_only"), "{e}");
        assert!(LayerStack::parse("inflation,inflation").unwrap_err().contains("twice"));
    }
}
