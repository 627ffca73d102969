"""One plan request, start to finish: map -> clearance -> validity -> motion model -> planner -> path.

``plan(request, maps)`` is the library's entry point: it knows nothing of zenoh or the command line
and raises ``PlanningError`` (with a contract code) for anything that cannot be served.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from planner_service.planning import seeding
from planner_service.planning.goals import PoseGoal
from planner_service.planning.guidance import GuidedSampler, find_corridor
from planner_service.planning.maps import OccupancyMap
from planner_service.planning.motion import check_motion_name, make_motion_model, normalize_angle
from planner_service.planning.planners import planner_config
from planner_service.planning.reachability import same_free_region
from planner_service.planning.validity import ArcMotionValidator, ValidityChecker
from planner_service.protocol.errors import ErrorCode, PlanningError, invalid_request
from planner_service.protocol.limits import GOAL_TOLERANCE_MAP_FRACTION, MAX_WAYPOINTS
from planner_service.protocol.requests import PlanRequest

SIMPLIFY_MAX_TIME = 0.5
# A guided planner draws from the goal with this probability, and of those draws this share are
# guide samples (the rest are the goal's own states): about 40% of all samples follow the corridor.
GUIDE_GOAL_BIAS = 0.5
GUIDE_SHARE = 0.9
# The first path is handed to the optimiser as poses this far apart, or farther so that there are
# at most this many: on a long path, handing it over would otherwise take most of the budget.
HAND_OVER_SPACING = 0.25
HAND_OVER_POSES = 60
HAND_OVER_SIMPLIFY = 0.05  # of the time limit, to shorten the first path before it is handed over
OMPL_REFUSALS = {ob.PlannerStatus.INVALID_START: (ErrorCode.START_INVALID, "start"),
                 ob.PlannerStatus.INVALID_GOAL: (ErrorCode.GOAL_INVALID, "goal")}


@dataclass
class PlanResult:
    """The reply of PROTOCOL.md (``reply``) plus what a picture or a benchmark wants."""

    reply: dict
    tree_edges: np.ndarray | None = None  # (N, 2, 2) segments, when asked for
    time_to_target: float | None = None
    cost_trace: list[tuple[float, float]] | None = None  # (seconds, best raw length) when it improved


def plan(request: PlanRequest, maps: Mapping[str, OccupancyMap], *, want_tree: bool = False,
         in_this_process: bool = False, trace: bool = False) -> PlanResult:
    """Plan one request on one of ``maps``; see PROTOCOL.md for the request and the reply.

    A seeded request runs in a fresh process when OMPL was already used in this one (OMPL takes
    its seed only before its first use in a process), unless ``in_this_process`` forbids it.
    """
    occupancy_map = maps.get(request.map)
    if occupancy_map is None:
        known = ", ".join(sorted(maps)) or "none"
        raise PlanningError(ErrorCode.UNKNOWN_MAP, f"no map named {request.map!r} (loaded: {known})")
    if request.seed is not None and not seeding.seed_this_process(request.seed):
        if in_this_process:
            raise PlanningError(ErrorCode.INTERNAL, "a seeded request reached a process that already planned")
        check_request(request, occupancy_map)  # a bad request fails here, before any fork
        return seeding.in_fresh_process(plan, request, {request.map: occupancy_map}, want_tree=want_tree,
                                        trace=trace)
    return Planning(request, occupancy_map).run(want_tree, trace)


def check_request(request: PlanRequest, occupancy_map: OccupancyMap) -> None:
    """The checks that need no planning (planner and motion names, tolerances, start, goal), cheaply."""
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


class Planning:
    """The objects of one planning problem, built in the order OMPL wants them."""

    def __init__(self, request: PlanRequest, occupancy_map: OccupancyMap, per_state_baseline: bool = False):
        """``per_state_baseline`` swaps our motion validator for OMPL's own, which calls the Python
        state check at every point (the naive way; only the benchmark uses it, for comparison)."""
        check_request(request, occupancy_map)
        self.per_state_baseline = per_state_baseline
        self.request = request
        self.map = occupancy_map
        self.config = planner_config(request.planner, request.motion)
        self.field = occupancy_map.clearance(request.unknown_is_free)
        self.model = make_motion_model(request.motion, request.turning_radius, self.field.free_bounds)
        self.checker = ValidityChecker(self.field, request.robot_radius, self.model, occupancy_map.resolution)

    def run(self, want_tree: bool = False, trace: bool = False) -> PlanResult:
        """``trace`` records the best raw length over time (one Python call per iteration)."""
        req = self.request
        if self._start_is_at_goal():
            return self._already_there()
        started = time.perf_counter()
        cut_off = None if req.allow_approximate else self._cut_off()
        if cut_off:  # one lookup in the map's pieces of free space: no planner could find a path
            raise PlanningError(ErrorCode.NO_SOLUTION, f"no path: {cut_off}")
        seeding.mark_used()
        ss = og.SimpleSetup(self.model.space)
        si = ss.getSpaceInformation()
        ss.setStateValidityChecker(self.checker)
        validator = ArcMotionValidator(si, self.checker)
        if self.per_state_baseline:
            si.setStateValidityCheckingResolution(self.checker.spacing / si.getMaximumExtent())
        else:
            si.setMotionValidator(validator)
        ss.setStartState(self.model.state(*req.start))
        goal = self._goal(si)
        ss.setGoal(goal)
        objective = ob.PathLengthOptimizationObjective(si)
        objective.setCostThreshold(ob.Cost(req.target_length if req.target_length else 0.0))
        ss.setOptimizationObjective(objective)
        self.trace = [] if trace else None

        t0 = time.perf_counter()
        status, planner, found = self._solve(ss, si, goal, t0)
        planning_time = time.perf_counter() - t0
        refused = OMPL_REFUSALS.get(status)
        if refused is not None and not found:  # our own checks passed it, OMPL did not: say what OMPL said
            code, what = refused
            raise PlanningError(code, f"OMPL's {self.config.ompl_class} found the {what} invalid ({status.name})")
        if not found:
            raise PlanningError(ErrorCode.NO_SOLUTION, self._why_no_path(
                f"no path found in {req.time_limit:g} s ({self.config.name}, {self.model.name} motion, "
                f"robot radius {req.robot_radius:g} m)"))
        exact = any(e for _, e in found)
        candidates = [p for p, e in found if e == exact]
        if not exact:
            path = min(candidates, key=lambda p: goal.distanceGoal(p.getState(p.getStateCount() - 1)))
            goal_distance = goal.distanceGoal(path.getState(path.getStateCount() - 1))
            if not req.allow_approximate:
                raise PlanningError(ErrorCode.NO_SOLUTION, self._why_no_path(
                    f"no path reaches the goal in {req.time_limit:g} s; the closest came {goal_distance:.3f} m from "
                    "it (set allow_approximate to get that path)"))
            candidates = [path]
        raw_length = min(self._length(p) for p in candidates)
        reached_target = req.target_length is not None and raw_length <= req.target_length
        simplify_time = 0.0
        if req.simplify:  # each candidate (the optimiser's and the first path), the shorter kept
            t1 = time.perf_counter()
            for p in candidates:
                og.PathSimplifier(si, goal).simplify(p, min(SIMPLIFY_MAX_TIME, max(0.05, 0.5 * req.time_limit)))
            simplify_time = time.perf_counter() - t1
        path = min(candidates, key=self._length)
        length = self._length(path)
        check_waypoint_count(req, length, "the path found")
        waypoints = self._waypoints(path)
        reply = {
            "status": "exact" if exact else "approximate",
            "path": waypoints.tolist(),
            "length": round(length, 6),
            "planning_time": round(planning_time, 6),
            "planner": self.config.ompl_class,
            "motion": self.model.name,
            "map": self.map.name,
            "stats": self._stats(ss, planner, validator, raw_length, simplify_time),
        }
        reply["stats"]["compute_time"] = round(time.perf_counter() - started, 6)
        if not exact:
            reply["goal_distance"] = round(goal_distance, 6)
        if req.seed is not None:
            reply["seed"] = req.seed
        return PlanResult(reply, self._tree(ss) if want_tree else None,
                          planning_time if reached_target else None, self.trace)

    def _cut_off(self) -> str | None:
        """Why no path can exist, when the goal's piece of free space is not the start's."""
        req = self.request
        if same_free_region(self.field, req.robot_radius, req.start[:2], req.goal[:2]):
            return None
        return "the goal's region is cut off from the start (no free corridor wide enough for the " \
               f"robot{'' if req.unknown_is_free else '; unknown cells count as obstacles'})"

    def _why_no_path(self, found: str) -> str:
        """``found`` (what the planner ended with), and whether the goal can be reached at all."""
        cut_off = self._cut_off()
        if cut_off:
            return f"{found}: {cut_off}"
        turns = "" if self.model.name == "holonomic" else " for a robot that turns in place"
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
        req = self.request
        reply = {"status": "exact", "path": [[req.start[0], req.start[1], normalize_angle(req.start[2])]],
                 "length": 0.0, "planning_time": 0.0, "planner": self.config.ompl_class, "motion": self.model.name,
                 "map": self.map.name, "stats": {"validity_checks": 1, "motion_checks": 0, "tree_size": 1,
                                                  "raw_length": 0.0, "simplify_time": 0.0, "compute_time": 0.0}}
        if req.seed is not None:
            reply["seed"] = req.seed
        return PlanResult(reply, np.zeros((0, 2, 2)), 0.0 if req.target_length is not None else None)

    def _goal(self, si):
        req = self.request
        gx, gy = req.goal[0], req.goal[1]
        if not self.model.has_heading and not self.config.guided:
            goal = ob.GoalState(si)
            goal.setState(self.model.state(gx, gy))
            goal.setThreshold(req.goal_tolerance)
            return goal
        return PoseGoal(si, self.model, gx, gy, req.goal_yaw, req.goal_tolerance, req.goal_yaw_tolerance)

    def _solve(self, ss, si, goal, t0: float):
        """Run the planner (after the quick first path, if configured): OMPL's status, the planner,
        and the paths found, each with whether it is exact."""
        req = self.request
        found = []
        self.first_solution_time = None
        self.handing_over = None  # the goal, while its guide hands a first path over
        if self.config.first_solution:
            first = getattr(og, self.config.first_solution)(si)
            status = self._solve_with(ss, first, t0)
            if not ss.haveExactSolutionPath():
                return status, first, self._take_paths(ss)
            self.first_solution_time = time.perf_counter() - t0
            found = self._take_paths(ss)
            length = self._length(found[0][0])
            if self.trace is not None:
                self.trace.append((self.first_solution_time, length))
            if (req.target_length is not None and length <= req.target_length) or \
                    time.perf_counter() - t0 >= req.time_limit:
                return status, first, found
        planner = self.config.make(si, self.model.name)
        if self.config.guided:
            handed_over = self._hand_over(si, goal, found[0][0]) if found else None
            self._guide(goal, planner, handed_over)
        status = self._solve_with(ss, planner, t0)
        if self.config.guided:
            goal.guide = None  # the simplifier samples the goal: its own states only from here
        if self.first_solution_time is None and ss.haveExactSolutionPath() and self.trace:
            self.first_solution_time = self.trace[0][0]
        return status, planner, found + self._take_paths(ss)

    def _solve_with(self, ss, planner, t0: float):
        ss.setPlanner(planner)
        ss.setup()
        return ss.solve(self._termination(t0, planner)).getStatus()

    @staticmethod
    def _take_paths(ss) -> list:
        """The solution path (a copy) with its exactness; the problem is left with none."""
        if not ss.haveSolutionPath():
            return []
        taken = [(og.PathGeometric(ss.getSolutionPath()), ss.haveExactSolutionPath())]
        ss.getProblemDefinition().clearSolutionPaths()
        return taken

    def _hand_over(self, si, goal, first_path) -> np.ndarray:
        """The first path, shortened by the simplifier, as poses for the optimiser's tree to grow
        along (a copy: the first path itself stays the fallback)."""
        path = og.PathGeometric(first_path)
        og.PathSimplifier(si, goal).simplify(path, HAND_OVER_SIMPLIFY * self.request.time_limit)
        states = [path.getState(i) for i in range(path.getStateCount())]
        spacing = max(HAND_OVER_SPACING, self._length(path) / HAND_OVER_POSES)
        return np.concatenate([self.model.sample(a, b, spacing)[1:] for a, b in zip(states, states[1:])])

    def _guide(self, goal, planner, handed_over: np.ndarray | None) -> None:
        """Guide samples through the goal (see goals.py): the path handed over, then the corridor."""
        req = self.request
        corridor = find_corridor(self.field, req.robot_radius, req.start[:2], req.goal[:2],
                                 smoothing=req.turning_radius)
        if corridor is None and handed_over is None:
            return
        rng = np.random.default_rng(req.seed)
        along = None if corridor is None else corridor.middle if self.model.has_heading else corridor.taut
        guide = GuidedSampler(along, self.field, req.robot_radius, self.checker.pose_valid, rng, handed_over)
        if handed_over is not None:  # every sample from the path until it is handed over
            goal.set_guide(guide, 1.0)
            planner.setGoalBias(1.0)
            self.handing_over = goal
        else:
            goal.set_guide(guide, GUIDE_SHARE)
            planner.setGoalBias(GUIDE_GOAL_BIAS)

    def _termination(self, t0: float, planner=None):
        """The time left of the budget, the iteration budget, and the trace of the best length."""
        req = self.request
        ptc = ob.timedPlannerTerminationCondition(max(req.time_limit - (time.perf_counter() - t0), 0.0))
        tracing = self.trace is not None and planner is not None and hasattr(planner, "bestCost")
        handing_over = self.handing_over
        if req.max_iterations is None and not tracing and handing_over is None:
            return ptc
        budget = [req.max_iterations]
        trace = self.trace

        def stop() -> bool:  # OMPL evaluates it once per iteration
            nonlocal handing_over
            if handing_over is not None and not handing_over.guide.handed_over:  # handed over: guide as usual
                handing_over.guide_share = GUIDE_SHARE
                planner.setGoalBias(GUIDE_GOAL_BIAS)
                handing_over = self.handing_over = None
            if tracing:
                cost = planner.bestCost().value()
                if math.isfinite(cost) and (not trace or cost < trace[-1][1] - 1e-9):
                    trace.append((time.perf_counter() - t0, cost))
            if budget[0] is None:
                return False
            budget[0] -= 1
            return budget[0] < 0

        return ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(stop))

    def _length(self, path) -> float:
        states = [path.getState(i) for i in range(path.getStateCount())]
        return float(sum(self.model.length(a, b) for a, b in zip(states, states[1:])))

    def _waypoints(self, path) -> np.ndarray:
        """The path at most ``waypoint_spacing`` apart, yaw along it, start pose first."""
        req = self.request
        states = [path.getState(i) for i in range(path.getStateCount())]
        pieces = [self.model.sample(a, b, req.waypoint_spacing)[1:] for a, b in zip(states, states[1:])]
        start = np.array([[req.start[0], req.start[1], req.start[2]]])
        poses = np.concatenate([start] + pieces) if pieces else start
        if not self.model.has_heading and req.goal_yaw is not None and len(poses) > 1:
            poses[-1, 2] = req.goal_yaw
        poses[:, 2] = [normalize_angle(a) for a in poses[:, 2]]
        return poses

    def _stats(self, ss, planner, validator, raw_length, simplify_time) -> dict:
        pd = ob.PlannerData(ss.getSpaceInformation())
        ss.getPlannerData(pd)
        stats = {
            "validity_checks": validator.point_checks + self.checker.state_checks,
            "motion_checks": validator.motion_checks,
            "tree_size": pd.numVertices(),
            "raw_length": round(raw_length, 6),
            "simplify_time": round(simplify_time, 6),
        }
        if hasattr(planner, "numIterations"):
            stats["iterations"] = planner.numIterations()
        if self.first_solution_time is not None:
            stats["first_solution_time"] = round(self.first_solution_time, 6)
        return stats

    def _tree(self, ss) -> np.ndarray:
        pd = ob.PlannerData(ss.getSpaceInformation())
        ss.getPlannerData(pd)
        xy = [self.model.xy(pd.getVertex(i).getState()) for i in range(pd.numVertices())]
        segments = []
        for i in range(pd.numVertices()):
            for j in pd.getEdges(i):
                segments.append((xy[i], xy[j]))
        return np.array(segments).reshape(-1, 2, 2)

