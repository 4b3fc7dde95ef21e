//! The `move_base` action's server side (actionlib's, for one goal at a time as move_base runs
//! it): [`ActionGoals`] keeps which goal is active and which have ended and how (pure);
//! [`MoveBaseServer`] publishes the status list, feedback and results on a [`Bus`]. The planner
//! node turns goals into targets and tells the server what happens to them.
//!
//! Semantics are actionlib's: a new goal preempts the active one; a cancel names one goal by
//! id, every goal stamped at or before a time, or (empty id, zero stamp) all of them; ended goals
//! stay in the status list for [`KEEP_ENDED_S`] so clients that poll late still see how theirs
//! ended.

use crate::report::publish_or_log;
use terrain_ros::bus::Level;
use terrain_ros::msgs::actionlib_msgs::{GoalID, GoalStatus, GoalStatusArray};
use terrain_ros::msgs::geometry_msgs::PoseStamped;
use terrain_ros::msgs::move_base_msgs::{MoveBaseActionFeedback, MoveBaseActionResult, MoveBaseFeedback};
use terrain_ros::msgs::std_msgs::Header;
use terrain_ros::{Bus, BusError, Publisher};

/// The action's topics, under its name (actionlib's five).
pub const TOPIC_ACTION_GOAL: &str = "move_base/goal";
pub const TOPIC_ACTION_CANCEL: &str = "move_base/cancel";
pub const TOPIC_ACTION_STATUS: &str = "move_base/status";
pub const TOPIC_ACTION_FEEDBACK: &str = "move_base/feedback";
pub const TOPIC_ACTION_RESULT: &str = "move_base/result";
/// How often the status list goes out even when nothing happens [s] (actionlib's clients take a
/// silent status topic for a server that is gone; 5 Hz as actionlib's servers).
pub const STATUS_PERIOD_S: f64 = 0.2;

/// How long an ended goal stays in the status list [s] (actionlib's default status_list_timeout).
pub const KEEP_ENDED_S: f64 = 5.0;

/// A goal the action accepted, while it runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveGoal {
    pub id: GoalID,
    /// Where it leads, in the odom frame [m].
    pub x: f64,
    pub y: f64,
}

/// How a goal ended: actionlib's terminal state and the text that says why.
#[derive(Debug, Clone, PartialEq)]
pub struct Ended {
    pub status: GoalStatus,
    /// When it ended [s, ROS time]: it leaves the status list [`KEEP_ENDED_S`] later.
    pub at_s: f64,
}

#[derive(Default)]
pub struct ActionGoals {
    active: Option<ActiveGoal>,
    ended: Vec<Ended>,
    issued: u64,
}

fn status(id: &GoalID, state: u8, text: &str) -> GoalStatus {
    GoalStatus { goal_id: id.clone(), status: state, text: text.into() }
}

impl ActionGoals {
    pub fn active(&self) -> Option<&ActiveGoal> {
        self.active.as_ref()
    }

    /// A goal id of the node's own for a goal sent without one (actionlib's clients always set
    /// one; a hand-made `rostopic pub` may not).
    pub fn fill_id(&mut self, mut id: GoalID, now: rosrust::Time) -> GoalID {
        if id.id.is_empty() {
            self.issued += 1;
            id.id = format!("/terrain_planner-{}-{}.{:09}", self.issued, now.sec, now.nsec);
        }
        if id.stamp.nanos() == 0 {
            id.stamp = now;
        }
        id
    }

    /// Accepts `goal`; the goal it replaces (if any) ends preempted. Returns that ending.
    pub fn accept(&mut self, goal: ActiveGoal, now_s: f64) -> Option<Ended> {
        let preempted = self.end(GoalStatus::PREEMPTED, &format!("preempted by goal {}", goal.id.id), now_s);
        self.active = Some(goal);
        preempted
    }

    /// Refuses a goal (its target cannot be used): it ends rejected without ever being active.
    pub fn reject(&mut self, id: GoalID, why: &str, now_s: f64) -> Ended {
        let e = Ended { status: status(&id, GoalStatus::REJECTED, why), at_s: now_s };
        self.ended.push(e.clone());
        e
    }

    /// Ends the active goal in `state` (SUCCEEDED, PREEMPTED, ABORTED) with `text`.
    pub fn end(&mut self, state: u8, text: &str, now_s: f64) -> Option<Ended> {
        let goal = self.active.take()?;
        let e = Ended { status: status(&goal.id, state, text), at_s: now_s };
        self.ended.push(e.clone());
        Some(e)
    }

    /// Whether `cancel` names the active goal, by actionlib's rules.
    pub fn cancels_active(&self, cancel: &GoalID) -> bool {
        let Some(goal) = &self.active else { return false };
        let all = cancel.id.is_empty() && cancel.stamp.nanos() == 0;
        let by_id = !cancel.id.is_empty() && cancel.id == goal.id.id;
        let by_time = cancel.stamp.nanos() != 0 && goal.id.stamp.nanos() <= cancel.stamp.nanos();
        all || by_id || by_time
    }

    /// The status list now: the active goal (ACTIVE, with `active_text`) and the goals that
    /// ended in the last [`KEEP_ENDED_S`] (older ones are forgotten here).
    pub fn status_array(&mut self, header: Header, active_text: &str) -> GoalStatusArray {
        let now_s = header.stamp.seconds();
        // A clock that went back (a bag played again) keeps nothing that seems to be from the future.
        self.ended.retain(|e| now_s - e.at_s <= KEEP_ENDED_S && e.at_s <= now_s + 1e-9);
        let mut status_list: Vec<GoalStatus> = self.ended.iter().map(|e| e.status.clone()).collect();
        if let Some(g) = &self.active {
            status_list.push(status(&g.id, GoalStatus::ACTIVE, active_text));
        }
        GoalStatusArray { header, status_list }
    }
}

/// The action's publishing side, over [`ActionGoals`].
pub struct MoveBaseServer {
    goals: ActionGoals,
    /// What the active goal's status says (distance left, or why the robot waits).
    text: String,
    status: Box<dyn Publisher<GoalStatusArray>>,
    feedback: Box<dyn Publisher<MoveBaseActionFeedback>>,
    result: Box<dyn Publisher<MoveBaseActionResult>>,
}

impl MoveBaseServer {
    pub fn new<B: Bus>(bus: &B) -> Result<Self, BusError> {
        Ok(MoveBaseServer {
            goals: ActionGoals::default(),
            text: String::new(),
            status: bus.publisher(TOPIC_ACTION_STATUS, 5, false)?,
            feedback: bus.publisher(TOPIC_ACTION_FEEDBACK, 5, false)?,
            result: bus.publisher(TOPIC_ACTION_RESULT, 5, false)?,
        })
    }

    pub fn active(&self) -> Option<&ActiveGoal> {
        self.goals.active()
    }

    /// The id a goal goes by (its own, or one of the server's for a goal sent without).
    pub fn goal_id<B: Bus>(&mut self, bus: &B, id: GoalID) -> GoalID {
        self.goals.fill_id(id, bus.now())
    }

    fn publish_result<B: Bus>(&self, bus: &B, ended: Ended) {
        let header = Header { stamp: bus.now(), ..Default::default() };
        publish_or_log(
            bus,
            self.result.as_ref(),
            MoveBaseActionResult { header, status: ended.status, ..Default::default() },
        );
    }

    /// The status list, now (also the heartbeat's).
    pub fn publish_status<B: Bus>(&mut self, bus: &B) {
        let msg = self.goals.status_array(Header { stamp: bus.now(), ..Default::default() }, &self.text);
        publish_or_log(bus, self.status.as_ref(), msg);
    }

    /// `goal` runs; the one it replaces ends preempted.
    pub fn accept<B: Bus>(&mut self, bus: &B, goal: ActiveGoal) {
        if let Some(e) = self.goals.accept(goal, bus.now().seconds()) {
            self.publish_result(bus, e);
        }
        self.text = "accepted: waiting for a map".into();
        self.publish_status(bus);
    }

    pub fn reject<B: Bus>(&mut self, bus: &B, id: GoalID, why: &str) {
        let e = self.goals.reject(id, why, bus.now().seconds());
        self.publish_result(bus, e);
        self.publish_status(bus);
    }

    /// The running goal (if any) ends preempted `by` a goal from elsewhere.
    pub fn preempt<B: Bus>(&mut self, bus: &B, by: &str) {
        if let Some(e) = self.goals.end(GoalStatus::PREEMPTED, &format!("preempted by {by}"), bus.now().seconds()) {
            self.publish_result(bus, e);
        }
    }

    /// Cancels the running goal if `cancel` names it (actionlib's rules); the goal it ended.
    pub fn cancel<B: Bus>(&mut self, bus: &B, cancel: &GoalID) -> Option<GoalID> {
        if !self.goals.cancels_active(cancel) {
            return None;
        }
        let e = self.goals.end(GoalStatus::PREEMPTED, "cancelled", bus.now().seconds())?;
        let id = e.status.goal_id.clone();
        self.publish_result(bus, e);
        self.publish_status(bus);
        Some(id)
    }

    /// A replan's news for the running goal: SUCCEEDED once the robot (its pose in odom, stamped
    /// as the map) is within `tolerance_m`, else feedback with that pose and, in the text, the
    /// path length left (`None`: no safe path now).
    pub fn progress<B: Bus>(&mut self, bus: &B, robot: &PoseStamped, left_m: Option<f64>, tolerance_m: f64) {
        let Some(goal) = self.goals.active().cloned() else { return };
        let at = &robot.pose.position;
        let off_m = (goal.x - at.x).hypot(goal.y - at.y);
        if off_m <= tolerance_m {
            if let Some(e) = self.goals.end(
                GoalStatus::SUCCEEDED,
                &format!("reached: {off_m:.2} m from the goal"),
                robot.header.stamp.seconds(),
            ) {
                bus.log(Level::Info, &format!("move_base goal {} reached", e.status.goal_id.id));
                self.publish_result(bus, e);
            }
            return self.publish_status(bus);
        }
        self.text = match left_m {
            Some(m) => format!("{m:.2} m left along the path"),
            None => format!("no safe path yet: {off_m:.2} m from the goal"),
        };
        let status = GoalStatus { goal_id: goal.id, status: GoalStatus::ACTIVE, text: self.text.clone() };
        let msg = MoveBaseActionFeedback {
            header: robot.header.clone(),
            status,
            feedback: MoveBaseFeedback { base_position: robot.clone() },
        };
        publish_or_log(bus, self.feedback.as_ref(), msg);
        // The status list says it too, at once rather than at the next heartbeat.
        self.publish_status(bus);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(name: &str, t: i64) -> GoalID {
        GoalID { id: name.into(), stamp: rosrust::Time::from_nanos(t * 1_000_000_000) }
    }

    fn goal(name: &str, t: i64) -> ActiveGoal {
        ActiveGoal { id: id(name, t), x: 1.0, y: 2.0 }
    }

    fn header(t: f64) -> Header {
        Header { stamp: rosrust::Time::from_nanos((t * 1e9) as i64), ..Default::default() }
    }

    #[test]
    fn a_new_goal_preempts_and_ended_goals_are_listed_for_a_while() {
        let mut g = ActionGoals::default();
        assert!(g.accept(goal("a", 1), 1.0).is_none());
        let pre = g.accept(goal("b", 2), 2.0).unwrap();
        assert_eq!(
            (pre.status.goal_id.id.as_str(), pre.status.status, pre.status.text.as_str()),
            ("a", GoalStatus::PREEMPTED, "preempted by goal b")
        );
        let s = g.status_array(header(3.0), "3.0 m left");
        let listed: Vec<(&str, u8)> = s.status_list.iter().map(|s| (s.goal_id.id.as_str(), s.status)).collect();
        assert_eq!(listed, [("a", GoalStatus::PREEMPTED), ("b", GoalStatus::ACTIVE)]);
        assert_eq!(s.status_list[1].text, "3.0 m left");
        g.end(GoalStatus::SUCCEEDED, "reached", 4.0).unwrap();
        assert!(g.active().is_none());
        assert!(g.end(GoalStatus::SUCCEEDED, "again", 4.0).is_none(), "nothing active to end");
        // a ended at 2 s: gone after 7 s; b (4 s) still listed.
        let s = g.status_array(header(8.0), "");
        assert_eq!(s.status_list.len(), 1);
        assert_eq!(s.status_list[0].status, GoalStatus::SUCCEEDED);
        assert!(g.status_array(header(10.0), "").status_list.is_empty());
    }

    #[test]
    fn cancels_follow_actionlibs_rules() {
        let mut g = ActionGoals::default();
        assert!(!g.cancels_active(&id("", 0)), "nothing to cancel");
        g.accept(goal("a", 5), 5.0);
        assert!(g.cancels_active(&id("", 0)), "empty id and zero stamp: all goals");
        assert!(g.cancels_active(&id("a", 0)));
        assert!(!g.cancels_active(&id("b", 0)));
        assert!(g.cancels_active(&id("", 5)), "stamped at or before");
        assert!(!g.cancels_active(&id("", 4)));
    }

    #[test]
    fn goals_without_an_id_get_one_and_rejections_are_listed() {
        let mut g = ActionGoals::default();
        let now = rosrust::Time::from_nanos(7_500_000_000);
        let a = g.fill_id(GoalID::default(), now);
        let b = g.fill_id(GoalID::default(), now);
        assert!(a.id.starts_with("/terrain_planner-1-7.5") && a.id != b.id, "{} {}", a.id, b.id);
        assert_eq!(a.stamp, now);
        assert_eq!(g.fill_id(id("mine", 3), now), id("mine", 3), "a client's id is kept");
        let r = g.reject(a, "goal rejected: its position is not finite", 7.5);
        assert_eq!(r.status.status, GoalStatus::REJECTED);
        assert!(g.active().is_none());
        assert_eq!(g.status_array(header(8.0), "").status_list, [r.status]);
    }
}
