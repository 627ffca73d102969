"""zenoh session configuration shared by every program, the client library and the tools.

Multicast scouting is off unless asked for: sessions find each other only through the endpoints
they are given (``listen`` / ``connect``), so nothing is sent to the local network by surprise.
zenoh's shared-memory transport is off too: each process would keep a 16 MiB pool in /dev/shm,
left there for good by a process that is killed; our payloads are small enough for loopback TCP.

:class:`SessionSettings` is how a program joins zenoh, as data (``zenoh_flags`` builds it from
the command line); :func:`make_config` is the one place a ``zenoh.Config`` is made.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES = ("peer", "client", "router")
# A client rejoins a restarted router within a second or so, not after zenoh's 4 s backoff.
CLIENT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


@dataclass(frozen=True)
class SessionSettings:
    """How a program joins zenoh. ``mode`` None: the config file's mode, else ``default_mode``.
    A program that ``serves`` (the service, the router) listens on DEFAULT_ENDPOINT unless it is
    a client or is told where to listen; a client with nowhere to connect connects there."""

    mode: str | None = None
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    overrides: tuple[str, ...] = ()  # zenoh's own KEY:VALUE settings (VALUE in JSON5), applied last
    multicast_scouting: bool = False
    default_mode: str = "client"
    serves: bool = False

    def config(self, **extra) -> zenoh.Config:
        """The zenoh configuration; ``extra``: make_config's ``max_message_bytes``, ``timestamping``."""
        return make_config(mode=self.mode, default_mode=self.default_mode, listen=self.listen,
                           connect=self.connect, config_file=self.config_file,
                           multicast_scouting=self.multicast_scouting, settings=self.overrides,
                           listen_by_default=self.serves, **extra)

    def open(self, **extra) -> zenoh.Session:
        return zenoh.open(self.config(**extra))

    def describe(self, config: zenoh.Config | None = None) -> str:
        """For a ready line: the mode and the endpoints, e.g. "client mode, connecting to tcp/..."."""
        config = config or self.config()
        mode = _read(config, "mode")
        listen, connect = _read(config, "listen/endpoints") or [], _read(config, "connect/endpoints") or []
        parts = [f"{mode} mode"]
        if listen:
            parts.append(f"listening on {', '.join(map(str, listen))}")
        if connect:
            parts.append(f"connecting to {', '.join(map(str, connect))}")
        return ", ".join(parts)


def make_config(mode: str | None = "peer", listen: Iterable[str] = (), connect: Iterable[str] = (),
                config_file: str | None = None, multicast_scouting: bool = False,
                max_message_bytes: int | None = None, settings: Iterable[str] = (),
                timestamping: bool = False, default_mode: str = "peer",
                listen_by_default: bool = False) -> zenoh.Config:
    """``mode`` None keeps the config file's mode (``default_mode`` without one). Endpoints given
    here replace the file's. ``max_message_bytes`` bounds what the transport accepts: a larger
    message is dropped before it is held in memory (its sender times out; the link stays up).
    ``timestamping`` stamps what this session sends (a ROS 2 transient-local publisher, zenoh's
    advanced publisher with a cache, needs it). ``settings`` are zenoh's own ``KEY:VALUE``
    overrides (VALUE in JSON5), applied last. A bad file or setting raises ValueError."""
    try:
        config = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    except zenoh.ZError as e:
        raise ValueError(f"zenoh configuration {config_file}: {e}") from None
    mode = mode or _read(config, "mode") or default_mode
    if mode not in MODES:
        raise ValueError(f"zenoh mode {mode!r}: use one of {', '.join(MODES)}")
    if max_message_bytes is not None:
        config.insert_json5("transport/link/rx/max_message_size", json.dumps(max_message_bytes))
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    if mode == "router" and not multicast_scouting:  # nothing to scout for: open now, not after 0.5 s
        config.insert_json5("scouting/delay", "0")
    config.insert_json5("transport/shared_memory/enabled", "false")
    if timestamping:
        config.insert_json5("timestamping/enabled", json.dumps({"router": True, "peer": True, "client": True}))
    # zenoh's own defaults listen on every interface (a peer on tcp/[::]:0): only what is asked for is used
    listen = list(listen) or _file_endpoints(config, config_file, "listen", mode) or \
        ([DEFAULT_ENDPOINT] if listen_by_default and mode != "client" else [])
    connect = list(connect) or _file_endpoints(config, config_file, "connect", mode) or \
        ([DEFAULT_ENDPOINT] if mode == "client" else [])
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    if mode == "client":
        config.insert_json5("connect/retry", json.dumps(CLIENT_RETRY))
    for setting in settings:
        key, sep, value = setting.partition(":")
        if not sep or not key:
            raise ValueError(f"--cfg takes KEY:VALUE with VALUE in JSON5 (got {setting!r})")
        try:
            config.insert_json5(key, value)
        except zenoh.ZError as e:
            raise ValueError(f"--cfg {setting}: {e}") from None
    return config


def _file_endpoints(config: zenoh.Config, config_file: str | None, what: str, mode: str) -> list[str]:
    """The endpoints a configuration file gives (a list, or one list per mode)."""
    if not config_file:
        return []
    endpoints = _read(config, f"{what}/endpoints")
    if isinstance(endpoints, dict):
        endpoints = endpoints.get(mode)
    return list(endpoints or [])


def _read(config: zenoh.Config, key: str):
    """A setting of ``config`` as a Python value (None when unset)."""
    try:
        return json.loads(config.get_json(key))
    except (zenoh.ZError, ValueError):
        return None
