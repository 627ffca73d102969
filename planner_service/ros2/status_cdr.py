"""action_msgs/msg/GoalStatusArray's CDR, written and read directly.

An action server publishes every goal it keeps (rcl_action keeps ended goals 15 minutes) on each
change of any goal's status, so the array grows with the goals a server has served: at a few
hundred goals, rosbags took about a millisecond to write it and two to read it, on each change.
Here each goal's bytes are written once and the array is joined from them; tests/test_ros2_actions.py
checks both ways against rosbags.

The layout (CDR: each value aligned to its size counted from the end of the 4-byte header): the
count, then per GoalStatus its 16 UUID bytes, the stamp (int32 sec, uint32 nanosec, 4-aligned) and
the int8 status. The first element's stamp is aligned already; every later one follows 3 bytes of
padding, so from the second element on each takes 28 bytes.
"""

from __future__ import annotations

import struct

import numpy as np

from planner_service.ros2.path_cdr import HEADER

FIRST_AT = len(HEADER) + 4  # the first element, after the count
FIRST_SIZE, LATER_SIZE = 25, 28
PADDING = b"\x00" * 3
LATER = np.dtype([("goal_id", "V16"), ("pad", "V3"), ("sec", "<i4"), ("nanosec", "<u4"), ("status", "i1")])


def goal_status_cdr(goal_id: bytes, sec: int, nanosec: int, status: int) -> tuple[bytes, bytes]:
    """One GoalStatus's bytes: (its UUID, its stamp and status), joined by goal_status_array_cdr."""
    return goal_id, struct.pack("<iIb", sec, nanosec, status)


def goal_status_array_cdr(statuses: list[tuple[bytes, bytes]]) -> bytes:
    """The GoalStatusArray of ``goal_status_cdr`` pieces, in their order."""
    parts = [HEADER, struct.pack("<I", len(statuses))]
    for i, (goal_id, stamp_and_status) in enumerate(statuses):
        parts += (goal_id, stamp_and_status) if i == 0 else (goal_id, PADDING, stamp_and_status)
    return b"".join(parts)


def read_goal_status_array(payload: bytes) -> list[tuple[bytes, int]] | None:
    """(goal id, status) of each GoalStatus, or None when the payload is not little-endian CDR of
    this layout (a big-endian one is read by the generic decoder instead). ValueError when it is
    too short for its count."""
    if payload[:2] != HEADER[:2] or len(payload) < FIRST_AT:
        return None
    (count,) = struct.unpack_from("<I", payload, len(HEADER))
    if count == 0:
        return []
    if len(payload) < FIRST_AT + FIRST_SIZE + LATER_SIZE * (count - 1):
        raise ValueError(f"a GoalStatusArray of {count} statuses in {len(payload)} bytes")
    first = (payload[FIRST_AT:FIRST_AT + 16], struct.unpack_from("<b", payload, FIRST_AT + 24)[0])
    later = np.frombuffer(payload, LATER, count - 1, FIRST_AT + FIRST_SIZE)
    return [first, *zip((g.tobytes() for g in later["goal_id"]), later["status"].tolist())]
