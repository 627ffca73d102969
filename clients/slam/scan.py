"""A LaserScan's usable returns as points in the robot's frame, or a :class:`BadScan` saying why none are.

A beam counts when its range is finite and in ``[range_min, range_max)``: ``range_max`` itself is
"nothing within reach" (how ``planner-sim`` and most drivers report it), and NaN, inf and zero are
no return. Returns beyond ``MATCH_RANGE`` are left out of matching (they still go into the map):
they would make the likelihood fields huge, and a far return's position depends most on the
heading. The sensor is taken to sit at the robot's centre, facing forwards (``planner-sim``'s
lidar; a real robot's base_scan offset would be composed in here).

Points are thinned to one per ``thin`` x ``thin`` square, so a wall seen from close up (many beams
per metre) does not outweigh one seen from afar in a match.
"""

from __future__ import annotations

import math

import numpy as np

MATCH_RANGE = 10.0  # [m]: farther returns are not matched (they still go into the map)


class BadScan(ValueError):
    """A scan that cannot be used at all (not one with a few bad beams: those are just skipped)."""


def _number(scan: dict, key: str) -> float:
    try:
        value = float(scan[key])
    except (KeyError, TypeError, ValueError):
        raise BadScan(f"the scan has no numeric {key!r}") from None
    if not math.isfinite(value):
        raise BadScan(f"the scan's {key} is {value}")
    return value


def scan_points(scan: dict, thin: float = 0.05) -> np.ndarray:
    """(N, 2) points in the robot's frame from the scan's valid returns (N may be 0)."""
    if not isinstance(scan, dict):
        raise BadScan("a scan is a JSON object")
    angle_min, increment = _number(scan, "angle_min"), _number(scan, "angle_increment")
    range_min, range_max = _number(scan, "range_min"), _number(scan, "range_max")
    if range_max <= range_min or range_max <= 0:
        raise BadScan(f"range_max {range_max} is not above range_min {range_min}")
    if increment == 0:
        raise BadScan("angle_increment is 0")
    try:
        ranges = np.asarray(scan["ranges"], dtype=float).ravel()
    except (KeyError, TypeError, ValueError):
        raise BadScan("the scan has no list of numeric 'ranges'") from None
    if ranges.size == 0:
        raise BadScan("the scan has no beams")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= max(range_min, 1e-3)) & (ranges < range_max) & (ranges <= MATCH_RANGE)
    angles = angle_min + np.flatnonzero(valid) * increment
    r = ranges[valid]
    points = np.column_stack((r * np.cos(angles), r * np.sin(angles)))
    return thin_points(points, thin)


def thin_points(points: np.ndarray, size: float) -> np.ndarray:
    """One point (the first) per size x size square."""
    if len(points) == 0 or size <= 0:
        return points
    keys = np.floor(points / size).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return points[np.sort(first)]
