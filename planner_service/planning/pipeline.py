"""One plan request, start to finish: checks -> problem -> staged solve -> post-processing.

``plan(request, maps)`` is the library's entry point: it knows nothing of zenoh or the command line
and raises ``PlanningError`` (with a contract code) for anything that cannot be served. Its stages
each have a module: ``checks`` (cheap, before any planning), ``problem`` (the OMPL objects),
``staged_solve`` (first path, hand-over, optimiser), ``termination`` (when to stop) and
``postprocess`` (the path, its waypoints, the reply).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np

from planner_service.planning import seeding
from planner_service.planning.checks import check_request, cut_off
from planner_service.planning.clearance_margin import COARSE_STEPS, SLOW_TRIAL, clearance_margin, margin_steps
from planner_service.planning.maps import OccupancyMap
from planner_service.planning.motion import normalize_angle
from planner_service.planning.postprocess import PlanResult, finish
from planner_service.planning.problem import Problem
from planner_service.planning.staged_solve import Solved, StagedSolve
from planner_service.planning.waypoint_notes import waypoint_notes
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import SIMPLIFY_MAX_TIME
from planner_service.protocol.replies import PlanReply, PlanStats, Waypoints
from planner_service.protocol.requests import PlanRequest

__all__ = ["SIMPLIFY_MAX_TIME", "PlanResult", "Planning", "check_request", "plan"]


def plan(request: PlanRequest, maps: Mapping[str, OccupancyMap], *, want_tree: bool = False,
         in_this_process: bool = False, trace: bool = False) -> PlanResult:
    """Plan one request on one of ``maps``; see PROTOCOL.md for the request and the reply.

    A seeded request runs in a fresh process when OMPL was already used in this one (OMPL takes
    its seed only before its first use in a process), unless ``in_this_process`` forbids it. The
    request is checked once in the process that plans (and, for a fresh process, once before it
    is started, so that a bad request costs no fork).
    """
    occupancy_map = maps.get(request.map)
    if occupancy_map is None:
        known = ", ".join(sorted(maps)) or "none"
        raise PlanningError(ErrorCode.UNKNOWN_MAP, f"no map named {request.map!r} (loaded: {known})")
    check_request(request, occupancy_map)
    if request.seed is not None and not seeding.seed_this_process(request.seed):
        if in_this_process:
            raise PlanningError(ErrorCode.INTERNAL, "a seeded request reached a process that already planned")
        return seeding.in_fresh_process(_plan_checked, request, occupancy_map, want_tree, trace)
    return Planning(request, occupancy_map).run(want_tree, trace)


def _plan_checked(request: PlanRequest, occupancy_map: OccupancyMap, want_tree: bool, trace: bool) -> PlanResult:
    """In a fresh process: seed OMPL, then plan a request already checked."""
    if not seeding.seed_this_process(request.seed):
        raise PlanningError(ErrorCode.INTERNAL, "a fresh planning process was already seeded")
    return Planning(request, occupancy_map).run(want_tree, trace)


# Of the time limit, for planning with a clearance margin: a robot that turns in place can always
# take a route the margin leaves open; a car may not turn round in it, and then the rest of the
# time must find its path (measured on the mazes with Dubins motion: with 0.6 of the time, the
# narrow maze was solved 5 times in 10; with 0.4, 7 and 9 times in two runs).
MARGIN_SHARE = {False: 0.8, True: 0.4}  # by whether the motion has a heading


class Planning:
    """One checked request: the problem, solved in stages, post-processed."""

    problem_class = Problem  # how the problem is made (a benchmark may make it another way)

    def __init__(self, request: PlanRequest, occupancy_map: OccupancyMap):
        self.request, self.map = request, occupancy_map
        self.problem = self.problem_class(request, occupancy_map)
        self.margins_tried: list[float] = []  # [m] the clearance margins planned with first, if any

    def run(self, want_tree: bool = False, trace: bool = False) -> PlanResult:
        """``trace`` records the best raw length over time (one Python call per iteration)."""
        req, p = self.request, self.problem
        if self._start_is_at_goal():
            return self._already_there()
        started = time.perf_counter()
        why = None if req.allow_approximate else cut_off(req, p.field)
        if why:  # one lookup in the map's pieces of free space: no planner could find a path
            raise PlanningError(ErrorCode.NO_SOLUTION, f"no path: {why}")
        seeding.mark_used()
        t0 = time.perf_counter()  # the time limit counts the margin's search too
        if req.previous_path:  # still valid (for the robot's own disc) to the goal: the answer, no margin sought
            solved = StagedSolve(p.set_up(), t0, trace).answer_by_previous_path()
            if solved is not None:
                return finish(p, solved, time.perf_counter() - t0, started, self._why_no_path, want_tree)
        full = clearance_margin(req, p.field)
        margins = list(margin_steps(full))
        # The margins' plans have their share of the time from here, not from t0: however long the
        # margin's search took (a loaded machine, a cold map), the first gets its share, so a seeded
        # plan that its time limit does not cut is the same plan (up to the request's time limit).
        window = min(time.perf_counter() - t0 + MARGIN_SHARE[p.model.has_heading] * req.time_limit, req.time_limit)
        solved = None
        while margins and time.perf_counter() - t0 < window:
            margin = margins.pop(0)
            self.margins_tried.append(margin)
            solved, expansions = self._solve_with_margin(margin, t0, window, trace)
            if solved is not None:
                break
            if expansions > SLOW_TRIAL:  # each next tenth might search as long: the coarse steps from here
                margins = [m for m in margins if m in margin_steps(full, COARSE_STEPS)]
        if solved is None:  # no margin asked for, or it left no path: the robot's own disc
            solved = StagedSolve(p.set_up(), t0, trace).run()  # to the request's own time limit
        return finish(self.problem, solved, time.perf_counter() - t0, started, self._why_no_path, want_tree)

    def _solve_with_margin(self, margin: float, t0: float, window: float, trace: bool) -> tuple[Solved | None, int]:
        """The disc ``margin`` larger, until ``window`` seconds after t0; None when that finds no
        exact path (a car-like robot that cannot turn round with the margin, in a tight maze): a
        smaller margin may, and else the rest of the time plans for the robot's own disc, the
        problem made already. With the expansions of the trial's Hybrid-A* search (0 without one)."""
        req = self.request
        within = req.model_copy(update={"time_limit": window})
        with_margin = self.problem_class(within, self.map, margin).set_up()
        staged = StagedSolve(with_margin, t0, trace, trial=True)
        solved = staged.run()
        expansions = staged.lattice.expansions if staged.lattice is not None else 0
        if not any(exact for _, exact in solved.found):
            return None, expansions
        self.problem = with_margin
        return solved, expansions

    def _why_no_path(self, found: str) -> str:
        """``found`` (what the planner ended with), and whether the goal can be reached at all."""
        why = cut_off(self.request, self.problem.field)
        if why:
            return f"{found}: {why}"
        if self.margins_tried:
            share = MARGIN_SHARE[self.problem.model.has_heading]
            margins = ", ".join(f"{m:.3f}" for m in self.margins_tried)
            found += (f" (first keeping a clearance margin of {margins} m for up to "
                      f"{share * self.request.time_limit:g} s, then without it)")
        turns = "" if self.problem.model.name == "holonomic" else " for a robot that turns in place"
        return f"{found}; the goal is reachable through free space{turns}: give the planner more time, or try " \
               "another planner"

    def _start_is_at_goal(self) -> bool:
        req = self.request
        near = math.dist(req.start[:2], req.goal[:2]) <= req.goal_tolerance
        aligned = req.goal_yaw is None or abs(normalize_angle(req.start[2] - req.goal_yaw)) <= req.goal_yaw_tolerance
        return near and aligned

    def _already_there(self) -> PlanResult:
        """The start meets the goal: the path is the start alone (no maneuver on the spot, which
        a car-like model would otherwise make of a heading that differs by a hair)."""
        req, p = self.request, self.problem
        pose = np.array([[req.start[0], req.start[1], normalize_angle(req.start[2])]])
        notes = waypoint_notes(pose, np.zeros(1), np.ones(1, int), p.map.exact_clearance(req.unknown_is_free),
                               req.robot_radius)
        reply = PlanReply(status="exact", path=pose, length=0.0, planning_time=0.0, planner=p.config.ompl_class,
                          motion=p.model.name, map=p.map.name, seed=req.seed, cost=0.0, stopped="at_goal", cusps=[],
                          clearance_margin=0.0,
                          waypoints=Waypoints(clearance=notes.clearance.round(4), curvature=notes.curvature,
                                              direction=notes.direction),
                          stats=PlanStats(validity_checks=1, motion_checks=0, tree_size=1, raw_length=0.0,
                                          simplify_time=0.0, compute_time=0.0))
        return PlanResult(reply, np.zeros((0, 2, 2)), 0.0 if req.target_length is not None else None)
