"""ROS 2 action servers over a Node: the five endpoints an action is on the wire (ROS2.md).

An action ``/<name>`` of type ``pkg/action/T`` is the services ``/<name>/_action/send_goal``
(``T_SendGoal``), ``/<name>/_action/get_result`` (``T_GetResult``) and
``/<name>/_action/cancel_goal`` (``action_msgs/srv/CancelGoal``), and the topics
``/<name>/_action/feedback`` (``T_FeedbackMessage``) and ``/<name>/_action/status``
(``action_msgs/msg/GoalStatusArray``, transient local). What each answers follows rcl_action and
rclcpp's server: a result request for a goal still running is answered when the goal ends; one
for an unknown goal id gets status UNKNOWN (0) at once; a cancel request with a zero goal id
cancels every goal accepted up to its stamp (every goal, with a zero stamp). Ended goals keep
their results for ``RESULT_TIMEOUT`` (rcl_action's default, 15 minutes), at most ``KEPT_GOALS``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from planner_service.ros2.messages import T, uuid_bytes, uuid_message
from planner_service.ros2.node import Node
from planner_service.ros2.status_cdr import goal_status_array_cdr, goal_status_cdr

log = logging.getLogger("planner_service.ros2")

UNKNOWN, ACCEPTED, EXECUTING, CANCELING, SUCCEEDED, CANCELED, ABORTED = range(7)  # action_msgs/GoalStatus
TERMINAL = {SUCCEEDED, CANCELED, ABORTED}
CANCEL_NONE, CANCEL_REJECTED, CANCEL_UNKNOWN_GOAL, CANCEL_GOAL_TERMINATED = range(4)  # CancelGoal's codes
RESULT_TIMEOUT = 900.0  # [s]
KEPT_GOALS = 1000
ZERO_ID = bytes(16)


@dataclass
class Goal:
    """One accepted goal: what the action's executor reads and ends."""

    goal_id: bytes
    request: object  # the action's T_Goal message
    accepted_ns: int  # when it was accepted, as its GoalInfo stamp says (ns since the epoch)
    server: ActionServer
    status: int = EXECUTING  # accepted and executed at once (rclcpp's ACCEPT_AND_EXECUTE, as Nav2's servers)
    result: object = None
    ended_at: float | None = None
    on_cancel: Callable[[], None] | None = None  # set by the executor: stop the work now
    _waiting: list = field(default_factory=list)  # get_result replies held until the goal ends
    _shown: tuple | None = None  # (status, its bytes)

    def status_cdr(self) -> tuple[bytes, bytes]:
        """This goal's GoalStatus, written once per status: a status array repeats every kept goal."""
        if self._shown is None or self._shown[0] != self.status:
            sec, nanosec = divmod(self.accepted_ns, 1_000_000_000)
            self._shown = self.status, goal_status_cdr(self.goal_id, sec, nanosec, self.status)
        return self._shown[1]

    @property
    def active(self) -> bool:
        return self.status not in TERMINAL

    @property
    def cancel_requested(self) -> bool:
        return self.status == CANCELING

    def publish_feedback(self, feedback) -> None:
        self.server._feedback(self, feedback)

    def succeed(self, result) -> None:
        """``result``: the action's result message, or an object whose ``response_cdr(status)``
        writes the GetResult response's bytes."""
        self.server._end(self, SUCCEEDED, result)

    def abort(self, result) -> None:
        self.server._end(self, ABORTED, result)

    def canceled(self, result) -> None:
        self.server._end(self, CANCELED, result)


class ActionServer:
    """``accept(goal_message)`` returns None to accept or a reason to reject (logged);
    ``execute(goal)`` starts the work of an accepted goal and returns at once; the work ends it
    with ``goal.succeed / abort / canceled(result)``, from any thread."""

    def __init__(self, node: Node, name: str, action_type: str, execute: Callable[[Goal], None],
                 accept: Callable[[object], str | None] | None = None):
        self.node, self.name, self.action_type = node, name, action_type
        self.execute = execute
        self.accept = accept or (lambda _goal: None)
        self._goals: dict[bytes, Goal] = {}
        self._ended: deque[Goal] = deque()  # in the order they ended: the oldest expires first
        self._lock = threading.RLock()
        prefix = f"{name}/_action"
        self._status = node.publisher(f"{prefix}/status", "action_msgs/msg/GoalStatusArray", transient_local=True)
        self._feedback_pub = node.publisher(f"{prefix}/feedback", f"{action_type}_FeedbackMessage")
        node.serve(f"{prefix}/send_goal", f"{action_type}_SendGoal", self._on_send_goal)
        node.serve(f"{prefix}/get_result", f"{action_type}_GetResult", self._on_get_result)
        node.serve(f"{prefix}/cancel_goal", "action_msgs/srv/CancelGoal", self._on_cancel_goal)

    def goals(self) -> list[Goal]:
        with self._lock:
            return list(self._goals.values())

    def empty_result(self):
        """The action's result message with every field at its default (as rclcpp sends for an
        unknown goal)."""
        return self.node.types.message(f"{self.action_type}_Result")

    # ---------------------------------------------------------------- the three services

    def _on_send_goal(self, request, reply) -> None:
        goal_id = uuid_bytes(request.goal_id)
        reason = self.accept(request.goal)
        now = time.time_ns()
        goal = Goal(goal_id, request.goal, now, self)
        with self._lock:  # known before the client hears it was accepted: its get_result may come at once
            self._expire()
            if goal_id in self._goals:
                reason = f"goal id {goal_id.hex()} is already in use"
            elif reason is None:
                self._goals[goal_id] = goal
        # Answered before the work starts, as rclcpp answers before handle_accepted: the work may
        # take a while to start (a /map version's first goal builds its clearance field), and
        # Nav2's behaviour tree fails a goal that is not acknowledged within its server_timeout.
        reply(T[f"{self.action_type}_SendGoal_Response"](accepted=reason is None, stamp=_time(now)))
        if reason is not None:
            log.info("%s: goal %s rejected: %s", self.node.wire.name(self.name), goal_id.hex()[:8], reason)
            return
        try:
            self.execute(goal)
        except Exception:  # noqa: BLE001 - an executor's bug ends its goal, not the server
            log.exception("%s: executing goal %s failed", self.name, goal_id.hex()[:8])
            goal.abort(self.empty_result())
        self._publish_status()

    def _on_get_result(self, request, reply) -> None:
        goal_id = uuid_bytes(request.goal_id)
        response_type = T[f"{self.action_type}_GetResult_Response"]
        with self._lock:
            self._expire()
            goal = self._goals.get(goal_id)
            if goal is not None and goal.active:
                goal._waiting.append(reply)
                return
        if goal is None:
            reply(response_type(status=UNKNOWN, result=self.empty_result()))
        else:
            reply(_result_response(response_type, goal.status, goal.result))

    def _on_cancel_goal(self, request, reply) -> None:
        """rcl_action's rules: the zero id and the zero stamp cancel every goal; a stamp, every goal
        accepted at or before it; an id, that goal (ERROR_UNKNOWN_GOAL_ID if there is none,
        ERROR_GOAL_TERMINATED if it has ended or is being canceled already, when it was the only
        goal asked for)."""
        goal_id = uuid_bytes(request.goal_info.goal_id)
        before = int(request.goal_info.stamp.sec) * 1_000_000_000 + int(request.goal_info.stamp.nanosec)
        with self._lock:
            self._expire()
            chosen = [g for g in self._goals.values() if g.goal_id == goal_id or
                      (goal_id == ZERO_ID and before == 0) or (before > 0 and g.accepted_ns <= before)]
            canceling = [g for g in chosen if g.active and g.status != CANCELING]
            for g in canceling:
                g.status = CANCELING
            known = goal_id in self._goals
        code = CANCEL_NONE
        if goal_id != ZERO_ID and before == 0 and not canceling:
            code = CANCEL_GOAL_TERMINATED if known else CANCEL_UNKNOWN_GOAL
        reply(T["action_msgs/srv/CancelGoal_Response"](
            return_code=code, goals_canceling=[_goal_info(g) for g in canceling]))
        if canceling:
            self._publish_status()
        for g in canceling:
            if g.on_cancel is not None:
                try:
                    g.on_cancel()
                except Exception:  # noqa: BLE001 - one executor's failure must not stop the others
                    log.exception("%s: canceling goal %s failed", self.name, g.goal_id.hex()[:8])

    # ---------------------------------------------------------------- goal state

    def _feedback(self, goal: Goal, feedback) -> None:
        message = T[f"{self.action_type}_FeedbackMessage"](goal_id=uuid_message(goal.goal_id), feedback=feedback)
        self._feedback_pub.publish(message)

    def _end(self, goal: Goal, status: int, result) -> None:
        with self._lock:
            if not goal.active:
                return
            goal.status, goal.result, goal.ended_at = status, result, time.monotonic()
            self._ended.append(goal)
            self._expire()  # before any reply: a client told this goal ended must find the kept set
            waiting, goal._waiting = goal._waiting, []
        response = _result_response(T[f"{self.action_type}_GetResult_Response"], status, result)
        for reply in waiting:  # the result first: a client waits for it, a monitor for the status
            reply(response)
        self._publish_status()

    def _publish_status(self) -> None:
        with self._lock:  # published under the lock too: a stale array must not go out after a newer one
            self._expire()
            self._status.publish(goal_status_array_cdr([g.status_cdr() for g in self._goals.values()]))

    def _expire(self) -> None:
        """Forget ended goals older than RESULT_TIMEOUT, and the oldest ended ones beyond
        KEPT_GOALS (called with the lock held)."""
        now = time.monotonic()
        while self._ended and (now - self._ended[0].ended_at > RESULT_TIMEOUT or len(self._ended) > KEPT_GOALS):
            del self._goals[self._ended.popleft().goal_id]


def _goal_info(goal: Goal):
    return T["action_msgs/msg/GoalInfo"](goal_id=uuid_message(goal.goal_id), stamp=_time(goal.accepted_ns))


def _result_response(response_type, status: int, result):
    """The GetResult response: built from the result message, or written by the result itself
    (a result with ``response_cdr(status)``, as a long path's is: path_cdr.py)."""
    if hasattr(result, "response_cdr"):
        return result.response_cdr(status)
    return response_type(status=status, result=result)


def _time(ns: int):
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
