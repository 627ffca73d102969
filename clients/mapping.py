"""Occupancy-grid mapping with known poses: a log-odds grid updated from laser scans.

For each scan, the cells crossed by a beam are observed free and the cell at a beam's end (when it
returned something) observed occupied; a cell is updated once per scan (occupied wins over free).
A beam that returned nothing (at or beyond ``range_max``, or +inf as REP 117 has it) says only that
the first few metres were free: it clears up to ``no_return_range`` (5 m, Cartographer's
``missing_data_ray_length``), never out to a long-range scanner's limit (a SICK's 81.91 m no-return
would erase every wall behind the beam). NaN, -inf and ranges below ``range_min`` say nothing.
Log-odds are clamped, so a cell can change its mind when the world does. The grid converts to a
nav_msgs/OccupancyGrid (row-major from the bottom-left cell, -1 for never observed) and saves as
a map_server YAML + PGM that the planner's loader reads back.

Poses come from the simulator, so this is mapping, not SLAM: pose correction by scan matching
(what slam_toolbox or Cartographer add) would plug in where ``update`` takes the scan's pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner_service.planning.maps import cells_from_occupancy, map_saver_files

L_FREE, L_OCCUPIED = -0.85, 1.2  # one observation: p = 0.30 free, 0.77 occupied
L_MIN, L_MAX = -4.0, 4.0
NO_RETURN_RANGE = 5.0  # [m] of free space a beam that returned nothing clears


@dataclass
class GridSpec:
    width: int
    height: int
    resolution: float
    origin: tuple[float, float]


def beam_reach(scan: dict, no_return_range: float = NO_RETURN_RANGE) -> float:
    """How far from the scanner a scan marks anything: its farthest return, or the free space a
    beam that returned nothing clears; 0 for a scan that says nothing."""
    try:
        ranges = np.asarray(scan["ranges"], float)
        low, high = float(scan["range_min"]), float(scan["range_max"])
    except (KeyError, TypeError, ValueError):
        return 0.0
    with np.errstate(invalid="ignore"):
        returned = ranges[np.isfinite(ranges) & (ranges >= low) & (ranges < high)]
        nothing = bool(((ranges >= high) & ~np.isnan(ranges)).any())
    return max(float(returned.max(initial=0.0)), min(high, no_return_range) if nothing else 0.0)


class OccupancyGridMapper:
    def __init__(self, spec: GridSpec, no_return_range: float = NO_RETURN_RANGE):
        self.spec = spec
        self.no_return_range = no_return_range
        self.log_odds = np.zeros((spec.height, spec.width), np.float32)  # row 0 at the bottom (y = origin)
        self.observed = np.zeros((spec.height, spec.width), bool)
        self._scratch = np.zeros(spec.height * spec.width, bool)
        self.scans = 0

    def _cells(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = self.spec.resolution
        cols = np.floor((xs - self.spec.origin[0]) / res)
        rows = np.floor((ys - self.spec.origin[1]) / res)
        inside = (cols >= 0) & (cols < self.spec.width) & (rows >= 0) & (rows < self.spec.height)  # before the cast
        return rows[inside].astype(np.intp) * self.spec.width + cols[inside].astype(np.intp), inside

    def update(self, scan: dict, pose: tuple[float, float, float], weight: float = 1.0) -> None:
        """Fold one scan (sensor_msgs/LaserScan fields) taken at ``pose`` into the grid, its
        evidence counted ``weight`` times (SLAM folds sparse keyframes, each worth several scans)."""
        x, y, yaw = pose
        ranges = np.asarray(scan["ranges"], float)
        angles = yaw + scan["angle_min"] + np.arange(len(ranges)) * scan["angle_increment"]
        with np.errstate(invalid="ignore"):
            returned = np.isfinite(ranges) & (ranges >= scan["range_min"]) & (ranges < scan["range_max"])
            nothing = (ranges >= scan["range_max"]) & ~np.isnan(ranges)  # +inf included
        clear = min(float(scan["range_max"]), self.no_return_range)
        reach = np.where(returned, ranges, np.where(nothing, clear, 0.0))
        # Nothing beyond the grid's far corner can be marked: a huge range_max (bad input, or a
        # long-range scanner on a small grid) must not make the beams long.
        s = self.spec
        corners = np.array([[s.origin[0], s.origin[1]], [s.origin[0] + s.width * s.resolution,
                                                          s.origin[1] + s.height * s.resolution]])
        reach = np.minimum(reach, float(np.hypot(*np.abs(corners - (x, y)).max(axis=0))) + s.resolution)
        step = self.spec.resolution / 2
        # Free: points along each beam, up to half a cell before its end.
        t = np.arange(0.0, float(reach.max(initial=0.0)), step)
        along = t[None, :] < (reach[:, None] - step)
        px = x + np.cos(angles)[:, None] * t[None, :]
        py = y + np.sin(angles)[:, None] * t[None, :]
        free, _ = self._cells(px[along], py[along])
        # A return is a point on the obstacle's surface, on a cell edge as often as not: the
        # obstacle is the cell a quarter cell beyond it, not the free cell in front of it.
        beyond = ranges[returned] + self.spec.resolution / 4
        hit, _ = self._cells(x + np.cos(angles[returned]) * beyond, y + np.sin(angles[returned]) * beyond)
        # Once per cell and scan, occupied over free: marks in a scratch mask instead of sorting.
        mask = self._scratch
        mask[:] = False
        mask[free] = True
        mask[hit] = False
        flat = self.log_odds.ravel()
        flat[mask] += weight * L_FREE
        seen = self.observed.ravel()
        seen |= mask
        mask[:] = False
        mask[hit] = True
        flat[mask] += weight * L_OCCUPIED
        seen |= mask
        np.clip(flat, L_MIN, L_MAX, out=flat)
        self.scans += 1

    def occupancy(self) -> np.ndarray:
        """OccupancyGrid values (-1 never observed, 0..100 percent), row 0 at the bottom."""
        p = 1.0 - 1.0 / (1.0 + np.exp(self.log_odds.astype(np.float64)))
        return np.where(self.observed, np.rint(p * 100), -1).astype(np.int8)

    def occupancy_grid(self) -> dict:
        s = self.spec
        return {"width": s.width, "height": s.height, "resolution": s.resolution,
                "origin": [s.origin[0], s.origin[1], 0.0], "data": self.occupancy().ravel().tolist()}

    def save(self, folder: str | Path, name: str) -> Path:
        """Write ``name.yaml`` + ``name.pgm`` as map_saver does (254 free, 0 occupied, 205 unknown)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        cells = cells_from_occupancy(np.flipud(self.occupancy()))  # image row 0 is the top of the map
        yaml_text, pgm = map_saver_files(cells, self.spec.resolution, self.spec.origin, f"{name}.pgm", "planner-mapper")
        (folder / f"{name}.pgm").write_bytes(pgm)
        yaml_path = folder / f"{name}.yaml"
        yaml_path.write_text(yaml_text)
        return yaml_path
