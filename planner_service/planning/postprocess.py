"""After the solve: the path to answer with (exact before approximate, each candidate simplified,
the shortest kept), its waypoints, and the reply of PROTOCOL.md with the run's statistics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from ompl import base as ob

from planner_service.planning.checks import check_waypoint_count
from planner_service.planning.problem import Problem
from planner_service.planning.staged_solve import Solved
from planner_service.planning.termination import Convergence
from planner_service.planning.waypoint_notes import waypoint_notes
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import SIMPLIFY_MAX_TIME
from planner_service.protocol.replies import PlanReply, PlanStats, Waypoints

OMPL_REFUSALS = {ob.PlannerStatus.INVALID_START: (ErrorCode.START_INVALID, "start"),
                 ob.PlannerStatus.INVALID_GOAL: (ErrorCode.GOAL_INVALID, "goal")}
# BITstar's getPlannerData leaks its graph (and the space it holds) in OMPL 2.0.1's bindings:
# nanobind reports it at exit. Its tree size is not asked for.
PLANNER_DATA_LEAKS = {"BITstar"}


@dataclass
class PlanResult:
    """The reply of PROTOCOL.md (``reply``) plus what a picture or a benchmark wants."""

    reply: PlanReply
    tree_edges: np.ndarray | None = None  # (N, 2, 2) segments, when asked for
    time_to_target: float | None = None
    cost_trace: list[tuple[float, float]] | None = None  # (seconds, best raw length) when it improved


def finish(problem: Problem, solved: Solved, planning_time: float, started: float, why_no_path,
           want_tree: bool = False) -> PlanResult:
    """The result of a solve; ``why_no_path(found)`` words a no_solution (with whether the goal
    can be reached at all)."""
    p, req = problem, problem.request
    refused = OMPL_REFUSALS.get(solved.status)
    if refused is not None and not solved.found:  # our own checks passed it, OMPL did not: say what OMPL said
        code, what = refused
        raise PlanningError(code, f"OMPL's {p.config.ompl_class} found the {what} invalid ({solved.status.name})")
    if not solved.found:
        raise PlanningError(ErrorCode.NO_SOLUTION, why_no_path(
            f"no path found in {req.time_limit:g} s ({p.config.name}, {p.model.name} motion, "
            f"robot radius {req.robot_radius:g} m)"))
    exact = any(e for _, e in solved.found)
    candidates = [path for path, e in solved.found if e == exact]
    goal_distance = None
    if not exact:
        path = min(candidates, key=p.goal_distance)
        goal_distance = p.goal_distance(path)
        if not req.allow_approximate:
            raise PlanningError(ErrorCode.NO_SOLUTION, why_no_path(
                f"no path reaches the goal in {req.time_limit:g} s; the closest came {goal_distance:.3f} m from "
                "it (set allow_approximate to get that path)"))
        candidates = [path]
    raw_length = min(p.length(path) for path in candidates)
    reached_target = req.target_length is not None and raw_length <= req.target_length
    # The first paths to the goal that the hand-over shortened lead the candidates (solved.shortened)
    simplify_time = simplify(p, candidates, solved.shortened if exact else 0) if req.simplify else 0.0
    path = min(candidates, key=p.length)
    length = p.length(path)
    check_waypoint_count(req, length, "the path found")
    poses, curvature, direction = p.waypoints(path)
    notes = waypoint_notes(poses, curvature, direction, p.map.exact_clearance(req.unknown_is_free), req.robot_radius)
    reply = PlanReply(status="exact" if exact else "approximate", path=poses, length=round(length, 6),
                      planning_time=round(planning_time, 6), planner=p.config.ompl_class, motion=p.model.name,
                      map=p.map.name, stats=stats(p, solved, raw_length, simplify_time, started),
                      goal_distance=None if goal_distance is None else round(goal_distance, 6), seed=req.seed,
                      cost=round(length + req.clearance.shortfall_cost(poses, notes.clearance), 6),
                      stopped=solved.stopped, cusps=notes.cusps, clearance_margin=round(p.margin, 4),
                      waypoints=Waypoints(clearance=notes.clearance.round(4), curvature=notes.curvature.round(4),
                                          direction=notes.direction))
    return PlanResult(reply, tree(p) if want_tree and solved.planner is not None else None,
                      planning_time if reached_target else None,
                      solved.trace)


def simplify(problem: Problem, candidates: list, shortened: int = 0) -> float:
    """Shortcut and smooth each candidate but the first ``shortened`` (first paths the hand-over's
    simplifier finished on: once more gains them 0-1%, for 10-30 ms with Reeds-Shepp motion),
    replacing it in the list; the time taken. A candidate less than the convergence rule's 0.5%
    shorter than the shortest of those is left as it is too: the optimiser's path, regrown along
    the copy handed over, gains 0.1-0.3% from it, for 20 ms with Reeds-Shepp motion (the classic
    query with the default clearance, in process: 111 -> 84 ms, 4.574 -> 4.595 m at the median)."""
    t0 = time.perf_counter()
    limit = min(SIMPLIFY_MAX_TIME, max(0.05, 0.5 * problem.request.time_limit))
    worth_it_below = (1.0 - Convergence.by) * min((problem.length(path) for path in candidates[:shortened]),
                                                  default=math.inf)
    for i in range(shortened, len(candidates)):
        if problem.length(candidates[i]) < worth_it_below:
            candidates[i] = problem.simplified(candidates[i], limit)
    return time.perf_counter() - t0


def stats(problem: Problem, solved: Solved, raw_length: float, simplify_time: float, started: float) -> PlanStats:
    planner = solved.planner
    tree_size = None
    if planner is not None and problem.config.ompl_class not in PLANNER_DATA_LEAKS:
        data = ob.PlannerData(problem.si)
        problem.ss.getPlannerData(data)
        tree_size = data.numVertices()
    return PlanStats(validity_checks=problem.validator.point_checks + problem.checker.state_checks,
                     motion_checks=problem.validator.motion_checks, tree_size=tree_size,
                     raw_length=round(raw_length, 6), simplify_time=round(simplify_time, 6),
                     iterations=planner.numIterations() if hasattr(planner, "numIterations") else None,
                     first_solution_time=None if solved.first_solution_time is None
                     else round(solved.first_solution_time, 6), first_path_by=solved.first_path_by,
                     compute_time=round(time.perf_counter() - started, 6))


def tree(problem: Problem) -> np.ndarray:
    """The planner's graph as (N, 2, 2) segments, for a picture."""
    data = ob.PlannerData(problem.si)
    problem.ss.getPlannerData(data)
    xy = [problem.model.xy(data.getVertex(i).getState()) for i in range(data.numVertices())]
    segments = [(xy[i], xy[j]) for i in range(data.numVertices()) for j in data.getEdges(i)]
    return np.array(segments).reshape(-1, 2, 2)
