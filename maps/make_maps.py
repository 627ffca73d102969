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
  between them on that line;
- ``maze_narrow``: a 3.1 m x 4 m serpentine of four walls with 0.5 m corridors and 0.5 m turns;
- ``building``: a 15 m x 15 m floor, a 1.6 m corridor across the middle, four rooms on each
  side with 0.8 m doors onto it, and two doors between neighbouring rooms;
- ``sealed``: the building with the north-east room's door walled up (its goal is cut off);
- ``warehouse``: 60 m x 60 m at 0.03 m per cell (2000 x 2000, stored as PNG): ten rows of racks
  1.2 m deep with 2.4 m aisles, split by three cross aisles, and a loading area along the south.

The benchmark suite's queries on these maps are data beside them, in ``suite.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

RESOLUTION = 0.05
FREE, OCCUPIED = 254, 0
WALL = 0.1


class Canvas:
    def __init__(self, width_m: float, height_m: float, resolution: float = RESOLUTION):
        self.resolution = resolution
        self.w = round(width_m / resolution)
        self.h = round(height_m / resolution)
        self.pixels = np.full((self.h, self.w), FREE, np.uint8)
        self.box(0, 0, width_m, WALL)
        self.box(0, height_m - WALL, width_m, height_m)
        self.box(0, 0, WALL, height_m)
        self.box(width_m - WALL, 0, width_m, height_m)

    def _centres(self):
        xs = (np.arange(self.w) + 0.5) * self.resolution
        ys = (self.h - np.arange(self.h) - 0.5) * self.resolution  # row 0 is the top
        return np.meshgrid(xs, ys, sparse=True)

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
        if self.w * self.h > 1_000_000:  # a big map: PNG keeps the repository small
            import cv2

            image = f"{name}.png"
            cv2.imwrite(str(folder / image), self.pixels, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        else:
            image = f"{name}.pgm"
            header = f"P5\n# {comment}\n{self.w} {self.h}\n255\n".encode()
            (folder / image).write_bytes(header + self.pixels.tobytes())
        (folder / f"{name}.yaml").write_text(
            f"# {comment}\nimage: {image}\nresolution: {self.resolution}\norigin: [0.0, 0.0, 0.0]\n"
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


def maze_narrow() -> Canvas:
    c = Canvas(3.1, 4.0)
    half = WALL / 2
    for i in range(4):  # walls every 0.6 m: 0.5 m corridors, a 0.5 m gap at alternate ends
        x = 0.6 * (i + 1) + 0.05
        c.box(x - half, 0.0, x + half, 3.4) if i % 2 == 0 else c.box(x - half, 0.6, x + half, 4.0)
    return c


DOOR = 0.8
ROOM_WIDTH = 15.0 / 4


def building(sealed: bool = False) -> Canvas:
    c = Canvas(15.0, 15.0)
    corridor = (6.7, 8.3)
    half = WALL / 2
    for y in corridor:
        c.box(0, y - half, 15.0, y + half)
    for i in range(1, 4):  # walls between rooms
        x = i * ROOM_WIDTH
        c.box(x - half, 0, x + half, corridor[0])
        c.box(x - half, corridor[1], x + half, 15.0)
    for i in range(4):  # a door from every room onto the corridor, off the room's centre
        x = i * ROOM_WIDTH + (1.2 if i % 2 else ROOM_WIDTH - 1.2)
        c.clear(x - DOOR / 2, corridor[0] - WALL, x + DOOR / 2, corridor[0] + WALL)
        if not (sealed and i == 3):
            c.clear(x - DOOR / 2, corridor[1] - WALL, x + DOOR / 2, corridor[1] + WALL)
    for x, y in ((ROOM_WIDTH, 2.0), (3 * ROOM_WIDTH, 12.0)):  # doors between neighbouring rooms
        if not (sealed and x > 7.5):
            c.clear(x - WALL, y - DOOR / 2, x + WALL, y + DOOR / 2)
    return c


def sealed() -> Canvas:
    return building(sealed=True)


def warehouse() -> Canvas:
    c = Canvas(60.0, 60.0, resolution=0.03)
    rack_depth, aisle = 1.2, 2.4
    cross_aisles = ((18.0, 21.0), (34.0, 37.0), (50.0, 53.0))
    x = 4.0
    while x + rack_depth < 57.0:  # racks run north-south, from the loading area to the north wall
        y0 = 8.0
        for a0, a1 in cross_aisles:
            c.box(x, y0, x + rack_depth, a0)
            y0 = a1
        c.box(x, y0, x + rack_depth, 58.0)
        x += rack_depth + aisle
    for cx, cy in ((10.0, 4.0), (25.0, 3.0), (40.0, 5.0), (52.0, 3.5)):  # pallets in the loading area
        c.box(cx - 0.6, cy - 0.6, cx + 0.6, cy + 0.6)
    return c


MAPS = {"maze": maze, "door": door, "forest": forest, "cylinder_arena": cylinder_arena,
        "two_cylinders": two_cylinders, "maze_narrow": maze_narrow, "building": building, "sealed": sealed,
        "warehouse": warehouse}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, draw in MAPS.items():
        draw().save(out, name, f"drawn by maps/make_maps.py ({name})")
        print(f"wrote {out / name}.yaml")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
