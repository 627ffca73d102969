"""A ROS 2 action client over a Node (the other side of actions.py), for our tools: the ROS 2
benchmark and the Nav2 demo send goals with it. The tests use their own, written from the wire."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

from planner_service.ros2.messages import T, uuid_bytes, uuid_message
from planner_service.ros2.node import Node
from planner_service.ros2.status_cdr import read_goal_status_array

TERMINAL = {4, 5, 6}  # succeeded, canceled, aborted


class ActionClient:
    def __init__(self, node: Node, name: str, action_type: str, on_feedback: Callable | None = None):
        self.node, self.name, self.type = node, name, action_type
        prefix = f"{name}/_action"
        self._send = node.client(f"{prefix}/send_goal", f"{action_type}_SendGoal")
        self._result = node.client(f"{prefix}/get_result", f"{action_type}_GetResult")
        self._cancel = node.client(f"{prefix}/cancel_goal", "action_msgs/srv/CancelGoal")
        self._statuses: dict[bytes, int] = {}
        self._changed = threading.Condition()
        self.on_feedback = on_feedback
        node.subscribe(f"{prefix}/status", "action_msgs/msg/GoalStatusArray", self._on_status, transient_local=True,
                       read=read_goal_status_array)
        node.subscribe(f"{prefix}/feedback", f"{action_type}_FeedbackMessage", self._on_feedback)

    def send_goal(self, goal, timeout: float = 10.0) -> bytes | None:
        """The new goal's id, or None if the server rejected it."""
        goal_id = os.urandom(16)
        request = T[f"{self.type}_SendGoal_Request"](goal_id=uuid_message(goal_id), goal=goal)
        response = self._send.call(request, timeout)
        return goal_id if response.accepted else None

    def result(self, goal_id: bytes, timeout: float = 60.0):
        """(status, result) when the goal has ended."""
        response = self._result.call(T[f"{self.type}_GetResult_Request"](goal_id=uuid_message(goal_id)), timeout)
        return int(response.status), response.result

    def cancel(self, goal_id: bytes, timeout: float = 10.0) -> int:
        """CancelGoal's return code (0: canceling)."""
        info = T["action_msgs/msg/GoalInfo"](goal_id=uuid_message(goal_id),
                                             stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0))
        return int(self._cancel.call(T["action_msgs/srv/CancelGoal_Request"](goal_info=info), timeout).return_code)

    def wait_status(self, goal_id: bytes, statuses: set[int], timeout: float) -> int | None:
        """The goal's status once the status topic shows one of ``statuses`` (None on timeout)."""
        with self._changed:
            self._changed.wait_for(lambda: self._statuses.get(goal_id) in statuses, timeout)
            status = self._statuses.get(goal_id)
        return status if status in statuses else None

    def _on_status(self, array) -> None:
        """``array``: read_goal_status_array's pairs, or a decoded GoalStatusArray (big-endian CDR)."""
        pairs = array if isinstance(array, list) else \
            [(uuid_bytes(s.goal_info.goal_id), int(s.status)) for s in array.status_list]
        with self._changed:
            self._statuses.update(pairs)
            self._changed.notify_all()

    def _on_feedback(self, message) -> None:
        if self.on_feedback is not None:
            self.on_feedback(uuid_bytes(message.goal_id), message.feedback)
