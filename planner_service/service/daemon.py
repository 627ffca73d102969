"""``planner-service serve`` and ``planner-service router``: processes that run until signalled."""

from __future__ import annotations

import logging
import os
import signal
import socket
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import zenoh

from planner_service.protocol.limits import MAX_STORE_BYTES, MAX_UPLOAD_BYTES, MAX_UPLOADED_MAPS_MEMORY
from planner_service.service.leftovers import own_temp_folder, sweep_dead_owners
from planner_service.service.zenoh_config import SessionSettings

if TYPE_CHECKING:  # the ROS 2 face (rosbags' types) loads only when it is used
    from planner_service.service.ros2_face import RosFaceSettings

TRANSPORT_SLACK = 1024 * 1024  # over the largest payload: zenoh's framing, and room for our own clear error

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

log = logging.getLogger("planner_service")


class StopSignals:
    """SIGINT and SIGTERM, caught from the moment this is made: make it before start-up work, so
    that a signal during start-up (or just after the ready line) still ends in a clean stop.

    The kernel hands a process's signal to any of its threads, zenoh's own among them. Python runs
    its handler in the main thread, but a main thread blocked on a lock is woken only by a signal
    delivered to itself: 3 of 320 stops under load never ended. So the wait is on the wake-up
    socket, which the C-level handler writes the signal's number to from whichever thread it runs
    on. One per process: it takes the process's one wake-up fd."""

    def __init__(self):
        self._wake_read, self._wake_write = socket.socketpair()
        self._wake_write.setblocking(False)
        signal.set_wakeup_fd(self._wake_write.fileno(), warn_on_full_buffer=False)
        for sig in STOP_SIGNALS:
            signal.signal(sig, _no_default_action)  # a Python handler: the C one writes the wake-up byte

    def wait(self) -> str:
        """Block until a signal has come (at once if one already has); its name."""
        while True:
            for number in self._wake_read.recv(64):
                if number in STOP_SIGNALS:
                    return signal.Signals(number).name


def _no_default_action(_signum, _frame) -> None:
    """Neither KeyboardInterrupt nor the default end: the program's own stop follows the wait."""


@dataclass(frozen=True)
class ServeSettings:
    """What ``planner-service serve`` runs with, built from its flags in the command line."""

    session: SessionSettings = field(default_factory=lambda: SessionSettings(default_mode="peer", serves=True))
    maps_dir: str | None = None  # None: the bundled maps
    prefix: str = "planner"
    workers: int | None = None  # None: one a CPU core
    queue: int | None = None  # requests that may wait for a worker; None: 4 x workers
    id_file: str | None = None  # where to write this instance's id (a container's health check reads it)
    protect_maps: bool = False  # the maps loaded at start-up cannot be replaced by uploads
    store: str | None = None  # a folder: uploaded maps are kept there and loaded at start-up
    store_limit: int = MAX_STORE_BYTES  # bytes the store's maps may take on disk
    maps_memory: int = MAX_UPLOADED_MAPS_MEMORY  # bytes the uploaded maps may hold in memory
    ros: RosFaceSettings | None = None  # the ROS 2 face, if any


def serve(settings: ServeSettings) -> int:
    from planner_service.planning.catalog import default_maps_dir
    from planner_service.planning.maps import load_maps_dir
    from planner_service.service.map_archive import MapArchive
    from planner_service.service.map_replication import ServiceMaps
    from planner_service.service.mapstore import MapStore
    from planner_service.service.server import PlannerService
    from planner_service.service.workers import WorkerPool

    signals = StopSignals()
    sweep_dead_owners()
    own_temp_folder()
    maps_dir = settings.maps_dir or str(default_maps_dir())
    # A bad configuration fails now. Timestamps: each upload's version is one (map_replication.py).
    config = settings.session.config(max_message_bytes=MAX_UPLOAD_BYTES + TRANSPORT_SLACK, timestamping=True)
    archive = MapArchive(settings.store, settings.store_limit) if settings.store else None
    with ExitStack() as cleanup:  # undone in reverse: ROS face, service, session, maps, workers
        # The workers first: their forkserver loads OMPL while this process loads the maps.
        workers = settings.workers or os.cpu_count() or 1
        pool = WorkerPool(workers, settings.queue if settings.queue is not None else 4 * workers)
        cleanup.callback(pool.close)  # a no-op after service.stop() has closed it
        store = MapStore()
        cleanup.callback(store.close)
        startup, problems = load_maps_dir(maps_dir)
        for problem in problems:
            log.warning("map not loaded: %s", problem)
        maps = ServiceMaps(store, archive, protected=set(startup) if settings.protect_maps else set(),
                           memory_limit=settings.maps_memory)
        for m in startup.values():
            maps.add_startup(m)
        restored = maps.restore()
        session = zenoh.open(config)
        cleanup.callback(session.close)
        service = PlannerService(session, maps, pool, settings.prefix)
        service.start()
        cleanup.callback(service.stop)
        if settings.ros is not None:
            from planner_service.service.ros2_face import RosFace

            face = RosFace(service, settings.ros)
            face.start()
            cleanup.callback(face.stop)
        if settings.id_file:
            with open(settings.id_file, "w") as f:
                f.write(service.instance)
        kept = f" ({restored} from the store {settings.store})" if archive else ""
        print(f"planner-service ready: instance {service.instance}, prefix {settings.prefix!r}, "
              f"{settings.session.describe(config)}; maps: {', '.join(store.names()) or 'none'}{kept}; "
              f"{workers} workers", flush=True)
        log.info("%s received: stopping", signals.wait())
    print("planner-service stopped", flush=True)
    return 0


def router(settings: SessionSettings) -> int:
    signals = StopSignals()
    config = settings.config()
    session = zenoh.open(config)
    try:
        print(f"zenoh router ready: {session.zid()}, {settings.describe(config)}", flush=True)
        signals.wait()
    finally:
        session.close()
    print("zenoh router stopped", flush=True)
    return 0
