"""What is derived from a clearance field and a robot radius, kept for the last few of them.

A service plans many requests on the same map for the same robot: a grid search's graph or the
pieces of free space are built once for them, not once per request. Fields are compared by
identity (a map's field is built once and kept by the map).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

from planner_service.planning.clearance import ClearanceField

T = TypeVar("T")


class FieldCache(Generic[T]):
    def __init__(self, build: Callable[[ClearanceField, float], T], size: int = 4):
        self.build, self.size = build, size
        self._entries: list[tuple[ClearanceField, float, T]] = []  # newest first
        self._lock = threading.Lock()

    def get(self, field: ClearanceField, radius: float) -> T:
        with self._lock:
            for f, r, value in self._entries:
                if f is field and r == radius:
                    return value
        value = self.build(field, radius)
        with self._lock:
            self._entries = [(field, radius, value)] + self._entries[:self.size - 1]
        return value
