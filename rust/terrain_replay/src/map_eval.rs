//! The recorded cost maps and paths against the simulator's top-down truth.
//!
//! A truth cell is judged by the last map that had it within `near_m` of the robot (the map's
//! centre): what the robot believed about it when it was close, after every frame that saw it.

use anyhow::Result;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use terrain_bag::{BagReader, Time};
use terrain_core::cost::{FREE, INSCRIBED, LETHAL, UNKNOWN};
use terrain_core::cost_grid::CostGrid;
use terrain_map::inflate::{inflate, InflationParams};
use terrain_map::planner::{plan, PlannerParams};
use terrain_ros::msg_convert::{cost_grid_from_msg, decode};
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path as PathMsg};
use terrain_sim::scene::Class;
use terrain_sim::truth::TruthMap;

/// A recorded map: its stamp and the checked grid (`msg_convert::cost_grid_from_msg`).
pub struct Map {
    pub stamp: Time,
    pub grid: CostGrid,
}

impl Map {
    /// The map a recorded `OccupancyGrid` holds; one that does not decode is an error.
    pub fn from_msg(m: &OccupancyGrid) -> Result<Map> {
        let grid = cost_grid_from_msg(m).map_err(|e| anyhow::anyhow!("recorded map: {e}"))?;
        Ok(Map { stamp: crate::stamp::bag_time(&m.header), grid })
    }
}

/// The fused and stereo-only maps and the paths of one recording, read in one pass.
pub struct Navigation {
    pub fused: Vec<Map>,
    pub stereo_only: Vec<Map>,
    /// Each path's stamp (that of the map it was planned on) and points.
    pub paths: Vec<(Time, Vec<(f64, f64)>)>,
}

impl Navigation {
    pub fn read(recorded: &Path, fused_topic: &str, stereo_topic: &str, path_topic: &str) -> Result<Navigation> {
        let mut n = Navigation { fused: Vec::new(), stereo_only: Vec::new(), paths: Vec::new() };
        for m in BagReader::open(recorded)? {
            let m = m?;
            if m.topic == fused_topic {
                n.fused.push(Map::from_msg(&decode::<OccupancyGrid>(&m.data)?)?);
            } else if m.topic == stereo_topic {
                n.stereo_only.push(Map::from_msg(&decode::<OccupancyGrid>(&m.data)?)?);
            } else if m.topic == path_topic {
                let p: PathMsg = decode(&m.data)?;
                n.paths.push((
                    crate::stamp::bag_time(&p.header),
                    p.poses.iter().map(|q| (q.pose.position.x, q.pose.position.y)).collect(),
                ));
            }
        }
        Ok(n)
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct MapReport {
    pub maps: usize,
    /// Cells of raised things taller than the override height within reach.
    pub tall_cells: usize,
    /// ... of which the map saw (not unknown).
    pub tall_seen: usize,
    pub tall_lethal: f64,
    /// Tall-obstacle cells the fused map called free (cost 0): must be none.
    pub tall_free: usize,
    pub mud_seen: usize,
    pub mud_lethal: f64,
    pub mud_stereo_only_free: f64,
    /// Tall obstacles and mud together: the cells the robot must not enter, lethal in the map.
    pub obstacle_seen: usize,
    pub obstacle_lethal: f64,
    pub tall_grass_seen: usize,
    /// Tall grass the fused map does not call an obstacle (below LETHAL): the fused label.
    pub tall_grass_not_lethal: f64,
    /// Tall grass the robot may drive through after inflation (below INSCRIBED).
    pub tall_grass_passable: f64,
    pub tall_grass_stereo_only_lethal: f64,
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Tall,
    Mud,
    TallGrass,
}

/// The last cost each interesting truth cell had in a map while within `near_m` of the robot.
fn verdicts(maps: &[Map], cells: &[(f64, f64, Kind)], near_m: f64) -> Vec<Option<i8>> {
    let mut v = vec![None; cells.len()];
    for m in maps {
        let (cx, cy) = m.grid.centre();
        for (k, &(x, y, _)) in cells.iter().enumerate() {
            if (x - cx).hypot(y - cy) <= near_m {
                if let Some(c) = m.grid.at(x, y) {
                    v[k] = Some(c);
                }
            }
        }
    }
    v
}

/// Judges the fused and stereo-only maps of a replay.
pub fn map_error(nav: &Navigation, truth: &TruthMap, near_m: f64, override_height_m: f32) -> MapReport {
    let cells: Vec<(f64, f64, Kind)> = truth
        .cells()
        .filter_map(|(x, y, c, h)| {
            let raised = matches!(Class::ALL[c as usize], Class::Box | Class::Rock | Class::Post | Class::Bush);
            match Class::ALL[c as usize] {
                _ if raised && h > override_height_m => Some((x, y, Kind::Tall)),
                Class::Mud => Some((x, y, Kind::Mud)),
                Class::TallGrass => Some((x, y, Kind::TallGrass)),
                _ => None,
            }
        })
        .collect();
    let fused_maps = &nav.fused;
    let fused = verdicts(fused_maps, &cells, near_m);
    let stereo = verdicts(&nav.stereo_only, &cells, near_m);
    let mut r = MapReport { maps: fused_maps.len(), ..Default::default() };
    let (mut tall_lethal, mut mud_lethal, mut mud_sfree, mut grass_pass, mut grass_slethal, mut grass_ok) =
        (0, 0, 0, 0, 0, 0);
    let (mut mud_stereo_seen, mut grass_stereo_seen) = (0, 0);
    for (k, &(x, y, kind)) in cells.iter().enumerate() {
        let near = fused_maps.iter().any(|m| (x - m.grid.centre().0).hypot(y - m.grid.centre().1) <= near_m);
        if kind == Kind::Tall && near {
            r.tall_cells += 1;
        }
        if let Some(c) = fused[k].filter(|&c| c != UNKNOWN) {
            match kind {
                Kind::Tall => {
                    r.tall_seen += 1;
                    tall_lethal += (c == LETHAL) as usize;
                    r.tall_free += (c == FREE) as usize;
                }
                Kind::Mud => {
                    r.mud_seen += 1;
                    mud_lethal += (c == LETHAL) as usize;
                }
                Kind::TallGrass => {
                    r.tall_grass_seen += 1;
                    grass_pass += (c < INSCRIBED) as usize;
                    grass_ok += (c < LETHAL) as usize;
                }
            }
        }
        if let Some(c) = stereo[k].filter(|&c| c != UNKNOWN) {
            match kind {
                Kind::Mud => {
                    mud_stereo_seen += 1;
                    mud_sfree += (c == FREE) as usize;
                }
                Kind::TallGrass => {
                    grass_stereo_seen += 1;
                    grass_slethal += (c == LETHAL) as usize;
                }
                Kind::Tall => {}
            }
        }
    }
    let frac = |a: usize, b: usize| a as f64 / b.max(1) as f64;
    r.tall_lethal = frac(tall_lethal, r.tall_seen);
    r.mud_lethal = frac(mud_lethal, r.mud_seen);
    r.mud_stereo_only_free = frac(mud_sfree, mud_stereo_seen);
    r.obstacle_seen = r.tall_seen + r.mud_seen;
    r.obstacle_lethal = frac(tall_lethal + mud_lethal, r.obstacle_seen);
    r.tall_grass_passable = frac(grass_pass, r.tall_grass_seen);
    r.tall_grass_not_lethal = frac(grass_ok, r.tall_grass_seen);
    r.tall_grass_stereo_only_lethal = frac(grass_slethal, grass_stereo_seen);
    r
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct PathReport {
    pub paths: usize,
    /// Paths with at least two points (the planner found a way).
    pub planned: usize,
    pub reaching_goal: usize,
    /// Path points on a cell at or above INSCRIBED in the map the path was planned on, after
    /// the path's first passable point (before it, the robot is leaving cells it stands in).
    pub points_on_impassable: usize,
    /// Paths that start by leaving impassable cells.
    pub escapes: usize,
    /// Path points on a truth cell of a raised thing taller than the override height.
    pub points_on_tall_obstacles: usize,
    /// Mean over planned paths of the fraction of their points on the gravel path.
    pub gravel_fraction: f64,
    /// The same for paths planned, with the same planner and inflation, on the stereo-only map.
    pub stereo_only_gravel_fraction: f64,
    /// Distance from the last path's end to the goal [m].
    pub final_distance_to_goal_m: f64,
}

/// Judges the planner's paths: against the fused map each was planned on and against the truth;
/// and, for the paper's path-following scenario (§5.2.2), how much of them keeps to the gravel
/// path, compared with what the same planner does on the stereo-only map.
pub fn path_error(
    nav: &Navigation,
    truth: &TruthMap,
    goal: (f64, f64),
    inflation: &InflationParams,
    override_height_m: f32,
) -> PathReport {
    let fused: HashMap<Time, &Map> = nav.fused.iter().map(|m| (m.stamp, m)).collect();
    let stereo: HashMap<Time, &Map> = nav.stereo_only.iter().map(|m| (m.stamp, m)).collect();
    let mut r = PathReport::default();
    let (mut gravel, mut stereo_gravel, mut stereo_planned) = (0.0, 0.0, 0usize);
    let on_gravel = |pts: &[(f64, f64)]| {
        pts.iter().filter(|&&(x, y)| truth.class_at(x, y) == Some(Class::Gravel as u8)).count() as f64
            / pts.len().max(1) as f64
    };
    let tall_at = |x: f64, y: f64| {
        let g = truth.geometry;
        let (col, up) = ((x - g.origin_x_m) / g.resolution_m, (y - g.origin_y_m) / g.resolution_m);
        if col < 0.0 || up < 0.0 || col >= g.width as f64 || up >= g.height as f64 {
            return false;
        }
        let k = (g.height as usize - 1 - up as usize) * g.width as usize + col as usize;
        matches!(Class::ALL[truth.class[k] as usize], Class::Box | Class::Rock | Class::Post | Class::Bush)
            && truth.height_m[k] > override_height_m
    };
    let mut last_end = None;
    for (stamp, pts) in &nav.paths {
        r.paths += 1;
        if pts.len() < 2 {
            continue;
        }
        r.planned += 1;
        let end = *pts.last().unwrap();
        last_end = Some(end);
        if let Some(map) = fused.get(stamp) {
            r.reaching_goal +=
                ((end.0 - goal.0).hypot(end.1 - goal.1) <= map.grid.geometry.resolution_m * 1.5) as usize;
            let blocked = |&(x, y): &(f64, f64)| map.grid.at(x, y).is_some_and(|c| c >= INSCRIBED);
            let lead = pts.iter().take_while(|p| blocked(p)).count();
            r.escapes += (lead > 0) as usize;
            r.points_on_impassable += pts[lead..].iter().filter(|p| blocked(p)).count();
        }
        r.points_on_tall_obstacles += pts.iter().filter(|&&(x, y)| tall_at(x, y)).count();
        gravel += on_gravel(pts);
        if let Some(s) = stereo.get(stamp) {
            let costs = inflate(&s.grid.costs, &s.grid.geometry, inflation);
            if let Ok(sp) = plan(&costs, &s.grid.geometry, pts[0], goal, &PlannerParams::default()) {
                stereo_gravel += on_gravel(&sp.path);
                stereo_planned += 1;
            }
        }
    }
    r.gravel_fraction = gravel / r.planned.max(1) as f64;
    r.stereo_only_gravel_fraction = stereo_gravel / stereo_planned.max(1) as f64;
    r.final_distance_to_goal_m = last_end.map_or(f64::INFINITY, |e: (f64, f64)| (e.0 - goal.0).hypot(e.1 - goal.1));
    r
}
