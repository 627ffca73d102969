"""Backing out: the way out for a robot that the map puts on an obstacle, or that has no room.

A SLAM map's noise, or a map uploaded while the robot drives, can mark cells within the robot's
disc as occupied. A plan from there fails ``start_invalid``, and it keeps failing while the robot
stands still; a car-like robot stopped close to an obstacle may have no room to turn, and its plans
fail ``no_solution``. Nav2 answers with its BackUp recovery (a straight reverse, 0.15 m by default). Here
the robot retraces the last :data:`BACK_OUT` metres of its own trail, slowly: ground it covered
moments ago, so the one motion known to be free whatever the map says, and one that a robot on
a curve can make too. From there the controller plans again.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

BACK_OUT = 0.30  # [m] retraced per back-out
BACK_OUT_SPEED = 0.10  # [m/s]
MAX_BACK_OUTS = 2  # in a row, before the robot just waits where it is
SPACING = 0.01  # [m] between the trail's poses
# A step between two poses longer than the robot could drive in the time between them, by this
# factor and SPACING, was not driven: the pose jumped (a localisation correction).
JUMP_SLACK = 1.5
TRAIL_LENGTH = MAX_BACK_OUTS * BACK_OUT + 0.1  # [m] kept


class Trail:
    """The poses (x, y, yaw, t) the robot drove through at up to ``max_speed``, SPACING apart, the
    last TRAIL_LENGTH metres."""

    def __init__(self, max_speed: float):
        self.max_speed = max_speed
        self.poses: deque[tuple[float, float, float, float]] = deque(maxlen=round(TRAIL_LENGTH / SPACING))

    def add(self, x: float, y: float, yaw: float, t: float) -> None:
        if not self.poses or math.dist(self.poses[-1][:2], (x, y)) >= SPACING:
            self.poses.append((x, y, yaw, t))

    def _jumped(self, later, earlier) -> bool:
        drivable = JUMP_SLACK * self.max_speed * abs(later[3] - earlier[3]) + SPACING
        return math.dist(later[:2], earlier[:2]) > drivable

    def take_back(self, distance: float = BACK_OUT) -> np.ndarray | None:
        """The path back over the trail's last ``distance`` metres (each pose with the heading the
        robot had there, so the path reverses where the robot drove forwards), taken off the trail;
        None when less than 5 cm of trail is left."""
        back = [self.poses.pop()] if self.poses else []
        covered = 0.0
        while self.poses and covered < distance:
            if self._jumped(back[-1], self.poses[-1]):  # not a way the robot drove
                break
            covered += math.dist(back[-1][:2], self.poses[-1][:2])
            back.append(self.poses.pop())
        if covered < 0.05:
            self.poses.extend(reversed(back))
            return None
        self.poses.append(back[-1])  # where the back-out ends, the trail goes on from
        return np.array(back)[:, :3]
