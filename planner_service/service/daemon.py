"""``planner-service serve`` and ``planner-service router``: processes that run until signalled."""

from __future__ import annotations

import logging
import os
import signal
import threading
from contextlib import ExitStack

import zenoh

from planner_service.protocol.limits import MAX_UPLOAD_BYTES
from planner_service.service.leftovers import own_temp_folder, sweep_dead_owners
from planner_service.service.zenoh_config import make_config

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


def ros_request_fields(text: str | None) -> dict:
    """--ros-request: a JSON object of plan request fields, checked now on a sample request."""
    import json

    from planner_service.protocol.errors import PlanningError
    from planner_service.protocol.requests import parse_plan_request

    if not text:
        return {}
    try:
        fields = json.loads(text)
        if not isinstance(fields, dict) or {"map", "start", "goal"} & set(fields):
            raise ValueError("give a JSON object of request fields other than map, start and goal")
        parse_plan_request({"map": "m", "start": [0, 0, 0], "goal": [1, 1], **fields})
    except (ValueError, PlanningError) as e:
        raise SystemExit(f"planner-service serve: --ros-request: {getattr(e, 'message', e)}") from None
    return fields


def start_ros2_face(args, service, fields: dict):
    """The ROS 2 face beside the JSON keys, with --ros2 (else None); ``fields``: --ros-request's."""
    from planner_service.ros2.flags import wire_from_args

    wire = wire_from_args(args)
    if wire is None:
        return None
    from planner_service.service.ros2_face import RosFace

    face = RosFace(service, wire, args.ros_map_name, request_fields=fields)
    face.start()
    return face


def serve(args) -> int:
    from planner_service.planning.catalog import default_maps_dir
    from planner_service.planning.maps import load_maps_dir
    from planner_service.service.mapstore import MapStore
    from planner_service.service.server import PlannerService
    from planner_service.service.workers import WorkerPool

    signals = StopSignals()
    fields = ros_request_fields(args.ros_request)  # a bad one exits here, before any process or session
    sweep_dead_owners()
    own_temp_folder()
    maps_dir = args.maps or str(default_maps_dir())
    with ExitStack() as cleanup:  # undone in reverse: ROS face, service, session, workers, maps
        store = MapStore()
        cleanup.callback(store.close)
        maps, problems = load_maps_dir(maps_dir)
        for problem in problems:
            log.warning("map not loaded: %s", problem)
        for m in maps.values():
            store.put(m)
        workers = args.workers or os.cpu_count() or 1
        pool = WorkerPool(workers, args.queue if args.queue is not None else 4 * workers)
        cleanup.callback(pool.close)  # a no-op after service.stop() has closed it
        listen = args.listen or (["tcp/127.0.0.1:7447"] if args.mode != "client" else [])
        session = zenoh.open(make_config(mode=args.mode, listen=listen, connect=args.connect or [],
                                         config_file=args.config, multicast_scouting=args.scouting,
                                         max_message_bytes=MAX_UPLOAD_BYTES + TRANSPORT_SLACK, settings=args.cfg))
        cleanup.callback(session.close)
        service = PlannerService(session, store, pool, args.prefix,
                                 protected=set(store.names()) if args.protect_maps else set())
        service.start()
        cleanup.callback(service.stop)
        face = start_ros2_face(args, service, fields)
        if face is not None:
            cleanup.callback(face.stop)
        if args.id_file:
            with open(args.id_file, "w") as f:
                f.write(service.instance)
        print(f"planner-service ready: instance {service.instance}, prefix {args.prefix!r}, {args.mode} "
              f"mode, listening on {', '.join(listen) or 'nothing'}"
              + (f", connecting to {', '.join(args.connect)}" if args.connect else "")
              + f"; maps: {', '.join(store.names()) or 'none'}; {workers} workers", flush=True)
        log.info("%s received: stopping", signals.wait())
    print("planner-service stopped", flush=True)
    return 0


def router(args) -> int:
    signals = StopSignals()
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    session = zenoh.open(make_config(mode="router", listen=listen, connect=args.connect or [],
                                     config_file=args.config, multicast_scouting=args.scouting, settings=args.cfg))
    try:
        print(f"zenoh router ready: {session.zid()} listening on {', '.join(listen)}", flush=True)
        signals.wait()
    finally:
        session.close()
    print("zenoh router stopped", flush=True)
    return 0
