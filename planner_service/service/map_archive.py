"""Uploaded maps on disk (``serve --store DIR``), so that they survive a restart.

Each map is what map_saver writes, ``NAME.yaml`` and an image, plus two keys map_server ignores:
``planner_version`` (the upload's version) and ``planner_hash`` (``OccupancyMap.grid_hash``). A
save writes the image under a new name first, then the YAML that names it; each file is written
to a temporary name, flushed to disk (fsync) and renamed over the old one, so the YAML's rename
is the commit: a crash at any moment leaves the old map or the new one, never a mix. What a crash
can leave (a temporary file, an image no YAML names) is removed with a warning at the next load,
and a map whose image does not match its hash is not loaded.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import yaml

from planner_service.planning.maps import OccupancyMap, load_map, map_saver_files
from planner_service.protocol.errors import PlanningError, invalid_map
from planner_service.protocol.limits import size_text

log = logging.getLogger("planner_service.service.map_archive")

TEMPORARY = ".tmp"


class MapArchive:
    def __init__(self, folder: str | os.PathLike, max_bytes: int):
        """``max_bytes``: the most the folder's maps may take on disk."""
        self.folder = Path(folder)
        self.max_bytes = max_bytes
        self.folder.mkdir(parents=True, exist_ok=True)

    # ---------------------------------------------------------------- writing

    def save(self, occupancy_map: OccupancyMap, version: str) -> None:
        """Write a map (replacing the one of that name) atomically; ``invalid_map`` past the limit."""
        name = occupancy_map.name
        image_name = f"{name}.{hashlib.sha256(version.encode()).hexdigest()[:12]}.pgm"
        yaml_text, pgm = map_saver_files(occupancy_map.cells, occupancy_map.resolution, occupancy_map.origin,
                                         image_name, "planner-service",
                                         {"planner_version": version, "planner_hash": occupancy_map.grid_hash()})
        self._check_room(name, len(pgm) + len(yaml_text))
        old_images = self._images_of(name)
        _write_atomically(self.folder / image_name, pgm)
        _write_atomically(self.folder / f"{name}.yaml", yaml_text.encode())  # the commit
        _sync_folder(self.folder)
        for image in old_images - {image_name}:
            (self.folder / image).unlink(missing_ok=True)

    def _check_room(self, name: str, size: int) -> None:
        replaced = sum(self._size(f) for f in [f"{name}.yaml", *self._images_of(name)])
        used = sum(p.stat().st_size for p in self.folder.iterdir() if p.is_file()) - replaced
        if used + size > self.max_bytes:
            raise invalid_map(f"storing map {name!r} ({size_text(size)}) would take the map store to "
                              f"{size_text(used + size)}, more than its {size_text(self.max_bytes)} "
                              "(serve --store-limit)")

    def _size(self, file_name: str) -> int:
        path = self.folder / file_name
        return path.stat().st_size if path.exists() else 0

    def _images_of(self, name: str) -> set[str]:
        yaml_path = self.folder / f"{name}.yaml"
        if not yaml_path.exists():
            return set()
        try:
            return {str(_keys(yaml_path)["image"])}
        except (OSError, ValueError, KeyError, yaml.YAMLError):
            return set()

    # ---------------------------------------------------------------- reading

    def load(self) -> list[tuple[OccupancyMap, str]]:
        """Every map saved here with its version; what a crash left is removed, with a warning."""
        for leftover in self.folder.glob(f"*{TEMPORARY}"):
            log.warning("map store %s: removing %s, half-written when the service last stopped", self.folder,
                        leftover.name)
            leftover.unlink()
        loaded, named = [], set()
        for yaml_path in sorted(self.folder.glob("*.yaml")):
            try:
                keys = _keys(yaml_path)
                named.add(str(keys.get("image")))
                occupancy_map = load_map(yaml_path)
                version, expected = keys["planner_version"], keys["planner_hash"]
            except (PlanningError, OSError, ValueError, KeyError, yaml.YAMLError) as e:
                log.warning("map store %s: %s not loaded (%s)", self.folder, yaml_path.name, getattr(e, "message", e))
                continue
            if occupancy_map.grid_hash() != expected:
                log.warning("map store %s: %s not loaded: its image does not match its hash", self.folder,
                            yaml_path.name)
                continue
            loaded.append((occupancy_map, str(version)))
        for image in self.folder.glob("*.pgm"):
            if image.name not in named:
                log.warning("map store %s: removing %s, an image no map names (a save cut short)", self.folder,
                            image.name)
                image.unlink()
        return loaded


def _keys(yaml_path: Path) -> dict:
    keys = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    if not isinstance(keys, dict):
        raise ValueError("not a map YAML")
    return keys


def _write_atomically(path: Path, data: bytes) -> None:
    temporary = path.with_name(path.name + TEMPORARY)
    with open(temporary, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, path)


def _sync_folder(folder: Path) -> None:
    """Make the renames durable (the folder's entries)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
