//! A* over the inflated cost grid, 8-connected. A step costs its length times
//! (1 + `cost_weight` · cost / 100), so paths keep away from obstacles where they can; cells at
//! INSCRIBED or above are impassable (the robot's centre there would touch an obstacle). A goal
//! outside the window is pursued through the reachable cell nearest to it: the drive direction
//! towards the goal.
//!
//! A robot already standing in an impassable cell (it drove into mud the map learnt about only
//! then, or inflation grew round it) is not stuck: the search may leave through the impassable
//! region around it, out to [`ESCAPE_RADIUS_M`], at a high cost — the shortest way out.
//!
//! A goal beyond the window (the usual case: the window is 15 m, goals are farther) would have
//! the search settle every reachable cell to find the one nearest the goal. That cell is found
//! first, by a flood fill, and the search stops once it settles it, with the same path: on the
//! sample bag's 201 maps, ~10 000 cells settled a plan instead of ~100 000.

use crate::rolling_grid::GridGeometry;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use terrain_core::cost::{FREE, INSCRIBED, UNKNOWN};

/// How far a path may run through impassable cells to get the robot out of them [m].
pub const ESCAPE_RADIUS_M: f64 = 1.0;
/// Cost per metre of escaping, relative to free ground.
const ESCAPE_COST: f64 = 20.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerParams {
    /// Extra cost per metre at cost 100, relative to free ground.
    pub cost_weight: f64,
    /// Cost assumed for unknown cells (the robot may explore them), or `None` to forbid them.
    pub unknown_cost: Option<i8>,
}

impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams { cost_weight: 5.0, unknown_cost: Some(50) }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Odom points from the start to the cell nearest the goal [m].
    pub path: Vec<(f64, f64)>,
    /// Whether the path ends at the goal itself (else: as near as the window allows).
    pub reaches_goal: bool,
    /// Whether the path starts by leaving impassable cells the robot stands in.
    pub escapes: bool,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("the robot is outside the map")]
    StartOutside,
    #[error("the robot is inside an obstacle (cost {0}) with no way out within {ESCAPE_RADIUS_M} m")]
    StartBlocked(i8),
    #[error("no passable path leads towards the goal")]
    NoPath,
}

/// A heap entry: the cell's estimated total cost, the cost it was reached at, the cell.
#[derive(PartialEq)]
struct Node(f64, f64, usize);
impl Eq for Node {}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.partial_cmp(&self.0).unwrap_or(Ordering::Equal)
    }
}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// The cost of stepping onto a cell of cost `c`, relative to free ground; `None`: impassable.
/// Values that are no costs (below -1, above 100) are impassable: a step must never cost less
/// than nothing, or A* goes round a cycle of ever cheaper steps for good.
fn step_cost(c: i8, p: &PlannerParams) -> Option<f64> {
    let c = if c == UNKNOWN { p.unknown_cost? } else { c };
    (FREE..INSCRIBED).contains(&c).then(|| 1.0 + p.cost_weight * c as f64 / 100.0)
}

/// Goals farther than this from the start are planned towards as if this far in their
/// direction [m]: beyond it the map's cells all look equally far to A*'s heuristic (or infinitely
/// far, once the squares overflow), and the search loses its order.
pub const MAX_GOAL_DISTANCE_M: f64 = 1e5;

pub fn plan(
    costs: &[i8],
    g: &GridGeometry,
    start: (f64, f64),
    goal: (f64, f64),
    p: &PlannerParams,
) -> Result<Plan, PlanError> {
    let s = g.cell_of(start.0, start.1).ok_or(PlanError::StartOutside)?;
    if !(goal.0.is_finite() && goal.1.is_finite()) {
        return Err(PlanError::NoPath);
    }
    let far = (goal.0 - start.0).hypot(goal.1 - start.1);
    let goal = if far > MAX_GOAL_DISTANCE_M {
        let k = MAX_GOAL_DISTANCE_M / far;
        (start.0 + (goal.0 - start.0) * k, start.1 + (goal.1 - start.1) * k)
    } else {
        goal
    };
    let escaping = escape_region(costs, g, s, p);
    let goal_cell = g.cell_of(goal.0, goal.1).filter(|&c| step_cost(costs[c], p).is_some());
    // Per cell, once: the cost of stepping onto it (infinite where impassable) and the
    // straight-line distance to the goal [m], A*'s heuristic. The search looks each up about
    // eight times, once per neighbour it is reached from.
    let (w, h) = (g.width, g.height);
    let n = costs.len();
    let enter: Vec<f64> = (0..n)
        .map(|i| {
            let c = step_cost(costs[i], p).or_else(|| escaping.contains(&i).then_some(ESCAPE_COST));
            c.unwrap_or(f64::INFINITY)
        })
        .collect();
    // A loop of its own, so that it runs in vector lanes (two square roots at a time).
    let mut to_goal = vec![0.0f64; n];
    for (row, line) in to_goal.chunks_exact_mut(w.max(1)).enumerate() {
        let dy2 = (g.centre_at(0, row).1 - goal.1).powi(2);
        for (col, d) in line.iter_mut().enumerate() {
            *d = ((g.centre_at(col, row).0 - goal.0).powi(2) + dy2).sqrt();
        }
    }
    let (straight_m, diagonal_m) = (g.resolution_m, std::f64::consts::SQRT_2 * g.resolution_m);
    // Without a goal cell to reach, the path ends at the first cell the search settles of those
    // nearest the goal: known before the search, it may stop there instead of settling every
    // reachable cell (a goal beyond the window, most of the time).
    let nearest = match goal_cell {
        Some(_) => Vec::new(),
        None => nearest_to_goal(costs, &enter, &to_goal, g, s, p),
    };
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut heap = BinaryHeap::new();
    best[s] = 0.0;
    heap.push(Node(to_goal[s], 0.0, s));
    let mut closest = s;
    while let Some(Node(_, reached, i)) = heap.pop() {
        // An entry left from before the cell was reached more cheaply: the cheaper entry came
        // off the heap first and expanded the cell at its best cost already.
        if reached > best[i] {
            continue;
        }
        if Some(i) == goal_cell {
            closest = i;
            break;
        }
        let passable = step_cost(costs[i], p).is_some();
        if passable && (to_goal[i] < to_goal[closest] || step_cost(costs[closest], p).is_none()) {
            closest = i;
        }
        // Of the cells nearest the goal, the first settled is the answer (a later one only
        // ties it), and its path is settled with it: the rest of the search changes nothing.
        if nearest.get(i) == Some(&true) {
            break;
        }
        each_neighbour(i, w, h, |j, diagonal| {
            let c = enter[j];
            if c == f64::INFINITY {
                return;
            }
            let len = if diagonal { diagonal_m } else { straight_m };
            let nb = best[i] + len * c;
            if nb < best[j] {
                best[j] = nb;
                parent[j] = i;
                heap.push(Node(nb + to_goal[j], nb, j));
            }
        });
    }
    if closest == s && to_goal[s] > g.resolution_m && goal_cell != Some(s) {
        return Err(if escaping.is_empty() { PlanError::NoPath } else { PlanError::StartBlocked(costs[s]) });
    }
    // The nearest-to-goal cell must be passable: escaping is a way out, not a destination.
    if step_cost(costs[closest], p).is_none() {
        return Err(PlanError::StartBlocked(costs[s]));
    }
    let mut cells = vec![closest];
    while *cells.last().unwrap() != s {
        cells.push(parent[*cells.last().unwrap()]);
    }
    cells.reverse();
    Ok(Plan {
        path: cells.into_iter().map(|c| g.centre_of(c)).collect(),
        reaches_goal: goal_cell == Some(closest),
        escapes: !escaping.is_empty(),
    })
}

/// A cell's eight neighbours (column, row steps), sides first.
const NEIGHBOURS: [(isize, isize); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

/// Calls `f` with each 8-connected neighbour of cell `i` of a `w`×`h` grid, in a fixed order, and
/// whether the step to it is diagonal. (A visitor, not an iterator: this is the inner loop of
/// the search, and the iterator's adapters cost a fifth of a plan.)
#[inline(always)]
fn each_neighbour(i: usize, w: usize, h: usize, mut f: impl FnMut(usize, bool)) {
    let (x, y) = (i % w, i / w);
    for (dx, dy) in NEIGHBOURS {
        let (nx, ny) = (x.wrapping_add_signed(dx), y.wrapping_add_signed(dy));
        // A step off the grid wraps to a huge index: one comparison each way.
        if nx < w && ny < h {
            f(ny * w + nx, dx != 0 && dy != 0);
        }
    }
}

/// Which cells are, of the passable ones reachable from `s` (through any cell `enter` gives a
/// finite cost), nearest the goal (`to_goal` [m]): one or a few cells of equal distance.
fn nearest_to_goal(
    costs: &[i8],
    enter: &[f64],
    to_goal: &[f64],
    g: &GridGeometry,
    s: usize,
    p: &PlannerParams,
) -> Vec<bool> {
    let (w, h) = (g.width, g.height);
    let mut reached = vec![false; costs.len()];
    // Cells to visit by column and row: no division to find a cell's neighbours. What is
    // reached, and the least distance, are the same in any order of visits.
    let mut todo = vec![(s % w, s / w)];
    reached[s] = true;
    let mut nearest_m = f64::INFINITY;
    while let Some((x, y)) = todo.pop() {
        let i = y * w + x;
        if step_cost(costs[i], p).is_some() {
            nearest_m = nearest_m.min(to_goal[i]);
        }
        for (dx, dy) in NEIGHBOURS {
            let (nx, ny) = (x.wrapping_add_signed(dx), y.wrapping_add_signed(dy));
            if nx < w && ny < h {
                let j = ny * w + nx;
                if !reached[j] && enter[j] != f64::INFINITY {
                    reached[j] = true;
                    todo.push((nx, ny));
                }
            }
        }
    }
    (0..costs.len()).map(|i| reached[i] && to_goal[i] == nearest_m && step_cost(costs[i], p).is_some()).collect()
}

/// The impassable cells connected to the start cell within [`ESCAPE_RADIUS_M`] of it (empty if
/// the start is passable).
fn escape_region(costs: &[i8], g: &GridGeometry, s: usize, p: &PlannerParams) -> std::collections::HashSet<usize> {
    let mut region = std::collections::HashSet::new();
    if step_cost(costs[s], p).is_some() {
        return region;
    }
    let (sx, sy) = ((s % g.width) as i64, (s / g.width) as i64);
    let r = (ESCAPE_RADIUS_M / g.resolution_m).ceil() as i64;
    let mut todo = vec![s];
    region.insert(s);
    while let Some(i) = todo.pop() {
        let (x, y) = ((i % g.width) as i64, (i / g.width) as i64);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0
                || ny < 0
                || nx >= g.width as i64
                || ny >= g.height as i64
                || (nx - sx).pow(2) + (ny - sy).pow(2) > r * r
            {
                continue;
            }
            let j = (ny * g.width as i64 + nx) as usize;
            if step_cost(costs[j], p).is_none() && region.insert(j) {
                todo.push(j);
            }
        }
    }
    region
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_core::cost::LETHAL;

    fn grid(n: usize) -> GridGeometry {
        GridGeometry { resolution_m: 0.1, width: n, height: n, origin_x_m: 0.0, origin_y_m: 0.0 }
    }

    #[test]
    fn goes_around_a_wall_without_touching_it() {
        let g = grid(50);
        let mut costs = vec![0i8; 2500];
        for y in 0..40 {
            costs[y * 50 + 25] = LETHAL; // wall at x = 2.5 m from y = 0 to 4 m
        }
        let costs = crate::inflate::inflate(&costs, &g, &Default::default());
        let plan = plan(&costs, &g, (1.0, 1.0), (4.0, 1.0), &PlannerParams::default()).unwrap();
        assert!(plan.reaches_goal);
        for &(x, y) in &plan.path {
            let c = costs[g.cell_of(x, y).unwrap()];
            assert!(c < INSCRIBED, "path touches an inflated obstacle at ({x}, {y}): {c}");
        }
        assert!(plan.path.iter().any(|&(_, y)| y > 4.0), "it must go round the wall's end");
    }

    #[test]
    fn a_goal_at_the_end_of_the_floats_is_planned_towards_at_once() {
        let g = grid(150);
        let costs = vec![0i8; 150 * 150];
        let t0 = std::time::Instant::now();
        let p = plan(&costs, &g, (7.5, 7.5), (1e300, -1e300), &PlannerParams::default()).unwrap();
        assert!(!p.reaches_goal);
        let end = *p.path.last().unwrap();
        assert!(end.0 > 14.0 && end.1 < 1.0, "heads for the lower-right corner: {end:?}");
        assert!(t0.elapsed() < std::time::Duration::from_secs(5), "took {:?}", t0.elapsed());
        assert_eq!(
            plan(&costs, &g, (7.5, 7.5), (f64::INFINITY, 0.0), &PlannerParams::default()).unwrap_err(),
            PlanError::NoPath
        );
    }

    #[test]
    fn cells_that_hold_no_cost_are_walls_not_shortcuts() {
        // -128 once read as a step cost of -5.4: A* looped on negative cycles for good.
        let g = grid(40);
        let mut costs = vec![-128i8; 40 * 40];
        for x in 0..40 {
            costs[20 * 40 + x] = 0; // one free row through the junk
        }
        let p = plan(&costs, &g, (0.05, 2.05), (3.95, 2.05), &PlannerParams::default()).unwrap();
        assert!(p.reaches_goal);
        assert!(p.path.iter().all(|&(_, y)| (y - 2.05).abs() < 0.06), "kept to the free row: {:?}", p.path);
        assert!(
            plan(&vec![127i8; 40 * 40], &g, (2.0, 2.0), (3.0, 3.0), &PlannerParams::default()).is_err(),
            "127 is no cost either"
        );
    }

    /// The cheapest cost [m of free ground] from `s` to every cell, settling all of them (the
    /// search as it was before it learnt to stop early).
    fn settle_everything(costs: &[i8], g: &GridGeometry, s: usize, p: &PlannerParams) -> Vec<f64> {
        let mut best = vec![f64::INFINITY; costs.len()];
        let mut done = vec![false; costs.len()];
        best[s] = 0.0;
        loop {
            let Some(i) = (0..costs.len()).filter(|&i| !done[i]).min_by(|&a, &b| best[a].total_cmp(&best[b])) else {
                return best;
            };
            if best[i] == f64::INFINITY {
                return best;
            }
            done[i] = true;
            each_neighbour(i, g.width, g.height, |j, diagonal| {
                if let Some(c) = step_cost(costs[j], p) {
                    let len = if diagonal { std::f64::consts::SQRT_2 } else { 1.0 } * g.resolution_m;
                    best[j] = best[j].min(best[i] + len * c);
                }
            });
        }
    }

    #[test]
    fn a_goal_beyond_the_map_is_approached_as_far_and_as_cheaply_as_settling_every_cell_gives() {
        let g = grid(30);
        let p = PlannerParams::default();
        let mut rng = terrain_core::rng::Rng::new(7);
        for case in 0..40 {
            // Walls, mud and unknown ground at random; a pocket of free cells walled off near the
            // goal's side, which the path must not claim to reach.
            let mut costs: Vec<i8> = (0..900)
                .map(|_| match rng.below(10) {
                    0 | 1 => LETHAL,
                    2 => UNKNOWN,
                    3 => 60,
                    _ => FREE,
                })
                .collect();
            for y in 10..20 {
                costs[y * 30 + 26] = LETHAL;
                costs[y * 30 + 28] = FREE;
            }
            let start = (0.05 + rng.below(5) as f64 * 0.1, 0.05 + rng.below(30) as f64 * 0.1);
            costs[g.cell_of(start.0, start.1).unwrap()] = FREE;
            let goal = (50.0, rng.uniform(-20.0, 20.0));
            let s = g.cell_of(start.0, start.1).unwrap();
            let best = settle_everything(&costs, &g, s, &p);
            let to_goal = |i: usize| {
                let (x, y) = g.centre_of(i);
                ((x - goal.0).powi(2) + (y - goal.1).powi(2)).sqrt()
            };
            let nearest = (0..900).filter(|&i| best[i].is_finite()).map(to_goal).fold(f64::INFINITY, f64::min);
            match plan(&costs, &g, start, goal, &p) {
                Ok(plan) => {
                    let end = g.cell_of(plan.path.last().unwrap().0, plan.path.last().unwrap().1).unwrap();
                    assert_eq!(to_goal(end), nearest, "case {case}: ends at the reachable cell nearest the goal");
                    let cost: f64 = plan
                        .path
                        .windows(2)
                        .map(|w| {
                            let c = step_cost(costs[g.cell_of(w[1].0, w[1].1).unwrap()], &p).unwrap();
                            (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) * c
                        })
                        .sum();
                    assert!(
                        (cost - best[end]).abs() < 1e-9,
                        "case {case}: path costs {cost}, the cheapest {}",
                        best[end]
                    );
                }
                Err(e) => {
                    assert_eq!(nearest, to_goal(s), "case {case}: {e} though cells nearer the goal are reachable")
                }
            }
        }
    }

    #[test]
    fn goal_beyond_the_map_and_no_path() {
        let g = grid(20);
        let costs = vec![0i8; 400];
        let p = plan(&costs, &g, (0.5, 1.0), (100.0, 1.0), &PlannerParams::default()).unwrap();
        assert!(!p.reaches_goal);
        assert!(p.path.last().unwrap().0 > 1.9, "heads to the edge nearest the goal");
        // Walled into the lower-left corner: it gets as near as the walls allow, not to the goal.
        let mut boxed = vec![0i8; 400];
        for i in 0..20 {
            boxed[5 * 20 + i] = LETHAL;
            boxed[i * 20 + 5] = LETHAL;
        }
        let p = plan(&boxed, &g, (0.2, 0.2), (1.5, 1.5), &PlannerParams::default()).unwrap();
        assert!(!p.reaches_goal && p.path.iter().all(|&(x, y)| x < 0.5 && y < 0.5));
        // Standing on the wall: the way out is the shortest one, here to the far side.
        let out = plan(&boxed, &g, (0.55, 0.2), (1.5, 1.5), &PlannerParams::default()).unwrap();
        assert!(
            out.escapes
                && out.path[1].0 > 0.55
                && step_cost(boxed[g.cell_of(out.path[1].0, out.path[1].1).unwrap()], &PlannerParams::default())
                    .is_some(),
            "{:?}",
            out.path
        );
        // Deep inside an obstacle: no way out within reach.
        let solid = vec![LETHAL; 400];
        assert_eq!(
            plan(&solid, &g, (1.05, 1.05), (1.9, 1.9), &PlannerParams::default()).unwrap_err(),
            PlanError::StartBlocked(LETHAL)
        );
        // Nowhere to go at all: every neighbour is blocked.
        let mut pocket = vec![0; 400];
        for (x, y) in [(9, 9), (10, 9), (11, 9), (9, 10), (11, 10), (9, 11), (10, 11), (11, 11)] {
            pocket[y * 20 + x] = LETHAL;
        }
        assert_eq!(
            plan(&pocket, &g, (1.05, 1.05), (1.9, 1.9), &PlannerParams { unknown_cost: None, ..Default::default() })
                .unwrap_err(),
            PlanError::NoPath
        );
    }
}
