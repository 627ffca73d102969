"""zenoh session configuration shared by the service, the router, the client and the tools.

Multicast scouting is off unless asked for: sessions find each other only through the endpoints
they are given (``listen`` / ``connect``), so nothing is sent to the local network by surprise.
zenoh's shared-memory transport is off too: each process would keep a 16 MiB pool in /dev/shm,
left there for good by a process that is killed; our payloads are small enough for loopback TCP.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def make_config(mode: str = "peer", listen: Iterable[str] = (), connect: Iterable[str] = (),
                config_file: str | None = None, multicast_scouting: bool = False,
                max_message_bytes: int | None = None, settings: Iterable[str] = (),
                timestamping: bool = False) -> zenoh.Config:
    """``max_message_bytes`` bounds what the transport accepts: a larger message is dropped
    before it is held in memory (its sender times out; the link stays up). ``timestamping`` stamps
    what this session sends (a ROS 2 transient-local publisher, zenoh's advanced publisher with a
    cache, needs it). ``settings`` are zenoh's own ``KEY:VALUE`` overrides (VALUE in JSON5),
    applied last."""
    config = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if max_message_bytes is not None:
        config.insert_json5("transport/link/rx/max_message_size", json.dumps(max_message_bytes))
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    config.insert_json5("transport/shared_memory/enabled", "false")
    if timestamping:
        config.insert_json5("timestamping/enabled", json.dumps({"router": True, "peer": True, "client": True}))
    listen, connect = list(listen), list(connect)
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    if mode == "client" and not connect:
        config.insert_json5("connect/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    if mode == "client":  # rejoin a restarted router within a second or so, not zenoh's 4 s backoff
        config.insert_json5("connect/retry", json.dumps({"period_init_ms": 250, "period_max_ms": 1000,
                                                         "period_increase_factor": 2}))
    for setting in settings:
        key, sep, value = setting.partition(":")
        if not sep or not key:
            raise ValueError(f"--cfg takes KEY:VALUE with VALUE in JSON5 (got {setting!r})")
        config.insert_json5(key, value)
    return config


def open_session(**kwargs) -> zenoh.Session:
    return zenoh.open(make_config(**kwargs))
