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
    """The newest ``size`` values; with ``weigh``, only as many of them as ``budget`` holds (the
    newest always), so that small maps keep more than large ones in the same memory."""

    def __init__(self, build: Callable[[ClearanceField, float], T], size: int = 4,
                 weigh: Callable[[T], int] | None = None, budget: int = 0):
        self.build, self.size, self.weigh, self.budget = build, size, weigh, budget
        self._entries: list[tuple[ClearanceField, float, T]] = []  # newest first
        self._lock = threading.Lock()

    def get(self, field: ClearanceField, radius: float) -> T:
        with self._lock:
            for f, r, value in self._entries:
                if f is field and r == radius:
                    return value
        value = self.build(field, radius)
        with self._lock:
            self._entries = self._kept([(field, radius, value)] + self._entries[:self.size - 1])
        return value

    def _kept(self, entries: list[tuple[ClearanceField, float, T]]) -> list[tuple[ClearanceField, float, T]]:
        if self.weigh is None:
            return entries
        total = 0
        for n, (_, _, value) in enumerate(entries):
            total += self.weigh(value)
            if n and total > self.budget:
                return entries[:n]
        return entries
