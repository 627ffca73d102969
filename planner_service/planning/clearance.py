"""The clearance field: how far each point of the map is from the nearest obstacle, in metres.

Obstacle cells are squares, and everything outside the map counts as obstacle (a robot must stay
inside its map). The field is stored on a grid of *sub-cells* (each map cell split ``factor`` x
``factor`` times) and each sub-cell holds the exact minimum, over the points of that sub-cell, of the
Euclidean distance to the nearest obstacle square. So ``at(x, y)`` is a guaranteed lower bound of the
true clearance of the point (x, y), never optimistic, and too small by at most one sub-cell diagonal.

A disc robot of radius r at (x, y) is clear of every obstacle when ``at(x, y) > r``: one lookup per
point, whatever the radius. The field is 1-Lipschitz with respect to the true clearance: a point
whose clearance is c certifies every point within c - r of it, which the motion validator uses to
skip ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from planner_service.protocol.errors import invalid_map
from planner_service.protocol.limits import MAX_FIELD_CELLS

# Sub-cells are made this small at most (metres) ...
TARGET_SUBCELL = 0.0125
# ... or this, for maps uploaded at run time (a mapper sends one a second: speed over tightness).
UPLOAD_SUBCELL = 0.025
# ... unless the field would then hold more cells than MAX_FIELD_CELLS (protocol/limits.py).


@dataclass(frozen=True)
class ClearanceField:
    values: np.ndarray  # float32 (rows, cols), row 0 at the top; includes a 1-sub-cell border
    resolution: float  # metres per sub-cell
    factor: int  # sub-cells per map cell, along each axis
    x0: float  # world x of the left edge of column 0 (the border)
    y_top: float  # world y of the top edge of row 0 (the border)
    map_bounds: tuple[float, float, float, float]
    free_bounds: tuple[float, float, float, float]  # bounding box of the points with clearance > 0

    @classmethod
    def from_map(cls, occupancy_map, unknown_is_free: bool = False,
                 target_subcell: float = TARGET_SUBCELL) -> ClearanceField:
        obstacles = occupancy_map.obstacles(unknown_is_free)
        factor = choose_factor(occupancy_map.resolution, obstacles.shape, target_subcell)
        sub = occupancy_map.resolution / factor
        # The distance transform is exact to float32 rounding; shaving a millionth keeps every value
        # at or below the true distance.
        values = clearance_grid(obstacles, factor) * np.float32(sub * (1.0 - 1e-6))
        xmin, ymin, xmax, ymax = occupancy_map.bounds
        x0, y_top = xmin - sub, ymax + sub
        free = values > 0
        rows, cols = np.flatnonzero(free.any(axis=1)), np.flatnonzero(free.any(axis=0))
        free_bounds = (float(x0 + cols[0] * sub), float(y_top - (rows[-1] + 1) * sub),
                       float(x0 + (cols[-1] + 1) * sub), float(y_top - rows[0] * sub)) if rows.size else \
            (xmin, ymin, xmax, ymax)
        values.setflags(write=False)
        return cls(values, sub, factor, x0, y_top, (xmin, ymin, xmax, ymax), free_bounds)

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    @cached_property
    def _lookup(self) -> tuple:
        """What ``at`` needs, gathered once: it is called for every point a validator checks."""
        rows, cols = self.values.shape
        return memoryview(self.values.ravel()), rows, cols, 1.0 / self.resolution, self.x0, self.y_top

    def __getstate__(self):  # the memoryview is rebuilt after pickling, not pickled
        state = dict(self.__dict__)
        state.pop("_lookup", None)
        return state

    def at(self, x: float, y: float) -> float:
        """Clearance of one point (0 outside the map)."""
        flat, rows, cols, inv, x0, y_top = self._lookup
        col = math.floor((x - x0) * inv)
        row = math.floor((y_top - y) * inv)
        if 0 <= row < rows and 0 <= col < cols:
            return flat[row * cols + col]
        return 0.0

    def at_many(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Clearance of many points at once (0 outside the map)."""
        inv = 1.0 / self.resolution
        rows, cols = self.values.shape
        c = np.floor((xs - self.x0) * inv)
        r = np.floor((self.y_top - ys) * inv)
        # Anything outside lands on the border, whose clearance is 0. (The ufuncs, not np.clip: its
        # wrapper costs more than the work on the few dozen points of a lattice's shot.)
        np.minimum(np.maximum(c, 0, out=c), cols - 1, out=c)
        np.minimum(np.maximum(r, 0, out=r), rows - 1, out=r)
        return self.values[r.astype(np.intp), c.astype(np.intp)]

    def is_inside(self, x: float, y: float) -> bool:
        xmin, ymin, xmax, ymax = self.map_bounds
        return xmin <= x < xmax and ymin <= y < ymax


def choose_factor(resolution: float, shape: tuple[int, int], target_subcell: float = TARGET_SUBCELL) -> int:
    """Sub-cells per cell: as many as make them ``target_subcell`` small, as few as fit the limit."""
    rows, cols = shape
    if (rows + 2) * (cols + 2) > MAX_FIELD_CELLS:
        raise invalid_map(f"a {cols} x {rows} map needs more than the {MAX_FIELD_CELLS} clearance cells allowed")
    wanted = max(1, math.ceil(resolution / target_subcell - 1e-9))
    fits = max(1, math.isqrt(MAX_FIELD_CELLS // (rows * cols)))  # (r f + 2)(c f + 2) > r c f^2: check below
    factor = min(wanted, fits)
    while factor > 1 and (rows * factor + 2) * (cols * factor + 2) > MAX_FIELD_CELLS:
        factor -= 1
    return factor


def clearance_grid(obstacles: np.ndarray, factor: int) -> np.ndarray:
    """Per sub-cell, the least distance (in sub-cells) from any of its points to an obstacle square.

    Between two squares of side 1 whose centres are (i, j) apart, the least distance is
    hypot(max(|i|-1, 0), max(|j|-1, 0)): the centre distance to the obstacles grown by one sub-cell
    in each of the 8 directions. So: upsample, add the outside border, dilate 3x3, distance
    transform (exact Euclidean).
    """
    blocked = obstacles.astype(np.uint8)
    if factor > 1:
        blocked = np.repeat(np.repeat(blocked, factor, axis=0), factor, axis=1)
    blocked = cv2.copyMakeBorder(blocked, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=1)
    blocked = cv2.dilate(blocked, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=1)
    free = (blocked == 0).astype(np.uint8)
    return cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
