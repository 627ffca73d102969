"""The error codes of the contract (PROTOCOL.md, "Errors") and the one exception that carries them.

Each problem is raised as a :class:`PlanningError` where it is found; the command line and the
zenoh server map it to the wire in one place (:meth:`PlanningError.to_dict`).
"""

from __future__ import annotations

from enum import Enum


class ErrorCode(str, Enum):
    INVALID_REQUEST = "invalid_request"
    UNKNOWN_MAP = "unknown_map"
    UNKNOWN_PLANNER = "unknown_planner"
    INVALID_MAP = "invalid_map"
    START_INVALID = "start_invalid"
    GOAL_INVALID = "goal_invalid"
    NO_SOLUTION = "no_solution"
    BUSY = "busy"
    INTERNAL = "internal"


class PlanningError(Exception):
    """A request that cannot be served, with its contract code and a message for a person."""

    def __init__(self, code: ErrorCode | str, message: str):
        super().__init__(message)
        self.code = ErrorCode(code)
        self.message = message

    def __reduce__(self):  # survives pickling between processes
        return (PlanningError, (self.code.value, self.message))

    def to_dict(self) -> dict:
        return {"error": {"code": self.code.value, "message": self.message}}

    def __repr__(self) -> str:
        return f"PlanningError({self.code.value!r}, {self.message!r})"


def invalid_request(message: str) -> PlanningError:
    return PlanningError(ErrorCode.INVALID_REQUEST, message)


def invalid_map(message: str) -> PlanningError:
    return PlanningError(ErrorCode.INVALID_MAP, message)
