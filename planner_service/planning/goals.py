"""Goals: a position within ``tolerance``, with or without a heading.

Without a heading any final yaw is accepted (the classic exercise's goal). Informed RRT* needs a
goal it can sample, and gets slow when that set is large, so a heading-free goal offers a small
fixed set of headings to sample from while accepting every heading.

A goal can also carry a guide (planning/guidance.py). OMPL 2.0.1's Python bindings cannot replace
a state space's sampler (no ``setStateSamplerAllocator``), and the one sampling call RRT, RRT* and
Informed RRT* make into Python is the goal's ``sampleGoal`` (with probability ``goalBias``): so
that is where guide samples enter. The planners still decide "reached" with ``distanceGoal``
alone, and the first ``maxSampleCount`` draws are the goal's own states, which is how OMPL's
informed sampler reads the goal set. A guide is only set for those planners, and taken off before
the path simplifier (which samples the goal to move the path's end) runs.
"""

from __future__ import annotations

import math

from ompl import base as ob

from planner_service.planning.motion import normalize_angle, ompl_angle

HEADING_SAMPLES = 16


class PoseGoal(ob.GoalSampleableRegion):
    """Satisfied within ``tolerance`` metres of (x, y) and, if a yaw is given, ``yaw_tolerance`` of it."""

    def __init__(self, si, model, x: float, y: float, yaw: float | None, tolerance: float,
                 yaw_tolerance: float):
        super().__init__(si)
        self.setThreshold(tolerance)
        self.model = model
        self.x, self.y, self.yaw = x, y, yaw
        self.tolerance = tolerance
        self.yaw_weight = tolerance / yaw_tolerance if yaw is not None else 0.0
        if yaw is not None or not model.has_heading:
            self.headings = [yaw or 0.0]
        else:
            self.headings = [normalize_angle(2.0 * math.pi * i / HEADING_SAMPLES)
                             for i in range(HEADING_SAMPLES)]
        self._next = 0
        self.guide = None  # a GuidedSampler, while an RRT-family planner runs
        self.guide_share = 0.0  # the share of sampleGoal draws that come from it

    def distanceGoal(self, state) -> float:  # noqa: N802 - OMPL's name
        x, y = self.model.xy(state)
        d = math.hypot(x - self.x, y - self.y)
        if self.yaw_weight:
            d = max(d, abs(normalize_angle(state.getYaw() - self.yaw)) * self.yaw_weight)
        return d

    def set_guide(self, guide, share: float) -> None:
        """Guide samples from now on; the goal's own states first, for OMPL's informed sampler."""
        self.guide, self.guide_share, self._next = guide, share, 0

    def sampleGoal(self, state) -> None:  # noqa: N802
        if self.guide is not None and self._next >= len(self.headings) and \
                self.guide.rng.random() < self.guide_share:
            self._set(state, *self.guide.sample())
            return
        self._set(state, self.x, self.y, self.headings[self._next % len(self.headings)])
        self._next += 1

    def _set(self, state, x: float, y: float, yaw: float) -> None:
        if self.model.has_heading:
            state.setX(x)
            state.setY(y)
            state.setYaw(ompl_angle(yaw))
        else:
            state[0] = x
            state[1] = y

    def maxSampleCount(self) -> int:  # noqa: N802
        return len(self.headings)

    def couldSample(self) -> bool:  # noqa: N802
        return True
