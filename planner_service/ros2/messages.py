"""ROS 2 messages as CDR bytes, with rosbags' typestore (pure Python, no ROS installed).

Payloads are CDR little-endian with the 4-byte encapsulation header, as ROS 2 sends them over
both zenoh-bridge-ros2dds and rmw_zenoh (../shared/ROS2.md). rosbags bundles the message types;
it has no service or action types, so those we speak are registered here from their definitions
(interfaces.py: a service's request, response and event messages, an action's goal, result,
feedback and the services and messages rosidl makes of them).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from planner_service.planning.maps import OccupancyMap, map_from_occupancy_values
from planner_service.protocol.errors import invalid_map
from planner_service.ros2.interfaces import all_definitions

GET_PLAN = "nav_msgs/srv/GetPlan"
DISTROS = ("humble", "jazzy", "kilted")  # wire.DISTROS says the same without loading rosbags
DEFAULT_DISTRO = "jazzy"
_STORES = {"humble": Stores.ROS2_HUMBLE, "jazzy": Stores.ROS2_JAZZY, "kilted": Stores.ROS2_KILTED}
NO_HASH = "TypeHashNotSupported"  # what Humble's rmw_zenoh writes instead of a hash
_DTYPES = {"bool": np.bool_, "int8": np.int8, "uint8": np.uint8, "byte": np.uint8, "char": np.uint8,
           "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
           "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


class Types:
    """One ROS 2 distribution's messages: rosbags' bundled ones and ours (interfaces.py)."""

    def __init__(self, distro: str):
        if distro not in DISTROS:
            raise ValueError(f"--ros-distro must be one of {', '.join(DISTROS)} (got {distro!r})")
        self.distro = distro
        self.store = get_typestore(_STORES[distro])
        for name, text in all_definitions(distro).items():
            self.store.register({service_name(k): _renamed(v) for k, v in get_types_from_msg(text, name).items()})
        self.T = self.store.types
        self._hashing = _hashing_typestore(self.store)

    def encode(self, msg, typename: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, typename))

    def decode(self, data: bytes, typename: str):
        """The message, or ValueError (any decoding failure) saying which type did not decode."""
        try:
            return self.store.deserialize_cdr(data, typename)
        except Exception as e:  # noqa: BLE001 - rosbags raises several kinds on bad bytes
            raise ValueError(f"{len(data)} bytes are not a CDR {typename} ({type(e).__name__}: {e})") from None

    def type_hash(self, typename: str) -> str:
        """REP 2011's RIHS01 hash; Humble has none (its rmw_zenoh writes NO_HASH)."""
        return NO_HASH if self.distro == "humble" else self._hashing.hash_rihs01(typename)

    def fields(self, typename: str) -> list[str]:
        return [name for name, _ in self.store.fielddefs[typename][1]]

    def message(self, typename: str, **values):
        """A message of this distribution from the values it has fields for (a newer field, such
        as Jazzy's ``error_msg``, is left out on Humble); the others at their zero value."""
        fields = self.store.fielddefs[typename][1]
        return self.T[typename](**{name: values[name] if name in values else self._zero(kind, spec)
                                   for name, (kind, spec) in fields})

    def _zero(self, kind, spec):
        if kind == Nodetype.BASE:
            base = spec[0]
            return "" if base in ("string", "wstring") else (False if base == "bool" else _DTYPES[base](0).item())
        if kind == Nodetype.NAME:
            return self.message(spec)
        (inner_kind, inner), length = spec
        count = length if kind == Nodetype.ARRAY else 0
        if inner_kind == Nodetype.BASE and inner[0] in _DTYPES:
            return np.zeros(count, _DTYPES[inner[0]])
        return [self._zero(inner_kind, inner) for _ in range(count)]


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


def _hashing_typestore(store):
    """A store as REP 2011 hashes it: rosidl turns ``char`` into ``uint8`` before hashing, so
    ServiceEventInfo's ``char[16] client_gid`` hashes as a uint8 array (rosbags hashes it as char)."""
    hashing = get_typestore(Stores.EMPTY)
    hashing.register({name: _char_as_uint8(definition) for name, definition in store.fielddefs.items()})
    return hashing


def _char_as_uint8(definition):
    if definition == ("char", 0):
        return ("uint8", 0)
    if isinstance(definition, (tuple, list)):
        return type(definition)(_char_as_uint8(part) for part in definition)
    return definition


@functools.cache
def types_for(distro: str = DEFAULT_DISTRO) -> Types:
    return Types(distro)


JAZZY = types_for(DEFAULT_DISTRO)
TYPES = JAZZY.store
T = JAZZY.T  # message classes by ROS name, e.g. T["nav_msgs/msg/Path"] (the messages we build are alike in
# every distribution we speak; an action's result, which is not, is built with Types.message)
encode, decode, type_hash = JAZZY.encode, JAZZY.decode, JAZZY.type_hash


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
