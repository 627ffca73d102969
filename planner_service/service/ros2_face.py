"""The service's ROS 2 face (``serve --ros2``, ../shared/ROS2.md): ``/map`` in, the
``/planner/get_plan`` service, Nav2's planner server interface (nav2_planner.py), ``/plan`` out.
The JSON keys keep serving beside it.

An OccupancyGrid on /map installs as the map named ``map_name``, exactly like an upload. A GetPlan
plans on that map with the request's defaults (the goal's orientation as its heading unless it is
the zero quaternion; ``tolerance`` as the goal tolerance, 0 meaning the default); a request the
service cannot serve (a start in a wall, an unknown frame, no path) is answered with an empty
plan and the reason is logged.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field

from planner_service.protocol.errors import PlanningError
from planner_service.protocol.replies import PlanReply
from planner_service.protocol.requests import parse_plan_request
from planner_service.ros2.messages import GET_PLAN, T, occupancy_grid_to_map, path_message, yaw_of
from planner_service.ros2.node import Node
from planner_service.ros2.path_cdr import path_cdr
from planner_service.ros2.wire import Wire
from planner_service.service.nav2_planner import ROS_CLIENT, Nav2Planner

log = logging.getLogger("planner_service.ros2")
FRAME = "map"


@dataclass(frozen=True)
class RosFaceSettings:
    wire: Wire
    map_name: str = "map"  # the map each /map message replaces
    request_fields: dict = field(default_factory=dict)  # plan request fields every GetPlan adds (--ros-request)
    node_name: str = "planner_service"


def ros_request_fields(text: str | None) -> dict:
    """``serve --ros-request``: a JSON object of plan request fields, checked now on a sample
    request; ValueError saying what is wrong."""
    if not text:
        return {}
    try:
        fields = json.loads(text)
        if not isinstance(fields, dict) or {"map", "start", "goal"} & set(fields):
            raise ValueError("give a JSON object of request fields other than map, start and goal")
        parse_plan_request({"map": "m", "start": [0, 0, 0], "goal": [1, 1], **fields})
    except (ValueError, PlanningError) as e:
        raise ValueError(f"--ros-request: {getattr(e, 'message', e)}") from None
    return fields


class RosFace:
    def __init__(self, service, settings: RosFaceSettings):
        self.service, self.settings = service, settings
        self.wire, self.map_name, self.node_name = settings.wire, settings.map_name, settings.node_name
        self.request_fields = dict(settings.request_fields)
        self.node: Node | None = None
        self.plan_publisher = None
        self.maps_installed = 0

    def start(self) -> None:
        self.node = Node(self.service.session, self.wire, self.node_name)
        self.plan_publisher = self.node.publisher("/plan", "nav_msgs/msg/Path")
        self.node.subscribe("/map", "nav_msgs/msg/OccupancyGrid", self.on_map, transient_local=True)
        self.node.serve("/planner/get_plan", GET_PLAN, self.on_get_plan)
        self.nav2 = Nav2Planner(self)
        log.info("ROS 2 face up (%s, domain %d, namespace %r): /map -> map %r, service /planner/get_plan, "
                 "Nav2's /compute_path_to_pose, /compute_path_through_poses and /is_path_valid, /plan",
                 self.wire.mode, self.wire.domain, self.wire.namespace or "/", self.map_name)

    def stop(self) -> None:
        if self.node is not None:
            self.node.close()

    def on_map(self, grid) -> None:
        try:
            self.service.install_map(occupancy_grid_to_map(grid, self.map_name), "received on /map")
            self.maps_installed += 1
        except PlanningError as e:
            self.node.warn_once(self.wire.name("/map"), e.message)

    def on_get_plan(self, request, reply) -> None:
        def empty(reason: str) -> None:
            log.info("GetPlan -> empty plan: %s", reason)
            reply(T["nav_msgs/srv/GetPlan_Response"](plan=path_message([], FRAME)))

        try:
            plan_request = parse_plan_request(self._plan_request(request))
        except PlanningError as e:
            return empty(e.message)

        def done(result) -> None:
            if isinstance(result, PlanningError):
                return empty(f"{result.code.value}: {result.message}")
            now = time.time_ns()
            path = path_cdr(PlanReply.from_json(result).path, FRAME, now // 1_000_000_000, now % 1_000_000_000)
            reply(path)  # GetPlan's response is its path alone: the same bytes
            self.plan_publisher.publish(path)

        try:
            self.service.submit_plan(plan_request, ROS_CLIENT, done)
        except PlanningError as e:
            empty(f"{e.code.value}: {e.message}")

    def _plan_request(self, request) -> dict:
        for what, stamped in (("start", request.start), ("goal", request.goal)):
            frame = stamped.header.frame_id
            if frame not in (FRAME, ""):
                raise PlanningError("invalid_request", f"{what} is in frame {frame!r}; GetPlan takes frame "
                                                       f"{FRAME!r}")
        start, goal = request.start.pose, request.goal.pose
        start_yaw = yaw_of(start.orientation)
        goal_yaw = yaw_of(goal.orientation)
        body = {**self.request_fields, "map": self.map_name,
                "start": [float(start.position.x), float(start.position.y), start_yaw or 0.0],
                "goal": [float(goal.position.x), float(goal.position.y)] + ([goal_yaw] if goal_yaw is not None else [])}
        if request.tolerance > 0:
            body["goal_tolerance"] = float(request.tolerance)
        return body
