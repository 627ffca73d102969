"""Exact disc-against-grid geometry for the robot side: how far a point is from the obstacle cells.

The planner uses a cautious clearance field; the simulated robot must decide contact exactly, so
it measures the Euclidean distance from the robot's centre to the nearest obstacle square (and to
the edge of the map) in a small window of cells around it.
"""

from __future__ import annotations

import math

import numpy as np


class ObstacleGeometry:
    def __init__(self, occupancy_map, unknown_is_free: bool = False):
        self.blocked = np.ascontiguousarray(occupancy_map.obstacles(unknown_is_free))
        self.resolution = occupancy_map.resolution
        self.x0, self.y0 = occupancy_map.origin[0], occupancy_map.origin[1]
        self.height, self.width = self.blocked.shape
        self.bounds = occupancy_map.bounds

    def _centres(self, x: float, y: float, up_to: float) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the obstacle cells in the window of cells within ``up_to`` of (x, y)."""
        res = self.resolution
        reach = math.ceil(up_to / res) + 1
        col = math.floor((x - self.x0) / res)
        row = self.height - 1 - math.floor((y - self.y0) / res)
        r0, c0 = max(0, row - reach), max(0, col - reach)
        rows, cols = np.nonzero(self.blocked[r0:max(0, row + reach + 1), c0:max(0, col + reach + 1)])
        return self.x0 + (cols + c0 + 0.5) * res, self.y0 + (self.height - (rows + r0) - 0.5) * res

    def clearance(self, x: float, y: float, up_to: float = 0.5) -> float:
        """Exact distance from (x, y) to the nearest obstacle square or map edge, capped at ``up_to``."""
        xmin, ymin, xmax, ymax = self.bounds
        edge = min(x - xmin, xmax - x, y - ymin, ymax - y)
        if edge <= 0.0:
            return 0.0
        best = min(edge, up_to)
        cx, cy = self._centres(x, y, up_to)
        if cx.size:
            half = self.resolution / 2
            dx = np.maximum(np.abs(cx - x) - half, 0.0)
            dy = np.maximum(np.abs(cy - y) - half, 0.0)
            best = min(best, float(np.min(np.hypot(dx, dy))))
        return best

    def nearby_obstacles(self, x: float, y: float, up_to: float, sectors: int = 16) -> list[tuple[float, float]]:
        """What a range sensor at (x, y) would report: in each of ``sectors`` directions, the offset
        (dx, dy) to the nearest obstacle point within ``up_to``."""
        cx, cy = self._centres(x, y, up_to)
        if not cx.size:
            return []
        half = self.resolution / 2
        px = np.clip(x, cx - half, cx + half) - x  # the nearest point of each square
        py = np.clip(y, cy - half, cy + half) - y
        d = np.hypot(px, py)
        near = d <= up_to
        return nearest_per_sector(px[near], py[near], d[near], sectors)


def nearest_per_sector(dx: np.ndarray, dy: np.ndarray, d: np.ndarray, sectors: int) -> list[tuple[float, float]]:
    """Of obstacle points at offsets (dx, dy) and distances d, the nearest in each direction sector."""
    sector = ((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    found = []
    for k in np.unique(sector):
        i = np.flatnonzero(sector == k)
        j = i[np.argmin(d[i])]
        found.append((float(dx[j]), float(dy[j])))
    return found
