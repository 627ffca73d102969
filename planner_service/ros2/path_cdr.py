"""The CDR of a path reply, written directly: nav_msgs/Path, GetPlan's response and
ComputePathToPose's result response, byte for byte what rosbags writes (tests/test_ros2_actions.py
checks it on random paths), in a fraction of the time: building rosbags' message objects for a
path of a few hundred poses and serialising them cost about 1 ms of every reply.

CDR as ROS 2 sends it (../shared/ROS2.md): little endian after a 4-byte encapsulation header, each
value aligned to its size counted from the end of that header, a string as its length with the
NUL, its bytes and the NUL, a sequence as its count and its elements.
"""

from __future__ import annotations

import math
import struct

import numpy as np

HEADER = b"\x00\x01\x00\x00"


class CdrWriter:
    def __init__(self):
        self.buffer = bytearray(HEADER)

    def align(self, size: int) -> None:
        self.buffer.extend(b"\x00" * (-(len(self.buffer) - len(HEADER)) % size))

    def pack(self, fmt: str, *values, size: int) -> None:
        self.align(size)
        self.buffer.extend(struct.pack("<" + fmt, *values))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.pack("I", len(data), size=4)
        self.buffer.extend(data)

    def bytes(self) -> bytes:
        return bytes(self.buffer)


def write_path(w: CdrWriter, waypoints: np.ndarray, frame: str, sec: int, nanosec: int) -> None:
    """A nav_msgs/Path of [x, y, yaw] rows, every pose with the path's header, z = 0."""
    w.pack("iI", sec, nanosec, size=4)
    w.string(frame)
    w.pack("I", len(waypoints), size=4)
    if not len(waypoints):
        return
    frame_bytes = frame.encode() + b"\x00"
    w.pack("iI", sec, nanosec, size=4)  # the first pose's header: where the poses' rhythm starts
    header_end = len(w.buffer) + 4 + len(frame_bytes)
    pad = -(header_end - len(HEADER)) % 8
    xy = np.asarray(waypoints, float)
    half = xy[:, 2] / 2.0
    values = np.zeros((len(xy), 7))
    values[:, 0], values[:, 1], values[:, 5], values[:, 6] = xy[:, 0], xy[:, 1], np.sin(half), np.cos(half)
    # Each pose after the first begins 8-aligned (a pose ends on 8 bytes), so its padding is the same.
    later_pad = -(8 + 4 + len(frame_bytes)) % 8
    head = struct.pack("<I", len(frame_bytes)) + frame_bytes
    stamp = struct.pack("<iI", sec, nanosec)
    rows = values.astype("<f8").tobytes()
    w.buffer.extend(head + b"\x00" * pad + rows[:56])
    later = stamp + head + b"\x00" * later_pad
    for i in range(1, len(xy)):
        w.buffer.extend(later)
        w.buffer.extend(rows[56 * i:56 * (i + 1)])


def path_cdr(waypoints, frame: str, sec: int, nanosec: int) -> bytes:
    """nav_msgs/msg/Path (also GetPlan's response, whose only field is the path)."""
    w = CdrWriter()
    write_path(w, np.asarray(waypoints, float).reshape(-1, 3), frame, sec, nanosec)
    return w.bytes()


def plan_result_response_cdr(status: int, waypoints, frame: str, sec: int, nanosec: int, planning_time: float,
                             error_code: int | None, error_msg: str | None) -> bytes:
    """ComputePathToPose's (or ComputePathThroughPoses') GetResult response: ``int8 status`` and
    the result (path, planning_time; error_code and error_msg unless None, as on Humble)."""
    w = CdrWriter()
    w.pack("b", status, size=1)
    write_path(w, np.asarray(waypoints, float).reshape(-1, 3), frame, sec, nanosec)
    whole = math.floor(planning_time)
    w.pack("iI", whole, int((planning_time - whole) * 1e9), size=4)
    if error_code is not None:
        w.pack("H", error_code, size=2)
        w.string(error_msg or "")
    return w.bytes()
