"""One map on every instance: uploads carry a version, reach every live instance, and the newest
version of each name wins everywhere.

A map's version is the zenoh timestamp its upload was given by the instance that took it (zenoh's
hybrid logical clock: ``<NTP64 time>/<zenoh id>``, totally ordered, so two uploads of one name at
once are ordered the same way on every instance). The instance that takes an upload installs it,
stores it (``serve --store``) and publishes it on ``P/replication/maps/<name>``; every instance
subscribes there and installs what is newer than what it has. An instance that starts asks the
live instances for their maps (``get P/replication/maps/*``, every instance answers from its
queryable) before it reports itself ready, takes the newest of each, and publishes those of its
own (from its store) that are newer than what it heard, so that the instances converge. Maps from
``--maps`` have no version: any upload of that name is newer, unless ``--protect-maps``.

On the wire a map is an ``.npz`` (numpy, no pickles): its cells, its OccupancyGrid values and a
JSON header (name, version, resolution, origin), checked on arrival as an upload is.
"""

from __future__ import annotations

import io
import json
import logging
import threading
import time

import numpy as np
import orjson
import zenoh

from planner_service.planning.clearance import UPLOAD_SUBCELL
from planner_service.planning.maps import OccupancyMap, check_map_name, map_from_cells
from planner_service.protocol.errors import PlanningError, invalid_map
from planner_service.protocol.limits import size_text
from planner_service.protocol.replies import MapInfo, version_order
from planner_service.service.map_archive import MapArchive
from planner_service.service.mapstore import MapStore

log = logging.getLogger("planner_service.service.map_replication")

SYNC_TIMEOUT = 10.0  # s: the start-up query to the live instances


# ---------------------------------------------------------------------------- the wire form


def encode_replica(occupancy_map: OccupancyMap, version: str) -> bytes:
    header = {"name": occupancy_map.name, "version": version, "resolution": occupancy_map.resolution,
              "origin": list(occupancy_map.origin)}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, cells=np.ascontiguousarray(occupancy_map.cells, np.uint8),
                        occupancy=np.ascontiguousarray(occupancy_map.occupancy, np.int8),
                        header=np.frombuffer(json.dumps(header).encode(), np.uint8))
    return buffer.getvalue()


def decode_replica(payload: bytes) -> tuple[OccupancyMap, str]:
    """A replicated map, checked as an upload is (``invalid_map``), with its version."""
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            header = json.loads(bytes(npz["header"]).decode())
            cells, occupancy = npz["cells"].copy(), npz["occupancy"].copy()
        name, version = check_map_name(header["name"]), str(header["version"])
        resolution, origin = header["resolution"], header["origin"]
        version_order(version)
    except (OSError, ValueError, KeyError, TypeError, EOFError) as e:
        raise invalid_map(f"a replicated map that does not decode ({type(e).__name__}: {e})") from None
    return map_from_cells(cells, occupancy, resolution, origin, name, f"replicated map {name!r}"), version


# ---------------------------------------------------------------------------- the maps of an instance


class ServiceMaps:
    """The maps an instance serves, with their versions: from ``--maps``, from its store, from
    uploads (its own and, replicated, the other instances')."""

    def __init__(self, store: MapStore, archive: MapArchive | None = None, protected: set[str] = frozenset(),
                 memory_limit: int | None = None):
        """``protected``: names uploads may not replace; ``memory_limit``: the most bytes (cells and
        values) the versioned maps may hold in memory."""
        self.store, self.archive = store, archive
        self.protected = set(protected)
        self.memory_limit = memory_limit
        self._versions: dict[str, str | None] = {}
        self._sizes: dict[str, int] = {}  # the versioned maps' bytes in memory
        self._installing = threading.Lock()  # newest-wins check and install, one map at a time
        self.session: zenoh.Session | None = None
        self.prefix = "planner"
        self._declared: list = []

    # ---------------------------------------------------------------- reading

    def names(self) -> list[str]:
        return self.store.names()

    def version(self, name: str) -> str | None:
        return self._versions.get(name)

    def versions(self) -> dict[str, str | None]:
        return {name: self._versions.get(name) for name in self.store.names()}

    def info(self, name: str) -> MapInfo:
        return self.store.get(name).info(self._versions.get(name))

    def all_info(self) -> list[MapInfo]:
        return [self.info(name) for name in self.store.names()]

    # ---------------------------------------------------------------- installing

    def add_startup(self, occupancy_map: OccupancyMap) -> None:
        """A map from ``--maps``: no version, its fields built now."""
        self.store.put(occupancy_map)
        self._versions[occupancy_map.name] = None

    def restore(self) -> int:
        """The store's maps, installed as they were saved; how many."""
        restored = 0
        for occupancy_map, version in self.archive.load() if self.archive else []:
            try:
                restored += self.offer(occupancy_map, version, "restored from the store", store=False)
            except PlanningError as e:
                log.warning("map %s in the store not restored: %s", occupancy_map.name, e.message)
        return restored

    def upload(self, occupancy_map: OccupancyMap, how: str = "uploaded") -> MapInfo:
        """An upload this instance takes: versioned now, installed, stored and published; its info
        (or the info of a newer version of that name, which wins)."""
        name = occupancy_map.name
        if name in self.protected:
            raise invalid_map(f"map {name!r} was loaded at start-up and is protected (serve --protect-maps): "
                              "upload it under another name")
        version = str(self.session.new_timestamp())
        if self.offer(occupancy_map, version, how):
            self._publish(occupancy_map, version)
        return self.info(name)

    def offer(self, occupancy_map: OccupancyMap, version: str, how: str, store: bool = True) -> bool:
        """Install a map if it is newer than the one of that name; whether it was."""
        name = occupancy_map.name
        if name in self.protected:
            log.info("map %s (%s) not installed: protected (serve --protect-maps)", name, how)
            return False
        with self._installing:
            if version_order(version) <= version_order(self._versions.get(name)) and name in self._versions:
                return False
            if name in self._versions and self.store.get(name).grid_hash() == occupancy_map.grid_hash():
                if store and self.archive is not None:
                    self.archive.save(occupancy_map, version)
                self._versions[name] = version  # the same map, newer: every instance agrees on the version
                return True
            self._check_memory(occupancy_map)
            if store and self.archive is not None:
                self.archive.save(occupancy_map, version)
            # Fields are built for the first request that needs one, a little coarser than for maps
            # loaded at start-up: a mapper uploads every second.
            self.store.put(occupancy_map, fields=(), subcell=UPLOAD_SUBCELL)
            self._versions[name] = version
            self._sizes[name] = occupancy_map.cells.nbytes + occupancy_map.occupancy.nbytes
        log.info("map %s %s (%d x %d cells, version %s)", name, how, occupancy_map.width, occupancy_map.height,
                 version)
        self._announce(name)
        return True

    def _check_memory(self, occupancy_map: OccupancyMap) -> None:
        if self.memory_limit is None:
            return
        size = occupancy_map.cells.nbytes + occupancy_map.occupancy.nbytes
        held = sum(self._sizes.values()) - self._sizes.get(occupancy_map.name, 0)
        if held + size > self.memory_limit:
            raise invalid_map(f"map {occupancy_map.name!r} ({size_text(size)}) would take the uploaded maps to "
                              f"{size_text(held + size)} of memory, more than the {size_text(self.memory_limit)} "
                              "this service keeps (serve --maps-memory)")

    # ---------------------------------------------------------------- zenoh

    def join(self, session: zenoh.Session, prefix: str) -> None:
        """Take part in replication: hear uploads, catch up with the live instances, answer the
        next ones (call before reporting ready)."""
        self.session, self.prefix = session, prefix
        key = f"{prefix}/replication/maps/*"
        self._declared.append(session.declare_subscriber(key, self._on_replica))
        heard = self._catch_up(key)
        self._declared.append(session.declare_queryable(key, self._on_sync_query))
        for name, version in self.versions().items():  # ours, newer than what the others have
            if version is not None and version_order(version) > version_order(heard.get(name)):
                self._publish(self.store.get(name), version)

    def leave(self) -> None:
        for declared in self._declared:
            declared.undeclare()
        self._declared.clear()

    def _catch_up(self, key: str) -> dict[str, str]:
        """Every live instance's maps, the newest of each installed; the versions heard."""
        heard: dict[str, str] = {}
        t0 = time.monotonic()
        for reply in self.session.get(key, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
                                      timeout=SYNC_TIMEOUT):
            if reply.ok is None:
                continue
            replica = self._decode(reply.ok.payload.to_bytes())
            if replica is None:
                continue
            occupancy_map, version = replica
            if version_order(version) > version_order(heard.get(occupancy_map.name)):
                heard[occupancy_map.name] = version
            try:
                self.offer(occupancy_map, version, "from a live instance")
            except PlanningError as e:
                log.warning("map %s from a live instance not installed: %s", occupancy_map.name, e.message)
        log.info("caught up with the live instances in %.3f s: %d maps heard", time.monotonic() - t0, len(heard))
        return heard

    def _on_replica(self, sample: zenoh.Sample) -> None:
        replica = self._decode(sample.payload.to_bytes())
        if replica is None:
            return
        try:
            self.offer(*replica, "replicated")
        except PlanningError as e:
            log.warning("replicated map %s not installed: %s", replica[0].name, e.message)
        except Exception:  # noqa: BLE001 - the subscription must go on
            log.exception("replicated map %s not installed", replica[0].name)

    def _on_sync_query(self, query: zenoh.Query) -> None:
        with query:
            for name, version in self.versions().items():
                if version is not None:
                    query.reply(f"{self.prefix}/replication/maps/{name}", encode_replica(self.store.get(name), version))

    def _decode(self, payload: bytes) -> tuple[OccupancyMap, str] | None:
        try:
            return decode_replica(payload)
        except PlanningError as e:
            log.warning("%s", e.message)
            return None

    def _publish(self, occupancy_map: OccupancyMap, version: str) -> None:
        self.session.put(f"{self.prefix}/replication/maps/{occupancy_map.name}", encode_replica(occupancy_map, version))

    def _announce(self, name: str) -> None:
        """Tell controllers driving on this map that it changed (so they replan)."""
        if self.session is not None:
            self.session.put(f"{self.prefix}/events/maps/{name}", orjson.dumps(self.info(name).wire()))

