"""Exact clearance at a few points: the Euclidean distance to the nearest obstacle square (or the
map's edge, beyond which everything is obstacle), for the waypoints of a reply.

The clearance field answers for every point a validator checks, a lower bound up to one
sub-cell diagonal cautious; a reply says how close its path really runs, so its few hundred
waypoints are measured exactly. Only obstacle cells with a free neighbour can be nearest, so
their centres go into a KD-tree; a point's nearest square has its centre within half a cell
diagonal of the nearest centre's distance, and the squares whose centres are that close are
measured exactly, for all the points at once (a loop over the points took 60 ms for the 1800
waypoints of a path across the 60 m warehouse).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

FOUR_NEIGHBOURS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
# Centres asked of the KD-tree at once, four times more for the points whose nearest squares they
# do not all hold (far from a straight wall, many centres lie within half a cell diagonal of the nearest).
NEAREST_FIRST = 16


class ExactClearance:
    def __init__(self, obstacles: np.ndarray, resolution: float, bounds: tuple[float, float, float, float]):
        """``obstacles``: (rows, cols) bool, row 0 at the top; ``bounds``: xmin, ymin, xmax, ymax."""
        self.resolution, self.bounds, self.obstacles = resolution, bounds, obstacles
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
        blocked = self._in_obstacle(xy, edge)
        clearance[blocked] = 0.0
        if self.tree is None:  # no obstacle, or nothing but obstacle
            return clearance
        pending, k = np.flatnonzero(~blocked), NEAREST_FIRST
        while pending.size:
            k = min(k, len(self.centres))
            distance, index = self.tree.query(xy[pending], k=k)
            distance, index = distance.reshape(len(pending), k), index.reshape(len(pending), k)
            reach = distance[:, 0] + self.resolution / 2 * math.sqrt(2) + 1e-9
            # Exact when the k nearest centres hold every one within reach; else ask for more.
            done = (distance[:, -1] > reach) | (k == len(self.centres))
            squares = self._square_distance(xy[pending[done]], self.centres[index[done]])
            clearance[pending[done]] = np.minimum(clearance[pending[done]], squares)
            pending, k = pending[~done], 4 * k
        return clearance

    def _in_obstacle(self, xy: np.ndarray, edge: np.ndarray) -> np.ndarray:
        """Which points lie in an obstacle cell (the tree holds only the cells at an obstacle's
        edge: a point inside a thick obstacle was once given its distance to that edge)."""
        rows, cols = self.obstacles.shape
        xmin, _, _, ymax = self.bounds
        inside = edge > 0
        col = np.clip(np.floor((xy[:, 0] - xmin) / self.resolution), 0, cols - 1).astype(int)
        row = np.clip(np.floor((ymax - xy[:, 1]) / self.resolution), 0, rows - 1).astype(int)
        return inside & self.obstacles[row, col]

    def _square_distance(self, points: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """Each point's (M, 2) distance to the nearest of its obstacle squares (centres (M, k, 2))."""
        gap = np.maximum(np.abs(centres - points[:, None, :]) - self.resolution / 2, 0.0)
        return np.sqrt((gap ** 2).sum(axis=2)).min(axis=1)
