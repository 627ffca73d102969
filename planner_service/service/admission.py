"""Who may take how much of the service: requests in flight per client, uploads per second per map.

A client names itself in each query's attachment (``client=<id>``; the client library does it);
queries without a name share one anonymous allowance. A name is a courtesy, not a proof: it
keeps a runaway client (a controller replanning in a loop, a mapper uploading too fast) from
crowding out the others; a hostile one is bounded by the pool's own queue (``busy``) and kept
out by zenoh's access control (see the README).
"""

from __future__ import annotations

import re
import threading
import time
from collections import defaultdict, deque

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import CLIENT_SHARE, MAX_UPLOADS_PER_SECOND

ANONYMOUS = "anonymous"
CLIENT_NAME = re.compile(rb"^client=([A-Za-z0-9_.\-]{1,64})$")


def client_of(attachment: bytes | None) -> str:
    match = CLIENT_NAME.match(attachment or b"")
    return match.group(1).decode() if match else ANONYMOUS


class Admission:
    def __init__(self, places: int):
        """``places``: what the pool holds at once (workers + queue)."""
        self.per_client = max(1, int(places * CLIENT_SHARE))
        self._lock = threading.Lock()
        self._in_flight: dict[str, int] = defaultdict(int)
        self._uploads: dict[str, deque[float]] = defaultdict(deque)

    def enter(self, client: str) -> None:
        """Count a request in; ``busy`` when this client already has its share in flight."""
        with self._lock:
            if self._in_flight[client] >= self.per_client:
                raise PlanningError(ErrorCode.BUSY, f"client {client!r} has {self._in_flight[client]} requests in "
                                                    f"flight, the most one client may have; try again")
            self._in_flight[client] += 1

    def leave(self, client: str) -> None:
        with self._lock:
            self._in_flight[client] -= 1
            if not self._in_flight[client]:
                del self._in_flight[client]

    def upload(self, name: str, now: float | None = None) -> None:
        """Count an upload of map ``name``; ``busy`` past MAX_UPLOADS_PER_SECOND in any second."""
        now = time.monotonic() if now is None else now
        with self._lock:
            recent = self._uploads[name]
            while recent and recent[0] <= now - 1.0:
                recent.popleft()
            if len(recent) >= MAX_UPLOADS_PER_SECOND:
                raise PlanningError(ErrorCode.BUSY, f"map {name!r} was uploaded {len(recent)} times in the last "
                                                    f"second, the most allowed; try again")
            recent.append(now)
