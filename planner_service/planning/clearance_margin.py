"""How far from obstacles a path keeps (the request's ``clearance``; by default 0.15 m).

The path is planned for a disc ``margin`` larger than the robot: the margin is the preferred
clearance where the widest route from start to goal leaves room for it, and nine tenths (PLAY) of
what that route leaves where it is narrower (a door). So every point of the path keeps at least
0.9 x min(preferred, the widest route's bottleneck) from obstacles, and the path is the shortest
(by the same planners, at the same speed) that does. Where a car-like robot cannot turn round with
that margin, smaller ones are tried (STEPS), then none (pipeline.py). A margin instead of a cost:
OMPL's optimisers call an objective written in Python tens of thousands of times a second, and such
a cost (length plus the shortfall of clearance along the path) converged neither in time nor away
from the walls (measured on the classic query: docs/benchmarks.md, "Keeping away from walls",
where ``bench --suite --clearance`` measures this margin).

The request's ``weight`` prices the shortfall: the cost of a path is its length plus ``weight`` x
the integral of how far it falls short of the preferred clearance
(requests.ClearanceRequest.shortfall_cost). The margin is kept when the way round with it costs no
more than the shortest way, both estimated on the grid corridor pulled taut; else the path is the
shortest. So ``weight`` says how much longer a path may get to keep away from walls: a metre of
shortfall of 0.1 m is worth ``weight`` x 0.1 m of length. 0 asks for no margin at all.

The widest route's bottleneck comes from the pieces of the clearance field's free space
(reachability.py): the largest m for which start and goal lie in one piece at radius r + m,
bisected to TOLERANCE; a route wide enough for the preferred clearance costs one lookup. The
start and the goal are on that route, so a start or goal near a wall limits the margin of the
whole path to its own room (a robot that must keep the margin everywhere cannot start there).
"""

from __future__ import annotations

import math

import numpy as np

from planner_service.planning.clearance import ClearanceField
from planner_service.planning.field_cache import FieldCache
from planner_service.planning.guidance import Corridor, find_corridor
from planner_service.planning.reachability import label_free_regions, same_free_region
from planner_service.protocol.requests import PlanRequest

PLAY = 0.9  # of the bottleneck's room taken as margin: the rest leaves the planner room to pass
# The margins tried in turn, as shares of the first: where a car-like robot cannot turn round with
# one (Hybrid-A*'s search ends without a path: staged_solve.py, "trial"), a smaller margin still
# keeps it off the walls, before the robot's own disc is planned for. A tenth less at a time: the
# car keeps as much as it can turn with (the maze and the forest all of it, the narrow maze 0.9,
# where the full margin's trial ends after about 100 expansions; halving kept 0.5 in all; before
# 2026-12-18 the guide's grid closed the maze's and the forest's passages for the full margin,
# guidance.route_grid, and the car kept 0.7 and 0.6). A trial that searched longer than SLOW_TRIAL
# expansions before it ended leaves the tenths for COARSE_STEPS: each would take as long (a count,
# not a time, so that a seeded plan does not depend on the machine).
STEPS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.25)
COARSE_STEPS = (0.5, 0.25)
SLOW_TRIAL = 250  # Hybrid-A* expansions (10-25 ms)
TOLERANCE = 0.002  # [m]
# The margin's labellings (about 20 ms each on turtlebot3_world) in caches of their own, so that
# they do not push out the robot-radius labels every request's cut_off check reads: the last
# preferred clearance asked for (requests repeat it), and the bisection's last step.
PREFERRED = FieldCache(label_free_regions, size=1)
BISECTION = FieldCache(label_free_regions, size=1)


def clearance_margin(request: PlanRequest, field: ClearanceField) -> float:
    """The margin [m] to plan with beyond the robot's radius: the widest route's (route_margin),
    when it is worth its length at the request's weight (worth_its_length), else 0."""
    margin = route_margin(request, field)
    return margin if margin > 0.0 and worth_its_length(request, field, margin) else 0.0


def route_margin(request: PlanRequest, field: ClearanceField) -> float:
    """The largest margin [m] the widest route from start to goal allows, up to the preferred
    clearance (0 when the request asks for none)."""
    if not request.clearance.kept:
        return 0.0
    preferred = request.clearance.preferred
    start, goal, radius = request.start[:2], request.goal[:2], request.robot_radius

    def connected(margin: float, cache: FieldCache = BISECTION) -> bool:
        return same_free_region(field, radius + margin, start, goal, cache)

    if connected(preferred / PLAY, PREFERRED):
        return preferred
    lo, hi = 0.0, preferred / PLAY
    if not connected(lo):
        return 0.0  # no route at all: the planner says why
    while hi - lo > TOLERANCE:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if connected(mid) else (lo, mid)
    return PLAY * lo


def worth_its_length(request: PlanRequest, field: ClearanceField, margin: float) -> bool:
    """Whether the way round with ``margin`` costs no more than the shortest way, by the request's
    cost (length plus weight x the clearance shortfall), both estimated on the grid corridor
    pulled taut (guidance.py) for the disc with each margin (the largest of the full margin and
    COARSE_STEPS with a corridor: each is a coarse grid of its own to build; a car's trials may
    give less). The shortest way is the grid's shortest route, wherever it passes. The taut lines
    run through the coarse grid's cells, cautious by up to a cell (or, where route_grid takes its
    second grid, through cells the disc fits only part of): they estimate, they do not bound."""
    start, goal, radius = request.start[:2], request.goal[:2], request.robot_radius
    shortest = find_corridor(field, radius, start, goal, smoothing=request.turning_radius, room=False)
    if shortest is None:
        return True  # no estimate: the trials decide
    for step in margin_steps(margin, (1.0,) + COARSE_STEPS):
        kept = find_corridor(field, radius + step, start, goal, smoothing=request.turning_radius)
        if kept is not None:
            return estimated_cost(request, field, kept, step) <= estimated_cost(request, field, shortest)
    return True


def estimated_cost(request: PlanRequest, field: ClearanceField, corridor: Corridor, margin: float = 0.0) -> float:
    """The request's cost of the corridor's taut line (its clearance read every field cell, and at
    least ``margin``: a path planned with it keeps that much, where the taut line cuts a corner or
    runs through a coarse cell the disc fits only part of, guidance.route_grid)."""
    points = densified(corridor.taut, field.resolution)
    clearance = np.maximum(field.at_many(points[:, 0], points[:, 1]) - request.robot_radius, margin)
    return corridor.length + request.clearance.shortfall_cost(points, clearance)


def densified(polyline: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline's points and, on each segment, points at most ``spacing`` apart."""
    pieces = [polyline[:1]]
    for a, b in zip(polyline[:-1], polyline[1:]):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        pieces.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(pieces)


def margin_steps(margin: float, steps: tuple[float, ...] = STEPS) -> tuple[float, ...]:
    """The margins [m] to try in turn (none without one)."""
    return tuple(round(step * margin, 6) for step in steps) if margin > 0.0 else ()
