"""The error codes of the contract (PROTOCOL.md, "Errors") and the one exception that carries them.

Each problem is raised as a :class:`PlanningError` where it is found; the command line and the
zenoh server map it to the wire in one place (:meth:`PlanningError.to_dict`).
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Any

import orjson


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
    # Client-side codes: the client library's own, never sent by the service.
    TIMEOUT = "timeout"  # no answer within the time the client waited
    UNAVAILABLE = "unavailable"  # no planning service answered at all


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


def short_value(value: Any) -> str:
    """A value for an error message: at most 60 characters, and never built whole from a huge or
    deep value (an integer of thousands of digits, a list nested hundreds deep)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        text = "a huge integer"
    elif isinstance(value, float) and not math.isfinite(value):
        text = str(value)
    else:
        try:
            text = orjson.dumps(value).decode()
        except orjson.JSONEncodeError:  # deeper than orjson writes, or not JSON at all
            text = f"a {type(value).__name__} too deep or odd to show"
    return text if len(text) <= 60 else text[:57] + "..."
