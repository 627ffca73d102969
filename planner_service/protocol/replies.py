"""The replies of PROTOCOL.md, and the validate request, as models: built where a reply is made
(the pipeline, the server), parsed where one arrives (the client library) and converted where it
changes wire (the ROS 2 face). A new field is added here, once.

Replies keep fields they do not know (``extra="allow"``): a client reads what a newer service
sends, and passes it on whole.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import orjson
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer, ValidationError

from planner_service.protocol.errors import ErrorCode, invalid_request
from planner_service.protocol.limits import MAX_VALIDATE_BYTES, MAX_VALIDATE_WAYPOINTS
from planner_service.protocol.requests import DEFAULT_ROBOT_RADIUS, decode_json_object, describe_validation_error


def _poses(value: Any) -> np.ndarray:
    """A path as an (N, 3) float array of x, y, yaw."""
    path = np.asarray(value, float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"a path is a list of [x, y, yaw] (got an array of shape {path.shape})")
    return path


Poses = Annotated[np.ndarray, BeforeValidator(_poses), PlainSerializer(lambda a: a.tolist(), when_used="json")]


class Reply(BaseModel):
    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)
    omit_none: ClassVar[bool] = True  # optional fields that are None are left out of the wire form

    def wire(self) -> dict:
        """The reply as PROTOCOL.md writes it (JSON types)."""
        return self.model_dump(mode="json", exclude_none=self.omit_none)

    def to_json(self) -> bytes:
        return orjson.dumps(self.model_dump(exclude_none=self.omit_none), option=orjson.OPT_SERIALIZE_NUMPY)

    @classmethod
    def from_json(cls, payload: bytes | str | dict):
        """Parse a reply; ValueError when it is not one (a service that does not keep the contract)."""
        try:
            data = payload if isinstance(payload, dict) else orjson.loads(payload)
            return cls.model_validate(data)
        except (orjson.JSONDecodeError, ValidationError) as e:
            raise ValueError(f"not a {cls.__name__}: {e}") from None


class PlanStats(Reply):
    validity_checks: int
    motion_checks: int | None = None
    tree_size: int | None = None  # None where OMPL cannot report it without leaking (BITstar)
    iterations: int | None = None
    raw_length: float | None = None  # the shortest candidate before the reply's simplification (a first path
    # handed to the optimiser was shortened already then)
    simplify_time: float | None = None
    first_solution_time: float | None = None
    first_path_by: str | None = None  # what found the first path: RRTConnect, lattice (Hybrid-A*), previous_path
    compute_time: float | None = None  # the whole request in the planning process, checks included


def _numbers(value: Any) -> np.ndarray:
    return np.asarray(value, float).reshape(-1)


Numbers = Annotated[np.ndarray, BeforeValidator(_numbers), PlainSerializer(lambda a: a.tolist(), when_used="json")]


class Waypoints(Reply):
    """How to drive the path, one value per waypoint of ``path`` (planning/waypoint_notes.py)."""

    clearance: Numbers  # [m] from the robot's disc to the nearest obstacle, exact
    curvature: Numbers  # [1/m], signed, of the stretch to the next waypoint
    direction: Numbers  # +1 forwards, -1 reverse, on the stretch to the next waypoint


class PlanReply(Reply):
    status: Literal["exact", "approximate"]
    path: Poses  # (N, 3): x, y, yaw
    length: float
    planning_time: float
    planner: str  # the OMPL class
    motion: str
    map: str
    stats: PlanStats
    goal_distance: float | None = None  # with status "approximate": how far from the goal it ends
    seed: int | None = None
    cost: float | None = None  # the length plus the clearance's price (requests.ClearanceRequest.shortfall_cost)
    stopped: str | None = None  # why the planner stopped: converged, time_limit, target_length, ...
    waypoints: Waypoints | None = None
    cusps: list[int] | None = None  # waypoint indices where the direction flips
    clearance_margin: float | None = None  # [m] planned with beyond the robot's radius (0: none)
    instance: str | None = Field(default=None, exclude=True)  # who answered (the client library sets it)


def version_order(version: str | None) -> tuple[int, str]:
    """A map version (``"<NTP64 time>/<zenoh id>"``, MapInfo.version) as something to compare;
    None (a map loaded from files, not uploaded) comes before every upload's."""
    if version is None:
        return (-1, "")
    time_part, sep, zid = version.partition("/")
    if not sep or not time_part.isdigit() or not zid:
        raise ValueError(f"not a map version: {version!r}")
    return (int(time_part), zid)


class MapInfo(Reply):
    name: str
    width: int
    height: int
    resolution: float
    origin: tuple[float, float, float]
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax
    free_fraction: float
    version: str | None = None  # an upload's zenoh timestamp ("<NTP64 time>/<zenoh id>"); None: from --maps
    hash: str | None = None  # of what planning sees (size, resolution, origin, cells): equal maps, equal hashes


class MapsReply(Reply):
    maps: list[MapInfo]


class Health(Reply):
    status: str = "ok"
    maps: int
    workers: int
    busy: int
    queued: int = 0
    version: str
    instance: str | None = None
    served: int = 0
    worker_pids: list[int] = []
    uptime: float = 0.0
    map_versions: dict[str, str | None] = {}  # each map's version (MapInfo.version), to see that instances agree


class ValidateReply(Reply):
    omit_none: ClassVar[bool] = False  # first_invalid is null, not left out, when the path is valid

    map: str
    valid: bool
    first_invalid: int | None = None  # the first waypoint whose stretch from the previous one is not clear


class ErrorBody(BaseModel):
    code: str
    message: str = ""


class ErrorReply(BaseModel):
    """``{"error": {"code", "message"}}``, as the service sends it."""

    error: ErrorBody

    def code_and_message(self) -> tuple[ErrorCode, str]:
        """The code, and the message; a code this release does not know is ``internal``, its name
        kept in the message."""
        try:
            return ErrorCode(self.error.code), self.error.message
        except ValueError:
            return ErrorCode.INTERNAL, f"{self.error.code}: {self.error.message}"


# ---------------------------------------------------------------------------- validate request

VALIDATE_USAGE = 'validate takes {"map", "path": [[x, y, yaw], ...], "robot_radius", "unknown_is_free"}'


def _waypoints(value: Any) -> np.ndarray:
    try:
        path = np.asarray(value, float)
    except (TypeError, ValueError):
        raise ValueError("path: a list of [x, y] or [x, y, yaw] numbers") from None
    if path.ndim != 2 or path.shape[1] not in (2, 3) or not len(path):
        raise ValueError("path: a non-empty list of [x, y] or [x, y, yaw]")
    if not np.all(np.isfinite(path)):
        raise ValueError("path: every coordinate must be a finite number")
    if len(path) > MAX_VALIDATE_WAYPOINTS:
        raise ValueError(f"path: at most {MAX_VALIDATE_WAYPOINTS} waypoints (got {len(path)})")
    return path


class ValidateRequest(BaseModel):
    """``planner/validate``: is this path still clear on the current map?"""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True, frozen=True)

    map: Annotated[str, Field(min_length=1, max_length=256, strict=True)]
    path: Annotated[np.ndarray, BeforeValidator(_waypoints)]
    robot_radius: Annotated[float, Field(ge=0, lt=1e3)] = DEFAULT_ROBOT_RADIUS
    unknown_is_free: Annotated[bool, Field(strict=True)] = False


def parse_validate_request(payload: bytes | str | dict) -> ValidateRequest:
    data = decode_json_object(payload, limit=MAX_VALIDATE_BYTES)
    try:
        return ValidateRequest.model_validate(data)
    except ValidationError as e:
        raise invalid_request(f"{VALIDATE_USAGE}: {describe_validation_error(e)}") from None
