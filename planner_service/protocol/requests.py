"""The plan request and reply of PROTOCOL.md, in one place.

``parse_plan_request`` turns JSON bytes or a dict into a checked :class:`PlanRequest` or raises
``PlanningError(invalid_request)`` with a message that names the field and what is wrong.
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any

import numpy as np
import orjson
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from planner_service.protocol.errors import invalid_request, short_value
from planner_service.protocol.limits import MAX_JSON_DEPTH, MAX_PREVIOUS_PATH, MAX_REQUEST_BYTES, MIN_TURNING_RADIUS

# The request's defaults, defined here once (the flags of every program use them).
DEFAULT_PLANNER = "informed_rrtstar"
MOTIONS = ("dubins", "reeds_shepp", "holonomic")
DEFAULT_MOTION = "dubins"
DEFAULT_TURNING_RADIUS = 0.2  # m
DEFAULT_ROBOT_RADIUS = 0.0525  # m: a TurtleBot3 Burger's disc
# Kept from obstacles by default where the route has room (a TurtleBot3 localises to a few
# centimetres), and the price of falling short of it, which decides whether keeping it is worth
# its length (planning/clearance_margin.py). Measured (docs/benchmarks.md, "Keeping away from
# walls"): 0.15 m keeps the demo's path 0.15 m from the pillars; with it, every suite case keeps its
# margin from a weight of at most 7.9 (the classic query, for the controller's disc; 13.4, the
# warehouse, while the shortest way was estimated along the route with room), so 20.
DEFAULT_PREFERRED_CLEARANCE = 0.15  # m from the robot's disc
DEFAULT_CLEARANCE_WEIGHT = 20.0  # 1/m: a metre driven 0.1 m short of it is worth 2 m more path
DEFAULT_TIME_LIMIT = 1.0  # s
DEFAULT_GOAL_TOLERANCE = 0.1  # m
DEFAULT_WAYPOINT_SPACING = 0.05  # m
# Decimals a client rounds its previous_path to (the controller does; the service follows a rounded
# path in runs, planning/previous_path.py): 0.1 mm and 1e-4 rad, a smaller request.
PREVIOUS_PATH_DECIMALS = 4

Coordinate = Annotated[float, Field(ge=-1e6, le=1e6)]
Angle = Annotated[float, Field(ge=-1e6, le=1e6)]


class ClearanceRequest(BaseModel):
    """Keep this far from obstacles where the route leaves room (planning/clearance_margin.py).

    A request without one keeps the defaults; ``weight`` 0 (or ``preferred`` 0) asks for the
    shortest path. The reply's ``cost`` is the length plus ``weight`` x the path's integral of how
    far it falls short of ``preferred``.
    """

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)

    preferred: Annotated[float, Field(ge=0, le=100)] = DEFAULT_PREFERRED_CLEARANCE  # [m] from the robot's disc
    weight: Annotated[float, Field(ge=0, le=1e6)] = DEFAULT_CLEARANCE_WEIGHT  # [1/m] price of the shortfall

    @property
    def kept(self) -> bool:
        """Whether a clearance is asked for at all (else the shortest path)."""
        return self.preferred > 0.0 and self.weight > 0.0

    def shortfall_cost(self, points: np.ndarray, clearance: np.ndarray) -> float:
        """``weight`` x the integral along the path through ``points`` (x, y; close together) of
        max(0, preferred - clearance), by the trapezoid rule."""
        if not self.kept or len(points) < 2:
            return 0.0
        short = np.maximum(0.0, self.preferred - clearance)
        steps = np.hypot(*np.diff(points[:, :2], axis=0).T)
        return self.weight * float(np.sum(0.5 * (short[1:] + short[:-1]) * steps))


class PlanRequest(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)

    map: Annotated[str, Field(min_length=1, max_length=256)]
    start: tuple[Coordinate, Coordinate, Angle]
    goal: tuple[Coordinate, Coordinate] | tuple[Coordinate, Coordinate, Angle]
    goal_tolerance: Annotated[float, Field(gt=0, le=1e3)] = DEFAULT_GOAL_TOLERANCE
    goal_yaw_tolerance: Annotated[float, Field(gt=0, le=math.pi)] = 0.1
    planner: Annotated[str, Field(min_length=1, max_length=64)] = DEFAULT_PLANNER
    motion: Annotated[str, Field(min_length=1, max_length=64)] = DEFAULT_MOTION
    turning_radius: Annotated[float, Field(ge=MIN_TURNING_RADIUS, le=1e3)] = DEFAULT_TURNING_RADIUS
    robot_radius: Annotated[float, Field(ge=0, le=1e3)] = DEFAULT_ROBOT_RADIUS
    time_limit: Annotated[float, Field(gt=0, le=60)] = DEFAULT_TIME_LIMIT
    target_length: Annotated[float, Field(gt=0, le=1000000000.0)] | None = None
    seed: Annotated[int, Field(ge=0, le=2 ** 31 - 1)] | None = None
    max_iterations: Annotated[int, Field(gt=0, le=10 ** 9)] | None = None
    simplify: bool = True
    converge: bool = True  # an optimiser stops once its cost has converged (False: it runs to time_limit)
    # the rest of the path the robot is driving, [x, y, yaw] each: where still valid, the first path
    previous_path: Annotated[list[Annotated[list[Coordinate], Field(min_length=3, max_length=3)]],
                             Field(min_length=1, max_length=MAX_PREVIOUS_PATH)] | None = None
    clearance: ClearanceRequest = Field(default_factory=ClearanceRequest)  # null: the defaults too
    waypoint_spacing: Annotated[float, Field(ge=1e-3, le=1e3)] = DEFAULT_WAYPOINT_SPACING
    unknown_is_free: bool = False
    allow_approximate: bool = False

    @field_validator("start", "goal", mode="before")
    @classmethod
    def _pose(cls, v: Any, info) -> Any:
        sizes, shape = ((3,), "[x, y, yaw]") if info.field_name == "start" else ((2, 3), "[x, y] or [x, y, yaw]")
        if not isinstance(v, (list, tuple)) or len(v) not in sizes or \
                not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v):
            raise ValueError(f"must be {shape}, numbers in metres and radians (got {short_value(v)})")
        return tuple(v)  # JSON arrays arrive as lists; strict mode takes tuples for tuple fields

    @field_validator("clearance", mode="before")
    @classmethod
    def _default_clearance(cls, v: Any) -> Any:
        return ClearanceRequest() if v is None else v

    @property
    def goal_yaw(self) -> float | None:
        return self.goal[2] if len(self.goal) == 3 else None


def parse_plan_request(payload: bytes | str | dict) -> PlanRequest:
    data = decode_json_object(payload)
    try:
        return PlanRequest.model_validate(data)
    except ValidationError as e:
        raise invalid_request(describe_validation_error(e)) from None


def decode_json_object(payload: bytes | str | dict, limit: int = MAX_REQUEST_BYTES, fast: bool = False) -> dict:
    """A JSON object from bytes or text (NaN and Infinity refused), or a dict as it is.

    ``fast`` parses with orjson (for big payloads such as map uploads: its messages are terser, and
    it refuses numbers no double holds); nesting deeper than MAX_JSON_DEPTH is refused either way.
    """
    if isinstance(payload, dict):
        return payload
    if len(payload) > limit:
        raise invalid_request(f"request of {len(payload)} bytes is larger than the {limit} allowed")
    try:
        data = orjson.loads(payload) if fast else json.loads(_text(payload), parse_constant=_refuse_constant)
    except RecursionError:
        raise invalid_request(f"request is nested deeper than {MAX_JSON_DEPTH} levels") from None
    except ValueError as e:
        if "depth limit" in str(e):
            raise invalid_request(f"request is nested deeper than {MAX_JSON_DEPTH} levels") from None
        raise invalid_request(f"request is not valid JSON: {e}") from None
    if not isinstance(data, dict):
        raise invalid_request(f"request must be a JSON object, not {type(data).__name__}")
    return data


def _text(payload: bytes | str) -> str:
    if isinstance(payload, str):
        return payload
    try:
        return bytes(payload).decode("utf-8")
    except UnicodeDecodeError:
        raise invalid_request("request is not UTF-8 text") from None


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def describe_validation_error(e: ValidationError) -> str:
    parts = []
    for err in e.errors()[:5]:
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("tuple["))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "value_error":
            parts.append(f"{loc}: {msg}")
            continue
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "required field is missing"
        elif "input" in err and err["type"] not in ("missing",):
            msg = f"{msg} (got {short_value(err['input'])})"
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(dict.fromkeys(parts))
