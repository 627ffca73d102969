"""Guidance for sampling planners from one grid search: the corridor of the shortest grid path.

A tree that grows from uniform samples in a maze spends most of its nodes in dead ends; OMPL's
RRT* over Dubins motion manages about a thousand iterations a second, so it runs out of time
before its tree reaches the goal. One Dijkstra search from the goal over a coarse grid of the
free space (the obstacle heuristic of Nav2's Smac planners) gives the cost-to-go of every cell
and the shortest grid path from the start; :class:`GuidedSampler` draws valid poses near that
path, headed along it, and a share of uniform valid poses so that the planner keeps reaching
every part of the free space (probabilistic completeness).

The search prefers room: a step costs its length times (1 + ROOM_WEIGHT / room), where room is
how far the robot could move sideways there, so the grid path runs down the middle of corridors
and doors; but where that route is much longer than the shortest (``prefers_room``: between the
trees of a forest), a plan without a clearance margin follows the shortest instead. A car-like
robot is guided along that middle line, headed along its smoothed tangent (the way it can turn);
a robot that moves in any direction along the same path pulled taut (the shortest path in that
corridor hugs corners).

The coarse grid is cautious: a coarse cell is free when the robot fits at every point of it
(the least clearance of its sub-cells exceeds the robot's radius), so the corridor passes only
where the robot passes. Where a gap too narrow for that grid leaves start and goal unjoined, a
second grid marks a cell free where the robot fits somewhere in it (route_grid): its corridor
may cut through the rest of such a cell.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra

from planner_service.planning.clearance import ClearanceField
from planner_service.planning.field_cache import FieldCache

# Coarse cells are at least this big (metres), and there are at most this many of them: the
# search then takes tens of milliseconds even on a 60 m warehouse.
MIN_GUIDE_CELL = 0.05
MAX_GUIDE_CELLS = 250_000
# A start or goal whose own coarse cell is not free (near a wall) joins the grid at the nearest
# free cell within this many cells.
SNAP_CELLS = 4
HAND_OVER_OFFERS = 3
NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # each edge of the 8-connected grid once
ROOM_WEIGHT = 0.05  # metres: a step with 5 cm of room costs twice its length
# The route with room at most this much longer than the shortest (pulled taut, both) for the search
# to prefer room (prefers_room): the suite's others are 1% shorter to 3.4% longer (the same way, pulled
# taut differently), the forest's 8.6% longer.
ROUTE_DETOUR = 1.05


@dataclass(frozen=True)
class CoarseGrid:
    """The free coarse cells for one robot radius, and the graph a search walks."""

    free: np.ndarray  # bool (rows, cols), row 0 at the top
    cell: float  # metres per coarse cell
    x0: float
    y_top: float
    graph: scipy.sparse.csr_matrix
    _searches: dict = field(default_factory=dict, compare=False, repr=False)  # from the last goal only
    _plain: list = field(default_factory=list, compare=False, repr=False)  # the graph without room, once made

    def search_from(self, cell: tuple[int, int], room: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One Dijkstra from ``cell`` over the graph: (cost of every cell, its predecessor). The
        lattice's heuristic and the guide's corridor both search from the goal's cell: the second
        asks again and gets the first's (a tenth of a second on the 60 m warehouse). ``room``
        False: every step costs its length alone (the shortest route, wherever it passes)."""
        index = cell[0] * self.free.shape[1] + cell[1]
        if (index, room) not in self._searches:
            if any(i != index for i, _ in self._searches):
                self._searches.clear()
            graph = self.graph if room else self._plain_graph()
            self._searches[index, room] = dijkstra(graph, directed=False, indices=index, return_predecessors=True)
        return self._searches[index, room]

    def _plain_graph(self) -> scipy.sparse.csr_matrix:
        if not self._plain:
            self._plain.append(grid_graph(self.free, np.ones(self.free.shape)))
        return self._plain[0]

    @classmethod
    def build(cls, field: ClearanceField, radius: float, partly: bool = False) -> CoarseGrid:
        """A coarse cell is free where the disc fits everywhere in its block; ``partly``: somewhere
        in it (a field cell's reading within a cell of the radius, for a point between cells). Its
        steps cost more where the block leaves the disc less room (the most where it leaves none:
        a route on the second grid keeps to the first's free cells where it can, and it pulls taut
        about as long: the maze's corridor with its full margin 16.3 m; by the most room the block
        has, 15.6 m, and its Dubins answers took 420 ms, against 70)."""
        k = guide_block(field)
        rows, cols = (n // k for n in field.values.shape)
        blocks = field.values[:rows * k, :cols * k].reshape(rows, k, cols, k)
        least = blocks.min(axis=(1, 3))
        free = blocks.max(axis=(1, 3)) > radius - field.resolution if partly else least > radius
        cost = 1.0 + ROOM_WEIGHT / np.maximum(least - radius, 1e-3)
        return cls(free, field.resolution * k, field.x0, field.y_top, grid_graph(free, cost))

    def cells(self) -> int:
        return self.free.size

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        rows, cols = self.free.shape
        return (min(max(math.floor((self.y_top - y) / self.cell), 0), rows - 1),
                min(max(math.floor((x - self.x0) / self.cell), 0), cols - 1))

    def centre(self, row: int, col: int) -> tuple[float, float]:
        return self.x0 + (col + 0.5) * self.cell, self.y_top - (row + 0.5) * self.cell

    def nearest_free(self, x: float, y: float) -> tuple[int, int] | None:
        row, col = self.cell_of(x, y)
        r0, c0 = max(row - SNAP_CELLS, 0), max(col - SNAP_CELLS, 0)
        window = self.free[r0:row + SNAP_CELLS + 1, c0:col + SNAP_CELLS + 1]
        rs, cs = np.nonzero(window)
        if rs.size == 0:
            return None
        best = np.argmin((rs + r0 - row) ** 2 + (cs + c0 - col) ** 2)
        return int(rs[best] + r0), int(cs[best] + c0)

    def line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Every coarse cell the segment a-b passes through is free (sampled at a quarter cell)."""
        steps = max(1, math.ceil(math.dist(a, b) / (0.25 * self.cell)))
        t = np.linspace(0.0, 1.0, steps + 1)
        xs, ys = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        rows, cols = self.free.shape
        r = np.floor((self.y_top - ys) / self.cell).astype(np.intp)
        c = np.floor((xs - self.x0) / self.cell).astype(np.intp)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        return bool(inside.all() and self.free[r, c].all())


def guide_block(field: ClearanceField) -> int:
    """Sub-cells per coarse cell along each axis."""
    rows, cols = field.values.shape
    k = max(1, math.ceil(MIN_GUIDE_CELL / field.resolution - 1e-9))
    while (rows // k) * (cols // k) > MAX_GUIDE_CELLS:
        k += 1
    return k


def grid_graph(free: np.ndarray, cost: np.ndarray) -> scipy.sparse.csr_matrix:
    """The 8-connected graph of the free cells: an edge weighs its length in cells (1 or sqrt 2)
    times the mean ``cost`` of its two cells. A diagonal step needs both cells beside it free, so
    a path never slips between two blocked corners."""
    rows, cols = free.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    heads, tails, weights = [], [], []
    for dr, dc in NEIGHBOURS:
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = free[0:rows - dr, c0:c1]
        b = free[dr:rows, c0 + dc:c1 + dc]
        both = a & b
        if dr and dc:
            both &= free[dr:rows, c0:c1] & free[0:rows - dr, c0 + dc:c1 + dc]
        heads.append(index[0:rows - dr, c0:c1][both])
        tails.append(index[dr:rows, c0 + dc:c1 + dc][both])
        mean_cost = 0.5 * (cost[0:rows - dr, c0:c1][both] + cost[dr:rows, c0 + dc:c1 + dc][both])
        weights.append(math.hypot(dr, dc) * mean_cost)
    n = rows * cols
    return scipy.sparse.csr_matrix((np.concatenate(weights), (np.concatenate(heads), np.concatenate(tails))),
                                   shape=(n, n))


# Built once per map and robot size, like the clearance field. A plan with a clearance margin asks
# for up to eight sizes (the margin's steps, the robot's own disc); with four kept, each plan built
# them all again (20 ms in the forest). About 90 bytes a coarse cell with its searches: the budget
# holds four of the largest grids (the 60 m warehouse's 250 000 cells, 22 MB each), and
# PARTLY_FREE_GRIDS one more.
GRIDS = FieldCache(CoarseGrid.build, size=12, weigh=CoarseGrid.cells, budget=4 * MAX_GUIDE_CELLS)
# Where GRIDS' grid joins start and goal by no path (route_grid): seldom, so one of the largest.
PARTLY_FREE_GRIDS = FieldCache(functools.partial(CoarseGrid.build, partly=True), size=4,
                               weigh=CoarseGrid.cells, budget=MAX_GUIDE_CELLS)


@dataclass(frozen=True)
class Corridor:
    """The grid path from start to goal: its middle line and the same path pulled taut."""

    middle: np.ndarray  # (N, 3) x, y and the smoothed heading along it, start first
    taut: np.ndarray  # (M, 2) polyline within the free coarse cells

    @property
    def length(self) -> float:
        return polyline_length(self.taut)


def polyline_length(points) -> float:
    """The length of the polyline through ``points`` (their first two columns)."""
    return float(np.linalg.norm(np.diff(np.asarray(points)[:, :2], axis=0), axis=1).sum())


def find_corridor(field: ClearanceField, radius: float, start: tuple[float, float],
                  goal: tuple[float, float], smoothing: float = 0.2, room: bool = True) -> Corridor | None:
    """The corridor from start to goal, or None when the coarse grid joins them by no path;
    ``room`` False: along the shortest grid route, wherever it passes (see prefers_room)."""
    grid, points = _routed(field, radius, start, goal, room)
    if points is None:
        return None
    return Corridor(with_headings(np.array(points), smoothing), string_pull(grid, points))


def route_grid(field: ClearanceField, radius: float, start: tuple[float, float], goal: tuple[float, float],
               room: bool = True) -> CoarseGrid:
    """The coarse grid for ``radius``, or where it joins start and goal by no path, the grid whose
    cells are free where the disc fits somewhere in their block, when that one does. On the first a
    passage up to about a block wider than the disc is closed: the maze's and the forest's, for the
    disc with the full clearance margin (a tenth of the bottleneck to spare), where their Hybrid-A*
    trials ended at once though a car drives through. The second joins them wherever the field
    does. (A block's diagonal less on the first would too, but opens gaps up to 7 cm too narrow:
    in the forest its corridor, pulled taut, was 5.55 m where the car's shortest is about 6.1.)"""
    return _routed(field, radius, start, goal, room)[0]


def _routed(field: ClearanceField, radius: float, start, goal, room: bool) -> tuple[CoarseGrid, list | None]:
    """route_grid's grid and its route's points (None, and the first grid, where neither joins them)."""
    grid = GRIDS.get(field, radius)
    points = _grid_route(grid, start, goal, room)
    if points is not None:
        return grid, points
    partly = PARTLY_FREE_GRIDS.get(field, radius)
    points = _grid_route(partly, start, goal, room)
    return (partly, points) if points is not None else (grid, None)


def prefers_room(roomy: Corridor | None, shortest: Corridor | None) -> bool:
    """Whether the search should prefer room: where the corridor with room (``find_corridor``) is
    at most ROUTE_DETOUR x the one along the shortest route (``room=False``), both pulled taut (the
    same way, or one about as short). Else a planner led round by it takes the long way: the
    forest's shortest paths pass between trees that the route with room goes round (5.4 m against
    its 6.2 m). Without either: room."""
    return roomy is None or shortest is None or roomy.length <= ROUTE_DETOUR * shortest.length


def _grid_route(grid: CoarseGrid, start, goal, room: bool) -> list[tuple[float, float]] | None:
    """The grid path's points, start and goal included (None: no path)."""
    a, b = grid.nearest_free(*start), grid.nearest_free(*goal)
    if a is None or b is None:
        return None
    cols = grid.free.shape[1]
    source, target = b[0] * cols + b[1], a[0] * cols + a[1]
    distances, predecessors = grid.search_from(b, room)
    if not np.isfinite(distances[target]):
        return None
    cells = [target]
    while cells[-1] != source:
        cells.append(int(predecessors[cells[-1]]))
    return [tuple(start)] + [grid.centre(*divmod(c, cols)) for c in cells] + [tuple(goal)]


def with_headings(points: np.ndarray, smoothing: float) -> np.ndarray:
    """Each point with the direction of the path around it, over ``smoothing`` metres either side."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    ahead = np.interp(np.minimum(s + smoothing, s[-1]), s, np.arange(len(s)))
    behind = np.interp(np.maximum(s - smoothing, 0.0), s, np.arange(len(s)))
    def at(f):  # the polyline at fractional point index f
        i = np.floor(f).astype(int)
        return points[i] + (f - i)[:, None] * (points[np.minimum(i + 1, len(points) - 1)] - points[i])

    d = at(ahead) - at(behind)
    return np.column_stack([points, np.arctan2(d[:, 1], d[:, 0])])


def string_pull(grid: CoarseGrid, points: list[tuple[float, float]]) -> np.ndarray:
    """From each kept point, jump to the farthest later point in sight (greedy, one pass)."""
    kept = [0]
    while kept[-1] < len(points) - 1:
        i = kept[-1]
        lo, hi = i + 1, len(points) - 1
        if not grid.line_free(points[i], points[lo]):  # the snapped start or goal: keep the step
            kept.append(lo)
            continue
        while lo < hi:  # the farthest point in sight, by bisection over the path's order
            mid = (lo + hi + 1) // 2
            if grid.line_free(points[i], points[mid]):
                lo = mid
            else:
                hi = mid - 1
        kept.append(lo)
    return np.array([points[k] for k in kept], dtype=float)


class GuidedSampler:
    """Valid poses: first the poses of a path handed over (in order), then poses near the
    corridor or, with ``uniform_share``, anywhere in the free space.

    ``handed_over`` are poses along a path already found (the shortest first path, simplified), spaced so
    that a tree grows along it one step per pose: the optimiser starts from that path rather
    than from nothing. ``along`` is the corridor's middle line with headings (car-like robots) or
    its taut path (headings along each segment), or None. ``valid(x, y)`` decides a pose; a draw
    that misses is drawn again, up to ``tries`` times, then the last valid pose drawn is returned
    again (there is always one: the start).
    """

    def __init__(self, along: np.ndarray | None, field: ClearanceField, radius: float, valid,
                 rng: np.random.Generator, handed_over: np.ndarray | None = None, uniform_share: float = 0.2,
                 heading_sigma: float = 0.25, tries: int = 50):
        if along is not None and along.shape[1] == 2:  # a taut path: headed along each segment
            d = np.diff(along, axis=0)
            headings = np.arctan2(d[:, 1], d[:, 0])
            along = np.column_stack([along, np.append(headings, headings[-1:])])
        self.along = along
        self.cumulative = None if along is None else \
            np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(along[:, :2], axis=0), axis=1))])
        poses = [] if handed_over is None else handed_over[::-1]
        self.handed_over = [tuple(float(v) for v in p) for p in poses for _ in range(HAND_OVER_OFFERS)]
        self.field, self.radius, self.valid, self.rng = field, radius, valid, rng
        self.uniform_share, self.heading_sigma, self.tries = uniform_share, heading_sigma, tries
        self.bounds = field.free_bounds
        self.last: tuple[float, float, float] | None = None

    def sample(self) -> tuple[float, float, float]:
        while self.handed_over:
            pose = self.handed_over.pop()
            if self.valid(pose[0], pose[1]):
                self.last = pose
                return pose
        for _ in range(self.tries):
            pose = self._uniform() if self.rng.random() < self.uniform_share else self._near_corridor()
            if self.valid(pose[0], pose[1]):
                self.last = pose
                return pose
        return self.last if self.last is not None else self._any_valid()

    def _any_valid(self) -> tuple[float, float, float]:
        while True:  # the caller's free space is not empty: its start is in it
            pose = self._uniform()
            if self.valid(pose[0], pose[1]):
                self.last = pose
                return pose

    def _uniform(self) -> tuple[float, float, float]:
        xmin, ymin, xmax, ymax = self.bounds
        return (float(self.rng.uniform(xmin, xmax)), float(self.rng.uniform(ymin, ymax)),
                float(self.rng.uniform(-math.pi, math.pi)))

    def _near_corridor(self) -> tuple[float, float, float]:
        """A point along the corridor (uniform in length), moved by about a quarter of the room the
        robot has there, headed along the corridor."""
        if self.cumulative is None or self.cumulative[-1] <= 0.0:
            return self._uniform()
        s = self.rng.uniform(0.0, self.cumulative[-1])
        i = min(int(np.searchsorted(self.cumulative, s, side="right")) - 1, len(self.along) - 2)
        t = (s - self.cumulative[i]) / max(self.cumulative[i + 1] - self.cumulative[i], 1e-12)
        x, y = self.along[i, :2] + t * (self.along[i + 1, :2] - self.along[i, :2])
        room = max(float(self.field.at(x, y)) - self.radius, self.field.resolution)
        dx, dy = self.rng.normal(0.0, 0.25 * room, 2)
        yaw = self.along[i, 2] + self.rng.normal(0.0, self.heading_sigma)
        return float(x + dx), float(y + dy), float(math.remainder(yaw, 2 * math.pi))
