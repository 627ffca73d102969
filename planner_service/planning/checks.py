"""The checks a request passes before any planning: names, tolerances, sizes, start and goal.

Each is cheap (a lookup in the clearance field at most) and raises ``PlanningError`` with the code
and a message that names what is wrong. The service runs them before a request takes a worker;
the pipeline runs them once in the process that plans.
"""

from __future__ import annotations

import math

from planner_service.planning.maps import OccupancyMap
from planner_service.planning.motion import check_motion_name
from planner_service.planning.planners import planner_config
from planner_service.planning.reachability import same_free_region
from planner_service.protocol.errors import ErrorCode, PlanningError, invalid_request
from planner_service.protocol.limits import GOAL_TOLERANCE_MAP_FRACTION, MAX_WAYPOINTS
from planner_service.protocol.requests import PlanRequest


def check_request(request: PlanRequest, occupancy_map: OccupancyMap) -> None:
    """The checks that need no planning (planner and motion names, tolerances, start, goal)."""
    check_motion_name(request.motion)
    planner_config(request.planner, request.motion)
    check_tolerance(request, occupancy_map)
    check_waypoint_count(request, math.dist(request.start[:2], request.goal[:2]), "the straight line to the goal")
    field = occupancy_map.clearance(request.unknown_is_free)
    for what, (x, y), code in (("start", request.start[:2], ErrorCode.START_INVALID),
                               ("goal", request.goal[:2], ErrorCode.GOAL_INVALID)):
        check_endpoint(field, occupancy_map.name, request, what, x, y, code)


def check_tolerance(request: PlanRequest, occupancy_map: OccupancyMap) -> None:
    """A goal tolerance as big as the map makes every path "reach" the goal: bound it by the map."""
    xmin, ymin, xmax, ymax = occupancy_map.bounds
    largest = GOAL_TOLERANCE_MAP_FRACTION * math.hypot(xmax - xmin, ymax - ymin)
    if request.goal_tolerance > largest:
        raise invalid_request(f"goal_tolerance {request.goal_tolerance:g} m is more than "
                              f"{GOAL_TOLERANCE_MAP_FRACTION:g} x the diagonal of map {occupancy_map.name!r} "
                              f"({largest:.3g} m)")


def check_waypoint_count(request: PlanRequest, length: float, what: str) -> None:
    """A reply holds at most MAX_WAYPOINTS waypoints: refuse before building more."""
    count = length / request.waypoint_spacing
    if count > MAX_WAYPOINTS:
        raise invalid_request(f"{what} ({length:.4g} m) at waypoint_spacing {request.waypoint_spacing:g} m needs "
                              f"{count:.3g} waypoints, more than the {MAX_WAYPOINTS} a reply may hold; "
                              "use a larger waypoint_spacing")


def check_endpoint(field, map_name: str, request: PlanRequest, what: str, x: float, y: float,
                   code: ErrorCode) -> None:
    """A start or goal must be inside the map and clear of obstacles."""
    if not field.is_inside(x, y):
        xmin, ymin, xmax, ymax = field.map_bounds
        raise PlanningError(code, f"{what} ({x:g}, {y:g}) is outside map {map_name!r} "
                                  f"(x in [{xmin:g}, {xmax:g}), y in [{ymin:g}, {ymax:g}))")
    c = field.at(x, y)
    if c <= request.robot_radius:
        raise PlanningError(code, f"{what} ({x:g}, {y:g}) is in collision on map {map_name!r}: "
                                  f"clearance {c:.3f} m, robot radius {request.robot_radius:g} m"
                                  + (" (unknown cells count as obstacles unless unknown_is_free)"
                                     if not request.unknown_is_free else ""))


def cut_off(request: PlanRequest, field) -> str | None:
    """Why no path can exist, when the goal's piece of free space is not the start's."""
    if same_free_region(field, request.robot_radius, request.start[:2], request.goal[:2]):
        return None
    return "the goal's region is cut off from the start (no free corridor wide enough for the " \
           f"robot{'' if request.unknown_is_free else '; unknown cells count as obstacles'})"
