//! The planner's parameters: declared once (default, unit, range, doc) and read once at
//! start-up.

use terrain_map::geo::GeoDatum;
use terrain_map::planner::PlannerParams;
use terrain_ros::params::Params;

#[derive(Debug, Clone, PartialEq)]
pub struct PlannerNodeParams {
    pub odom_frame: String,
    pub base_frame: String,
    pub planner: PlannerParams,
    pub lookahead_m: f64,
    pub gps_datum: Option<GeoDatum>,
    /// A `move_base` action goal succeeds with the robot this close to it [m].
    pub goal_tolerance_m: f64,
}

impl PlannerNodeParams {
    pub fn read(p: &mut Params) -> Self {
        let d = PlannerParams::default();
        let unknown = p.i64(
            "unknown_cost",
            d.unknown_cost.map_or(-1, |c| c as i64),
            "cost assumed for unknown cells; -1: never enter them [0..98]",
            (-1, 98),
        );
        let datum = p.string("gps_datum", "", "LAT,LON[,YAW_DEG] of odom's origin (yaw: odom x from east, counter-clockwise); empty: GPS goals are refused");
        let gps_datum = match datum.trim() {
            "" => None,
            s => match GeoDatum::parse(s) {
                Ok(d) => Some(d),
                Err(e) => {
                    p.invalid(format!("~gps_datum {s:?}: {e}"));
                    None
                }
            },
        };
        PlannerNodeParams {
            odom_frame: p.string("odom_frame", "odom", "the cost map's frame; goals are converted to it"),
            base_frame: p.string("base_frame", "base_link", "the robot's frame: where paths start"),
            planner: PlannerParams {
                cost_weight: p.f64("cost_weight", d.cost_weight, "extra path cost per metre through cost-100 cells, relative to free ground", (0.0, 1000.0)),
                unknown_cost: (unknown >= 0).then_some(unknown as i8),
            },
            lookahead_m: p.f64("lookahead_m", 1.0, "the drive direction points at the path this far ahead [m]", (0.05, 20.0)),
            gps_datum,
            goal_tolerance_m: p.f64("goal_tolerance_m", terrain_map::pure_pursuit::DriveParams::default().goal_tolerance_m, "a move_base action goal succeeds with the robot this close (the motor stops at its own ~goal_tolerance_m: set both alike) [m]", (0.01, 10.0)),
        }
    }
}
