"""Is the goal's region cut off from the start? One search over the clearance field tells.

The free space of a disc of radius r is where the clearance exceeds r. Two sub-cells whose
least clearance both exceed r, side by side or corner to corner, are joined by free points (the
field holds each sub-cell's minimum), so the 8-connected components of ``field > r`` are pieces
of free space. The field is cautious (by up to a sub-cell diagonal), so a corridor that is just
wide enough can look closed: the answer "cut off" means no corridor was found with that margin.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planner_service.planning.clearance import ClearanceField
from planner_service.planning.field_cache import FieldCache


def same_free_region(field: ClearanceField, radius: float, a: tuple[float, float], b: tuple[float, float],
                     cache: FieldCache | None = None) -> bool:
    """Whether a and b lie in one piece of free space at ``radius``; ``cache`` None: the shared one."""
    labels = (cache or REGIONS).get(field, radius)
    la, lb = (labels[cell(field, *p)] for p in (a, b))
    return bool(la != 0 and la == lb)


def label_free_regions(field: ClearanceField, radius: float) -> np.ndarray:
    """Labels of the pieces of free space (0: not free)."""
    _, labels = cv2.connectedComponents((np.asarray(field.values) > radius).astype(np.uint8), connectivity=8)
    return labels


REGIONS = FieldCache(label_free_regions)  # a service asks on every request; the search takes milliseconds


def cell(field: ClearanceField, x: float, y: float) -> tuple[int, int]:
    rows, cols = field.values.shape
    col = min(max(math.floor((x - field.x0) / field.resolution), 0), cols - 1)
    row = min(max(math.floor((field.y_top - y) / field.resolution), 0), rows - 1)
    return row, col
