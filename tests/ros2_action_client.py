"""A ROS 2 action client written from the wire, for the tests: it shares nothing with the server's
action code but the CDR codec (rosbags). Its keys and type hashes are written out by hand, the
hashes copied from what rosidl generates for nav2_msgs and action_msgs (the
``*__description.c`` files of an installed workspace), so a wrong hash or key on our side fails.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

from planner_service.ros2.messages import T, types_for

# RIHS01 hashes as rosidl generates them (nav2_msgs, action_msgs; Jazzy's and Kilted's alike but
# where KILTED_HASHES says otherwise).
ROSIDL_HASHES = {
    "nav2_msgs/action/ComputePathToPose": "b11d50c914791956069419b8f4ad441e3c66fcfbd9461f8e87110b77dc6febe9",
    "nav2_msgs/action/ComputePathToPose_SendGoal": "e800806a220935f225495784663dfdd78b509335309a5127ed1112f6ce6b9dbc",
    "nav2_msgs/action/ComputePathToPose_GetResult": "386ab12c2f62a441596ef1140b3beca654a957eaac87e769c10de01b0e28208f",
    "nav2_msgs/action/ComputePathToPose_FeedbackMessage":
        "a086c8f040554ab5883b433bded128a1d1a732d21ca57596b7fdbe7ad2d0b64a",
    "action_msgs/srv/CancelGoal": "573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a",
    "action_msgs/msg/GoalStatusArray": "6c1684b00f177d37438febe6e709fc4e2b0d4248dca4854946f9ed8b30cda83e",
}

KILTED_HASHES = {"nav2_msgs/srv/IsPathValid": "2401d5bf42a039352d891bd166423067a5a3860e33b01e278855b98b346b544b"}


def wire_key(mode: str, name: str, typename: str, type_hash: str | None = None, distro: str = "jazzy") -> str:
    """The key of a topic or service. Humble's rmw_zenoh writes no hash; a type without a hash
    above (the generated code at hand was Kilted's, and the type differs in Jazzy) takes the hash
    our side computes."""
    bare = name.lstrip("/")
    if mode == "bridge":
        return bare
    package, kind, short = typename.split("/")
    if distro == "humble":
        return f"0/{bare}/{package}::{kind}::dds_::{short}_/TypeHashNotSupported"
    if type_hash is None:
        rosidl = KILTED_HASHES.get(typename) if distro == "kilted" else None
        type_hash = rosidl or ROSIDL_HASHES.get(typename) or ours(typename, distro)
    return f"0/{bare}/{package}::{kind}::dds_::{short}_/RIHS01_{type_hash}"


def ours(typename: str, distro: str) -> str:
    return types_for(distro).type_hash(typename).removeprefix("RIHS01_")


class Attachment:
    def __init__(self):
        self.gid, self.sequence = os.urandom(16), 0

    def next(self) -> bytes:
        self.sequence += 1
        return struct.pack("<qqB", self.sequence, time.time_ns(), 16) + self.gid


@dataclass
class Watch:
    """Every message seen on a topic."""

    messages: list = field(default_factory=list)
    changed: threading.Condition = field(default_factory=threading.Condition)

    def add(self, message) -> None:
        with self.changed:
            self.messages.append(message)
            self.changed.notify_all()

    def wait_for(self, predicate, timeout: float = 10.0):
        with self.changed:
            if not self.changed.wait_for(lambda: any(predicate(m) for m in self.messages), timeout):
                raise AssertionError(f"no message matched within {timeout} s (saw {len(self.messages)})")
            return next(m for m in self.messages if predicate(m))


class ActionClient:
    def __init__(self, session: zenoh.Session, mode: str, name: str, action_type: str, distro: str = "jazzy"):
        self.session, self.mode, self.name, self.type, self.distro = session, mode, name, action_type, distro
        self.types = types_for(distro)  # the codec of that release's definitions
        decode = self.types.decode
        self.attachment = Attachment()
        self.status, self.feedback = Watch(), Watch()
        self._subscribers = [
            session.declare_subscriber(self._key("_action/status", "action_msgs/msg/GoalStatusArray"),
                                       lambda s: self.status.add(decode(s.payload.to_bytes(),
                                                                        "action_msgs/msg/GoalStatusArray"))),
            session.declare_subscriber(self._key("_action/feedback", f"{action_type}_FeedbackMessage"),
                                       lambda s: self.feedback.add(decode(s.payload.to_bytes(),
                                                                          f"{action_type}_FeedbackMessage")))]

    def _key(self, suffix: str, typename: str) -> str:
        return wire_key(self.mode, f"{self.name}/{suffix}", typename, distro=self.distro)

    def call(self, suffix: str, service_type: str, request, timeout: float = 10.0):
        """One service call; the decoded response, or AssertionError with what came back."""
        payload = self.types.encode(request, f"{service_type}_Request")
        attachment = self.attachment.next() if self.mode == "rmw_zenoh" else None
        replies = list(self.session.get(self._key(suffix, service_type), payload=payload, attachment=attachment,
                                        timeout=timeout))
        assert replies, f"no reply to {suffix} within {timeout} s"
        reply = replies[0]
        assert reply.ok is not None, f"{suffix} answered with an error: {reply.err.payload.to_bytes()!r}"
        return self.types.decode(reply.ok.payload.to_bytes(), f"{service_type}_Response")

    def send_goal(self, goal, goal_id: bytes | None = None):
        """(goal id, accepted)."""
        goal_id = goal_id or os.urandom(16)
        response = self.call("_action/send_goal", f"{self.type}_SendGoal",
                             T[f"{self.type}_SendGoal_Request"](goal_id=uuid(goal_id), goal=goal))
        return goal_id, bool(response.accepted)

    def get_result(self, goal_id: bytes, timeout: float = 30.0):
        """(status, result) once the goal has ended."""
        response = self.call("_action/get_result", f"{self.type}_GetResult",
                             T[f"{self.type}_GetResult_Request"](goal_id=uuid(goal_id)), timeout)
        return int(response.status), response.result

    def cancel(self, goal_id: bytes, sec: int = 0):
        info = T["action_msgs/msg/GoalInfo"](goal_id=uuid(goal_id), stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=0))
        return self.call("_action/cancel_goal", "action_msgs/srv/CancelGoal",
                         T["action_msgs/srv/CancelGoal_Request"](goal_info=info))

    def statuses_of(self, goal_id: bytes) -> list[int]:
        """The statuses this goal went through, in the order the status topic told them."""
        seen: list[int] = []
        with self.status.changed:
            for array in self.status.messages:
                for s in array.status_list:
                    if bytes(s.goal_info.goal_id.uuid) == goal_id and (not seen or seen[-1] != s.status):
                        seen.append(int(s.status))
        return seen

    def close(self) -> None:
        for s in self._subscribers:
            s.undeclare()


def uuid(goal_id: bytes):
    return T["unique_identifier_msgs/msg/UUID"](uuid=np.frombuffer(goal_id, np.uint8).copy())
