"""The command-line flags that make a plan request (``plan``, ``bench`` and ``query plan`` share them)."""

from __future__ import annotations

import argparse

from planner_service.protocol.requests import (
    DEFAULT_CLEARANCE_WEIGHT,
    DEFAULT_GOAL_TOLERANCE,
    DEFAULT_MOTION,
    DEFAULT_PLANNER,
    DEFAULT_PREFERRED_CLEARANCE,
    DEFAULT_ROBOT_RADIUS,
    DEFAULT_TIME_LIMIT,
    DEFAULT_TURNING_RADIUS,
    DEFAULT_WAYPOINT_SPACING,
    MOTIONS,
)


def add_request_flags(p: argparse.ArgumentParser, *, single_planner: bool = True, required: bool = True) -> None:
    """The flags that make a plan request (shared by ``plan``, ``bench`` and ``query plan``)."""
    p.add_argument("--map", required=required, help="map name (in --maps) or path of a map YAML file")
    p.add_argument("--start", required=required, nargs=3, type=float, metavar=("X", "Y", "YAW"))
    p.add_argument("--goal", required=required, nargs="+", type=float, metavar="X Y [YAW]",
                   help="goal position, and heading if it matters")
    if single_planner:
        add_planner_flag(p)
    p.add_argument("--motion", default=DEFAULT_MOTION, help=f"{', '.join(MOTIONS)} (default: {DEFAULT_MOTION})")
    p.add_argument("--turning-radius", type=float, default=DEFAULT_TURNING_RADIUS)
    p.add_argument("--robot-radius", type=float, default=DEFAULT_ROBOT_RADIUS)
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT)
    p.add_argument("--target-length", type=float)
    p.add_argument("--goal-tolerance", type=float, default=DEFAULT_GOAL_TOLERANCE)
    p.add_argument("--max-iterations", type=int)
    p.add_argument("--no-simplify", dest="simplify", action="store_false")
    p.add_argument("--spacing", type=float, default=DEFAULT_WAYPOINT_SPACING, help="max distance between waypoints [m]")
    p.add_argument("--unknown-is-free", action="store_true")
    p.add_argument("--allow-approximate", action="store_true")
    add_clearance_flag(p)


def add_clearance_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--clearance", type=float, metavar="METRES",
                   help="keep this far from obstacles where the route has room (request field clearance.preferred; "
                        f"default {DEFAULT_PREFERRED_CLEARANCE} m, 0: the shortest path)")
    p.add_argument("--clearance-weight", type=float, metavar="W",
                   help="the price of falling short of it in the reply's cost (clearance.weight, 1/m; "
                        f"default {DEFAULT_CLEARANCE_WEIGHT}, 0: the shortest path)")


def clearance_fields(preferred: float | None, weight: float | None = None) -> dict:
    """A plan request's clearance field for ``--clearance`` and ``--clearance-weight`` (none, the
    defaults, without either)."""
    given = {key: value for key, value in (("preferred", preferred), ("weight", weight)) if value is not None}
    return {"clearance": given} if given else {}


def add_planner_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--planner", default=DEFAULT_PLANNER,
                   help=f"rrt, rrtstar, {DEFAULT_PLANNER} (the default, guided), informed_rrtstar_unguided, "
                        "or an OMPL class name")


def request_from_args(args: argparse.Namespace, map_name: str, **override) -> dict:
    if len(args.goal) not in (2, 3):
        raise ValueError("--goal takes X Y or X Y YAW")
    request = {
        "map": map_name, "start": list(args.start), "goal": list(args.goal), "motion": args.motion,
        "turning_radius": args.turning_radius, "robot_radius": args.robot_radius,
        "time_limit": args.time_limit, "goal_tolerance": args.goal_tolerance,
        "simplify": args.simplify, "waypoint_spacing": args.spacing,
        "unknown_is_free": args.unknown_is_free, "allow_approximate": args.allow_approximate,
    }
    for key in ("planner", "target_length", "max_iterations", "seed"):
        if getattr(args, key, None) is not None:
            request[key] = getattr(args, key)
    request.update(clearance_fields(getattr(args, "clearance", None), getattr(args, "clearance_weight", None)))
    request.update(override)
    return request
