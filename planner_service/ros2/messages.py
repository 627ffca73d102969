"""ROS 2 messages as CDR bytes, with rosbags' typestore (pure Python, no ROS installed).

Payloads are CDR little-endian with the 4-byte encapsulation header, as ROS 2 sends them over
both zenoh-bridge-ros2dds and rmw_zenoh (../shared/ROS2.md). rosbags bundles the message types;
it has no service or action types, so those we speak are registered here from their definitions
(interfaces.py: a service's request, response and event messages, an action's goal, result,
feedback and the services and messages rosidl makes of them).
"""

from __future__ import annotations

import math
import time

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from planner_service.planning.maps import OccupancyMap, map_from_occupancy_values
from planner_service.protocol.errors import invalid_map
from planner_service.ros2.interfaces import all_definitions

GET_PLAN = "nav_msgs/srv/GetPlan"


def _typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    for name, text in all_definitions().items():
        store.register({service_name(k): _renamed(v) for k, v in get_types_from_msg(text, name).items()})
    return store


def service_name(name: str) -> str:
    """rosbags files a service's or an action's messages as ``pkg/srv/msg/Name``; REP 2011 (and
    the hash) says ``pkg/srv/Name`` (``pkg/action/Name``)."""
    return name.replace("/srv/msg/", "/srv/").replace("/action/msg/", "/action/")


def _renamed(definition):
    """A rosbags (constants, fields) definition with its references to service messages renamed."""
    if isinstance(definition, str):
        return service_name(definition)
    if isinstance(definition, (tuple, list)):
        return type(definition)(_renamed(part) for part in definition)
    return definition


TYPES = _typestore()
T = TYPES.types  # message classes by ROS name, e.g. T["nav_msgs/msg/Path"]


def encode(msg, typename: str) -> bytes:
    return bytes(TYPES.serialize_cdr(msg, typename))


def decode(data: bytes, typename: str):
    """The message, or ValueError (any decoding failure) saying which type did not decode."""
    try:
        return TYPES.deserialize_cdr(data, typename)
    except Exception as e:  # noqa: BLE001 - rosbags raises several kinds on bad bytes
        raise ValueError(f"{len(data)} bytes are not a CDR {typename} ({type(e).__name__}: {e})") from None


def type_hash(typename: str) -> str:
    return _HASHING.hash_rihs01(typename)


def _hashing_typestore():
    """TYPES as REP 2011 hashes it: rosidl turns ``char`` into ``uint8`` before hashing, so
    ServiceEventInfo's ``char[16] client_gid`` hashes as a uint8 array (rosbags hashes it as char)."""
    store = get_typestore(Stores.EMPTY)
    store.register({name: _char_as_uint8(definition) for name, definition in TYPES.fielddefs.items()})
    return store


def _char_as_uint8(definition):
    if definition == ("char", 0):
        return ("uint8", 0)
    if isinstance(definition, (tuple, list)):
        return type(definition)(_char_as_uint8(part) for part in definition)
    return definition


_HASHING = _hashing_typestore()


_DTYPES = {"bool": np.bool_, "int8": np.int8, "uint8": np.uint8, "byte": np.uint8, "char": np.uint8,
           "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
           "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


def default_message(typename: str):
    """A message with every field at its zero value (what a C++ node sends for an empty result)."""
    _, fields = TYPES.fielddefs[typename]
    return T[typename](**{name: _default_value(kind, spec) for name, (kind, spec) in fields})


def _default_value(kind, spec):
    if kind == Nodetype.BASE:
        base = spec[0]
        return "" if base in ("string", "wstring") else (False if base == "bool" else _DTYPES[base](0).item())
    if kind == Nodetype.NAME:
        return default_message(spec)
    (inner_kind, inner), length = spec
    if inner_kind == Nodetype.BASE and inner[0] in _DTYPES:
        return np.zeros(length if kind == Nodetype.ARRAY else 0, _DTYPES[inner[0]])
    return [_default_value(inner_kind, inner) for _ in range(length if kind == Nodetype.ARRAY else 0)]


def uuid_message(goal_id: bytes):
    """A goal id (16 bytes) as unique_identifier_msgs/UUID."""
    return T["unique_identifier_msgs/msg/UUID"](uuid=np.frombuffer(goal_id, np.uint8).copy())


def uuid_bytes(message) -> bytes:
    return bytes(np.asarray(message.uuid, np.uint8))


def stamp(seconds: float | None = None):
    t = time.time() if seconds is None else seconds
    sec = math.floor(t)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((t - sec) * 1e9))


def header(frame: str, at=None):
    return T["std_msgs/msg/Header"](stamp=at or stamp(), frame_id=frame)


def pose(x: float, y: float, yaw: float):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


def pose_stamped(x: float, y: float, yaw: float, frame: str = "map", at=None):
    return T["geometry_msgs/msg/PoseStamped"](header=header(frame, at), pose=pose(x, y, yaw))


def yaw_of(q) -> float | None:
    """The heading of a quaternion about z; None for the zero quaternion (no heading given)."""
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-9:
        return None
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def planar_pose(position, orientation) -> tuple[float, float, float] | None:
    """(x, y, yaw) of a position and a rotation about z, or None when not finite or no rotation."""
    yaw = yaw_of(orientation)
    if yaw is None or not all(math.isfinite(v) for v in (position.x, position.y, yaw)):
        return None
    return float(position.x), float(position.y), yaw


def path_message(waypoints, frame: str = "map", at=None):
    """A nav_msgs/Path of [x, y, yaw] waypoints."""
    when = at or stamp()
    return T["nav_msgs/msg/Path"](header=header(frame, when),
                                  poses=[pose_stamped(x, y, yaw, frame, when) for x, y, yaw in waypoints])


def occupancy_grid_to_map(grid, name: str) -> OccupancyMap:
    """An OccupancyGrid message as a map, checked as an upload is (invalid_map on anything wrong)."""
    info = grid.info
    where = f"OccupancyGrid for map {name!r}"
    q = info.origin.orientation
    yaw = yaw_of(q)
    if yaw is None or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
        raise invalid_map(f"{where}: its origin's orientation is not a rotation about z")
    data = np.asarray(grid.data)
    if data.size != int(info.width) * int(info.height):
        raise invalid_map(f"{where}: data holds {data.size} values, width x height is "
                          f"{int(info.width)} x {int(info.height)} = {int(info.width) * int(info.height)}")
    origin = [float(info.origin.position.x), float(info.origin.position.y), yaw]
    return map_from_occupancy_values(data.astype(np.int64), int(info.width), int(info.height),
                                     float(info.resolution), origin, name, where)


def map_to_occupancy_grid(occupancy_map: OccupancyMap, frame: str = "map", at=None):
    """A map as an OccupancyGrid (row-major from the bottom-left cell, -1 unknown)."""
    xmin, ymin, _, _ = occupancy_map.bounds
    return occupancy_grid_message({"width": occupancy_map.width, "height": occupancy_map.height,
                                   "resolution": occupancy_map.resolution, "origin": [xmin, ymin, 0.0],
                                   "data": np.flipud(occupancy_map.occupancy).ravel()}, frame, at)


def _vector(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def twist(v: float, w: float):
    return T["geometry_msgs/msg/Twist"](linear=_vector(v), angular=_vector(z=w))


def twist_stamped(v: float, w: float, frame: str = "base_footprint", at=None):
    return T["geometry_msgs/msg/TwistStamped"](header=header(frame, at), twist=twist(v, w))


def odometry(x: float, y: float, yaw: float, v: float, w: float, at=None, frame: str = "odom",
             child: str = "base_footprint"):
    covariance = np.zeros(36, np.float64)
    return T["nav_msgs/msg/Odometry"](
        header=header(frame, at), child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(x, y, yaw), covariance=covariance),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(v, w), covariance=covariance.copy()))


def transform(x: float, y: float, yaw: float, parent: str, child: str, at=None):
    q = pose(x, y, yaw).orientation
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(parent, at), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=_vector(x, y), rotation=q))


def tf_message(*transforms):
    return T["tf2_msgs/msg/TFMessage"](transforms=list(transforms))


def laser_scan(scan: dict, frame: str = "base_scan", at=None):
    """A sensor_msgs/LaserScan from the simulator's scan fields (PROTOCOL.md's JSON form)."""
    ranges = np.asarray(scan["ranges"], np.float32)
    return T["sensor_msgs/msg/LaserScan"](
        header=header(frame, at), angle_min=float(scan["angle_min"]), angle_max=float(scan["angle_max"]),
        angle_increment=float(scan["angle_increment"]), time_increment=0.0, scan_time=0.0,
        range_min=float(scan["range_min"]), range_max=float(scan["range_max"]), ranges=ranges,
        intensities=np.zeros(0, np.float32))


def occupancy_grid_message(grid: dict, frame: str = "map", at=None):
    """An OccupancyGrid message from PROTOCOL.md's JSON form (width, height, resolution, origin
    [x, y, yaw], data row-major from the bottom-left cell)."""
    when = at or stamp()
    x, y, yaw = grid["origin"]
    info = T["nav_msgs/msg/MapMetaData"](map_load_time=when, resolution=float(grid["resolution"]),
                                         width=int(grid["width"]), height=int(grid["height"]), origin=pose(x, y, yaw))
    return T["nav_msgs/msg/OccupancyGrid"](header=header(frame, when), info=info,
                                           data=np.asarray(grid["data"], np.int8))


def scan_fields(message) -> dict:
    """A LaserScan message as the scan fields the mapper reads."""
    return {"angle_min": float(message.angle_min), "angle_increment": float(message.angle_increment),
            "range_min": float(message.range_min), "range_max": float(message.range_max),
            "ranges": np.asarray(message.ranges, float)}
