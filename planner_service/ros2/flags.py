"""The command-line flags every part shares for its ROS 2 face (ROS2.md)."""

from __future__ import annotations

import argparse

from planner_service.ros2.wire import DISTROS, MODES, Wire


def add_ros2_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ros2", choices=MODES, help="also speak ROS 2: through zenoh-bridge-ros2dds (bridge) or as "
                                                 "rmw_zenoh nodes do (rmw_zenoh)")
    p.add_argument("--ros-domain", type=int, default=0, help="ROS_DOMAIN_ID (rmw_zenoh; default 0)")
    p.add_argument("--ros-namespace", default="", help="a namespace prefixed to every ROS name, e.g. /robot1")
    p.add_argument("--ros-distro", choices=DISTROS, default="jazzy",
                   help="the ROS 2 release whose message definitions (Nav2's differ) and type hashes to speak "
                        "(default: jazzy; humble's rmw_zenoh sends no type hashes)")


def wire_from_args(args: argparse.Namespace) -> Wire | None:
    """The wire the flags ask for, or None without --ros2; ValueError for a bad flag."""
    return Wire(args.ros2, args.ros_domain, args.ros_namespace, args.ros_distro) if args.ros2 else None
