//! From a path to skid-steer commands: pure pursuit on a lookahead point, with speed and
//! turn-rate limits; a skid-steer base turns on the spot when the path lies well to its side.
//! It stops — and says why — when there is no safe path or its inputs are stale.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    pub max_speed_mps: f64,
    pub max_turn_rate_radps: f64,
    /// Pure-pursuit lookahead along the path [m].
    pub lookahead_m: f64,
    /// Heading error beyond which the robot turns on the spot [rad].
    pub turn_in_place_rad: f64,
    /// Inputs older than this stop the robot [s].
    pub stale_after_s: f64,
    /// Distance at which the goal counts as reached [m].
    pub goal_tolerance_m: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            max_speed_mps: 0.5,
            max_turn_rate_radps: 1.0,
            lookahead_m: 1.0,
            turn_in_place_rad: 1.0,
            stale_after_s: 1.0,
            goal_tolerance_m: 0.3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    NoPath,
    StaleInputs {
        age_s: f64,
    },
    GoalReached,
    /// An input has never arrived (its name).
    Waiting(&'static str),
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::NoPath => write!(f, "stopped: no safe path to the goal"),
            StopReason::StaleInputs { age_s } => write!(f, "stopped: inputs are {age_s:.1} s old"),
            StopReason::GoalReached => write!(f, "stopped: goal reached"),
            StopReason::Waiting(what) => write!(f, "stopped: no {what} yet"),
        }
    }
}

/// Linear speed [m/s] and turn rate [rad/s, counter-clockwise], or a stop with its reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveCommand {
    pub linear_mps: f64,
    pub angular_radps: f64,
    pub stopped: Option<StopReason>,
}

impl DriveCommand {
    pub fn stop(reason: StopReason) -> Self {
        DriveCommand { linear_mps: 0.0, angular_radps: 0.0, stopped: Some(reason) }
    }
}

/// The command for a robot at (x, y) facing `yaw` [rad] in odom, following `path`, whose inputs
/// are `input_age_s` old.
pub fn command(
    pose: (f64, f64, f64),
    path: Option<&[(f64, f64)]>,
    goal: (f64, f64),
    input_age_s: f64,
    p: &DriveParams,
) -> DriveCommand {
    if input_age_s.is_nan() || input_age_s > p.stale_after_s {
        return DriveCommand::stop(StopReason::StaleInputs { age_s: input_age_s });
    }
    let (x, y, yaw) = pose;
    if (goal.0 - x).hypot(goal.1 - y) <= p.goal_tolerance_m {
        return DriveCommand::stop(StopReason::GoalReached);
    }
    let Some(path) = path.filter(|p| p.len() >= 2) else { return DriveCommand::stop(StopReason::NoPath) };
    // The first path point at least `lookahead` away, else the path's end.
    let target = path.iter().find(|(px, py)| (px - x).hypot(py - y) >= p.lookahead_m).unwrap_or(path.last().unwrap());
    let bearing = (target.1 - y).atan2(target.0 - x);
    let err = (bearing - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let angular = (2.0 * err).clamp(-p.max_turn_rate_radps, p.max_turn_rate_radps);
    let linear = if err.abs() > p.turn_in_place_rad { 0.0 } else { p.max_speed_mps * err.cos().max(0.0) };
    DriveCommand { linear_mps: linear, angular_radps: angular, stopped: None }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_turns_and_stops() {
        let p = DriveParams::default();
        let straight: Vec<(f64, f64)> = (0..30).map(|i| (i as f64 * 0.1, 0.0)).collect();
        let c = command((0.0, 0.0, 0.0), Some(&straight), (3.0, 0.0), 0.1, &p);
        assert_eq!((c.linear_mps, c.angular_radps, c.stopped), (0.5, 0.0, None));
        // Path to the left: turns left; behind: turns on the spot.
        let left: Vec<(f64, f64)> = (0..30).map(|i| (0.0, i as f64 * 0.1)).collect();
        let c = command((0.0, 0.0, 0.0), Some(&left), (0.0, 3.0), 0.1, &p);
        assert_eq!(c.linear_mps, 0.0, "90 deg off: turn in place");
        assert_eq!(c.angular_radps, p.max_turn_rate_radps);
        assert_eq!(command((0.0, 0.0, 0.0), None, (3.0, 0.0), 0.1, &p).stopped, Some(StopReason::NoPath));
        assert_eq!(
            command((0.0, 0.0, 0.0), Some(&straight), (3.0, 0.0), 5.0, &p).stopped,
            Some(StopReason::StaleInputs { age_s: 5.0 })
        );
        assert_eq!(
            command((0.0, 0.0, 0.0), Some(&straight), (3.0, 0.0), f64::NAN, &p)
                .stopped
                .map(|r| matches!(r, StopReason::StaleInputs { .. })),
            Some(true)
        );
        assert_eq!(
            command((2.9, 0.0, 0.0), Some(&straight), (3.0, 0.0), 0.1, &p).stopped,
            Some(StopReason::GoalReached)
        );
        assert_eq!(StopReason::NoPath.to_string(), "stopped: no safe path to the goal");
    }
}
