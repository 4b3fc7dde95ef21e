#!/usr/bin/python3
"""A mission script's view of terrain_nav's move_base action, with Debian's actionlib.

  move_base_client.py preempt_and_cancel X Y
      sends a goal, then a second one (the first must end PREEMPTED), waits for feedback and
      for the motor to drive, cancels, and waits for the motor to stop;
  move_base_client.py reach X Y TIMEOUT_S
      sends a goal and waits for its result, noting the fastest command the motor gave.

It prints what it saw, one fact a line ("KEY value ..."), for the Rust test to judge; it
judges nothing itself beyond giving up (exit 3) when something never comes.
"""
import sys
import threading
import time

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import Twist
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from std_msgs.msg import String

STATE = {v: k for k, v in GoalStatus.__dict__.items() if k.isupper() and isinstance(v, int)}


class Motor:
    """The latest motor command and status, and the fastest command since `reset_max`."""

    def __init__(self):
        self.lock = threading.Lock()
        self.twist = None
        self.status = ""
        self.max_linear = 0.0
        self.commands = 0
        rospy.Subscriber("/terrain_motor/cmd_vel", Twist, self.on_twist)
        rospy.Subscriber("/terrain_motor/status", String, self.on_status)

    def on_twist(self, t):
        with self.lock:
            self.twist = t
            self.commands += 1
            self.max_linear = max(self.max_linear, t.linear.x)

    def on_status(self, s):
        with self.lock:
            self.status = s.data


def goal(x, y):
    g = MoveBaseGoal()
    g.target_pose.header.frame_id = "odom"
    g.target_pose.pose.position.x = x
    g.target_pose.pose.position.y = y
    g.target_pose.pose.orientation.w = 1.0
    return g


def poll(cond, timeout_s):
    """Whether cond() came true within timeout_s (checked every 50 ms; False at rospy shutdown)."""
    end = time.time() + timeout_s
    while time.time() < end and not rospy.is_shutdown():
        if cond():
            return True
        time.sleep(0.05)
    return False


def wait(what, cond, timeout_s):
    if poll(cond, timeout_s):
        return
    # Say which it was: the time ran out, or rospy shut down (then the wait ended at once).
    why = "rospy shut down" if rospy.is_shutdown() else "after %.0f s" % timeout_s
    print("GAVE_UP waiting for", what, "(%s)" % why, flush=True)
    sys.exit(3)


def wait_for_ros_time():
    """Wait, on the wall clock, until ROS time has started.

    Under use_sim_time ROS time is 0 until the first /clock, and actionlib's timeouts are in
    ROS time: a 30 s wait begun at 0 ends the moment the bag's clock (years past 0) arrives.
    """
    wait("the ROS clock (/clock under use_sim_time)", lambda: not rospy.get_rostime().is_zero(), 30)


def preempt_and_cancel(x, y):
    motor = Motor()
    client = actionlib.ActionClient("move_base", MoveBaseAction)
    if not client.wait_for_server(rospy.Duration(30)):
        print("GAVE_UP waiting for the server", flush=True)
        sys.exit(3)
    print("SERVER up", flush=True)
    feedback = []
    first = client.send_goal(goal(x, y))
    second = client.send_goal(goal(x, y), feedback_cb=lambda gh, fb: feedback.append(fb))
    wait("the first goal to end", lambda: first.get_goal_status() == GoalStatus.PREEMPTED, 20)
    print("FIRST", STATE[first.get_goal_status()], first.get_goal_status_text(), flush=True)
    wait("feedback", lambda: len(feedback) >= 2, 30)
    fb = feedback[-1]
    print("FEEDBACK", fb.base_position.header.frame_id, fb.base_position.pose.position.x, fb.base_position.pose.position.y, flush=True)
    # The status list carries the distance left once the planner has planned for this goal.
    wait("the distance left in the status", lambda: "left along the path" in second.get_goal_status_text() or "no safe path" in second.get_goal_status_text(), 20)
    print("SECOND_TEXT", second.get_goal_status_text(), flush=True)
    with motor.lock:
        motor.max_linear = 0.0
    wait("the motor to drive", lambda: motor.max_linear > 0.0, 30)
    print("DRIVING", motor.max_linear, flush=True)
    second.cancel()
    wait("the cancel", lambda: second.get_goal_status() in (GoalStatus.PREEMPTED, GoalStatus.RECALLED), 20)
    print("SECOND", STATE[second.get_goal_status()], second.get_goal_status_text(), flush=True)
    cancelled_at = time.time()
    with motor.lock:
        motor.commands = 0

    def stopped():
        with motor.lock:
            t = motor.twist
            return motor.commands > 0 and t.linear.x == 0.0 and t.angular.z == 0.0
    wait("the motor to stop", stopped, 20)
    print("STOPPED_AFTER_S", round(time.time() - cancelled_at, 2), flush=True)
    # The status of the tick that stopped comes on its own topic: messages on two topics keep no
    # order between them, so the zero twist may arrive before it. Its reason, once it says one
    # (printed either way: the test names the status it got).
    def says_stopped():
        with motor.lock:
            return "stopped" in motor.status

    poll(says_stopped, 5)
    with motor.lock:
        print("MOTOR_STATUS", motor.status, flush=True)


def reach(x, y, timeout_s):
    motor = Motor()
    client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
    if not client.wait_for_server(rospy.Duration(30)):
        print("GAVE_UP waiting for the server", flush=True)
        sys.exit(3)
    with motor.lock:
        motor.max_linear = 0.0
    feedback = []
    client.send_goal(goal(x, y), feedback_cb=lambda fb: feedback.append(fb))
    if not client.wait_for_result(rospy.Duration(timeout_s)):
        print("GAVE_UP waiting for the result", flush=True)
        sys.exit(3)
    print("RESULT", STATE[client.get_state()], client.get_goal_status_text(), flush=True)
    print("FEEDBACKS", len(feedback), flush=True)
    with motor.lock:
        print("MAX_LINEAR", motor.max_linear, flush=True)


def main():
    rospy.init_node("move_base_client", anonymous=True, disable_signals=True)
    wait_for_ros_time()
    mode, x, y = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    if mode == "preempt_and_cancel":
        preempt_and_cancel(x, y)
    elif mode == "reach":
        reach(x, y, float(sys.argv[4]))
    else:
        sys.exit("unknown mode " + mode)


if __name__ == "__main__":
    main()
