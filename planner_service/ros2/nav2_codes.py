"""Nav2's error codes (the results' constants of nav2_msgs 1.3, Jazzy) and which of our
contract's errors each one stands for: one table, PROTOCOL.md's "Nav2" section."""

from __future__ import annotations

from dataclasses import dataclass

from planner_service.protocol.errors import ErrorCode, PlanningError


@dataclass(frozen=True)
class Codes:
    """An action's error codes (its result's constants)."""

    unknown: int
    invalid_planner: int
    tf_error: int
    start_outside_map: int
    goal_outside_map: int
    start_occupied: int
    goal_occupied: int
    timeout: int
    no_valid_path: int
    no_viapoints_given: int | None = None


TO_POSE_CODES = Codes(*range(200, 209))
THROUGH_POSES_CODES = Codes(*range(300, 310))


FOLLOW_PATH = {"unknown": 100, "invalid_controller": 101, "tf_error": 102, "invalid_path": 103,
               "patience_exceeded": 104, "failed_to_make_progress": 105, "no_valid_control": 106,
               "controller_timed_out": 107}


def nav2_code(error: PlanningError, codes: Codes, start_inside: bool, goal_inside: bool) -> int:
    """Nav2's error code for one of our contract's errors."""
    if error.code == ErrorCode.START_INVALID:
        return codes.start_occupied if start_inside else codes.start_outside_map
    if error.code == ErrorCode.GOAL_INVALID:
        return codes.goal_occupied if goal_inside else codes.goal_outside_map
    if error.code == ErrorCode.UNKNOWN_PLANNER:
        return codes.invalid_planner
    if error.code == ErrorCode.NO_SOLUTION:
        # "no path: ..." is a proof that the goal is cut off; any other no_solution ran out of time
        return codes.no_valid_path if error.message.startswith("no path:") else codes.timeout
    if error.code == ErrorCode.TIMEOUT:
        return codes.timeout
    return codes.unknown
