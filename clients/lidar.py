"""A simulated 2-D laser scanner (like a TurtleBot3's LDS), ray-cast against the true map with numpy.

All beams are marched at once, a quarter of a cell at a time (one array for every beam and
step). A beam's range is where it first enters a cell that is not free (or leaves the map).
A beam that hits nothing within ``range_max`` reports ``range_max`` (a mapper takes that as "no
return"); a return closer than ``range_min`` reports 0 (invalid), as a real scanner does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LidarSettings:
    beams: int = 360
    range_min: float = 0.12
    range_max: float = 3.5
    rate: float = 5.0  # Hz
    noise: float = 0.0  # std-dev of the range noise [m]

    @property
    def angle_increment(self) -> float:
        return 2 * math.pi / self.beams


class Lidar:
    def __init__(self, blocked: np.ndarray, resolution: float, origin: tuple[float, float],
                 settings: LidarSettings = LidarSettings(), seed: int | None = None):
        self.blocked = np.ascontiguousarray(blocked, dtype=bool)
        self.resolution = resolution
        self.x0, self.y0 = origin
        self.settings = settings
        self.step = resolution / 4
        self.distances = np.arange(self.step / 2, settings.range_max + self.step, self.step)
        angles = np.arange(settings.beams) * settings.angle_increment
        self.cos, self.sin = np.cos(angles), np.sin(angles)
        self.rng = np.random.default_rng(seed)

    def _first_hits(self, x: float, y: float, dirx: np.ndarray, diry: np.ndarray,
                    distances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each beam, whether it hits within ``distances`` and the index of the first hit."""
        height, width = self.blocked.shape
        cols = np.floor((x - self.x0 + np.outer(dirx, distances)) / self.resolution).astype(np.intp)
        rows = height - 1 - np.floor((y - self.y0 + np.outer(diry, distances)) / self.resolution).astype(np.intp)
        outside = (cols < 0) | (cols >= width) | (rows < 0) | (rows >= height)
        hit = outside | self.blocked[np.clip(rows, 0, height - 1), np.clip(cols, 0, width - 1)]
        first = np.argmax(hit, axis=1)
        return hit[np.arange(len(first)), first], first

    def ranges(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Range of every beam (beam i at angle yaw + i * angle_increment)."""
        st = self.settings
        c, s = math.cos(yaw), math.sin(yaw)
        dirx = self.cos * c - self.sin * s
        diry = self.sin * c + self.cos * s
        ranges = np.full(st.beams, st.range_max)
        any_hit = np.zeros(st.beams, bool)
        todo = np.arange(st.beams)
        # March in stretches of a metre: most beams end in the first ones, and are not marched further.
        chunk = max(1, int(round(1.0 / self.step)))
        for start in range(0, len(self.distances), chunk):
            distances = self.distances[start:start + chunk]
            hits, first = self._first_hits(x, y, dirx[todo], diry[todo], distances)
            ranges[todo[hits]] = distances[first[hits]] - self.step / 2
            any_hit[todo[hits]] = True
            todo = todo[~hits]
            if not todo.size:
                break
        if st.noise > 0:
            ranges = ranges + self.rng.normal(0.0, st.noise, ranges.shape) * any_hit
        ranges = np.minimum(ranges, st.range_max)
        ranges[ranges < st.range_min] = 0.0
        return ranges

    def scan(self, x: float, y: float, yaw: float, t: float) -> dict:
        """A sensor_msgs/LaserScan as JSON fields, plus the pose it was taken from."""
        st = self.settings
        return {"angle_min": 0.0, "angle_max": (st.beams - 1) * st.angle_increment,
                "angle_increment": st.angle_increment, "range_min": st.range_min, "range_max": st.range_max,
                "ranges": np.round(self.ranges(x, y, yaw), 4).tolist(), "time": t, "pose": [x, y, yaw]}
