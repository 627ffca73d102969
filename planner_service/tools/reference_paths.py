"""Reference lengths for the benchmark suite, computed without the planners they judge.

For a robot that moves in any direction, the reference is the shortest path in the free space of
the clearance field (the points where the field exceeds the robot's radius: the space the
planners' own validity checks allow):

1. a shortest path on the 16-connected grid of free sub-cells (scipy's Dijkstra), which also gives
   the grid's own length as a check (an any-angle path is never longer);
2. that path pulled taut in its corridor: greedy string pulling, then vertex relaxation (each
   vertex slides toward the chord of its neighbours as far as both segments stay free, vertices
   whose neighbours see each other are dropped, and every segment is split and relaxed again, so
   the polyline wraps round the rounded corners of the inflated obstacles instead of cutting
   across them).

The result is a free path, so it is an upper bound of the true shortest length; it is within a few
millimetres of it when the 16-connected path already lies in the best corridor (its corridor is
never more than about 3% longer than the true one). A benchmark path shorter than the reference
therefore says the reference missed a corridor, not that the path is wrong.

This module shares no code with planning/guidance.py (the default planner's grid search), so the
reference does not inherit a mistake of the planner it judges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra

from planner_service.planning.clearance import ClearanceField
from planner_service.planning.guidance import polyline_length

MAX_GRID_CELLS = 2_500_000  # sub-cells are pooled (least clearance) beyond this many
# 16-connected steps, each with the cells its segment crosses between its two ends.
STEPS = (((0, 1), ()), ((1, 0), ()), ((1, 1), ((0, 1), (1, 0))), ((1, -1), ((0, -1), (1, 0))),
         ((1, 2), ((0, 1), (1, 1))), ((2, 1), ((1, 0), (1, 1))),
         ((1, -2), ((0, -1), (1, -1))), ((2, -1), ((1, 0), (1, -1))))
SPLIT_ROUNDS = 4
MAX_PASSES = 60


@dataclass(frozen=True)
class Reference:
    length: float  # the taut path's length (metres)
    grid_length: float  # the 16-connected grid path's length
    path: np.ndarray  # (N, 2) the taut polyline, start first


class FreeSpace:
    """Where the robot's centre may be: the clearance field above the robot's radius."""

    def __init__(self, field: ClearanceField, radius: float):
        self.field, self.radius = field, radius
        self.step = 0.5 * field.resolution

    def free(self, x: float, y: float) -> bool:
        return bool(self.field.at(x, y) > self.radius)

    def visible(self, a, b) -> bool:
        n = max(1, math.ceil(math.dist(a, b) / self.step))
        t = np.linspace(0.0, 1.0, n + 1)
        xs, ys = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        return bool((self.field.at_many(xs, ys) > self.radius).all())


def holonomic_reference(field: ClearanceField, radius: float, start, goal) -> Reference | None:
    """The any-angle reference from start to goal, or None when no grid path joins them."""
    space = FreeSpace(field, radius)
    grid = grid_path(field, radius, start, goal)
    if grid is None:
        return None
    points, grid_length = grid
    path = relax(space, pull(space, points))
    return Reference(polyline_length(path), grid_length, path)


def grid_path(field: ClearanceField, radius: float, start, goal) -> tuple[np.ndarray, float] | None:
    """The 16-connected shortest path between the sub-cells of start and goal (start, cell
    centres, goal) and its length, on the field pooled to at most MAX_GRID_CELLS cells."""
    k = 1
    while (field.values.shape[0] // k) * (field.values.shape[1] // k) > MAX_GRID_CELLS:
        k += 1
    rows, cols = (n // k for n in field.values.shape)
    free = field.values[:rows * k, :cols * k].reshape(rows, k, cols, k).min(axis=(1, 3)) > radius
    cell = field.resolution * k

    def index_of(x, y):
        r = math.floor((field.y_top - y) / cell)
        c = math.floor((x - field.x0) / cell)
        return r * cols + c if 0 <= r < rows and 0 <= c < cols and free[r, c] else None

    a, b = index_of(*start), index_of(*goal)
    if a is None or b is None:
        return None
    distances, predecessors = dijkstra(sixteen_connected(free), directed=False, indices=a,
                                       return_predecessors=True)
    if not np.isfinite(distances[b]):
        return None
    chain = [b]
    while chain[-1] != a:
        chain.append(int(predecessors[chain[-1]]))
    centres = [(field.x0 + (c % cols + 0.5) * cell, field.y_top - (c // cols + 0.5) * cell) for c in chain[::-1]]
    points = np.array([tuple(start)] + centres[1:-1] + [tuple(goal)], dtype=float)
    return points, float(distances[b]) * cell


def sixteen_connected(free: np.ndarray) -> scipy.sparse.csr_matrix:
    """The graph of free cells joined by the 16-connected steps whose crossed cells are free too."""
    rows, cols = free.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    heads, tails, weights = [], [], []
    for (dr, dc), crossed in STEPS:
        c_lo, c_hi = max(0, -dc), cols - max(0, dc)  # head columns whose step stays on the grid

        def shifted(grid, r, c, dr=dr, c_lo=c_lo, c_hi=c_hi):  # grid at (row + r, col + c) for every head cell
            return grid[r:rows - dr + r, c_lo + c:c_hi + c]

        ok = shifted(free, 0, 0) & shifted(free, dr, dc)
        for r, c in crossed:
            ok &= shifted(free, r, c)
        heads.append(shifted(index, 0, 0)[ok])
        tails.append(shifted(index, dr, dc)[ok])
        weights.append(np.full(int(ok.sum()), math.hypot(dr, dc)))
    n = rows * cols
    return scipy.sparse.csr_matrix((np.concatenate(weights), (np.concatenate(heads), np.concatenate(tails))),
                                   shape=(n, n))


def pull(space: FreeSpace, points: np.ndarray) -> np.ndarray:
    """Greedy string pulling: from each kept point, on to the last later point still in sight."""
    kept = [0]
    while kept[-1] < len(points) - 1:
        i, j = kept[-1], kept[-1] + 1
        while j + 1 < len(points) and space.visible(points[i], points[j + 1]):
            j += 1
        kept.append(j)
    return points[kept]


def relax(space: FreeSpace, points: np.ndarray) -> np.ndarray:
    """Slide vertices toward their neighbours' chord until the path is taut, splitting the
    segments between rounds so that the path can follow rounded corners."""
    path = [tuple(p) for p in points]
    for round_ in range(SPLIT_ROUNDS + 1):
        if round_:
            path = split(path)
        for _ in range(MAX_PASSES):
            before = polyline_length(np.array(path))
            path = relax_pass(space, path)
            if before - polyline_length(np.array(path)) < 1e-7:
                break
    return np.array(path)


def relax_pass(space: FreeSpace, path: list) -> list:
    out = [path[0]]
    for i in range(1, len(path) - 1):
        a, p, b = out[-1], path[i], path[i + 1]
        if space.visible(a, b):
            continue  # p is not needed
        target = closest_on_segment(p, a, b)
        lo, hi = 0.0, 1.0
        for _ in range(12):  # how far p can move toward the chord with both segments free
            mid = 0.5 * (lo + hi)
            q = (p[0] + mid * (target[0] - p[0]), p[1] + mid * (target[1] - p[1]))
            if space.visible(a, q) and space.visible(q, b):
                lo = mid
            else:
                hi = mid
        out.append((p[0] + lo * (target[0] - p[0]), p[1] + lo * (target[1] - p[1])))
    out.append(path[-1])
    return out


def split(path: list) -> list:
    out = [path[0]]
    for a, b in zip(path, path[1:]):
        out.append(((a[0] + b[0]) / 2, (a[1] + b[1]) / 2))
        out.append(b)
    return out


def closest_on_segment(p, a, b) -> tuple[float, float]:
    dx, dy = b[0] - a[0], b[1] - a[1]
    d2 = dx * dx + dy * dy
    t = 0.0 if d2 == 0 else min(max(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / d2, 0.0), 1.0)
    return a[0] + t * dx, a[1] + t * dy
