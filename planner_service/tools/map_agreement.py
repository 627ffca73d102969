"""How well a built map agrees with the true map (the mapping tests, benches and demos score with it).

Occupied and free cells are scored apart, because most cells are free: a mapper that never marks
an obstacle would otherwise look good.

- occupied precision: of the cells the built map calls occupied, the share the true map calls occupied;
- occupied recall: of the true map's obstacle surfaces the robot saw (occupied cells that share an edge
  with a cell the built map calls free), the share the built map calls occupied;
- free agreement: of the cells the built map calls free, the share the true map calls free;
- agreement: of the cells both maps decide (occupied or free), the share where they say the same.

Each built cell is compared with the true map's cell under its centre.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from planner_service.planning.maps import FREE, OCCUPIED, UNKNOWN

FACING = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)  # a surface faces free space across an edge


@dataclass(frozen=True)
class MapAgreement:
    occupied_precision: float
    occupied_recall: float
    free_agreement: float
    agreement: float
    occupied_cells: int  # the built map's
    free_cells: int  # the built map's
    seen_surface_cells: int  # true obstacle cells sharing an edge with a built free cell

    def as_dict(self) -> dict:
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}


def map_agreement(built, truth) -> MapAgreement:
    true_cells = truth_under(built, truth)  # UNKNOWN outside the true map
    built_occ, built_free = built.cells == OCCUPIED, built.cells == FREE
    true_occ = true_cells == OCCUPIED
    next_to_free = cv2.dilate(built_free.astype(np.uint8), FACING).astype(bool)
    surface = true_occ & next_to_free
    return MapAgreement(
        occupied_precision=_share(true_occ[built_occ]),
        occupied_recall=_share(built_occ[surface]),
        free_agreement=_share(true_cells[built_free] == FREE),
        agreement=_share((built.cells == true_cells)[(built_occ | built_free) & (true_occ | (true_cells == FREE))]),
        occupied_cells=int(built_occ.sum()), free_cells=int(built_free.sum()),
        seen_surface_cells=int(surface.sum()))


def truth_under(built, truth) -> np.ndarray:
    """The true map's cell under the centre of each built cell (UNKNOWN where the true map ends)."""
    rows, cols = np.indices(built.cells.shape)
    xs = built.origin[0] + (cols + 0.5) * built.resolution
    ys = built.origin[1] + (built.height - rows - 0.5) * built.resolution
    tc = np.floor((xs - truth.origin[0]) / truth.resolution).astype(int)
    tr = truth.height - 1 - np.floor((ys - truth.origin[1]) / truth.resolution).astype(int)
    inside = (tc >= 0) & (tc < truth.width) & (tr >= 0) & (tr < truth.height)
    out = np.full(built.cells.shape, UNKNOWN, np.uint8)
    out[inside] = truth.cells[tr[inside], tc[inside]]
    return out


def _share(hits: np.ndarray) -> float:
    return float(np.mean(hits)) if hits.size else 0.0
