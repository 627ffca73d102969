"""The controller as Nav2's navigator (``planner-controller --ros2 rmw_zenoh --navigate``), driving
the simulator on ROS topics only, sent goals by the wire client of tests/ros2_action_client.py."""

from __future__ import annotations

import math
import threading
import time

import pytest
import zenoh

from planner_service.ros2.messages import T, decode, pose_stamped
from planner_service.service.client import PlannerClient
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, Processes, endpoint, free_port, wait_until
from tests.ros2_action_client import ActionClient, wire_key

pytestmark = pytest.mark.xdist_group("test_ros2_navigate")

NAVIGATE, FOLLOW = "nav2_msgs/action/NavigateToPose", "nav2_msgs/action/FollowPath"
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6
TWIST_HASH = "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"  # ROS2.md's table
ODOM_HASH = "3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"


class Robot:
    """What the test sees of the robot on ROS topics: every /cmd_vel with its arrival time, the last /odom."""

    def __init__(self, session):
        self.commands: list[tuple[float, float, float]] = []
        self.odom = None
        self._lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(wire_key("rmw_zenoh", "/cmd_vel", "geometry_msgs/msg/Twist", TWIST_HASH),
                                       self._on_cmd),
            session.declare_subscriber(wire_key("rmw_zenoh", "/odom", "nav_msgs/msg/Odometry", ODOM_HASH),
                                       lambda s: setattr(self, "odom", decode(s.payload.to_bytes(),
                                                                              "nav_msgs/msg/Odometry")))]

    def _on_cmd(self, sample) -> None:
        twist = decode(sample.payload.to_bytes(), "geometry_msgs/msg/Twist")
        with self._lock:
            self.commands.append((time.monotonic(), twist.linear.x, twist.angular.z))

    def commands_since(self, t: float) -> list[tuple[float, float, float]]:
        with self._lock:
            return [c for c in self.commands if c[0] >= t]

    def position(self) -> tuple[float, float]:
        p = self.odom.pose.pose.position
        return p.x, p.y

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


@pytest.fixture(scope="module")
def navigator():
    with Processes() as group:
        connect = endpoint(free_port())
        group.start("router", "--listen", connect)
        group.start("serve", "--mode", "client", "--connect", connect, "--workers", "1")
        group.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--mode", "client", "--connect",
                    connect, "--ros2", "rmw_zenoh", "--robot", "navsim", module="clients.sim")
        controller = group.add(Process("--map", "turtlebot3_world", "--mode", "client", "--connect", connect,
                                       "--ros2", "rmw_zenoh", "--navigate", "--robot", "unused", "--timeout", "60",
                                       module="clients.controller", ready="serving /navigate_to_pose"))
        with zenoh.open(make_config(mode="client", connect=[connect])) as session:
            robot = Robot(session)
            navigate = ActionClient(session, "rmw_zenoh", "/navigate_to_pose", NAVIGATE)
            follow = ActionClient(session, "rmw_zenoh", "/follow_path", FOLLOW)
            wait_until(lambda: robot.odom, 30, "the simulator's /odom")
            yield navigate, follow, robot, connect, controller
            for c in (navigate, follow, robot):
                c.close()


def nav_goal(x: float, y: float, yaw: float = 0.0, frame: str = "map"):
    return T[f"{NAVIGATE}_Goal"](pose=pose_stamped(x, y, yaw, frame=frame), behavior_tree="")


def test_navigate_to_pose_drives_to_the_goal_with_feedback(navigator):
    navigate, _, robot, _, _ = navigator
    goal_id, accepted = navigate.send_goal(nav_goal(0.5, -1.5))
    status, result = navigate.get_result(goal_id, timeout=60)
    assert accepted and status == SUCCEEDED and result.error_code == 0, result.error_msg
    assert math.dist(robot.position(), (0.5, -1.5)) <= 0.15
    feedback = [m.feedback for m in navigate.feedback.messages if bytes(m.goal_id.uuid) == goal_id]
    assert len(feedback) >= 5
    remaining = [f.distance_remaining for f in feedback]
    assert remaining[0] > 1.5 and remaining[-1] < 0.5 and feedback[-1].current_pose.header.frame_id == "map"
    assert feedback[-1].navigation_time.sec >= 1


def test_cancel_stops_the_robot_within_a_control_period_and_a_new_goal_preempts(navigator):
    navigate, _, robot, _, _ = navigator
    far, _ = navigate.send_goal(nav_goal(1.5, 1.5))
    navigate.feedback.wait_for(lambda m: bytes(m.goal_id.uuid) == far and m.feedback.navigation_time.sec >= 2, 30)
    near, accepted = navigate.send_goal(nav_goal(0.5, -0.5))  # preempts the far one
    status, result = navigate.get_result(far)
    assert accepted and status == ABORTED and "preempted" in result.error_msg
    navigate.feedback.wait_for(lambda m: bytes(m.goal_id.uuid) == near, 30)
    t0 = time.monotonic()
    response = navigate.cancel(near)
    assert response.return_code == 0
    assert navigate.get_result(near)[0] == CANCELED
    # Within one control period, in the controller's own ticks (a loaded machine stretches seconds):
    # at most the command already due when the cancel came, then zero.
    since = robot.commands_since(t0)
    first_zero = next(i for i, c in enumerate(since) if c[1] == c[2] == 0.0)
    assert first_zero <= 1, f"a zero command within one control period of the cancel: {since[:3]}"
    stop = since[first_zero]
    wait_until(lambda: robot.odom.twist.twist.linear.x == 0.0 or None, 5, "the simulator stopped")
    assert all(v == w == 0.0 for _, v, w in robot.commands_since(stop[0])), "nothing but zero after it"
    assert navigate.get_result(bytes(range(16)))[0] == 0, "an unknown goal id: status UNKNOWN"


def test_a_goal_it_cannot_plan_to_is_retried_as_nav2_recovers_then_aborted_with_the_planners_code(navigator):
    """As Nav2's default tree: a failed plan is tried again after a recovery (here: the robot held
    still), six times, each counted in the feedback; then the goal is aborted with the planner's
    code. A cancel during a recovery ends the goal at once."""
    from clients.ros2_navigator import RECOVERIES
    from planner_service.ros2.nav2_codes import TO_POSE_CODES

    navigate, _, robot, _, _ = navigator
    t0 = time.monotonic()
    in_a_pillar, accepted = navigate.send_goal(nav_goal(1.1, 0.0))
    status, result = navigate.get_result(in_a_pillar, timeout=60)
    assert accepted and status == ABORTED and result.error_code == TO_POSE_CODES.goal_occupied, result.error_msg
    counts = [m.feedback.number_of_recoveries for m in navigate.feedback.messages
              if bytes(m.goal_id.uuid) == in_a_pillar]
    assert counts == list(range(1, RECOVERIES + 1)), "each recovery once in the feedback, in order"
    assert all(v == w == 0.0 for _, v, w in robot.commands_since(t0)), "held still all along"
    again, _ = navigate.send_goal(nav_goal(1.1, 0.0))
    navigate.feedback.wait_for(lambda m: bytes(m.goal_id.uuid) == again, 30)
    assert navigate.cancel(again).return_code == 0
    assert navigate.get_result(again, timeout=5)[0] == CANCELED


def test_a_goal_in_another_frame_is_aborted_and_follow_path_drives_a_given_path(navigator):
    navigate, follow, robot, connect, _ = navigator
    goal_id, _ = navigate.send_goal(nav_goal(0.0, 0.0, frame="odom"))
    status, result = navigate.get_result(goal_id)
    assert status == ABORTED and result.error_code == 9002 and "frame 'odom'" in result.error_msg
    x, y = robot.position()
    q = robot.odom.pose.pose.orientation
    yaw = 2 * math.atan2(q.z, q.w)
    with PlannerClient(connect=[connect], timeout=20) as client:
        plan = client.plan("turtlebot3_world", (x, y, yaw), (-1.5, -1.5), robot_radius=0.0825)
    path = T["nav_msgs/msg/Path"](header=pose_stamped(0, 0, 0).header,
                                  poses=[pose_stamped(px, py, pyaw) for px, py, pyaw in plan.path.tolist()])
    goal_id, accepted = follow.send_goal(T[f"{FOLLOW}_Goal"](path=path, controller_id="", goal_checker_id="",
                                                             progress_checker_id=""))
    status, result = follow.get_result(goal_id, timeout=60)
    assert accepted and status == SUCCEEDED and result.error_code == 0, result.error_msg
    assert math.dist(robot.position(), (-1.5, -1.5)) <= 0.15
    assert any(bytes(m.goal_id.uuid) == goal_id and m.feedback.distance_to_goal > 0.5 for m in follow.feedback.messages)
