"""``planner-service serve`` and ``planner-service router``: processes that run until signalled."""

from __future__ import annotations

import logging
import os
import signal
import threading
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import zenoh

from planner_service.protocol.limits import MAX_UPLOAD_BYTES
from planner_service.service.leftovers import own_temp_folder, sweep_dead_owners
from planner_service.service.zenoh_config import SessionSettings

if TYPE_CHECKING:  # the ROS 2 face (rosbags' types) loads only when it is used
    from planner_service.service.ros2_face import RosFaceSettings

TRANSPORT_SLACK = 1024 * 1024  # over the largest payload: zenoh's framing, and room for our own clear error

log = logging.getLogger("planner_service")


class StopSignals:
    """SIGINT and SIGTERM, caught from the moment this is made: make it before start-up work, so
    that a signal during start-up (or just after the ready line) still ends in a clean stop."""

    def __init__(self):
        self.received: list[str] = []
        self._stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, _frame) -> None:
        self.received.append(signal.Signals(signum).name)
        self._stop.set()

    def wait(self) -> str:
        """Block until a signal has come (at once if one already has); its name."""
        self._stop.wait()
        return self.received[0]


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
    ros: RosFaceSettings | None = None  # the ROS 2 face, if any


def serve(settings: ServeSettings) -> int:
    from planner_service.planning.catalog import default_maps_dir
    from planner_service.planning.maps import load_maps_dir
    from planner_service.service.mapstore import MapStore
    from planner_service.service.server import PlannerService
    from planner_service.service.workers import WorkerPool

    signals = StopSignals()
    sweep_dead_owners()
    own_temp_folder()
    maps_dir = settings.maps_dir or str(default_maps_dir())
    config = settings.session.config(max_message_bytes=MAX_UPLOAD_BYTES + TRANSPORT_SLACK)  # a bad one fails now
    with ExitStack() as cleanup:  # undone in reverse: ROS face, service, session, workers, maps
        store = MapStore()
        cleanup.callback(store.close)
        maps, problems = load_maps_dir(maps_dir)
        for problem in problems:
            log.warning("map not loaded: %s", problem)
        for m in maps.values():
            store.put(m)
        workers = settings.workers or os.cpu_count() or 1
        pool = WorkerPool(workers, settings.queue if settings.queue is not None else 4 * workers)
        cleanup.callback(pool.close)  # a no-op after service.stop() has closed it
        session = zenoh.open(config)
        cleanup.callback(session.close)
        service = PlannerService(session, store, pool, settings.prefix,
                                 protected=set(store.names()) if settings.protect_maps else set())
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
        print(f"planner-service ready: instance {service.instance}, prefix {settings.prefix!r}, "
              f"{settings.session.describe(config)}; maps: {', '.join(store.names()) or 'none'}; {workers} workers",
              flush=True)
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
