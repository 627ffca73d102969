"""When a planner stops.

The time limit is OMPL's own timed condition (C++, no Python call). Everything else is decided
by :class:`StopRule`, a pure function of how far the run has got, and watched once per iteration
by :class:`IterationWatch`, which also records the best length and calls the planner's
per-iteration hook (the guided planner's hand-over): the watch carries the side effects, the rule
decides.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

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


class IterationWatch:
    """OMPL evaluates the termination condition once per iteration: count it, trace the planner's
    best cost when it improves, run ``each_iteration``, then ask the rule."""

    def __init__(self, rule: StopRule, t0: float, planner=None, trace: list | None = None,
                 each_iteration: Callable[[], None] | None = None):
        self.rule, self.t0 = rule, t0
        self.planner = planner if trace is not None and planner is not None and hasattr(planner, "bestCost") \
            else None
        self.trace = trace
        self.each_iteration = each_iteration
        self.iterations = 0

    @property
    def needed(self) -> bool:
        """Whether any of this needs a Python call per iteration."""
        return self.rule.watches or self.planner is not None or self.each_iteration is not None

    def __call__(self) -> bool:
        self.iterations += 1
        if self.each_iteration is not None:
            self.each_iteration()
        if self.planner is not None:
            cost = self.planner.bestCost().value()
            if math.isfinite(cost) and (not self.trace or cost < self.trace[-1][1] - 1e-9):
                self.trace.append((time.perf_counter() - self.t0, cost))
        return self.rule.should_stop(self.iterations)


def termination_condition(seconds_left: float, watch: IterationWatch):
    """OMPL's condition: the time left, or the watch's verdict."""
    timed = ob.timedPlannerTerminationCondition(max(seconds_left, 0.0))
    if not watch.needed:
        return timed
    return ob.plannerOrTerminationCondition(timed, ob.PlannerTerminationCondition(watch))
