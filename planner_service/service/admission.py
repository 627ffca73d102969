"""Who asks, and how often a map may be replaced.

A client names itself in each query's attachment (``client=<id>``; the client library does it);
queries without a name count as one client, ``anonymous``. The worker pool shares its places
among clients by name (fair_queue.py). A name is a courtesy, not a proof: it keeps a runaway
client (a controller replanning in a loop) from crowding out the others; a hostile one is bounded
by the pool's own places (``busy``) and kept out by zenoh's access control (see the README).
Uploads are limited per map name and second.
"""

from __future__ import annotations

import re
import threading
import time
from collections import defaultdict, deque

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import MAX_UPLOADS_PER_SECOND

ANONYMOUS = "anonymous"
CLIENT_NAME = re.compile(rb"^client=([A-Za-z0-9_.\-]{1,64})$")


def client_of(attachment: bytes | None) -> str:
    match = CLIENT_NAME.match(attachment or b"")
    return match.group(1).decode() if match else ANONYMOUS


class UploadRate:
    """Uploads of one map name in any one second, at most MAX_UPLOADS_PER_SECOND (a mapper
    uploads about once a second; more is a runaway)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._uploads: dict[str, deque[float]] = defaultdict(deque)

    def count(self, name: str, now: float | None = None) -> None:
        """Count an upload of map ``name``; ``busy`` past the rate."""
        now = time.monotonic() if now is None else now
        with self._lock:
            recent = self._uploads[name]
            while recent and recent[0] <= now - 1.0:
                recent.popleft()
            if len(recent) >= MAX_UPLOADS_PER_SECOND:
                raise PlanningError(ErrorCode.BUSY, f"map {name!r} was uploaded {len(recent)} times in the last "
                                                    f"second, the most allowed; try again")
            recent.append(now)
