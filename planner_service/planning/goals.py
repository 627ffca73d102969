"""Goals: a position within ``tolerance``, with or without a heading.

Without a heading any final yaw is accepted (the classic exercise's goal). Informed RRT* needs a
goal it can sample, and gets slow when that set is large, so a heading-free goal offers a small
fixed set of headings to sample from while accepting every heading.
"""

from __future__ import annotations

import math

from ompl import base as ob

from planner_service.planning.motion import normalize_angle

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

    def distanceGoal(self, state) -> float:  # noqa: N802 - OMPL's name
        x, y = self.model.xy(state)
        d = math.hypot(x - self.x, y - self.y)
        if self.yaw_weight:
            d = max(d, abs(normalize_angle(state.getYaw() - self.yaw)) * self.yaw_weight)
        return d

    def sampleGoal(self, state) -> None:  # noqa: N802
        yaw = self.headings[self._next % len(self.headings)]
        self._next += 1
        if self.model.has_heading:
            state.setX(self.x)
            state.setY(self.y)
            state.setYaw(yaw)
        else:
            state[0] = self.x
            state[1] = self.y

    def maxSampleCount(self) -> int:  # noqa: N802
        return len(self.headings)

    def couldSample(self) -> bool:  # noqa: N802
        return True
