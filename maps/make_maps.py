#!/usr/bin/env python3
"""Draw the project's own test and demo maps as map_server YAML + PGM files.

    python maps/make_maps.py [OUT_DIR]      (default: the folder of this script)

Every map is drawn from fixed numbers (the forest from a fixed seed), so running this again
writes the same files. Each map is a walled box, 0.05 m per cell, origin at its bottom-left corner:

- ``maze``: a 4 m x 4 m serpentine of 0.1 m walls, 0.7 m corridors and two dead-end stubs;
- ``door``: two 3 m x 3 m rooms joined by a single door 0.3 m wide;
- ``forest``: a 6 m x 4 m field of 60 round trees of radius 0.08 to 0.2 m;
- ``cylinder_arena``: 6 m x 4 m, one cylinder of radius 0.3 m at (3, 2), exactly on the line
  from (1, 2) to (5, 2) (the potential-field exercise);
- ``two_cylinders``: 6 m x 4 m, cylinders at (3, 1.45) and (3, 2.55), radius 0.3 m, a 0.5 m gap
  between them on that line.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

RESOLUTION = 0.05
FREE, OCCUPIED = 254, 0
WALL = 0.1


class Canvas:
    def __init__(self, width_m: float, height_m: float):
        self.w = round(width_m / RESOLUTION)
        self.h = round(height_m / RESOLUTION)
        self.pixels = np.full((self.h, self.w), FREE, np.uint8)
        self.box(0, 0, width_m, WALL)
        self.box(0, height_m - WALL, width_m, height_m)
        self.box(0, 0, WALL, height_m)
        self.box(width_m - WALL, 0, width_m, height_m)

    def _centres(self):
        xs = (np.arange(self.w) + 0.5) * RESOLUTION
        ys = (self.h - np.arange(self.h) - 0.5) * RESOLUTION  # row 0 is the top
        return np.meshgrid(xs, ys)

    def box(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Fill the cells whose centres lie in [x0, x1] x [y0, y1] (metres)."""
        x, y = self._centres()
        self.pixels[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = OCCUPIED

    def clear(self, x0: float, y0: float, x1: float, y1: float) -> None:
        x, y = self._centres()
        self.pixels[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = FREE

    def disc(self, cx: float, cy: float, radius: float) -> None:
        x, y = self._centres()
        self.pixels[(x - cx) ** 2 + (y - cy) ** 2 <= radius ** 2] = OCCUPIED

    def save(self, folder: Path, name: str, comment: str) -> None:
        header = f"P5\n# {comment}\n{self.w} {self.h}\n255\n".encode()
        (folder / f"{name}.pgm").write_bytes(header + self.pixels.tobytes())
        (folder / f"{name}.yaml").write_text(
            f"# {comment}\nimage: {name}.pgm\nresolution: {RESOLUTION}\norigin: [0.0, 0.0, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")


def maze() -> Canvas:
    c = Canvas(4.0, 4.0)
    half = WALL / 2
    # A serpentine: walls at x = 0.8, 1.6, 2.4, 3.2 leaving a gap at alternate ends ...
    for x, (y0, y1) in zip((0.8, 1.6, 2.4, 3.2), ((0.0, 3.2), (0.8, 4.0), (0.0, 3.2), (0.8, 4.0))):
        c.box(x - half, y0, x + half, y1)
    # ... and two dead-end stubs narrowing the corridors to 0.35 m.
    c.box(1.6, 2.0 - half, 2.0, 2.0 + half)
    c.box(3.2, 2.4 - half, 3.6, 2.4 + half)
    return c


def door() -> Canvas:
    c = Canvas(6.0, 3.0)
    c.box(3.0 - WALL / 2, 0, 3.0 + WALL / 2, 3.0)
    c.clear(3.0 - WALL, 1.35, 3.0 + WALL, 1.65)
    return c


def forest() -> Canvas:
    c = Canvas(6.0, 4.0)
    rng = np.random.default_rng(7)
    placed = 0
    while placed < 60:
        x, y = rng.uniform(0.8, 5.2), rng.uniform(0.4, 3.6)
        if min(np.hypot(x - 0.5, y - 2.0), np.hypot(x - 5.5, y - 2.0)) < 0.6:
            continue  # keep the start (0.5, 2) and goal (5.5, 2) areas open
        c.disc(x, y, rng.uniform(0.08, 0.2))
        placed += 1
    return c


def cylinder_arena() -> Canvas:
    c = Canvas(6.0, 4.0)
    c.disc(3.0, 2.0, 0.3)
    return c


def two_cylinders() -> Canvas:
    c = Canvas(6.0, 4.0)
    c.disc(3.0, 1.45, 0.3)
    c.disc(3.0, 2.55, 0.3)
    return c


MAPS = {"maze": maze, "door": door, "forest": forest, "cylinder_arena": cylinder_arena,
        "two_cylinders": two_cylinders}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, draw in MAPS.items():
        draw().save(out, name, f"drawn by maps/make_maps.py ({name})")
        print(f"wrote {out / name}.yaml")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
