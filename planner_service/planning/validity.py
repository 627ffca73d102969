"""Validity: is a pose allowed, and is a whole motion allowed, for a disc robot on a clearance field.

A pose is valid when the robot's disc lies inside the map and touches no obstacle: the clearance
field (a lower bound of the true distance to obstacles) is larger than the radius there.

A motion is checked by :class:`ArcMotionValidator`, one Python call per motion (not per point).
It walks the motion's actual curve (Dubins / Reeds-Shepp arcs and lines, or the segment) by arc
length and uses the clearance to skip ahead safely: a point at arc length s with clearance c
certifies the whole stretch of curve within c - r of it, because a curve never moves faster than
its arc length. An interval whose two ends certify each other is done; any other is split at its
middle until it is, so no wall is jumped and no point between two checked ones can touch an
obstacle. The first point found in collision ends the check; an interval still uncertified at
``GRAZING`` length (a curve that grazes an obstacle within a fraction of a millimetre) refuses the
motion. (Splitting used to stop at half the radius and half a cell: the property tests found a
Reeds-Shepp cusp between two such points 0.8 mm into a wall.)
"""

from __future__ import annotations

from collections import deque

import numpy as np
from ompl import base as ob

from planner_service.planning.clearance import ClearanceField
from planner_service.protocol.errors import invalid_request
from planner_service.protocol.limits import MAX_VALIDATE_CHECKS

GRAZING = 1e-4  # [m] of arc length


def check_spacing(resolution: float, radius: float) -> float:
    """The coarsest spacing allowed between checked points: half the radius and half a cell."""
    half_cell = 0.5 * resolution
    return min(half_cell, 0.5 * radius) if radius > 0 else half_cell


WALK_CHUNK = 1_000_000  # points checked at once by first_invalid_waypoint (memory, not speed)


def first_invalid_waypoint(field: ClearanceField, path: np.ndarray, radius: float, spacing: float,
                           max_checks: int = MAX_VALIDATE_CHECKS) -> int | None:
    """Index of the first waypoint whose stretch of the path (from the previous waypoint, checked
    every ``spacing``) is not clear for a disc of ``radius``; None if the whole path is clear.

    The waypoints are looked up first: only the stretches before the first bad one are walked,
    and those lie inside the map, so each is bounded by the map; a walk that would pass
    ``max_checks`` points before finding a collision is refused (``invalid_request``)."""
    xy = np.asarray(path, float)[:, :2]
    if len(xy) == 0:
        return None
    bad_waypoints = np.flatnonzero(field.at_many(xy[:, 0], xy[:, 1]) <= radius)
    first_bad = int(bad_waypoints[0]) if bad_waypoints.size else len(xy)
    # Stretches 1 .. first_bad - 1 join good waypoints; stretch first_bad ends at a bad one.
    seg = np.hypot(*np.diff(xy[:max(first_bad, 1)], axis=0).T)
    steps = np.maximum(1, np.ceil(seg / spacing)).astype(np.int64)
    done_before = np.concatenate(([0], np.cumsum(steps)))  # points in the stretches before each one
    first = 0
    while first < len(steps):  # whole stretches, about a million points at a time, up to the limit
        end = min(done_before[first] + WALK_CHUNK, max_checks)
        last = int(np.searchsorted(done_before, end, side="right")) - 1
        if last <= first:
            raise invalid_request(f"checking this path every {spacing:g} m takes more than the {max_checks} points "
                                  "a validate request may ask for")
        bad = _first_bad_point(field, xy, radius, steps, first, last)
        if bad is not None:
            return bad
        first = last
    return first_bad if first_bad < len(xy) else None


def _first_bad_point(field, xy, radius, steps, first: int, last: int) -> int | None:
    """Walk stretches first+1 .. last (stretch k runs from waypoint k-1 to k); the first bad one's k."""
    n = steps[first:last]
    owner = np.repeat(np.arange(first + 1, last + 1), n)
    t = np.concatenate([np.arange(1, k + 1) / k for k in n])
    start = xy[owner - 1]
    points = start + (xy[owner] - start) * t[:, None]
    bad = np.flatnonzero(field.at_many(points[:, 0], points[:, 1]) <= radius)
    return int(owner[bad[0]]) if bad.size else None


class ValidityChecker:
    """Pose validity for a disc of ``radius``; also the state validity callback OMPL calls."""

    def __init__(self, field: ClearanceField, radius: float, model, map_resolution: float):
        self.field = field
        self.radius = float(radius)
        self.model = model
        self.spacing = check_spacing(map_resolution, radius)
        self.state_checks = 0
        self.clearance = field.at  # bound once: the lookup of every checked point

    def pose_valid(self, x: float, y: float) -> bool:
        return self.clearance(x, y) > self.radius

    def __call__(self, state) -> bool:
        self.state_checks += 1
        x, y = self.model.xy(state)
        return self.clearance(x, y) > self.radius


class ArcMotionValidator(ob.MotionValidator):
    """Checks whole motions along their true geometry; see the module's docstring."""

    def __init__(self, si, checker: ValidityChecker):
        super().__init__(si)
        self.checker = checker
        self.point_checks = 0
        self.motion_checks = 0

    def checkMotion(self, s1, s2, *last_valid) -> bool:  # noqa: N802 - OMPL's name
        self.motion_checks += 1
        return self.motion_valid(s1, s2)

    def motion_valid(self, s1, s2) -> bool:
        checker = self.checker
        model = checker.model
        clearance = checker.clearance
        r = checker.radius
        x1, y1 = model.xy(s1)
        x2, y2 = model.xy(s2)
        c1, c2 = clearance(x1, y1), clearance(x2, y2)
        checks = 2
        try:
            if c1 <= r or c2 <= r:
                return False
            length = model.length(s1, s2)
            if (c1 - r) + (c2 - r) > length:
                return True
            point_at = model.point_at
            pending = deque(((0.0, c1, length, c2),))
            while pending:
                sa, ca, sb, cb = pending.popleft()
                sm = 0.5 * (sa + sb)
                x, y = point_at(s1, s2, sm / length)
                cm = clearance(x, y)
                checks += 1
                if cm <= r:
                    return False
                half = sm - sa
                left, right = (ca - r) + (cm - r) <= half, (cm - r) + (cb - r) <= half  # not yet certified
                if left or right:
                    if half <= GRAZING:
                        return False  # clear at the checked points, yet not provably between: refuse
                    if left:
                        pending.append((sa, ca, sm, cm))
                    if right:
                        pending.append((sm, cm, sb, cb))
            return True
        finally:
            self.point_checks += checks
