"""Where frames are: the newest planar transforms from ``/tf`` and ``/tf_static`` (REP 105).

Enough of tf2 for a planar robot: each child frame's newest transform from its parent, kept as
(x, y, yaw) (a transform that is not finite, or not a rotation about z, is dropped and logged
once); ``lookup(target, source)`` composes the chain between two frames of the tree. A dynamic
transform older than ``max_age`` counts as missing, as tf2's lookups fail on stale data.
"""

from __future__ import annotations

import math
import threading
import time

from planner_service.ros2.messages import planar_pose
from planner_service.ros2.node import Node

Planar = tuple[float, float, float]
MAX_AGE = 2.0  # [s]: the simulator and the mapper publish /tf at 10 Hz or more


def compose(parent: Planar, child: Planar) -> Planar:
    """The pose ``child`` (given in the frame whose pose is ``parent``) in ``parent``'s frame."""
    px, py, pyaw = parent
    x, y, yaw = child
    c, s = math.cos(pyaw), math.sin(pyaw)
    return px + c * x - s * y, py + s * x + c * y, math.remainder(pyaw + yaw, 2 * math.pi)


def inverse(pose: Planar) -> Planar:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return -c * x - s * y, s * x - c * y, -yaw


def frame_name(frame: str) -> str:
    return frame.lstrip("/")


class FrameTree:
    """Each child frame's newest pose in its parent, and lookups between any two frames."""

    def __init__(self, max_age: float = MAX_AGE):
        self.max_age = max_age
        self._parents: dict[str, tuple[str, Planar, float | None]] = {}  # child -> (parent, pose, received or None)
        self._lock = threading.Lock()

    def set(self, parent: str, child: str, pose: Planar, received: float | None) -> None:
        """``received``: monotonic seconds, or None for a static transform (never stale)."""
        with self._lock:
            self._parents[frame_name(child)] = (frame_name(parent), pose, received)

    def _chain_to_root(self, frame: str) -> list[tuple[str, Planar, float | None]]:
        """[(frame, its pose in its parent, when received or None if static), ...] up to the root,
        whose pose is the identity."""
        chain, seen = [], set()
        while frame in self._parents and frame not in seen:
            seen.add(frame)
            parent, pose, received = self._parents[frame]
            chain.append((frame, pose, received))
            frame = parent
        chain.append((frame, (0.0, 0.0, 0.0), None))
        return chain

    def lookup(self, target: str, source: str) -> Planar | None:
        """The pose of frame ``source`` in frame ``target``, or None if no fresh chain joins them
        (as tf2, only the links between the two and their lowest common ancestor count)."""
        target, source = frame_name(target), frame_name(source)
        if target == source:
            return 0.0, 0.0, 0.0
        with self._lock:
            up_source, up_target = self._chain_to_root(source), self._chain_to_root(target)
        in_target = {frame for frame, _, _ in up_target}
        common = next((frame for frame, _, _ in up_source if frame in in_target), None)
        if common is None:
            return None
        below_source = up_source[:[f for f, _, _ in up_source].index(common)]
        below_target = up_target[:[f for f, _, _ in up_target].index(common)]
        now = time.monotonic()
        if any(received is not None and now - received > self.max_age
               for _, _, received in below_source + below_target):
            return None
        return compose(inverse(_in_ancestor(below_target)), _in_ancestor(below_source))

    def transform(self, pose: Planar, frame: str, target: str = "map") -> Planar | None:
        """A pose given in ``frame`` as a pose in ``target`` (None without the transform)."""
        frame_pose = self.lookup(target, frame or target)
        return None if frame_pose is None else compose(frame_pose, pose)


class TransformBuffer(FrameTree):
    def __init__(self, node: Node, max_age: float = MAX_AGE):
        super().__init__(max_age)
        self.node = node
        node.subscribe("/tf", "tf2_msgs/msg/TFMessage", lambda m: self._take(m, static=False))
        node.subscribe("/tf_static", "tf2_msgs/msg/TFMessage", lambda m: self._take(m, static=True),
                       transient_local=True)

    def _take(self, message, static: bool) -> None:
        now = time.monotonic()
        for t in message.transforms:
            q = t.transform.rotation
            pose = planar_pose(t.transform.translation, q)
            if pose is None or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
                self.node.warn_once(self.node.wire.name("/tf_static" if static else "/tf"),
                                    f"a transform {t.header.frame_id!r} -> {t.child_frame_id!r} that is not a "
                                    "finite rotation about z")
                continue
            self.set(t.header.frame_id, t.child_frame_id, pose, None if static else now)

def _in_ancestor(links: list[tuple[str, Planar, float | None]]) -> Planar:
    """The first frame of a chain of links in the parent of the last link."""
    pose = (0.0, 0.0, 0.0)
    for _, link, _ in reversed(links):
        pose = compose(pose, link)
    return pose
