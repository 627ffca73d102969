"""The solve, in stages: a quick first path (RRT-Connect, for the configurations that have one),
handed over to the optimiser as its first samples, then the optimiser (guided along the grid
corridor, for the guided configurations) for the rest of the time limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from planner_service.planning.guidance import GuidedSampler, find_corridor, prefers_room
from planner_service.planning.lattice import LatticeSearch
from planner_service.planning.planners import CONVERGES, LATTICE, TREE_THEN_LATTICE
from planner_service.planning.previous_path import previous_path
from planner_service.planning.problem import Problem
from planner_service.planning.termination import Convergence, IterationWatch, StopRule, termination_condition

# A guided planner draws from the goal with this probability, and of those draws this share are
# guide samples (the rest are the goal's own states): about 40% of all samples follow the corridor.
GUIDE_GOAL_BIAS = 0.5
GUIDE_SHARE = 0.9
# The first path is handed to the optimiser as poses this far apart, or farther so that there are
# at most this many: on a long path, handing it over would otherwise take most of the budget.
HAND_OVER_SPACING = 0.25
HAND_OVER_POSES = 60
HAND_OVER_SIMPLIFY = 0.05  # of the time limit, to shorten each first path before one is handed over
LATTICE_SHARE = 0.3  # of the time limit, for Hybrid-A*'s first path at most ...
FIRST_TREE = "RRTConnect"  # ... the tree planner that takes turns with it, and goes on after it
# [s] of each turn (TREE_THEN_LATTICE). Where a tree finds the way at once (open maps, the 60 m
# warehouse: 5 ms at the median, 17 ms at worst over 40 Dubins runs) it finds it in its first
# turn; where it wanders (mazes: 137-231 ms at the median) the lattice finds it in its second.
TURN = 0.025
# Of the time limit, for Hybrid-A* to search on after the tree found the first path (car-like motion):
# its path, simplified, is near the shortest on open maps (turtlebot3_world, the building: within
# 1-4% of the best known after 4-30 ms; RRT-Connect's, simplified, 1.26-1.59 x at the median in
# bench --suite), and the shorter of the two is handed over.
LATTICE_AFTER_TREE = 0.05
# A first path at most this much longer than the grid corridor pulled taut starts the convergence
# count (_hand_over). A car's path is seldom shorter than that taut line (a line, not a curve): the
# lattice's came 0.1-2.4% longer in the mazes and on the classic query. Measured (in process, 8
# runs, two rounds, 1.0 against 1.02): the Dubins answers in the maze 390 -> 102 ms, in the narrow
# maze (with the default clearance) 377 -> 78 ms, on the classic query 134 -> 74 ms, for paths
# 0.5-2.7% longer (the maze 1.030 -> 1.057 x the best known, the classic query 1.021 -> 1.019).
GOOD_PATH_SLACK = 1.02
# The reply's "stopped" (and "at_goal": the start meets the goal, nothing planned; "previous_path": the
# request's previous path is still valid to the goal, and is the answer).
STOPPED = ("converged", "time_limit", "target_length", "max_iterations", "first_solution")


@dataclass
class Solved:
    """What the stages ended with: OMPL's last status, the last planner, and every path found
    (a copy each, with whether it reaches the goal), the first path's time."""

    status: object
    planner: object
    found: list[tuple[object, bool]]
    first_solution_time: float | None = None
    trace: list[tuple[float, float]] | None = field(default=None)  # (seconds, best raw length)
    stopped: str = "time_limit"  # why: see STOPPED
    first_path_by: str | None = None  # "RRTConnect", "lattice" (Hybrid-A*), "previous_path"; None: the planner
    shortened: int = 0  # how many of ``found``, from the first, the simplifier has shortened already


class StagedSolve:
    def __init__(self, problem: Problem, t0: float, trace: bool = False, trial: bool = False):
        """``t0``: when the time limit started; ``trace`` records the best raw length over time
        (a Python call per iteration); ``trial``: a solve that another will follow if it finds
        nothing (a clearance margin's, pipeline.py), which gives up as soon as Hybrid-A*'s search
        ends without a path (car-like motion; in a tight maze it ends within milliseconds where the
        margin leaves a car no room to turn, or its grid no way through)."""
        self.problem, self.t0, self.trial = problem, t0, trial
        self.trace = [] if trace else None
        self.rule = StopRule(problem.request.max_iterations)
        self.watch: IterationWatch | None = None
        self.still_valid = None  # the previous path's valid part, for the optimiser to grow along
        self.lattice: LatticeSearch | None = None  # Hybrid-A*, once it has had a turn
        self.route: tuple | None = None  # (whether the searches prefer room, the corridor), once asked (_route)
        self.handed_over_at: tuple[float, float] | None = None  # (seconds, length) of a first path good enough

    def run(self) -> Solved:
        p, req = self.problem, self.problem.request
        found, sources = [], []  # the first paths, and what found each
        first_solution_time, status, first, by, shortened = None, None, None, None, 0
        previous = previous_path(p) if req.previous_path else None
        if previous is not None and previous[1]:  # still valid to the goal: the answer, at once, as it was
            return self._answered_by(previous[0])
        self.still_valid = previous[0] if previous is not None else None
        if p.config.first_solution:
            found, status, first = self._first_path()
            if not found:
                return Solved(status, first, self._take_paths(), None, self.trace)
            first_solution_time = time.perf_counter() - self.t0
            by = "lattice" if first is None else type(first).__name__
            sources = [by] * len(found)
            if self.trace is not None:
                self.trace.append((first_solution_time, p.length(found[0][0])))
            if first is not None and not self._stops_early(found):
                lattice_path = self._lattice_after_tree()
                if lattice_path is not None:
                    found.append((lattice_path, True))
                    sources.append("lattice")
            stop = self._stops_early(found)
            if stop is not None:
                return Solved(status, first, found, first_solution_time, self.trace, stop, by)
        planner = p.config.make(p.si, p.model.name)
        each_iteration = None
        if p.config.guided:
            firsts = [path for path, _ in found] or ([self.still_valid] if self.still_valid is not None else [])
            corridor = self._corridor()
            handed_over = None
            if firsts:
                handed_over, copies, chosen = self._hand_over(firsts, corridor, reaches_goal=bool(found))
                if found:
                    by = sources[chosen]
                    if req.simplify:  # the first paths as the hand-over shortened them (those it did)
                        copies.sort(key=lambda copy: not copy[2])  # those the simplifier finished on first
                        found = [(path, found[i][1]) for i, path, _ in copies]
                        shortened = sum(finished for _, _, finished in copies)
                    if self._stops_early(found) == "target_length":
                        return Solved(status, first, found, first_solution_time, self.trace, "target_length", by,
                                      shortened)
            each_iteration = self._guide(planner, handed_over, corridor)
        status = self._solve_with(planner, each_iteration)
        if p.config.guided:
            p.goal.guide = None  # the simplifier samples the goal: its own states only from here
        if first_solution_time is None and p.ss.haveExactSolutionPath() and self.trace:
            first_solution_time = self.trace[0][0]
        found += self._take_paths()
        return Solved(status, planner, found, first_solution_time, self.trace, self._why_stopped(found), by, shortened)

    def answer_by_previous_path(self) -> Solved | None:
        """The request's previous path, when it is still valid to the goal; else None."""
        previous = previous_path(self.problem)
        return self._answered_by(previous[0]) if previous is not None and previous[1] else None

    def _answered_by(self, previous) -> Solved:
        return Solved(ob.PlannerStatus.EXACT_SOLUTION, None, [(previous, True)], time.perf_counter() - self.t0,
                      self.trace, "previous_path", "previous_path", shortened=1)

    def _stops_early(self, found: list) -> str | None:
        """Before the optimiser: "target_length" when a path found meets the request's target,
        "time_limit" when no time is left, else None."""
        req = self.problem.request
        if req.target_length is not None and any(exact and self.problem.length(path) <= req.target_length
                                                 for path, exact in found):
            return "target_length"
        return "time_limit" if time.perf_counter() - self.t0 >= req.time_limit else None

    def _why_stopped(self, found: list) -> str:
        p, req, watch = self.problem, self.problem.request, self.watch
        if watch is not None and watch.converged:
            return "converged"
        if req.target_length is not None and any(exact and p.length(path) <= req.target_length
                                                 for path, exact in found):
            return "target_length"
        if watch is not None and self.rule.should_stop(watch.iterations):
            return "max_iterations"
        if time.perf_counter() - self.t0 >= req.time_limit or not found:
            return "time_limit"
        return "first_solution"  # a planner that stops at its first path

    def _first_path(self) -> tuple[list, object, object]:
        """The first-path stage: (the paths found, OMPL's status, the planner that found them or
        None). For car-like motion with LATTICE or TREE_THEN_LATTICE, Hybrid-A* has its share of
        the time first (alone, or taking turns with the tree planner: _lattice_turns); then, or
        otherwise, the tree planner for the rest of the time. An approximate path of the tree's
        stays in the problem for the caller."""
        p, req = self.problem, self.problem.request
        mode = p.config.first_solution
        tree = getattr(og, FIRST_TREE if mode in (LATTICE, TREE_THEN_LATTICE) else mode)(p.si)
        status = None
        if mode in (LATTICE, TREE_THEN_LATTICE) and p.model.has_heading:
            if self.trial:  # made first: it has the first turn, and none if it cannot even start
                self.lattice = self._lattice_search()
            found, status = self._lattice_turns(tree)
            if found is not None:
                return found
            if self.trial and self.lattice.done:
                return [], status, tree
        if status is None or time.perf_counter() - self.t0 < req.time_limit:
            status = self._solve_with(tree)
        return (self._take_paths() if p.ss.haveExactSolutionPath() else []), status, tree

    def _lattice_turns(self, tree) -> tuple[tuple[list, object, object] | None, object]:
        """TREE_THEN_LATTICE: the tree planner and Hybrid-A* take turns of TURN seconds, the tree
        first, until one has a path or Hybrid-A* has had LATTICE_SHARE of the time limit: the
        first path comes within about twice the time of whichever finds it sooner on this map.
        LATTICE, or a request with an iteration budget: Hybrid-A* alone first (a wall-clock turn
        would make a budgeted run depend on the machine; the search gets as many expansions as
        the budget, beside its share of the time, as OMPL's iterations stop beside the time
        limit). A trial's Hybrid-A* is made already (to give up at once if it cannot start): it has
        the first turn (in a tight maze, where it finds the path in its first turn, the tree's would
        come first for nothing). Returns what was found (None: nothing) and the tree's last status
        (None: no turn)."""
        p, req = self.problem, self.problem.request
        taking_turns = p.config.first_solution == TREE_THEN_LATTICE and req.max_iterations is None
        lattice, lattice_left, status = self.lattice, LATTICE_SHARE * req.time_limit, None
        tree_turn = lattice is None
        while lattice_left > 0 and not (lattice is not None and lattice.done):
            if taking_turns and tree_turn:
                status = self._solve_with(tree, seconds=TURN)
                if p.ss.haveExactSolutionPath():
                    return (self._take_paths(), status, tree), status
            tree_turn = True
            t = time.perf_counter()
            time_left = req.time_limit - (t - self.t0)
            if time_left <= 0:  # a time limit shorter than a few turns
                break
            lattice = self.lattice = lattice or self._lattice_search()  # made in its first turn: its Dijkstra counts
            turn = min(TURN, lattice_left, time_left) if taking_turns else lattice_left
            lattice.run(turn - (time.perf_counter() - t), expansions=req.max_iterations)
            lattice_left -= time.perf_counter() - t
            path = self._exact(lattice.path) if lattice.path is not None else None
            if path is not None:
                p.ss.getProblemDefinition().clearSolutionPaths()  # the tree's approximate ones
                return ([(path, True)], ob.PlannerStatus.EXACT_SOLUTION, None), status
        return None, status

    def _lattice_search(self) -> LatticeSearch:
        """Hybrid-A* set up from the start to the goal (its grid's Dijkstra is done here). A trial's
        checks a primitive that its points do not certify with the exact validator: the trial ends
        when its path is refused (lattice.py). Others' do not (each check is a Python call): a
        refused path leaves their tree its turns."""
        p, req = self.problem, self.problem.request

        def curve_clear(a: tuple, b: tuple) -> bool:
            return p.validator.checkMotion(p.model.state(*a), p.model.state(*b))

        return LatticeSearch(p.field, p.disc_radius, p.model, req.start, req.goal[:2], req.goal_yaw,
                             req.goal_tolerance, self._prefer_room(), curve_clear if self.trial else None)

    def _lattice_after_tree(self):
        """For car-like motion, after the tree planner's first path: Hybrid-A* searches on (from
        where its turns left it) for LATTICE_AFTER_TREE of the time limit; its path if it passes
        the exact validator (a second first path to choose from), else None. Its set-up, the coarse
        grid's Dijkstra from the goal, does not count: the guide's corridor needs the same search
        next, and gets this one (guidance.CoarseGrid.search_from)."""
        p, req = self.problem, self.problem.request
        if not (p.model.has_heading and p.config.first_solution == TREE_THEN_LATTICE and req.max_iterations is None):
            return None
        self.lattice = self.lattice or self._lattice_search()
        seconds = min(LATTICE_AFTER_TREE * req.time_limit, req.time_limit - (time.perf_counter() - self.t0))
        if seconds > 0:
            self.lattice.run(seconds)
        return self._exact(self.lattice.path) if self.lattice.path is not None else None

    def _exact(self, poses):
        """Hybrid-A*'s poses as an OMPL path when every motion of it passes the exact validator and
        it ends at the goal; else None (its own check is the field's at its primitives' points, with
        the exact validator for those beside a wall only in a trial: lattice.py)."""
        p = self.problem
        states = [p.model.state(*pose) for pose in poses]
        path = p.valid_prefix(states)
        return path if path.getStateCount() == len(states) and p.goal.isSatisfied(states[-1]) else None

    def _solve_with(self, planner, each_iteration=None, seconds: float | None = None):
        """Run ``planner`` until the time limit (or ``seconds`` from now, if sooner) or the watch stops it."""
        p = self.problem
        p.ss.setPlanner(planner)
        p.ss.setup()
        # An iteration budget makes a seeded run reproducible; a wall-clock rule would not.
        converges = p.request.converge and p.request.max_iterations is None and type(planner).__name__ in CONVERGES
        convergence = Convergence() if converges else None
        if convergence is not None and self.handed_over_at is not None:
            convergence.start_from(*self.handed_over_at)
        self.watch = IterationWatch(self.rule, self.t0, planner, self.trace, each_iteration, convergence)
        seconds_left = p.request.time_limit - (time.perf_counter() - self.t0)
        if seconds is not None:
            seconds_left = min(seconds_left, seconds)
        return p.ss.solve(termination_condition(seconds_left, self.watch)).getStatus()

    def _take_paths(self) -> list:
        """The solution path (a copy) with its exactness; the problem is left with none."""
        ss = self.problem.ss
        if not ss.haveSolutionPath():
            return []
        taken = [(og.PathGeometric(ss.getSolutionPath()), ss.haveExactSolutionPath())]
        ss.getProblemDefinition().clearSolutionPaths()
        return taken

    def _corridor(self):
        return self._route()[1]

    def _prefer_room(self) -> bool:
        """Whether the lattice's heuristic and the guide's corridor follow the route with room:
        always with a clearance margin (the room is what the margin asks for; a margin's trial,
        which may end at once, makes no corridor for it), else where that route is not much longer
        than the shortest (_route). On the classic query with the default margin, the shortest
        route made a Dubins answer 1.5% shorter and 56 ms slower."""
        return self.problem.margin > 0.0 or self._route()[0]

    def _route(self) -> tuple:
        """(Whether the searches prefer room, the guide's corridor along that route or None),
        worked out once: without a margin both corridors, for guidance.prefers_room to choose."""
        if self.route is None:
            p, req = self.problem, self.problem.request

            def along(room: bool):
                return find_corridor(p.field, p.disc_radius, req.start[:2], req.goal[:2],
                                     smoothing=req.turning_radius, room=room)

            roomy = along(True)
            shortest = None if p.margin > 0.0 else along(False)
            room = prefers_room(roomy, shortest)
            self.route = (room, roomy if room else shortest)
        return self.route

    def _hand_over(self, first_paths: list, corridor, reaches_goal: bool) -> tuple[np.ndarray, list, int]:
        """The first paths shortened by the simplifier (copies), and the shortest copy as poses for
        the optimiser's tree to grow along: (those poses, the copies as (index in ``first_paths``,
        copy, whether the simplifier finished on it in its time), the shortest's index). A path to
        the goal that is no longer than GOOD_PATH_SLACK x the grid corridor pulled taut (as the
        reply would answer with it: shortened, or without the request's simplify as found) is good:
        it starts the convergence count (termination.py): the optimiser, which first regrows its
        tree along it, has FROM_A_GOOD_PATH to improve on it, and seldom does; a longer one may
        wander, and the count waits for the optimiser's own path. The paths are shortened shortest
        first, and the rest are left once one is good: within 2% of the taut line, they have
        little to gain on it, and shortening one costs 10-20 ms with Reeds-Shepp motion (the
        classic query: RRT-Connect's path, when Hybrid-A*'s is good)."""
        p, req = self.problem, self.problem.request
        simplifier = og.PathSimplifier(p.si, p.goal)
        seconds = HAND_OVER_SIMPLIFY * req.time_limit
        good_below = GOOD_PATH_SLACK * corridor.length if reaches_goal and corridor is not None else -1.0
        raw = [p.length(path) for path in first_paths]
        copies, lengths = [], []
        for i in sorted(range(len(first_paths)), key=raw.__getitem__):
            began = time.perf_counter()
            copy = p.simplified(first_paths[i], seconds, simplifier)
            copies.append((i, copy, time.perf_counter() - began < seconds))
            lengths.append(p.length(copy))
            answered = lengths[-1] if req.simplify else raw[i]  # the shortest raw one comes first
            if answered <= good_below:
                self.handed_over_at = (time.perf_counter() - self.t0, answered)
                break
        chosen, shortest, _ = copies[int(np.argmin(lengths))]
        states = p.states(shortest)
        spacing = max(HAND_OVER_SPACING, min(lengths) / HAND_OVER_POSES)
        # Poses to grow a tree along: a Reeds-Shepp sample's cusps are not needed (a tenth of its cost).
        poses = np.concatenate([p.model.positions(a, b, spacing)[1:] for a, b in zip(states, states[1:])])
        return poses, copies, chosen

    def _guide(self, planner, handed_over: np.ndarray | None, corridor):
        """Guide samples through the goal (see goals.py): the path handed over, then the corridor.
        Returns what to do at each iteration while the path is being handed over (else None)."""
        p, req = self.problem, self.problem.request
        if corridor is None and handed_over is None:
            return None
        rng = np.random.default_rng(req.seed)
        along = None if corridor is None else corridor.middle if p.model.has_heading else corridor.taut
        guide = GuidedSampler(along, p.field, p.disc_radius, p.checker.pose_valid, rng, handed_over)
        if handed_over is None:
            p.goal.set_guide(guide, GUIDE_SHARE)
            planner.setGoalBias(GUIDE_GOAL_BIAS)
            return None
        p.goal.set_guide(guide, 1.0)  # every sample from the path until it is handed over
        planner.setGoalBias(1.0)
        switched = False

        def after_hand_over() -> None:  # then guide as usual
            nonlocal switched
            if not switched and not guide.handed_over:
                p.goal.guide_share = GUIDE_SHARE
                planner.setGoalBias(GUIDE_GOAL_BIAS)
                switched = True

        return after_hand_over
