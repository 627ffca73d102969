"""When a planner stops.

The time limit is OMPL's own timed condition (C++, no Python call). Everything else is decided
by :class:`StopRule` (an iteration budget) and :class:`Convergence` (the best cost stopped
improving), pure functions of how far the run has got, and watched once per iteration by
:class:`IterationWatch`, which also records the best length and calls the planner's
per-iteration hook (the guided planner's hand-over): the watch carries the side effects, the
rules decide.

Convergence: an optimiser's best cost has converged when it improved by less than ``by`` (0.5%)
over the last ``over`` share (two thirds) of the time since its first solution, and that stretch
is at least ``min_seconds`` (0.1 s) long. A share, not a fixed stretch, so the rule means the same
on a fast map and a slow one. Measured on the suite's solvable cases (8 runs each, Dubins and
holonomic): with half and 50 ms, the forest's Dubins paths came out 25% longer than at the time
limit (a plateau before a late improvement); with two thirds and 0.1 s, within 1-4% at the median.
A first path handed over that is already about as short as the grid corridor pulled taut (at most
GOOD_PATH_SLACK, 2%, longer: staged_solve.py) starts the count (``start_from``), with a least
stretch of FROM_A_GOOD_PATH: the optimiser must improve on it within that to go on. It first
regrows its tree along the path handed over and seldom does, so such a path is mostly the answer,
30 ms after it was found (staged_solve.py; measured in docs/benchmarks.md, "Where a car's answer
time goes").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from ompl import base as ob


@dataclass(frozen=True)
class StopRule:
    """Stop after ``max_iterations`` iterations (None: no iteration budget)."""

    max_iterations: int | None = None

    def should_stop(self, iterations: int) -> bool:
        """``iterations``: the iterations begun, this one included."""
        return self.max_iterations is not None and iterations > self.max_iterations

    @property
    def watches(self) -> bool:
        return self.max_iterations is not None


# [s] the least stretch when counting from a path handed over (start_from). 0.05 s until 2026-12-18;
# 0.03 s answered 15-25 ms sooner on the suite's open maps and mazes (in process, 8 runs, two rounds)
# for paths 0-0.6% longer: the optimiser seldom improves on a good path in its first 50 ms.
FROM_A_GOOD_PATH = 0.03


@dataclass
class Convergence:
    by: float = 0.005
    over: float = 0.67
    min_seconds: float = 0.1
    history: list = field(default_factory=list)  # (seconds, best cost) when it changed
    best: float = math.inf  # the best cost so far (a path handed over counts: start_from)

    def start_from(self, seconds: float, cost: float) -> None:
        """Count from a path of ``cost`` found at ``seconds`` before the optimiser ran, as if it were
        the optimiser's first, with the shorter least stretch: to go on, the optimiser must improve
        on it."""
        self.best = cost
        self.history.append((seconds, cost))
        self.min_seconds = min(self.min_seconds, FROM_A_GOOD_PATH)

    def observe(self, seconds: float, cost: float) -> bool:
        """Take the optimiser's best cost at ``seconds``; whether the best so far has converged."""
        self.best = cost = min(cost, self.best)
        if not math.isfinite(cost):
            return False
        if not self.history or cost < self.history[-1][1]:
            self.history.append((seconds, cost))
        first = self.history[0][0]
        stretch = max(self.min_seconds, self.over * (seconds - first))
        since = seconds - stretch
        if since < first:
            return False
        then = next(c for t, c in reversed(self.history) if t <= since)
        return then - cost < self.by * cost


CHECK_EVERY = 0.002  # [s]: the best cost is read this often at most (a Python call into OMPL)


class IterationWatch:
    """OMPL evaluates the termination condition once per iteration: count it, trace the planner's
    best cost when it improves, run ``each_iteration``, then ask the rule."""

    def __init__(self, rule: StopRule, t0: float, planner=None, trace: list | None = None,
                 each_iteration: Callable[[], None] | None = None, convergence: Convergence | None = None):
        self.rule, self.t0 = rule, t0
        optimises = planner is not None and hasattr(planner, "bestCost")
        self.planner = planner if optimises and (trace is not None or convergence is not None) else None
        self.trace = trace
        self.each_iteration = each_iteration
        self.convergence = convergence if optimises else None
        self.iterations = 0
        self.converged = False
        self._next_check = 0.0

    @property
    def needed(self) -> bool:
        """Whether any of this needs a Python call per iteration."""
        return self.rule.watches or self.planner is not None or self.each_iteration is not None

    def __call__(self) -> bool:
        self.iterations += 1
        if self.each_iteration is not None:
            self.each_iteration()
        if self.planner is not None:
            now = time.perf_counter()
            if self.trace is not None or now >= self._next_check:
                self._next_check = now + CHECK_EVERY
                cost = self.planner.bestCost().value()
                if self.trace is not None and math.isfinite(cost) and \
                        (not self.trace or cost < self.trace[-1][1] - 1e-9):
                    self.trace.append((now - self.t0, cost))
                if self.convergence is not None and self.convergence.observe(now - self.t0, cost):
                    self.converged = True
                    return True
        return self.rule.should_stop(self.iterations)


def termination_condition(seconds_left: float, watch: IterationWatch):
    """OMPL's condition: the time left, or the watch's verdict."""
    timed = ob.timedPlannerTerminationCondition(max(seconds_left, 0.0))
    if not watch.needed:
        return timed
    return ob.plannerOrTerminationCondition(timed, ob.PlannerTerminationCondition(watch))
