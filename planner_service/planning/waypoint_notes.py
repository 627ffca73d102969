"""How to drive a path, waypoint by waypoint: what a controller needs beyond the poses.

- ``clearance``: the robot disc's exact distance to the nearest obstacle at the waypoint (metres;
  the map's edge counts as obstacle);
- ``direction``: +1 where the robot drives forwards from this waypoint on, -1 in reverse (a
  Reeds-Shepp path's reversing stretches);
- ``curvature``: the signed curvature of the path just after the waypoint, in 1/m, as the robot
  steers it (positive: turning left while driving in ``direction``): 1/turning radius on an arc,
  0 on a line (the segment of the motion model's own curve, from its closed form; see
  ``motion.py``, ``drive``). Holonomic
  paths are straight lines (0; their corners are turns on the spot);
- ``cusps``: the indices of the waypoints where the direction flips (the robot stops there).

The last waypoint carries the steering just before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_service.planning.exact_clearance import ExactClearance


@dataclass
class WaypointNotes:
    clearance: np.ndarray
    curvature: np.ndarray
    direction: np.ndarray
    cusps: list[int]


def waypoint_notes(poses: np.ndarray, curvature: np.ndarray, direction: np.ndarray, exact: ExactClearance,
                   robot_radius: float) -> WaypointNotes:
    clearance = exact.at(poses[:, :2]) - robot_radius
    return WaypointNotes(clearance, curvature, direction, cusp_indices(direction))


def cusp_indices(direction) -> list[int]:
    """The waypoints where the direction of travel flips (a stretch's direction is its first
    waypoint's; the last waypoint only repeats the one before it)."""
    direction = np.asarray(direction)
    return [int(i) for i in np.flatnonzero(direction[1:-1] != direction[:-2]) + 1] if len(direction) > 2 else []
