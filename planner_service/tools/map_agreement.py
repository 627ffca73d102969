"""How well a built map agrees with the true map (the mapping tests, benches and demos score with it)."""

from __future__ import annotations

import numpy as np

from planner_service.planning.maps import FREE, UNKNOWN


def agreement_with(built, truth) -> tuple[float, int]:
    """Of the cells the built map decided (free or occupied), the fraction on which the true map,
    looked up at the same place, agrees about free / not free; and how many cells that is."""
    rows, cols = np.nonzero(built.cells != UNKNOWN)
    if not rows.size:
        return 0.0, 0
    res = built.resolution
    xs = built.origin[0] + (cols + 0.5) * res
    ys = built.origin[1] + (built.height - rows - 0.5) * res
    tc = np.floor((xs - truth.origin[0]) / truth.resolution).astype(int)
    tr = truth.height - 1 - np.floor((ys - truth.origin[1]) / truth.resolution).astype(int)
    inside = (tc >= 0) & (tc < truth.width) & (tr >= 0) & (tr < truth.height)
    built_free = built.cells[rows[inside], cols[inside]] == FREE
    true_free = truth.cells[tr[inside], tc[inside]] == FREE
    return float(np.mean(built_free == true_free)), int(inside.sum())

