"""The service's maps, shared by every worker process without a private copy each.

The service process owns the maps. For each map version it writes the cells and each clearance
field it needs into anonymous memory files (``memfd_create``) and from then on reads them back
memory-mapped, as do the workers: one copy in RAM however many workers there are. A worker opens
a file through the service's descriptor (``/proc/<service pid>/fd/<n>``); the files have no name
anywhere, so the kernel frees them when the last process holding one ends: a killed service
leaves nothing behind. A :class:`MapHandle` is the small, picklable description of one version
that travels with each job; an upload makes a new version and swaps it in at once, while jobs
already dispatched keep the handle (and so the files) of the version they started on. A
version's files are closed when it is no longer current and no job holds it.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from planner_service.planning.clearance import TARGET_SUBCELL, ClearanceField
from planner_service.planning.maps import OccupancyMap
from planner_service.protocol.errors import ErrorCode, PlanningError


@dataclass(frozen=True)
class MapHandle:
    name: str
    generation: int  # this store's count of the maps it was given (not the map's replicated version)
    resolution: float
    origin: tuple[float, float, float]
    cells_path: str
    occupancy_path: str
    fields: dict = field(default_factory=dict)  # unknown_is_free -> (ClearanceField meta, path)


def _save(array: np.ndarray, label: str) -> tuple[int, str, np.ndarray]:
    """``array`` in a new anonymous memory file: its descriptor, the path other processes open it
    by, and the array memory-mapped back from it."""
    fd = os.memfd_create(f"planner-service-{label}", os.MFD_CLOEXEC)
    with os.fdopen(os.dup(fd), "wb") as f:
        np.save(f, array)
    path = f"/proc/{os.getpid()}/fd/{fd}"
    return fd, path, np.load(path, mmap_mode="r")


def open_map(handle: MapHandle) -> OccupancyMap:
    """The map of a handle, memory-mapped (what a worker plans on)."""
    m = OccupancyMap(name=handle.name, resolution=handle.resolution, origin=handle.origin,
                     cells=np.load(handle.cells_path, mmap_mode="r"),
                     occupancy=np.load(handle.occupancy_path, mmap_mode="r"), source="shared")
    for unknown_is_free, (meta, path) in handle.fields.items():
        m.attach_clearance(unknown_is_free, replace(meta, values=np.load(path, mmap_mode="r")))
    return m


class MapStore:
    def __init__(self):
        self._lock = threading.Lock()
        self._files: dict[tuple[str, int], list[int]] = {}  # descriptors of each version's files
        self._field_paths: dict[tuple[tuple[str, int], bool], str] = {}
        self._current: dict[str, tuple[MapHandle, OccupancyMap]] = {}
        self._holds: dict[tuple[str, int], int] = {}
        self._subcell: dict[tuple[str, int], float] = {}
        self._generation = 0
        self._building = threading.Lock()  # one clearance field built at a time, outside ``_lock``

    # ---------------------------------------------------------------- writing

    def put(self, occupancy_map: OccupancyMap, fields: tuple[bool, ...] = (False,),
            subcell: float = TARGET_SUBCELL) -> MapHandle:
        """Add or replace a map (atomically: a lookup sees the old version or the new one).

        ``fields`` are the clearance fields built now (by ``unknown_is_free``); any other is built
        on the first request that needs it. ``subcell`` is the fields' finest sub-cell.
        """
        with self._lock:
            self._generation += 1
            generation = self._generation
        key = (occupancy_map.name, generation)
        cells_fd, cells_path, cells = _save(np.ascontiguousarray(occupancy_map.cells), "cells")
        occupancy_fd, occupancy_path, occupancy = _save(np.ascontiguousarray(occupancy_map.occupancy), "occupancy")
        with self._lock:
            self._files[key] = [cells_fd, occupancy_fd]
        handle = MapHandle(occupancy_map.name, generation, occupancy_map.resolution, occupancy_map.origin,
                           cells_path, occupancy_path)
        shared = OccupancyMap(name=occupancy_map.name, resolution=occupancy_map.resolution,
                              origin=occupancy_map.origin, cells=cells, occupancy=occupancy,
                              source=occupancy_map.source)
        self._subcell[occupancy_map.name, generation] = subcell
        for unknown_is_free in fields:
            handle = replace(handle, fields={**handle.fields,
                                             unknown_is_free: self._field_entry(handle, shared, unknown_is_free)})
        with self._lock:
            old = self._current.get(occupancy_map.name)
            self._current[occupancy_map.name] = (handle, shared)
        if old is not None:
            self._maybe_remove(old[0])
        return handle

    def _field_entry(self, handle: MapHandle, shared: OccupancyMap, unknown_is_free: bool) -> tuple:
        """This version's clearance field as a handle holds it (meta, file), built now if not yet."""
        key = (handle.name, handle.generation)
        with self._building:
            if not shared.has_clearance(unknown_is_free):
                built = ClearanceField.from_map(shared, unknown_is_free, self._subcell[key])
                fd, path, values = _save(built.values, "clearance")
                with self._lock:
                    self._files[key].append(fd)
                    self._field_paths[key, unknown_is_free] = path
                shared.attach_clearance(unknown_is_free, replace(built, values=values))
            path = self._field_paths[key, unknown_is_free]
        return replace(shared.clearance(unknown_is_free), values=None), path

    # ---------------------------------------------------------------- reading

    def names(self) -> list[str]:
        with self._lock:
            return sorted(self._current)

    def get(self, name: str) -> OccupancyMap:
        with self._lock:
            entry = self._current.get(name)
        if entry is None:
            known = ", ".join(self.names()) or "none"
            raise PlanningError(ErrorCode.UNKNOWN_MAP, f"no map named {name!r} (loaded: {known})")
        return entry[1]

    def acquire(self, name: str, unknown_is_free: bool) -> tuple[MapHandle, OccupancyMap]:
        """The current version of a map, with the field a request needs, held until released.

        A missing field is built without holding the store's lock (a big map takes a while), so
        requests on other maps, and uploads, go on meanwhile."""
        self.get(name)  # unknown_map if absent
        with self._lock:
            handle, shared = self._current[name]
            key = (name, handle.generation)
            self._holds[key] = self._holds.get(key, 0) + 1
        if unknown_is_free not in handle.fields:
            try:
                handle = self._with_field(handle, shared, unknown_is_free)
            except BaseException:
                self.release(handle)
                raise
        return handle, shared

    def _with_field(self, handle: MapHandle, shared: OccupancyMap, unknown_is_free: bool) -> MapHandle:
        entry = self._field_entry(handle, shared, unknown_is_free)
        with self._lock:
            current = self._current.get(handle.name)
            if current is not None and current[0].generation == handle.generation:
                self._current[handle.name] = (replace(current[0], fields={**current[0].fields, unknown_is_free: entry}),
                                              shared)
        return replace(handle, fields={**handle.fields, unknown_is_free: entry})

    def release(self, handle: MapHandle) -> None:
        key = (handle.name, handle.generation)
        with self._lock:
            self._holds[key] -= 1
            if self._holds[key] == 0:
                del self._holds[key]
        self._maybe_remove(handle)

    def _maybe_remove(self, handle: MapHandle) -> None:
        key = (handle.name, handle.generation)
        with self._lock:
            current = self._current.get(handle.name)
            if (current and current[0].generation == handle.generation) or key in self._holds:
                return
        with self._lock:
            self._subcell.pop(key, None)
            for unknown_is_free in (False, True):
                self._field_paths.pop((key, unknown_is_free), None)
            fds = self._files.pop(key, [])
        for fd in fds:  # the memory goes once every worker has unmapped it too
            os.close(fd)

    def shared_bytes(self) -> int:
        with self._lock:
            return sum(os.fstat(fd).st_size for fds in self._files.values() for fd in fds)

    def close(self) -> None:
        with self._lock:
            fds = [fd for fds in self._files.values() for fd in fds]
            self._files.clear()
        for fd in fds:
            os.close(fd)
