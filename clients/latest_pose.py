"""The robot's newest pose and how old it is, from whichever feed delivers it (JSON or ROS 2)."""

from __future__ import annotations

import threading

from . import clock


class LatestPose:
    def __init__(self, on_pose=None):
        self._cond = threading.Condition()
        self.latest: dict | None = None
        self.received = 0.0
        self.on_pose = on_pose

    def store(self, pose: dict) -> None:
        with self._cond:
            self.latest, self.received = pose, clock.monotonic()
            self._cond.notify_all()
        if self.on_pose is not None:
            self.on_pose(pose)

    def wait_first(self, timeout: float) -> dict | None:
        with self._cond:
            self._cond.wait_for(lambda: self.latest is not None, timeout)
            return self.latest

    def get(self) -> tuple[dict | None, float]:
        with self._cond:
            return self.latest, clock.monotonic() - self.received
