"""A Python client for the planning service (PROTOCOL.md), with load sharing and failover.

    with PlannerClient(connect=["tcp/127.0.0.1:7447"]) as client:
        reply = client.plan("turtlebot3_world", start=(-1.5, -1.5, 0), goal=(1.5, 1.5), planner="rrt")
        reply.path  # (N, 3) numpy array of x, y, yaw

The client watches the service instances' liveliness tokens and published load. Each plan goes
to the least-loaded live instance on its own key (so exactly one instance answers it); if that
instance dies before answering, the plan is sent to another. With no instance known it falls back
to the generic ``<prefix>/plan`` key.
"""

from __future__ import annotations

import base64
import math
import random
import secrets
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import orjson
import zenoh

from planner_service.planning.maps import read_map_files
from planner_service.protocol.errors import ErrorCode, PlanningError, invalid_map
from planner_service.protocol.limits import MAX_UPLOAD_BYTES
from planner_service.protocol.replies import (
    ErrorReply,
    Health,
    MapInfo,
    MapsReply,
    PlanReply,
    Reply,
    ValidateReply,
    version_order,
)
from planner_service.protocol.requests import DEFAULT_TIME_LIMIT
from planner_service.service.zenoh_config import DEFAULT_ENDPOINT, SessionSettings

__all__ = ["PlanReply", "PlannerClient", "PlannerError", "PlannerTimeout", "ServiceUnavailable"]


class PlannerError(PlanningError):
    """An error reply from the service, or the client's own ``timeout`` / ``unavailable``:
    ``code`` is an ErrorCode of PROTOCOL.md."""

    def __init__(self, code: ErrorCode | str, message: str):
        super().__init__(code, message)
        self.args = (f"{self.code.value}: {message}",)

    def __reduce__(self):
        return (type(self), (self.code.value, self.message))


class PlannerTimeout(PlannerError):
    """No answer in time (``code`` timeout)."""

    def __init__(self, message: str):
        super().__init__(ErrorCode.TIMEOUT, message)

    def __reduce__(self):
        return (type(self), (self.message,))


class ServiceUnavailable(PlannerError):
    """No planning service answered at all (``code`` unavailable)."""

    def __init__(self, message: str):
        super().__init__(ErrorCode.UNAVAILABLE, message)

    def __reduce__(self):
        return (type(self), (self.message,))


SOFTMIN = 2.0  # how sharply the client prefers the less loaded instance (per request a worker)
POLL = 0.02  # s between asking the instances whether an upload has reached them
TOKEN_QUERY_TIMEOUT = 0.5  # s; a router answers a liveliness query from its own table at once


class PlannerClient:
    def __init__(self, connect: Sequence[str] | str = (DEFAULT_ENDPOINT,), prefix: str = "planner",
                 timeout: float | None = None, mode: str = "client", config_file: str | None = None,
                 session: zenoh.Session | None = None, attempts: int = 3, name: str | None = None,
                 settings: Sequence[str] = ()):
        """Joins zenoh as ``mode`` through ``connect`` (with ``config_file`` and zenoh's own
        ``KEY:VALUE`` ``settings``), or uses an open ``session`` (which it then leaves open).
        ``name`` is how this client introduces itself to the service (each query's attachment),
        which counts requests in flight per client; by default a random one per client."""
        if isinstance(connect, str):
            connect = [connect]
        self.name = name or secrets.token_hex(8)
        self._attachment = f"client={self.name}".encode()
        self.prefix = prefix
        self.timeout = timeout
        self.attempts = attempts
        self._own_session = session is None
        self.session = session or SessionSettings(mode=mode, connect=tuple(connect), config_file=config_file,
                                                  overrides=tuple(settings)).open()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._instances: dict[str, dict] = {}
        self._inflight: dict[str, int] = {}
        self._dead: set[str] = set()
        self._stop = threading.Event()  # set on close: ends a wait
        self._asked_for_tokens = False
        self._subs = [
            self.session.liveliness().declare_subscriber(f"{prefix}/instances/*", self._on_token, history=True),
            self.session.declare_subscriber(f"{prefix}/instances/*/load", self._on_load),
        ]

    # ---------------------------------------------------------------- lifecycle

    def close(self) -> None:
        self._stop.set()
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
        if self._own_session:
            self.session.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- instances

    def _on_token(self, sample: zenoh.Sample) -> None:
        instance = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._instances.setdefault(instance, {"busy": 0, "queued": 0, "workers": 1})
                self._dead.discard(instance)
            else:
                self._instances.pop(instance, None)
            self._changed.notify_all()

    def _on_load(self, sample: zenoh.Sample) -> None:
        instance = str(sample.key_expr).split("/")[-2]
        try:
            load = orjson.loads(sample.payload.to_bytes())
        except orjson.JSONDecodeError:
            return
        with self._lock:
            if instance in self._instances:
                self._instances[instance] = load

    def instances(self) -> list[str]:
        """The ids of the live service instances this client knows of."""
        with self._lock:
            return sorted(self._instances)

    def wait_for_service(self, count: int = 1, timeout: float = 10.0) -> list[str]:
        """Block until ``count`` instances are live (their tokens seen); their ids."""
        end = time.monotonic() + timeout
        with self._changed:
            while len(self._instances) < count:
                left = end - time.monotonic()
                if left <= 0:
                    raise ServiceUnavailable(f"{len(self._instances)} of {count} planner instances seen "
                                             f"under {self.prefix!r} within {timeout:g} s")
                self._changed.wait(left)
            return sorted(self._instances)

    def _ask_for_tokens(self) -> None:
        """Once, before a client's first plan while it knows no instance: fetch the live tokens
        rather than wait for the subscriber's history, which arrives some milliseconds after the
        client is made (a fresh client's first plan otherwise went to the generic key, which zenoh
        gives to one instance, unbalanced)."""
        if self._asked_for_tokens:
            return
        self._asked_for_tokens = True
        try:
            for reply in self.session.liveliness().get(f"{self.prefix}/instances/*", timeout=TOKEN_QUERY_TIMEOUT):
                if reply.ok is not None:
                    self._on_token(reply.ok)
        except zenoh.ZError:
            pass  # the session is closing or cut off: the subscriber will hear the tokens

    def _pick(self, exclude: Iterable[str]) -> str | None:
        if not self._instances:
            self._ask_for_tokens()
        with self._lock:
            candidates = [i for i in self._instances if i not in exclude and i not in self._dead]
            if not candidates:
                return None

            def load(i):
                info = self._instances[i]
                return (info.get("busy", 0) + info.get("queued", 0) + self._inflight.get(i, 0)) / \
                    max(1, info.get("workers", 1))

            # A soft minimum: a clearly less loaded instance nearly always wins (one request a worker
            # less: 88%), near-equal ones share. A plain minimum made independent clients, who all
            # read the same load published a moment ago, pick the same instance together.
            loads = [load(i) for i in candidates]
            weights = [math.exp(-SOFTMIN * (x - min(loads))) for x in loads]
            choice = random.choices(candidates, weights=weights)[0]
            self._inflight[choice] = self._inflight.get(choice, 0) + 1
            return choice

    def _done(self, instance: str) -> None:
        with self._lock:
            self._inflight[instance] = max(0, self._inflight.get(instance, 1) - 1)

    # ---------------------------------------------------------------- queries

    def _get(self, key: str, payload: bytes | None, timeout: float) -> bytes | None:
        """One query: the reply's payload (an error reply raises PlannerError), or None when
        nothing answered."""
        for reply in self.session.get(key, payload=payload, timeout=timeout, attachment=self._attachment):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            raise _error(key, reply.err.payload.to_bytes(), timeout)
        return None

    def _call(self, model: type[Reply], key: str, payload: bytes | None = None, timeout: float | None = None):
        body = self._get(key, payload, timeout or self.timeout or 10.0)
        if body is None:
            raise ServiceUnavailable(f"no planning service answered on {key!r}")
        return _parse(model, key, body)

    def plan(self, map: str, start: Sequence[float], goal: Sequence[float], **fields) -> PlanReply:
        """Plan a path; ``fields`` are any other fields of the plan request (PROTOCOL.md)."""
        request = {"map": map, "start": [float(v) for v in start], "goal": [float(v) for v in goal], **fields}
        return self.plan_request(request)

    def plan_request(self, request: dict) -> PlanReply:
        payload = orjson.dumps(request)
        timeout = self.timeout or float(request.get("time_limit", DEFAULT_TIME_LIMIT)) + 10.0
        tried: list[str] = []
        for _ in range(self.attempts):
            instance = self._pick(tried)
            key = f"{self.prefix}/instances/{instance}/plan" if instance else f"{self.prefix}/plan"
            try:
                body = self._get(key, payload, timeout)
            finally:
                if instance:
                    self._done(instance)
            if body is not None:
                reply = _parse(PlanReply, key, body)
                reply.instance = instance
                return reply
            if instance is None:
                break
            tried.append(instance)  # it vanished mid-request: try another
            with self._lock:
                self._dead.add(instance)
        raise ServiceUnavailable(f"no planning instance answered (tried {len(tried) or 'the generic key'})")

    def validate(self, map: str, path, robot_radius: float, unknown_is_free: bool = False) -> ValidateReply:
        """Whether a path is still clear on the service's current map (``valid``, ``first_invalid``)."""
        body = {"map": map, "path": np.asarray(path, float).tolist(), "robot_radius": robot_radius,
                "unknown_is_free": unknown_is_free}
        return self._call(ValidateReply, f"{self.prefix}/validate", orjson.dumps(body))

    def maps(self) -> list[MapInfo]:
        return self._call(MapsReply, f"{self.prefix}/maps").maps

    def map_info(self, name: str, instance: str | None = None) -> MapInfo:
        """A map's info (with its version), from any instance or from that one."""
        return self._call(MapInfo, self._map_key(name, instance))

    def _map_key(self, name: str, instance: str | None) -> str:
        return f"{self.prefix}/instances/{instance}/maps/{name}" if instance else f"{self.prefix}/maps/{name}"

    def health(self, instance: str | None = None) -> Health:
        key = f"{self.prefix}/instances/{instance}/health" if instance else f"{self.prefix}/health"
        return self._call(Health, key)

    def upload_map(self, name: str, yaml_path: str | Path | None = None, *, yaml_text: str | None = None,
                   image: bytes | None = None, occupancy_grid: dict | None = None,
                   timeout: float = 30.0, wait: float | None = 10.0, instance: str | None = None) -> MapInfo:
        """Upload a map: a map_server YAML file (its image is read beside it), YAML text plus image
        bytes, or an OccupancyGrid dict. Returns the map's info. A YAML file that cannot be read, or
        an upload larger than the service takes, raises ``planner_service.protocol.PlanningError``
        (``invalid_map``) before anything is sent.

        The instance that answers passes the map on to the others; this then waits, up to ``wait``
        seconds, until every instance this client knows has that version (or a newer one), so that
        a plan made next, wherever it goes, is made on it (``PlannerTimeout`` names those that did
        not; ``wait=None``: return at once). ``instance``: upload through that instance."""
        if occupancy_grid is not None:
            body = {"occupancy_grid": occupancy_grid}
        else:
            if yaml_path is not None:
                yaml_text, _, _, image = read_map_files(yaml_path)
            if yaml_text is None or image is None:
                raise ValueError("give yaml_path, or yaml_text and image, or occupancy_grid")
            body = {"yaml": yaml_text, "image": base64.b64encode(image).decode()}
        payload = orjson.dumps(body)
        if len(payload) > MAX_UPLOAD_BYTES:  # the service's transport would drop it: say so instead
            raise invalid_map(f"upload of {len(payload)} bytes is larger than the {MAX_UPLOAD_BYTES} a service takes")
        info = self._call(MapInfo, self._map_key(name, instance), payload, timeout)
        if wait and info.version is not None:
            self.wait_for_map(name, info.version, wait)
        return info

    def wait_for_map(self, name: str, version: str, timeout: float = 10.0) -> None:
        """Wait until every live instance this client knows serves map ``name`` at ``version`` or
        newer; ``PlannerTimeout`` names those that do not."""
        end = time.monotonic() + timeout
        if not self.instances():  # just made: its liveliness subscriber may not have heard them yet
            try:
                self.wait_for_service(timeout=min(timeout, 1.0))
            except ServiceUnavailable:
                return
        wanted, pending = version_order(version), set(self.instances())
        while pending:
            for instance in sorted(pending):
                try:
                    have = self.map_info(name, instance).version
                except PlannerError:  # not there yet, gone, or slow: asked again, or dropped when its token goes
                    continue
                if have is not None and version_order(have) >= wanted:
                    pending.discard(instance)
            pending &= set(self.instances())
            if pending and time.monotonic() > end:
                raise PlannerTimeout(f"map {name!r} version {version} was uploaded but has not reached "
                                     f"{len(pending)} of the instances within {timeout:g} s: "
                                     f"{', '.join(sorted(pending))}")
            if pending:
                self._stop.wait(POLL)


def _error(key: str, text: bytes, timeout: float) -> PlannerError:
    """What an error reply says: the service's error, or zenoh's own timeout."""
    try:
        return PlannerError(*ErrorReply.model_validate_json(text).code_and_message())
    except ValueError:
        said = text.decode(errors="replace").strip()
        if said.lower() == "timeout":
            return PlannerTimeout(f"no answer on {key!r} within {timeout:g} s")
        return PlannerError(ErrorCode.INTERNAL, f"{key!r} answered an error that is not the contract's: {said[:200]}")


def _parse(model: type[Reply], key: str, body: bytes):
    try:
        return model.from_json(body)
    except ValueError as e:
        raise PlannerError(ErrorCode.INTERNAL, f"{key!r} answered something that is not the contract's: {e}") from None
