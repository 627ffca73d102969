"""ROS map_server maps: YAML + PGM/PNG read exactly as map_server reads them, and OccupancyGrids.

The result is an :class:`OccupancyMap`: a grid of cells, row 0 at the top (largest y), each cell
free, occupied or unknown, plus the nav_msgs/OccupancyGrid values (-1, 0..100) they came from.
Any problem with a map raises ``PlanningError(invalid_map)`` naming the file and what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from planner_service.planning.clearance import ClearanceField
from planner_service.planning.exact_clearance import ExactClearance
from planner_service.planning.image_header import read_image_header
from planner_service.protocol.errors import invalid_map, short_value
from planner_service.protocol.limits import (
    MAX_FIELD_CELLS,
    MAX_MAP_CELLS,
    MAX_MAP_EXTENT,
    MAX_RESOLUTION,
    MAX_YAML_BYTES,
    MIN_RESOLUTION,
)
from planner_service.protocol.replies import MapInfo

FREE, OCCUPIED, UNKNOWN = 0, 1, 2
MODES = ("trinary", "scale", "raw")
MAP_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")


@dataclass
class OccupancyMap:
    """A loaded map. ``cells`` holds FREE / OCCUPIED / UNKNOWN, row 0 at the top."""

    name: str
    resolution: float
    origin: tuple[float, float, float]
    cells: np.ndarray  # uint8, (height, width)
    occupancy: np.ndarray  # int8, (height, width): -1 unknown, 0..100 percent
    source: str = ""
    _fields: dict = field(default_factory=dict, repr=False, compare=False)
    _hash: str | None = field(default=None, repr=False, compare=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def __getstate__(self):  # picklable, to hand a map to another process
        state = self.__dict__.copy()
        del state["_lock"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._lock = threading.Lock()

    @property
    def height(self) -> int:
        return int(self.cells.shape[0])

    @property
    def width(self) -> int:
        return int(self.cells.shape[1])

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        x0, y0 = self.origin[0], self.origin[1]
        return (x0, y0, x0 + self.width * self.resolution, y0 + self.height * self.resolution)

    def obstacles(self, unknown_is_free: bool = False) -> np.ndarray:
        """Boolean mask of the cells a robot must not touch."""
        if unknown_is_free:
            return self.cells == OCCUPIED
        return self.cells != FREE

    def clearance(self, unknown_is_free: bool = False) -> ClearanceField:
        """The clearance field of this map, built once per setting and then shared."""
        field = self._fields.get(unknown_is_free)
        if field is not None:
            return field
        with self._lock:
            if unknown_is_free not in self._fields:
                self._fields[unknown_is_free] = ClearanceField.from_map(self, unknown_is_free)
            return self._fields[unknown_is_free]

    def exact_clearance(self, unknown_is_free: bool = False) -> ExactClearance:
        """Exact clearance at a few points (a reply's waypoints), built once per setting."""
        key = ("exact", unknown_is_free)
        with self._lock:
            if key not in self._fields:
                self._fields[key] = ExactClearance(self.obstacles(unknown_is_free), self.resolution, self.bounds)
            return self._fields[key]

    def has_clearance(self, unknown_is_free: bool) -> bool:
        """Whether that clearance field is built (or attached) already."""
        return unknown_is_free in self._fields

    def attach_clearance(self, unknown_is_free: bool, field: ClearanceField) -> None:
        """Use a field built elsewhere (the service's, in shared memory) as this map's."""
        with self._lock:
            self._fields[unknown_is_free] = field

    def grid_hash(self) -> str:
        """What planning sees of the map (size, resolution, origin, each cell free, occupied or
        unknown), hashed: two maps with one hash plan alike. (A map's cells are never changed in
        place, so it is computed once.)"""
        if self._hash is None:
            digest = hashlib.sha256(f"{self.width}x{self.height}@{self.resolution!r}:{self.origin!r}".encode())
            digest.update(np.ascontiguousarray(self.cells, np.uint8).tobytes())
            self._hash = digest.hexdigest()[:16]
        return self._hash

    def info(self, version: str | None = None) -> MapInfo:
        return MapInfo(name=self.name, width=self.width, height=self.height, resolution=self.resolution,
                       origin=self.origin, bounds=self.bounds,
                       free_fraction=round(float(np.count_nonzero(self.cells == FREE)) / self.cells.size, 6),
                       version=version, hash=self.grid_hash())


def load_map(yaml_path: str | os.PathLike, name: str | None = None) -> OccupancyMap:
    """Load a map_server YAML file and the image it names (relative to the YAML's folder)."""
    path = Path(yaml_path)
    _, meta, image_path, image_bytes = read_map_files(path)
    return map_from_image(meta, image_bytes, name or path.stem, f"{path} (image {image_path.name})")


def read_map_files(yaml_path: str | os.PathLike) -> tuple[str, dict[str, Any], Path, bytes]:
    """A map YAML's text, its checked keys, and the path and bytes of the image it names."""
    path = Path(yaml_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise invalid_map(f"{path}: cannot read the map YAML ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise invalid_map(f"{path}: the map YAML is not UTF-8 text") from None
    meta = parse_map_yaml(text, str(path))
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    try:
        image_bytes = image_path.read_bytes()
    except OSError as e:
        raise invalid_map(f"{path}: cannot read its image {image_path} ({e.strerror or e})") from None
    return text, meta, image_path, image_bytes


def load_maps_dir(folder: str | os.PathLike) -> tuple[dict[str, OccupancyMap], list[str]]:
    """Every ``*.yaml`` map in a folder, by name, and the problems with those that failed."""
    maps: dict[str, OccupancyMap] = {}
    problems: list[str] = []
    for yaml_path in sorted(Path(folder).glob("*.yaml")):
        try:
            maps[yaml_path.stem] = load_map(yaml_path)
        except Exception as e:  # noqa: BLE001 - a bad map must not stop the others from loading
            problems.append(getattr(e, "message", str(e)))
    return maps, problems


def map_from_upload(yaml_text: str, image_bytes: bytes, name: str) -> OccupancyMap:
    """A map uploaded as the text of its YAML and the bytes of its image."""
    meta = parse_map_yaml(yaml_text, f"uploaded map {name!r}")
    return map_from_image(meta, image_bytes, name, f"uploaded map {name!r}")


class MapYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading a map YAML as map_server (yaml-cpp) does: ``1e-2`` is the
    number 0.01 (YAML 1.1 would make it a string), and aliases are refused (a map YAML has no
    use for them, and a few nested ones expand to gigabytes)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise yaml.composer.ComposerError(None, None, "aliases (*name) are not allowed in a map YAML",
                                              self.peek_event().start_mark)
        return super().compose_node(parent, index)


MapYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))


def parse_map_yaml(text: str, where: str) -> dict[str, Any]:
    """Check and normalise the keys of a map_server YAML file."""
    if len(text) > MAX_YAML_BYTES:
        raise invalid_map(f"{where}: the YAML has {len(text)} characters, more than the {MAX_YAML_BYTES} allowed")
    try:
        doc = yaml.load(text, Loader=MapYamlLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        raise invalid_map(f"{where}: not valid YAML ({_one_line(e)})") from None
    except RecursionError:
        raise invalid_map(f"{where}: the YAML is nested too deeply") from None
    except ValueError:  # Python refuses integers of more than 4300 digits
        raise invalid_map(f"{where}: the YAML holds a number with too many digits") from None
    if not isinstance(doc, dict):
        raise invalid_map(f"{where}: the YAML is not a mapping of keys")
    missing = [k for k in ("image", "resolution", "origin") if k not in doc]
    if missing:
        raise invalid_map(f"{where}: missing key(s) {', '.join(missing)}")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise invalid_map(f"{where}: 'image' must be a file name")
    resolution, origin = _check_geometry(doc["resolution"], doc["origin"], where)
    occupied = _finite_number(doc.get("occupied_thresh", 0.65), "occupied_thresh", where)
    free = _finite_number(doc.get("free_thresh", 0.196), "free_thresh", where)
    if not 0.0 <= free < occupied <= 1.0:
        raise invalid_map(f"{where}: thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1 "
                          f"(got free {free}, occupied {occupied})")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise invalid_map(f"{where}: 'negate' must be 0 or 1 (got {short_value(negate)})")
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in MODES:
        raise invalid_map(f"{where}: 'mode' must be one of {', '.join(MODES)} (got {short_value(mode)})")
    mode = mode.lower()
    return {"image": image.strip(), "resolution": resolution, "origin": origin,
            "occupied_thresh": occupied, "free_thresh": free, "negate": bool(negate), "mode": mode}


def map_from_image(meta: dict[str, Any], image_bytes: bytes, name: str, where: str) -> OccupancyMap:
    image = decode_image(image_bytes, where)
    occupancy, cells = classify_pixels(image, meta)
    return _finish(name, meta["resolution"], meta["origin"], cells, occupancy, where)


def decode_image(data: bytes, where: str) -> np.ndarray:
    """Decode PGM/PPM/PNG bytes (8 or 16 bit, grey or colour), refusing truncated files.

    The size is read from the header and checked before decoding: a small file can claim
    billions of pixels."""
    if len(data) == 0:
        raise invalid_map(f"{where}: the image is empty")
    header = read_image_header(data, where)
    check_cell_count(header.width, header.height, where)
    header.check_complete(where)
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as e:
        raise invalid_map(f"{where}: the image cannot be decoded ({_one_line(e)[:200]})") from None
    if image is None or image.size == 0:
        raise invalid_map(f"{where}: the image cannot be decoded (not a readable PGM/PNG, or truncated)")
    if image.dtype not in (np.uint8, np.uint16):
        raise invalid_map(f"{where}: unsupported pixel type {image.dtype} (8- or 16-bit images only)")
    if image.shape[:2] != (header.height, header.width):
        raise invalid_map(f"{where}: the image decodes to {image.shape[1]} x {image.shape[0]}, "
                          f"not the {header.width} x {header.height} its header says")
    return image


def check_cell_count(width: int, height: int, where: str) -> None:
    """A map's size against the limits: its cells, and the clearance field it will need."""
    if width * height > MAX_MAP_CELLS or (width + 2) * (height + 2) > MAX_FIELD_CELLS:
        raise invalid_map(f"{where}: {width} x {height} cells is more than a map may have ({MAX_MAP_CELLS} "
                          f"cells, and {MAX_FIELD_CELLS} with a one-cell border)")


def classify_pixels(image: np.ndarray, meta: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Pixels to OccupancyGrid values and FREE/OCCUPIED/UNKNOWN cells, as map_server does."""
    maxval = float(np.iinfo(image.dtype).max)
    alpha_opaque = np.ones(image.shape[:2], bool)
    if image.ndim == 3:
        channels = image.shape[2]
        if channels == 4:
            alpha_opaque = image[:, :, 3] == np.iinfo(image.dtype).max
        if channels in (2, 4):
            colour = image[:, :, : channels - 1]
        else:
            colour = image
        value = colour.astype(np.float64).mean(axis=2)
    else:
        value = image.astype(np.float64)
    mode = meta["mode"]
    if mode == "raw":
        raw = np.rint(value)
        occupancy = np.where(raw <= 100, raw, -1).astype(np.int8)
        return occupancy, cells_from_occupancy(occupancy, meta["free_thresh"], meta["occupied_thresh"])
    shade = value / maxval
    occ = shade if meta["negate"] else 1.0 - shade
    free = occ < meta["free_thresh"]
    occupied = occ > meta["occupied_thresh"]
    occupancy = np.full(value.shape, -1, np.int8)
    occupancy[free] = 0
    occupancy[occupied] = 100
    if mode == "scale":
        between = ~free & ~occupied & alpha_opaque
        span = meta["occupied_thresh"] - meta["free_thresh"]
        occupancy[between] = np.rint((occ[between] - meta["free_thresh"]) / span * 100.0).astype(np.int8)
        occupancy[~alpha_opaque] = -1
        free &= alpha_opaque
        occupied &= alpha_opaque
    cells = np.full(value.shape, UNKNOWN, np.uint8)
    cells[free] = FREE
    cells[occupied] = OCCUPIED
    return occupancy, cells


def cells_from_occupancy(occupancy: np.ndarray, free_thresh: float = 0.196,
                         occupied_thresh: float = 0.65) -> np.ndarray:
    """nav_msgs/OccupancyGrid values to cells: -1 unknown, <= free% free, >= occupied% occupied."""
    cells = np.full(occupancy.shape, UNKNOWN, np.uint8)
    known = occupancy >= 0
    cells[known & (occupancy <= free_thresh * 100.0)] = FREE
    cells[known & (occupancy >= occupied_thresh * 100.0)] = OCCUPIED
    return cells


# ---------------------------------------------------------------- OccupancyGrid


def map_from_occupancy_grid(grid: Any, name: str) -> OccupancyMap:
    """A nav_msgs/OccupancyGrid given as a dict (row-major from the bottom-left cell)."""
    where = f"occupancy grid {name!r}"
    if not isinstance(grid, dict):
        raise invalid_map(f"{where}: must be an object with width, height, resolution, origin, data")
    missing = [k for k in ("width", "height", "resolution", "origin", "data") if k not in grid]
    if missing:
        raise invalid_map(f"{where}: missing field(s) {', '.join(missing)}")
    width, height = grid["width"], grid["height"]
    for key, v in (("width", width), ("height", height)):
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise invalid_map(f"{where}: '{key}' must be a positive integer")
    check_cell_count(width, height, where)
    resolution, origin = _check_geometry(grid["resolution"], grid["origin"], where)
    data = grid["data"]
    if not isinstance(data, list) or len(data) != width * height:
        got = f"{len(data)} values" if isinstance(data, list) else type(data).__name__
        raise invalid_map(f"{where}: 'data' must be a list of width x height = {width * height} values (got {got})")
    if not set(map(type, data)) <= {int}:  # no floats, strings, booleans (numpy would convert them)
        raise invalid_map(f"{where}: 'data' must hold integers from -1 to 100")
    try:
        values = np.array(data, dtype=np.int64)
    except OverflowError:
        raise invalid_map(f"{where}: 'data' must hold integers from -1 to 100") from None
    return map_from_occupancy_values(values, width, height, resolution, origin, name, where)


def map_from_occupancy_values(values: np.ndarray, width: int, height: int, resolution, origin, name: str,
                              where: str) -> OccupancyMap:
    """OccupancyGrid values (width x height of them, row-major from the bottom-left cell) as a map."""
    check_cell_count(width, height, where)
    resolution, origin = _check_geometry(resolution, origin, where)
    if values.size != width * height:
        raise invalid_map(f"{where}: {values.size} values for width x height = {width * height}")
    if values.size and (values.min() < -1 or values.max() > 100):
        raise invalid_map(f"{where}: 'data' must hold integers from -1 to 100")
    occupancy = np.flipud(values.astype(np.int8).reshape(height, width)).copy()
    cells = cells_from_occupancy(occupancy)
    return _finish(name, resolution, origin, cells, occupancy, where)


def map_saver_files(cells: np.ndarray, resolution: float, origin, image_name: str, creator: str,
                    extra: dict[str, str] | None = None) -> tuple[str, bytes]:
    """The YAML text and PGM bytes map_saver writes for these cells (254 free, 0 occupied, 205
    unknown; trinary thresholds), which read back as exactly these cells. ``extra`` YAML keys
    (strings) are added; map_server ignores them."""
    pixels = np.full(cells.shape, 205, np.uint8)
    pixels[cells == FREE] = 254
    pixels[cells == OCCUPIED] = 0
    height, width = cells.shape
    pgm = f"P5\n# CREATOR: {creator} {resolution:.3f} m/pix\n{width} {height}\n255\n".encode() + pixels.tobytes()
    yaml_text = (f"image: {image_name}\nresolution: {resolution!r}\norigin: [{origin[0]!r}, {origin[1]!r}, 0.0]\n"
                 "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
                 + "".join(f"{key}: {json.dumps(value)}\n" for key, value in (extra or {}).items()))
    return yaml_text, pgm


def map_from_cells(cells: np.ndarray, occupancy: np.ndarray, resolution, origin, name: str,
                   where: str) -> OccupancyMap:
    """A map from its cells and OccupancyGrid values as OccupancyMap holds them (row 0 at the
    top), checked as any map is (``invalid_map``)."""
    if cells.dtype != np.uint8 or occupancy.dtype != np.int8 or cells.ndim != 2 or cells.shape != occupancy.shape:
        raise invalid_map(f"{where}: cells (uint8) and values (int8) of one 2-D shape are needed")
    check_cell_count(cells.shape[1], cells.shape[0], where)
    resolution, origin = _check_geometry(resolution, origin, where)
    if cells.size and cells.max() > UNKNOWN:
        raise invalid_map(f"{where}: cells must be free, occupied or unknown")
    if occupancy.size and (occupancy.min() < -1 or occupancy.max() > 100):
        raise invalid_map(f"{where}: values must be integers from -1 to 100")
    return _finish(name, resolution, origin, cells, occupancy, where)


def occupancy_grid(occupancy: np.ndarray, resolution: float, origin) -> dict:
    """OccupancyGrid values with row 0 at the top (as in ``OccupancyMap.occupancy``) as the
    nav_msgs/OccupancyGrid dict of PROTOCOL.md (row-major from the bottom-left cell)."""
    occupancy = np.asarray(occupancy)
    return {"width": int(occupancy.shape[1]), "height": int(occupancy.shape[0]), "resolution": float(resolution),
            "origin": [float(origin[0]), float(origin[1]), 0.0], "data": np.flipud(occupancy).ravel().tolist()}


# ---------------------------------------------------------------- helpers


def check_map_name(name: Any) -> str:
    if not isinstance(name, str) or not MAP_NAME.match(name):
        raise invalid_map(f"map name {name!r} must be 1 to 128 letters, digits, '_', '-' or '.'")
    return name


def _finish(name, resolution, origin, cells, occupancy, where) -> OccupancyMap:
    far = max(abs(origin[0]), abs(origin[1])) + max(cells.shape) * resolution
    if far > MAX_MAP_EXTENT:
        raise invalid_map(f"{where}: the map reaches {far:.3g} m from (0, 0), farther than the "
                          f"{MAX_MAP_EXTENT:.0e} m allowed")
    if not np.any(cells == FREE):
        raise invalid_map(f"{where}: the map has no free cell, so nothing can be planned on it")
    return OccupancyMap(name=name, resolution=float(resolution), origin=tuple(map(float, origin)),
                        cells=cells, occupancy=occupancy, source=where)


def _check_geometry(resolution: Any, origin: Any, where: str) -> tuple[float, tuple[float, float, float]]:
    resolution = _finite_number(resolution, "resolution", where)
    if not MIN_RESOLUTION <= resolution <= MAX_RESOLUTION:
        raise invalid_map(f"{where}: 'resolution' must be from {MIN_RESOLUTION} to {MAX_RESOLUTION} m per cell "
                          f"(got {resolution})")
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise invalid_map(f"{where}: 'origin' must be [x, y, yaw]")
    ox, oy, oyaw = (_finite_number(v, "origin", where) for v in origin)
    if abs(oyaw) > 1e-9:
        raise invalid_map(f"{where}: rotated map origins (yaw {oyaw}) are not supported; yaw must be 0")
    return resolution, (ox, oy, 0.0)


def _finite_number(v: Any, key: str, where: str) -> float:
    try:
        value = float(v) if _is_plain_number(v) else math.nan
    except OverflowError:  # an integer too big for a float
        value = math.nan
    if not math.isfinite(value):
        raise invalid_map(f"{where}: '{key}' must be a finite number (got {short_value(v)})")
    return value


def _is_plain_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split())
