"""A first path for car-like motion from a grid search over (x, y, heading): Hybrid-A*, as Nav2's
Smac planner does it (Dolgov et al. 2008), made to start OMPL's optimiser near an answer.

Each expansion drives the motion model's own primitives from a node's exact pose: an arc of the
turning radius to the left, a straight, an arc to the right, each turning the heading by one of
``HEADINGS`` bins (so its length is the turning radius times the bin), and for Reeds-Shepp the
same three backwards, costing ``REVERSE_PENALTY`` times their length (as Smac's default). A node
is kept per (cell, heading bin); its cost is the length driven. The heuristic is the grid's
cost-to-go (one Dijkstra from the goal over the coarse grid of ``guidance.py``, which knows the
walls; its steps cost more beside them, so it overestimates a little and the search is greedy,
which a first path may be). Smac also takes the larger of that and the motion model's distance
on an empty map; not done here. Every few expansions, and whenever the grid says the goal is
near, the motion model's own curve to the goal is tried (an analytic expansion); when it is clear
the search is done.

A primitive is clear when the clearance field reads more than the radius at its three points.
With ``curve_clear`` (the exact validator: a clearance margin's trial, which ends when its path is
refused), one that those readings do not certify by the validator's rule (validity.py: each two
neighbours' room beyond the radius adds up to more than the arc between them), nor the readings
halfway between, is handed to it. The validator reads other points, which may read up to a
sub-cell lower, so now and then it still refuses a path (20 of about 230 000 primitives beside
the maze's walls with the full margin, the review measured); without these checks a Reeds-Shepp
car's trial with the full margin was refused in three of six random tight mazes (it kept 0.5-0.9
of the margin there, all of it with them: docs/benchmarks.md, "Tight mazes").
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable

import numpy as np

from planner_service.planning.guidance import PARTLY_FREE_GRIDS, route_grid

HEADINGS = 16
REVERSE_PENALTY = 2.0
SHOT_EVERY = 8  # expansions between analytic expansions
SHOT_NEAR = 2.0  # [m] of grid cost-to-go within which every expansion tries one
SHOT_SPACING = 0.025  # [m] between the points of a shot that the field checks
SHOT_COARSE = 4  # a shot is first checked at this many times the spacing: a blocked one is cheaper
SHOT_SLACK = 1e-3  # [m] beyond the clearance a shot's fine check asks for (see LatticeSearch.shot_spare)


class LatticeSearch:
    """The search, resumable: ``run(seconds)`` searches on for that long, so that it can take turns
    with another planner (staged_solve.py). ``path`` is the poses (N, 3) once found, each joined to
    the next by the motion model's curve (a primitive, or at the end the shot to the goal); ``done``
    says the search has ended (found, or no path: the frontier ran out)."""

    def __init__(self, field, radius: float, model, start, goal_xy, goal_yaw: float | None, goal_tolerance: float,
                 room: bool = True, curve_clear: Callable[[tuple, tuple], bool] | None = None):
        self.field, self.radius, self.model, self.curve_clear = field, radius, model, curve_clear
        self.goal_xy, self.goal_yaw, self.goal_tolerance = goal_xy, goal_yaw, goal_tolerance
        self.path: np.ndarray | None = None
        self.done = False
        self.expansions = 0
        start = tuple(float(v) for v in start)
        for grid in self._grids(route_grid(field, radius, start[:2], goal_xy, room), field, radius):
            goal_cell = grid.nearest_free(*goal_xy)
            if goal_cell is None:
                continue
            self.grid = grid
            self.cost_to_go = grid.search_from(goal_cell, room)[0].reshape(grid.free.shape) * grid.cell
            # The start's own cell must reach the goal: route_grid's snaps a start beside a wall to
            # the nearest free cell, and a search from a cell the grid cannot reach ends at once.
            if math.isfinite(self.h(*start)):
                break
        else:
            self.done = True
            return
        r = model.turning_radius
        self.bin_angle = 2 * math.pi / HEADINGS
        step = r * self.bin_angle
        reverse = model.name == "reeds_shepp"
        primitives = [(turn, way) for way in ((1, -1) if reverse else (1,)) for turn in (-1, 0, 1)]
        offsets = _offsets(primitives, r, step, (1 / 3, 2 / 3, 1.0))  # (P, 3 points, dx dy dyaw), robot's frame
        # A node's heading is the start's plus a whole number of bins: each primitive's points from
        # a node of each heading, rotated once here (an expansion only adds its node's x, y).
        self.turns = [turn * way for turn, way in primitives]  # bins each primitive turns by
        self.rotated = _rotated(offsets, start[2], self.bin_angle).reshape(HEADINGS, len(primitives), 6).tolist()
        # The points halfway between those, for a primitive that they do not certify.
        halfway = _offsets(primitives, r, step, (1 / 6, 1 / 2, 5 / 6))
        self.halfway = _rotated(halfway, start[2], self.bin_angle).reshape(HEADINGS, len(primitives), 6).tolist()
        self.yaw_steps = offsets[:, -1, 2].tolist()
        self.step_costs = [step * (REVERSE_PENALTY if way < 0 else 1.0) for _, way in primitives]
        self.between_points = step / 3  # [m] of arc between a primitive's checked points
        self.cell = max(step * 0.7, grid.cell)
        # A shot ends the path as one motion, which the exact validator then judges by the field at
        # points of its own: each is within half the spacing of a point the shot checked, and the
        # field may read up to a sub-cell diagonal lower there. With that to spare (and a little
        # more, so its bisection certifies before GRAZING) every one of its readings clears.
        self.shot_spare = SHOT_SPACING / 2 + field.resolution * math.sqrt(2) + SHOT_SLACK
        self.nodes = [(start, -1, 0)]  # pose, parent index, heading (bins turned from the start's)
        self.best = {self.key(*start): 0.0}
        self.frontier = [(self.h(*start), 0.0, 0)]

    @staticmethod
    def _grids(first, field, radius: float):
        """``first``, then (built only if asked for) the grid whose cells are free where the disc
        fits somewhere in them."""
        yield first
        yield PARTLY_FREE_GRIDS.get(field, radius)

    def key(self, x, y, yaw):
        return int(math.floor(x / self.cell)), int(math.floor(y / self.cell)), \
            int(round(yaw / self.bin_angle)) % HEADINGS

    def h(self, x, y, _yaw=None) -> float:
        """The grid's cost-to-go (inf where the grid cannot reach the goal)."""
        row, col = self.grid.cell_of(x, y)
        return float(self.cost_to_go[row, col])

    def shot(self, pose) -> tuple[float, float, float] | None:
        """The goal pose, when the field says the motion model's own curve to it from ``pose`` is
        clear: the path ends with that curve, as its last two poses (sampling it, with a
        Reeds-Shepp curve's cusps, took a quarter of a maze search)."""
        goal_xy, model = self.goal_xy, self.model
        yaw = self.goal_yaw if self.goal_yaw is not None else math.atan2(goal_xy[1] - pose[1], goal_xy[0] - pose[0])
        s1, s2 = model.state(*pose), model.state(goal_xy[0], goal_xy[1], yaw)
        word = model.word(s1, s2)
        # Most shots are blocked: seen coarsely first. Then finely, with room to spare (see __init__).
        for spacing, spare in ((SHOT_SPACING * SHOT_COARSE, 0.0), (SHOT_SPACING, self.shot_spare)):
            points = model.positions(s1, s2, spacing, word)
            if not (self.field.at_many(points[:, 0], points[:, 1]) > self.radius + spare).all():
                return None
        return goal_xy[0], goal_xy[1], yaw

    def run(self, seconds: float, expansions: int | None = None) -> bool:
        """Search on for up to ``seconds`` (and up to ``expansions`` expansions in all, if given:
        a budget that does not depend on the machine); whether the search has ended."""
        t_end = time.perf_counter() + seconds
        while not self.done and time.perf_counter() < t_end and (expansions is None or self.expansions < expansions):
            self._expand()
        return self.done

    def _found(self, i: int, goal: tuple[float, float, float] | None) -> None:
        self.path, self.done = _chain(self.nodes, i, goal), True

    def _expand(self) -> None:
        """Expand the frontier's best node."""
        if not self.frontier:
            self.done = True
            return
        _, g, i = heapq.heappop(self.frontier)
        (x, y, yaw), _, heading = self.nodes[i]
        if self.best.get(self.key(x, y, yaw), math.inf) < g - 1e-9:
            return
        self.expansions += 1
        if math.hypot(x - self.goal_xy[0], y - self.goal_xy[1]) <= self.goal_tolerance and self.goal_yaw is None:
            return self._found(i, None)
        if self.expansions % SHOT_EVERY == 0 or self.h(x, y) < SHOT_NEAR:
            goal = self.shot((x, y, yaw))
            if goal is not None:
                return self._found(i, goal)
        at, radius, between = self.field.at, self.radius, self.between_points
        room = at(x, y) - radius
        # In Python, not numpy: on a primitive's three points numpy's overhead is more than the work.
        for p, (ax, ay, bx, by, end_dx, end_dy) in enumerate(self.rotated[heading]):
            end_x, end_y = x + end_dx, y + end_dy
            room_a = at(x + ax, y + ay) - radius
            room_b = at(x + bx, y + by) - radius if room_a > 0 else 0.0
            room_end = at(end_x, end_y) - radius if room_b > 0 else 0.0
            if room_end <= 0:
                continue
            child_yaw = math.remainder(yaw + self.yaw_steps[p], 2 * math.pi)
            k = self.key(end_x, end_y, child_yaw)
            cost = g + self.step_costs[p]
            if cost >= self.best.get(k, math.inf) - 1e-9:
                continue
            hv = self.h(end_x, end_y)
            if not math.isfinite(hv):
                continue
            if min(room + room_a, room_a + room_b, room_b + room_end) <= between and self.curve_clear is not None \
                    and not self._certified(x, y, self.halfway[heading][p], (room, room_a, room_b, room_end)) \
                    and not self.curve_clear((x, y, yaw), (end_x, end_y, child_yaw)):
                continue
            self.best[k] = cost
            self.nodes.append(((end_x, end_y, child_yaw), i, (heading + self.turns[p]) % HEADINGS))
            heapq.heappush(self.frontier, (cost + hv, cost, len(self.nodes) - 1))


    def _certified(self, x: float, y: float, halfway: list, rooms: tuple) -> bool:
        """Whether the points halfway between a primitive's checked ones (``rooms``: the room beyond
        the radius at its node and at those) certify it, each two neighbours half as far apart."""
        at, radius, half = self.field.at, self.radius, self.between_points / 2
        for n in range(3):
            room = at(x + halfway[2 * n], y + halfway[2 * n + 1]) - radius
            if room <= 0 or rooms[n] + room <= half or room + rooms[n + 1] <= half:
                return False
        return True


def _offsets(primitives: list[tuple[int, int]], r: float, step: float, fractions: tuple) -> np.ndarray:
    """Each primitive's points at those ``fractions`` of its length from a pose at the origin
    heading along x: (P, points, [dx, dy, dyaw]). A primitive from any pose is these, rotated and
    moved."""
    table = np.zeros((len(primitives), len(fractions), 3))
    for i, (turn, way) in enumerate(primitives):
        s = np.array(fractions) * step * way
        if turn == 0:
            table[i, :, 0] = s
        else:
            k = turn / r
            table[i, :, 0], table[i, :, 1], table[i, :, 2] = np.sin(k * s) / k, (1 - np.cos(k * s)) / k, k * s
    return table


def _rotated(offsets: np.ndarray, start_yaw: float, bin_angle: float) -> np.ndarray:
    """The primitives' points (dx, dy) from a node heading ``start_yaw`` plus each whole number of
    bins: (HEADINGS, P, points, 2)."""
    yaws = start_yaw + bin_angle * np.arange(HEADINGS)
    c, s = np.cos(yaws)[:, None, None], np.sin(yaws)[:, None, None]
    dx, dy = offsets[None, :, :, 0], offsets[None, :, :, 1]
    return np.stack((c * dx - s * dy, s * dx + c * dy), axis=-1)


def _chain(nodes, i: int, goal: tuple[float, float, float] | None) -> np.ndarray:
    """The poses from the start to node i, and then to the goal a shot reached (if one did)."""
    poses = [goal] if goal is not None else []
    while i >= 0:
        poses.append(nodes[i][0])
        i = nodes[i][1]
    return np.array(poses[::-1], float)
