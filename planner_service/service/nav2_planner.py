"""Nav2's planner server interface on the ROS 2 face (ROS2.md, PROTOCOL.md's "Nav2" table).

- action ``/compute_path_to_pose`` (nav2_msgs/action/ComputePathToPose): a path from ``start``
  (with ``use_start``) or from the robot's pose in ``/tf`` (``map -> base_footprint``, as Nav2's
  planner server does) to ``goal``; ``planner_id`` is one of our planner names, ``""`` or
  ``"GridBased"`` (Nav2's default id) meaning the service default;
- action ``/compute_path_through_poses``: one path through ``goals`` in order, leg by leg;
- service ``/is_path_valid``: is each pose of a path clear for the robot's disc?

Every goal is accepted, as Nav2's server accepts them, and a goal it cannot serve is aborted with
Nav2's error code and our contract's message in ``error_msg``. A cancel stops the goal's planning
job at once (its worker is replaced, so it serves the next job without waiting for the solve).
Poses in another frame than ``map`` are transformed with ``/tf`` when the transform is known, and
are a TF_ERROR otherwise.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from planner_service.protocol.errors import PlanningError
from planner_service.protocol.replies import PlanReply
from planner_service.protocol.requests import DEFAULT_ROBOT_RADIUS, parse_plan_request
from planner_service.ros2.actions import ActionServer, Goal
from planner_service.ros2.messages import T, path_message, planar_pose, yaw_of
from planner_service.ros2.nav2_codes import THROUGH_POSES_CODES, TO_POSE_CODES, Codes, nav2_code
from planner_service.ros2.path_cdr import path_cdr, plan_result_response_cdr
from planner_service.ros2.tf import TransformBuffer

log = logging.getLogger("planner_service.ros2")

TO_POSE = "nav2_msgs/action/ComputePathToPose"
THROUGH_POSES = "nav2_msgs/action/ComputePathThroughPoses"
IS_PATH_VALID = "nav2_msgs/srv/IsPathValid"
FRAME, ROBOT_FRAME = "map", "base_footprint"
ROS_CLIENT = "ros2"  # the client name every ROS caller shares (fair_queue.py)
DEFAULT_PLANNER_IDS = ("", "GridBased")

# Nav2's costmap scale for is_path_valid's max_cost: 254 on an obstacle, 253 within the robot's
# radius of one, then the inflation layer's decay 252 exp(-k (d - r)) out to the inflation radius
# (TurtleBot3's nav2_params.yaml: k = 3.0, 0.55 m). A pose at 253 or more is in collision for a
# round robot, so it is invalid whatever max_cost says.
LETHAL, INSCRIBED = 254, 253
COST_SCALING_FACTOR, INFLATION_RADIUS = 3.0, 0.55


class Refusal(Exception):
    """A goal that cannot be served: its Nav2 error code and message."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code, self.message = code, message


def nav2_cost(distance: np.ndarray, robot_radius: float) -> np.ndarray:
    """Nav2's costmap cost of a robot centred ``distance`` from the nearest obstacle."""
    decay = np.floor(252 * np.exp(-COST_SCALING_FACTOR * (distance - robot_radius)))
    cost = np.where(distance <= INFLATION_RADIUS, decay, 0)
    cost = np.where(distance <= robot_radius, INSCRIBED, cost)
    return np.where(distance <= 0, LETHAL, cost).astype(np.int64)


class Nav2Planner:
    def __init__(self, face):
        self.face, self.service = face, face.service
        self.tf = TransformBuffer(face.node)
        self.to_pose = ActionServer(face.node, "/compute_path_to_pose", TO_POSE, self._to_pose)
        self.through_poses = ActionServer(face.node, "/compute_path_through_poses", THROUGH_POSES,
                                          self._through_poses)
        face.node.serve("/is_path_valid", IS_PATH_VALID, self._is_path_valid)

    # ---------------------------------------------------------------- the two actions

    def _to_pose(self, goal: Goal) -> None:
        self._plan_legs(goal, TO_POSE, TO_POSE_CODES, [goal.request.goal])

    def _through_poses(self, goal: Goal) -> None:
        if len(_poses(goal.request.goals)) == 0:
            return self._abort(goal, THROUGH_POSES, THROUGH_POSES_CODES.no_viapoints_given,
                               "goals is empty: give at least one pose to pass through")
        self._plan_legs(goal, THROUGH_POSES, THROUGH_POSES_CODES, _poses(goal.request.goals))

    def _plan_legs(self, goal: Goal, action: str, codes: Codes, targets: list) -> None:
        """Plan start -> targets[0] -> targets[1] ..., one job at a time; the goal ends with the
        joined path, or with the first leg's failure."""
        t0 = time.perf_counter()
        try:
            start = self._start(goal.request, codes)
            names = [f"goals[{i}]" for i in range(len(targets))] if len(targets) > 1 else ["goal"]
            points = [self._in_map(t, name, codes, codes.goal_outside_map) for t, name in zip(targets, names)]
        except Refusal as e:
            return self._abort(goal, action, e.code, e.message)
        planner = self._planner(goal.request.planner_id)
        path: list[list[float]] = []

        def failed(body: dict, error: PlanningError) -> None:
            code = nav2_code(error, codes, self._inside(body["start"]), self._inside(body["goal"]))
            self._abort(goal, action, code, f"{error.code.value}: {error.message}")

        def leg(i: int, leg_start) -> None:
            x, y, yaw = points[i]
            body = {**self.face.request_fields, "map": self.face.map_name, "start": list(leg_start),
                    "goal": [x, y] if yaw is None else [x, y, yaw]}
            if planner is not None:
                body["planner"] = planner
            try:
                job = self.service.submit_plan(parse_plan_request(body), ROS_CLIENT,
                                               lambda result: finished(i, body, result))
            except PlanningError as e:
                return failed(body, e)
            goal.on_cancel = lambda: self.service.cancel(job)
            if goal.cancel_requested:  # canceled before on_cancel was set: stop the job now
                self.service.cancel(job)

        def finished(i: int, body: dict, result) -> None:
            try:
                next_leg(i, body, result)
            except Exception as e:  # noqa: BLE001 - a bug here must still end the goal, not leave it running
                log.exception("%s: goal %s failed", action, goal.goal_id.hex()[:8])
                self._abort(goal, action, codes.unknown, f"internal: {type(e).__name__}: {e}")

        def next_leg(i: int, body: dict, result) -> None:
            if goal.cancel_requested:
                return goal.canceled(self._result(action))
            if isinstance(result, PlanningError):
                return failed(body, result)
            waypoints = PlanReply.from_json(result).path.tolist()
            path.extend(waypoints[1:] if path else waypoints)
            if i + 1 < len(points):
                return leg(i + 1, path[-1])
            written = PathResult(path, time.perf_counter() - t0, has_error_fields=self._has_error_fields(action))
            goal.succeed(written)
            self.face.plan_publisher.publish(written.path_cdr())

        if goal.cancel_requested:
            return goal.canceled(self._result(action))
        leg(0, start)

    def _start(self, request, codes: Codes) -> tuple[float, float, float]:
        if request.use_start:
            x, y, yaw = self._in_map(request.start, "start", codes, codes.start_outside_map)
            return x, y, 0.0 if yaw is None else yaw
        pose = self.tf.lookup(FRAME, ROBOT_FRAME)
        if pose is None:
            raise Refusal(codes.tf_error, f"use_start is false and there is no fresh transform {FRAME} -> "
                                          f"{ROBOT_FRAME} on /tf to start from")
        return pose

    def _in_map(self, stamped, what: str, codes: Codes, bad_pose_code: int) -> tuple[float, float, float | None]:
        """(x, y, yaw or None) of a PoseStamped in the map frame."""
        p = stamped.pose
        yaw = yaw_of(p.orientation)
        values = planar_pose(p.position, p.orientation) if yaw is not None else \
            planar_pose(p.position, T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        if values is None:
            raise Refusal(bad_pose_code, f"{what} is not a finite pose")
        frame = stamped.header.frame_id
        moved = self.tf.transform(values, frame, FRAME)
        if moved is None:
            raise Refusal(codes.tf_error, f"{what} is in frame {frame!r} and there is no transform {FRAME} -> "
                                          f"{frame!r} on /tf")
        return moved[0], moved[1], (moved[2] if yaw is not None else None)

    def _planner(self, planner_id: str) -> str | None:
        return None if planner_id in DEFAULT_PLANNER_IDS else planner_id

    def _inside(self, point) -> bool:
        try:
            xmin, ymin, xmax, ymax = self.service.maps.info(self.face.map_name).bounds
        except PlanningError:
            return False
        return xmin <= point[0] <= xmax and ymin <= point[1] <= ymax

    def _has_error_fields(self, action: str) -> bool:
        return "error_code" in self.face.node.types.fields(f"{action}_Result")  # not on Humble

    def _result(self, action: str, path=None, seconds: float = 0.0, code: int = 0, message: str = ""):
        whole = math.floor(seconds)
        return self.face.node.types.message(  # Humble's results have no error_code, no error_msg
            f"{action}_Result", path=path if path is not None else path_message([], FRAME),
            planning_time=T["builtin_interfaces/msg/Duration"](sec=whole, nanosec=int((seconds - whole) * 1e9)),
            error_code=code, error_msg=message)

    def _abort(self, goal: Goal, action: str, code: int, message: str) -> None:
        log.info("%s -> aborted, error %d: %s", action.rsplit("/", 1)[-1], code, message)
        goal.abort(self._result(action, code=code, message=message))

    # ---------------------------------------------------------------- is_path_valid

    def _is_path_valid(self, request, reply) -> None:
        """As Nav2's planner server: the poses from the one nearest the robot (when /tf places it)
        on, each in collision for the robot's disc or, where the release has ``max_cost`` (Kilted),
        at that cost or more, is invalid; all of them are listed. Unknown cells count as obstacles
        only with ``consider_unknown_as_obstacle`` (Kilted's; false before, as in Nav2)."""
        poses = [self._in_map_or_none(p) for p in request.path.poses]
        response = T[f"{IS_PATH_VALID}_Response"]
        if not poses:
            return reply(response(is_valid=False, invalid_pose_indices=np.zeros(0, np.int32)))
        unknown_is_free = not getattr(request, "consider_unknown_as_obstacle", False)
        max_cost = int(getattr(request, "max_cost", LETHAL))
        radius = float(self.face.request_fields.get("robot_radius", DEFAULT_ROBOT_RADIUS))
        try:
            handle, shared = self.service.store.acquire(self.face.map_name, unknown_is_free)
        except PlanningError as e:
            log.info("is_path_valid -> not valid: %s", e.message)
            return reply(response(is_valid=False, invalid_pose_indices=np.arange(len(poses), dtype=np.int32)))
        try:
            field = shared.clearance(unknown_is_free)
            xy = np.array([p[:2] if p is not None else (math.nan, math.nan) for p in poses])
            inside = np.array([p is not None and field.is_inside(p[0], p[1]) for p in poses])
            distance = np.full(len(poses), -1.0)  # outside the map, or not a pose: lethal
            distance[inside] = field.at_many(xy[inside, 0], xy[inside, 1])
        finally:
            self.service.store.release(handle)
        cost = nav2_cost(distance, radius)
        bad = (cost >= INSCRIBED) | (cost >= max_cost)
        bad[:self._nearest_to_robot(xy)] = False  # passed already: it may have become occupied since
        invalid = np.flatnonzero(bad).astype(np.int32)
        reply(response(is_valid=invalid.size == 0, invalid_pose_indices=invalid))

    def _nearest_to_robot(self, xy: np.ndarray) -> int:
        robot = self.tf.lookup(FRAME, ROBOT_FRAME)
        if robot is None:
            return 0
        d = np.hypot(xy[:, 0] - robot[0], xy[:, 1] - robot[1])
        return int(np.nanargmin(d)) if np.isfinite(d).any() else 0

    def _in_map_or_none(self, stamped):
        try:
            return self._in_map(stamped, "pose", TO_POSE_CODES, TO_POSE_CODES.unknown)
        except Refusal:
            return None


class PathResult:
    """A planning goal's result, written straight to CDR (path_cdr.py): for a path of hundreds of
    poses, building rosbags' messages and serialising them cost about 1 ms a reply."""

    def __init__(self, waypoints: list, planning_time: float, has_error_fields: bool):
        self.waypoints, self.planning_time, self.has_error_fields = waypoints, planning_time, has_error_fields
        now = time.time_ns()
        self.sec, self.nanosec = now // 1_000_000_000, now % 1_000_000_000

    def response_cdr(self, status: int) -> bytes:
        error = (0, "") if self.has_error_fields else (None, None)
        return plan_result_response_cdr(status, self.waypoints, FRAME, self.sec, self.nanosec, self.planning_time,
                                        *error)

    def path_cdr(self) -> bytes:
        return path_cdr(self.waypoints, FRAME, self.sec, self.nanosec)


def _poses(goals) -> list:
    """ComputePathThroughPoses' goals: a PoseStamped[] (Humble, Jazzy) or a nav_msgs/Goals (Kilted)."""
    return list(goals.goals if hasattr(goals, "goals") else goals)
