"""How ROS 2 names, types and endpoints look on zenoh, in the two conventions of ../shared/ROS2.md.

``bridge`` (zenoh-bridge-ros2dds): the key is the ROS name without its leading ``/``; a zenoh
publisher tells the bridge to make the DDS writer with a liveliness token
``@/<zid>/@ros2_lv/MP/<key, / as §>/<type, / as §>/<qos>``.

``rmw_zenoh``: the key is ``<domain>/<name>/<dds type>/<RIHS01 hash>``; every sample, request and
reply carries a 33-byte attachment (sequence number, source time, 16-byte gid), and the graph
(``ros2 node list``, ``ros2 topic list``) is made of liveliness tokens for the node and for each
endpoint. Their QoS chunk follows rmw_zenoh's ``qos_to_keyexpr``: reliability, durability,
history,depth, deadline, lifespan, liveliness; a component equal to rmw_zenoh's default is empty.
"""

from __future__ import annotations

import itertools
import os
import struct
import time
from dataclasses import dataclass


def type_hash(typename: str, distro: str = "jazzy") -> str:
    from planner_service.ros2.messages import types_for  # rosbags loads only when ROS 2 is used

    return types_for(distro).type_hash(typename)


MODES = ("bridge", "rmw_zenoh")
DISTROS = ("humble", "jazzy", "kilted")
ENTITY_KINDS = {"publisher": "MP", "subscriber": "MS", "service": "SS", "client": "SC"}
TRANSIENT_LOCAL = 1  # rmw_qos_durability_policy_e
DEFAULT_DEPTH = 42  # rmw_zenoh's default QoS depth (an equal depth is written empty)


def qos_chunk(depth: int = 10, transient_local: bool = False) -> str:
    """rmw_zenoh's QoS chunk for a reliable keep-last endpoint."""
    durability = str(TRANSIENT_LOCAL) if transient_local else ""
    shown_depth = "" if depth == DEFAULT_DEPTH else str(depth)
    return f":{durability}:,{shown_depth}:,:,:,,"


def dds_type(typename: str) -> str:
    """``nav_msgs/msg/Path`` -> ``nav_msgs::msg::dds_::Path_``."""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """A name inside a liveliness token: ``/`` written ``%``, empty as ``%``."""
    return name.replace("/", "%") if name else "%"


@dataclass(frozen=True)
class Wire:
    mode: str  # "bridge" or "rmw_zenoh"
    domain: int = 0
    namespace: str = ""  # "/robot1" or ""
    distro: str = "jazzy"  # the ROS 2 distribution whose message definitions and hashes are spoken

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"--ros2 must be one of {', '.join(MODES)} (got {self.mode!r})")
        if not 0 <= self.domain <= 232:
            raise ValueError(f"--ros-domain must be from 0 to 232 (got {self.domain})")
        if self.namespace and (not self.namespace.startswith("/") or self.namespace.endswith("/")):
            raise ValueError(f"--ros-namespace must look like /name (got {self.namespace!r})")
        if self.distro not in DISTROS:
            raise ValueError(f"--ros-distro must be one of {', '.join(DISTROS)} (got {self.distro!r})")

    def name(self, ros_name: str) -> str:
        """The fully qualified ROS name: the namespace prefixed to a relative or absolute name."""
        return f"{self.namespace}/{ros_name.lstrip('/')}"

    def key(self, ros_name: str, typename: str) -> str:
        """The data key of a topic or service."""
        bare = self.name(ros_name).lstrip("/")
        if self.mode == "bridge":
            return bare
        return f"{self.domain}/{bare}/{dds_type(typename)}/{type_hash(typename, self.distro)}"

    def key_any_hash(self, ros_name: str, typename: str) -> str:
        """What a subscriber listens on: any hash, so that a wrong one can be told apart and logged."""
        if self.mode == "bridge":
            return self.key(ros_name, typename)
        return f"{self.domain}/{self.name(ros_name).lstrip('/')}/{dds_type(typename)}/*"

    def hash_in(self, key: str) -> str | None:
        return key.rsplit("/", 1)[-1] if self.mode == "rmw_zenoh" else None


class Gid:
    """An endpoint's identity on rmw_zenoh, and the attachment each of its messages carries."""

    def __init__(self):
        self.gid = os.urandom(16)
        self._sequence = itertools.count(1)

    def attachment(self) -> bytes:
        return struct.pack("<qqB", next(self._sequence), time.time_ns(), 16) + self.gid


def parse_attachment(data: bytes | None) -> tuple[int, int, bytes] | None:
    """(sequence number, source time in ns, gid) of an rmw_zenoh attachment, or None if malformed."""
    if data is None or len(data) != 33 or data[16] != 16:
        return None
    sequence, stamp_ns, _ = struct.unpack_from("<qqB", data)
    return sequence, stamp_ns, bytes(data[17:])


def node_token(wire: Wire, zid: str, node_id: int, node_name: str) -> str:
    return f"@ros2_lv/{wire.domain}/{zid}/{node_id}/{node_id}/NN/%/{mangle(wire.namespace)}/{node_name}"


def endpoint_token(wire: Wire, zid: str, node_id: int, entity_id: int, kind: str, node_name: str,
                   ros_name: str, typename: str, qos: str) -> str:
    """An endpoint's graph token (rmw_zenoh) or, for a bridge publisher, the bridge's announcement."""
    if wire.mode == "bridge":
        key = wire.key(ros_name, typename).replace("/", "§")
        return f"@/{zid}/@ros2_lv/{ENTITY_KINDS[kind]}/{key}/{typename.replace('/', '§')}/{qos}"
    return (f"@ros2_lv/{wire.domain}/{zid}/{node_id}/{entity_id}/{ENTITY_KINDS[kind]}/%/{mangle(wire.namespace)}/"
            f"{node_name}/{mangle(wire.name(ros_name))}/{dds_type(typename)}/{type_hash(typename, wire.distro)}/{qos}")
