//! The one place for cost values and their `nav_msgs/OccupancyGrid` encoding.
//!
//! terrain_nav follows costmap_2d's conventions so `move_base` can consume its maps:
//! 0 is free, 1..=98 are graded costs, 99 is inscribed (the robot's footprint would touch an
//! obstacle), 100 is lethal, and -1 is unknown.

/// Free space.
pub const FREE: i8 = 0;
/// The robot centred here would overlap an obstacle (costmap_2d's INSCRIBED_INFLATED_OBSTACLE).
pub const INSCRIBED: i8 = 99;
/// An obstacle.
pub const LETHAL: i8 = 100;
/// Nothing is known about the cell.
pub const UNKNOWN: i8 = -1;

/// Whether `c` is a value an `OccupancyGrid` cell may hold under these conventions: unknown, or
/// 0..=100. Others (-128..-2, 101..127) are not costs: a planner must refuse them rather than
/// read -128 as "cheaper than free" (it once made A* loop on negative step costs).
pub fn is_cost(c: i8) -> bool {
    c == UNKNOWN || (FREE..=LETHAL).contains(&c)
}

/// In a per-pixel cost image (`mono8`, the classifier's `~cost`), a pixel with no cost: the
/// classifier abstained. Other pixels hold 0..=100 on the scale above.
pub const NO_COST_PIXEL: u8 = 255;

/// In a per-pixel cost image, a pixel like nothing the model was taught: the cost map gives it
/// its `~untaught_cost` (cautious by default), never the cost of a class it merely resembles.
pub const UNTAUGHT_COST_PIXEL: u8 = 254;
