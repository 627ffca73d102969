"""The controller's planner over ROS 2 (``planner-controller --ros2 ... --ros-planner``): plans
come from Nav2's ``/compute_path_to_pose`` and paths are checked with ``/is_path_valid``, so the
controller needs nothing of ours but those two (our service's ROS face, or Nav2's planner server).

It answers the calls the controller makes of PlannerClient (plan, validate, instances,
wait_for_service) with what the actions say; a Nav2 error code comes back as our contract's code.
The request fields a ROS goal cannot carry (robot radius, motion, ...) are the planner server's own
settings (``serve --ros-request``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner_service.protocol.errors import ErrorCode
from planner_service.ros2.action_client import ActionClient
from planner_service.ros2.messages import T, path_message, pose_stamped
from planner_service.ros2.nav2_codes import TO_POSE_CODES
from planner_service.service.client import PlannerError

TO_POSE, IS_PATH_VALID = "nav2_msgs/action/ComputePathToPose", "nav2_msgs/srv/IsPathValid"
SUCCEEDED = 4
OUR_CODES = {TO_POSE_CODES.start_occupied: ErrorCode.START_INVALID, TO_POSE_CODES.start_outside_map:
             ErrorCode.START_INVALID, TO_POSE_CODES.goal_occupied: ErrorCode.GOAL_INVALID,
             TO_POSE_CODES.goal_outside_map: ErrorCode.GOAL_INVALID, TO_POSE_CODES.no_valid_path:
             ErrorCode.NO_SOLUTION, TO_POSE_CODES.timeout: ErrorCode.NO_SOLUTION,
             TO_POSE_CODES.invalid_planner: ErrorCode.UNKNOWN_PLANNER}


@dataclass
class RosPlan:
    """What the controller reads of a plan reply."""

    path: np.ndarray
    length: float
    planning_time: float
    waypoints: None = None  # a nav_msgs/Path says where, not how: no driving notes


@dataclass
class RosValidity:
    valid: bool
    first_invalid: int | None = None  # the first of IsPathValid's invalid_pose_indices (Humble has none)


class RosPlanner:
    def __init__(self, node, timeout: float):
        self.timeout, self.types = timeout, node.types
        self._asked, self._answers = -math.inf, False  # when the planner server was last asked, and whether it answered
        self.actions = ActionClient(node, "/compute_path_to_pose", TO_POSE)
        self.is_path_valid = node.client("/is_path_valid", IS_PATH_VALID)

    def plan(self, map_name: str, start, goal, planner: str = "", **_fields) -> RosPlan:
        goal_pose = pose_stamped(goal[0], goal[1], goal[2] if len(goal) > 2 else 0.0)
        if len(goal) == 2:  # no heading asked: the zero quaternion
            goal_pose.pose.orientation.w = 0.0
        request = T[f"{TO_POSE}_Goal"](goal=goal_pose, start=pose_stamped(*start), planner_id=planner or "",
                                       use_start=True)
        try:
            goal_id = self.actions.send_goal(request, timeout=2.0)
            if goal_id is None:
                raise PlannerError(ErrorCode.BUSY, "/compute_path_to_pose rejected the goal")
            status, result = self.actions.result(goal_id, timeout=self.timeout)
        except TimeoutError as e:
            raise PlannerError(ErrorCode.UNAVAILABLE, str(e)) from None
        except ValueError as e:  # refused, or an answer that does not decode
            raise PlannerError(ErrorCode.INTERNAL, str(e)) from None
        if status != SUCCEEDED or not result.path.poses:  # (Humble's result says no more than that)
            error = int(getattr(result, "error_code", 0))
            code = OUR_CODES.get(error, ErrorCode.NO_SOLUTION if error == 0 else ErrorCode.INTERNAL)
            failure = PlannerError(code, f"/compute_path_to_pose: status {status}, error {error}: "
                                         f"{getattr(result, 'error_msg', '')}")
            failure.nav2_code = error or None  # the navigator reports the planner's own code
            raise failure
        path = np.array([(p.pose.position.x, p.pose.position.y,
                          2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w)) for p in result.path.poses])
        path[:, 2] = np.remainder(path[:, 2] + math.pi, 2 * math.pi) - math.pi
        length = float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())
        return RosPlan(path, length, result.planning_time.sec + result.planning_time.nanosec * 1e-9)

    def validate(self, map_name: str, path, radius: float, unknown_is_free: bool) -> RosValidity:
        poses = np.asarray(path, float)
        if poses.shape[1] == 2:
            poses = np.column_stack([poses, np.zeros(len(poses))])
        request = self.types.message(f"{IS_PATH_VALID}_Request", path=path_message(poses.tolist()),
                                     consider_unknown_as_obstacle=not unknown_is_free, max_cost=254)
        try:
            response = self.is_path_valid.call(request, timeout=2.0)
            invalid = list(getattr(response, "invalid_pose_indices", []))
            return RosValidity(bool(response.is_valid), int(invalid[0]) if invalid else None)
        except TimeoutError as e:
            raise PlannerError(ErrorCode.UNAVAILABLE, str(e)) from None
        except ValueError as e:
            raise PlannerError(ErrorCode.INTERNAL, str(e)) from None

    def instances(self) -> list[str]:
        """The planner server, when it answers (a result request for no goal: status UNKNOWN);
        asked at most once a second (the controller asks at every control period)."""
        if time.monotonic() - self._asked > 1.0:  # a server that does not answer costs 0.5 s a second at most
            self._asked = time.monotonic()
            try:
                self.actions.result(bytes(16), timeout=0.5)
                self._answers = True
            except (TimeoutError, ValueError):
                self._answers = False
        return ["/compute_path_to_pose"] if self._answers else []

    def wait_for_service(self, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while True:
            self._asked = -math.inf  # ask now
            if self.instances():
                return
            if time.monotonic() > end:
                raise PlannerError(ErrorCode.UNAVAILABLE, f"/compute_path_to_pose did not answer in {timeout:g} s")

    def close(self) -> None:
        pass
