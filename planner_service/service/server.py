"""The zenoh face of the service: a thin adapter from queries to the planning core (PROTOCOL.md).

Callbacks only parse, check and hand over; planning happens in the worker pool and its answer is
sent from the pool's thread. Every query gets exactly one answer: a reply or an error reply
(``{"error": {"code", "message"}}``), mapped from ``PlanningError`` in one place (``_fail``).

Keys, with ``P`` the prefix (``planner`` by default) and ``ID`` this instance's zenoh id:

- ``P/plan``: plan requests; declared *complete*, so a generic client's query is answered by one
  instance, not computed by all of them;
- ``P/instances/ID/plan``: the same, for this instance only (what the client library uses to
  share load and to fail over);
- ``P/maps``, ``P/maps/<name>`` (with a payload: upload), ``P/health``; ``P/instances/ID/health``
  and ``P/instances/ID/maps/<name>``, the same for this instance only;
- ``P/validate``: is a path (``{"map", "path", "robot_radius", "unknown_is_free"}``) still clear
  on the current map? ``{"map", "valid", "first_invalid"}``;
- ``P/events/maps/<name>``: a publication after each new version of that map;
- ``P/replication/maps/<name>``: maps between instances (map_replication.py);
- liveliness token ``P/instances/ID`` while this instance serves; its load is published on
  ``P/instances/ID/load`` whenever it changes and every second.
"""

from __future__ import annotations

import base64
import binascii
import logging
import threading
import time

import orjson
import zenoh

from planner_service import __version__
from planner_service.planning.checks import check_request
from planner_service.planning.maps import check_map_name, map_from_occupancy_grid, map_from_upload
from planner_service.planning.validity import check_spacing, first_invalid_waypoint
from planner_service.protocol.errors import ErrorCode, PlanningError, invalid_map
from planner_service.protocol.limits import MAX_UPLOAD_BYTES
from planner_service.protocol.replies import Health, MapInfo, MapsReply, Reply, ValidateReply, parse_validate_request
from planner_service.protocol.requests import decode_json_object, parse_plan_request
from planner_service.service.admission import UploadRate, client_of
from planner_service.service.map_replication import ServiceMaps
from planner_service.service.workers import Job, WorkerPool

log = logging.getLogger("planner_service.service.server")

LOAD_PERIOD = 1.0  # the load is published at least this often ...
LOAD_MIN_INTERVAL = 0.05  # ... and at most this often (clients add their own requests in flight)


class PlannerService:
    def __init__(self, session: zenoh.Session, maps: ServiceMaps, pool: WorkerPool, prefix: str = "planner"):
        self.session = session
        self.maps = maps
        self.store = maps.store
        self.pool = pool
        self.prefix = prefix
        self.instance = str(session.zid())
        self.started = time.time()
        self._closing = False
        self.served = 0
        self._last_load = 0.0
        self._declared: list = []
        self._token = None
        self._publisher = None
        self._stop_load = threading.Event()
        self._load_changed = threading.Event()  # a change came too soon after the last publication
        self._load_lock = threading.Lock()  # read and put as one: an older load must not follow a newer
        pool.on_change = self.publish_load
        self.uploads = UploadRate()

    # ---------------------------------------------------------------- lifecycle

    def start(self) -> None:
        """Catch up with the other instances' maps, then serve (the liveliness token last)."""
        self.maps.join(self.session, self.prefix)
        p, me = self.prefix, f"{self.prefix}/instances/{self.instance}"
        self._publisher = self.session.declare_publisher(f"{me}/load")
        for key, handler, complete in ((f"{p}/plan", self.on_plan, True), (f"{me}/plan", self.on_plan, True),
                                       (f"{p}/maps", self.on_maps, True), (f"{p}/maps/*", self.on_map, True),
                                       (f"{me}/maps/*", self.on_map, True),
                                       (f"{p}/validate", self.on_validate, True),
                                       (f"{p}/health", self.on_health, False),
                                       (f"{me}/health", self.on_health, True)):
            self._declared.append(self.session.declare_queryable(key, handler, complete=complete))
        self._token = self.session.liveliness().declare_token(me)
        threading.Thread(target=self._load_heartbeat, name="planner-load", daemon=True).start()

    def stop(self, grace: float = 1.0) -> None:
        """Stop taking queries, answer or fail what is in flight, then leave the network."""
        self._closing = True
        self._stop_load.set()
        self._load_changed.set()
        if self._token is not None:
            self._token.undeclare()
        self.pool.close(grace)
        for q in self._declared:
            q.undeclare()
        self._declared.clear()
        self.maps.leave()

    # ---------------------------------------------------------------- answers

    @staticmethod
    def _reply(query: zenoh.Query, body: bytes | Reply) -> None:
        payload = body if isinstance(body, bytes) else body.to_json()
        with query:
            query.reply(query.key_expr, payload, encoding="application/json")

    @staticmethod
    def _fail(query: zenoh.Query, error: PlanningError) -> None:
        with query:
            query.reply_err(orjson.dumps(error.to_dict()), encoding="application/json")

    def _guard(self, query: zenoh.Query, what: str, fn) -> None:
        """Run one handler; whatever it raises becomes that query's one error reply."""
        try:
            fn()
        except PlanningError as e:
            log.info("%s -> %s: %s", what, e.code.value, e.message)
            self._fail(query, e)
        except Exception as e:  # noqa: BLE001 - the service keeps serving
            log.exception("%s failed", what)
            self._fail(query, PlanningError(ErrorCode.INTERNAL, f"{what} failed: {type(e).__name__}: {e}"))

    # ---------------------------------------------------------------- plan

    def on_plan(self, query: zenoh.Query) -> None:
        self._guard(query, "plan", lambda: self._plan(query))

    def _plan(self, query: zenoh.Query) -> None:
        request = parse_plan_request(_payload(query))
        client = client_of(query.attachment.to_bytes() if query.attachment is not None else None)

        def done(result) -> None:
            if isinstance(result, PlanningError):
                self._fail(query, result)
            else:
                self._reply(query, result)

        self.submit_plan(request, client, done)

    def submit_plan(self, request, client: str, done) -> Job:
        """Check a parsed request and hand it to the pool; ``done(reply JSON bytes or PlanningError)``
        is called once, from the pool's thread. Raises PlanningError for a request refused at once.
        The job returned can be given to ``cancel``."""
        if self._closing:
            raise PlanningError(ErrorCode.BUSY, "the service is shutting down")
        handle, shared = self.store.acquire(request.map, request.unknown_is_free)
        t0 = time.perf_counter()

        def finished(result):
            self.store.release(handle)
            self.served += 1
            elapsed = time.perf_counter() - t0
            if isinstance(result, PlanningError):
                log.info("plan map=%s planner=%s motion=%s -> %s (%.3f s): %s", request.map, request.planner,
                         request.motion, result.code.value, elapsed, result.message)
            else:
                log.info("plan map=%s planner=%s motion=%s -> ok (%.3f s)", request.map, request.planner,
                         request.motion, elapsed)
            done(result)

        try:
            check_request(request, shared)
            job = Job(request, handle, finished, client)
            self.pool.submit(job)
        except BaseException:
            self.store.release(handle)
            raise
        return job

    def cancel(self, job: Job) -> bool:
        """Stop a plan submitted here (its ``done`` gets ``internal: canceled``); False if it had ended."""
        return self.pool.cancel(job)

    # ---------------------------------------------------------------- maps and health

    def on_maps(self, query: zenoh.Query) -> None:
        self._guard(query, "maps", lambda: self._reply(
            query, MapsReply(maps=self.maps.all_info())))

    def on_map(self, query: zenoh.Query) -> None:
        name = str(query.key_expr).rsplit("/", 1)[-1]
        payload = _payload(query)
        if payload:
            self._guard(query, f"upload {name}", lambda: self._reply(query, self._upload(name, payload)))
        else:
            self._guard(query, f"map {name}", lambda: self._reply(query, self.maps.info(name)))

    def _upload(self, name: str, payload: bytes) -> MapInfo:
        check_map_name(name)
        if name in self.maps.protected:
            raise invalid_map(f"map {name!r} was loaded at start-up and is protected (serve --protect-maps): "
                              "upload it under another name")
        self.uploads.count(name)
        if len(payload) > MAX_UPLOAD_BYTES:
            raise invalid_map(f"upload of {len(payload)} bytes is larger than the {MAX_UPLOAD_BYTES} allowed")
        try:
            body = decode_json_object(payload, limit=MAX_UPLOAD_BYTES, fast=True)
        except PlanningError as e:
            raise invalid_map(f"uploaded map {name!r}: {e.message}") from None
        if "occupancy_grid" in body:
            occupancy_map = map_from_occupancy_grid(body["occupancy_grid"], name)
        elif isinstance(body.get("yaml"), str) and isinstance(body.get("image"), str):
            try:
                image = base64.b64decode(body["image"], validate=True)
            except (binascii.Error, ValueError):
                raise invalid_map(f"uploaded map {name!r}: 'image' is not base64") from None
            occupancy_map = map_from_upload(body["yaml"], image, name)
        else:
            raise invalid_map(f"uploaded map {name!r}: give either 'yaml' (text) and 'image' (base64), "
                              "or 'occupancy_grid'")
        return self.install_map(occupancy_map, "uploaded")

    def install_map(self, occupancy_map, how: str) -> MapInfo:
        """A map received at run time (an upload, /map): on every instance, the newest wins."""
        return self.maps.upload(occupancy_map, how)

    def on_validate(self, query: zenoh.Query) -> None:
        self._guard(query, "validate", lambda: self._reply(query, self._validate(_payload(query))))

    def _validate(self, payload: bytes) -> ValidateReply:
        """Is this path still clear on the current map? (for controllers, after an upload)"""
        request = parse_validate_request(payload)
        handle, shared = self.store.acquire(request.map, request.unknown_is_free)
        try:
            bad = first_invalid_waypoint(shared.clearance(request.unknown_is_free), request.path,
                                         request.robot_radius, check_spacing(shared.resolution, request.robot_radius))
        finally:
            self.store.release(handle)
        return ValidateReply(map=request.map, valid=bad is None, first_invalid=bad)

    def health(self) -> Health:
        stats = self.pool.stats()
        return Health(status="ok", maps=len(self.store.names()), workers=stats["workers"], busy=stats["busy"],
                      queued=stats["queued"], version=__version__, instance=self.instance, served=self.served,
                      worker_pids=stats["worker_pids"], uptime=round(time.time() - self.started, 3),
                      map_versions=self.maps.versions())

    def on_health(self, query: zenoh.Query) -> None:
        self._guard(query, "health", lambda: self._reply(query, self.health()))

    def publish_load(self, force: bool = False) -> None:
        """Publish the load, at most every LOAD_MIN_INTERVAL unless forced (the heartbeat). A change
        that comes sooner is published by the heartbeat thread once the interval is over: dropped,
        an instance that went idle just after a publication looked busy until the next heartbeat,
        a second on, and clients sent everything to the other instances meanwhile."""
        if self._publisher is None or self._closing:
            return
        with self._load_lock:
            now = time.monotonic()
            if not force and now - self._last_load < LOAD_MIN_INTERVAL:
                self._load_changed.set()
                return
            self._last_load = now
            stats = self.pool.stats()
            try:
                self._publisher.put(orjson.dumps({"instance": self.instance, "workers": stats["workers"],
                                                  "busy": stats["busy"], "queued": stats["queued"]}))
            except zenoh.ZError:
                pass

    def _load_heartbeat(self) -> None:
        while not self._stop_load.is_set():
            if self._load_changed.wait(LOAD_PERIOD):
                self._load_changed.clear()
                self._stop_load.wait(max(0.0, self._last_load + LOAD_MIN_INTERVAL - time.monotonic()))
            if not self._stop_load.is_set():
                self.publish_load(force=True)


def _payload(query: zenoh.Query) -> bytes:
    return query.payload.to_bytes() if query.payload is not None else b""
