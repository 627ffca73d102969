"""Exact clearance at a few points: the Euclidean distance to the nearest obstacle square (or the
map's edge, beyond which everything is obstacle), for the waypoints of a reply.

The clearance field answers for every point a validator checks, a lower bound up to one
sub-cell diagonal cautious; a reply says how close its path really runs, so its few hundred
waypoints are measured exactly. Only obstacle cells with a free neighbour can be nearest, so
their centres go into a KD-tree; a point's nearest square has its centre within half a cell
diagonal of the nearest centre's distance, and the squares whose centres are that close are
measured exactly.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

FOUR_NEIGHBOURS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


class ExactClearance:
    def __init__(self, obstacles: np.ndarray, resolution: float, bounds: tuple[float, float, float, float]):
        """``obstacles``: (rows, cols) bool, row 0 at the top; ``bounds``: xmin, ymin, xmax, ymax."""
        self.resolution, self.bounds = resolution, bounds
        from scipy.spatial import cKDTree  # here, not at import: every process that reads a map imports this module

        eroded = cv2.erode(obstacles.astype(np.uint8), FOUR_NEIGHBOURS, borderType=cv2.BORDER_CONSTANT, borderValue=1)
        inner = obstacles & ~eroded.astype(bool)  # the obstacle cells with a free 4-neighbour
        rows, cols = np.nonzero(inner)
        xmin, _, _, ymax = bounds
        self.centres = np.column_stack((xmin + (cols + 0.5) * resolution, ymax - (rows + 0.5) * resolution))
        self.tree = cKDTree(self.centres) if len(self.centres) else None

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Clearance of each point (N, 2): 0 inside an obstacle square or outside the map."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        xmin, ymin, xmax, ymax = self.bounds
        edge = np.minimum.reduce([xy[:, 0] - xmin, xmax - xy[:, 0], xy[:, 1] - ymin, ymax - xy[:, 1]])
        clearance = np.maximum(edge, 0.0)
        if self.tree is None:
            return clearance
        half = self.resolution / 2
        nearest, _ = self.tree.query(xy)
        for i, (point, reach) in enumerate(zip(xy, nearest + half * math.sqrt(2) + 1e-9)):
            near = self.centres[self.tree.query_ball_point(point, reach)]
            gap = np.maximum(np.abs(near - point) - half, 0.0)
            clearance[i] = min(clearance[i], float(np.sqrt((gap ** 2).sum(axis=1)).min()))
        return clearance
