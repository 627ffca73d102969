"""The controller's ROS 2 face (``planner-controller --ros2``, ../shared/ROS2.md).

Goals come from ``/goal_pose`` (PoseStamped in frame ``map``, what RViz's "2D Goal Pose" sends; a
new goal replaces the running one). The pose is ``/odom`` composed with the newest ``map -> odom``
from ``/tf`` when someone (SLAM, AMCL) publishes it. Commands go out on ``/cmd_vel`` (Twist, or
TwistStamped with ``--stamped-cmd-vel``), and each path followed on ``/plan``. In field mode the
obstacles are what the newest ``/scan`` shows (the lidar taken to sit at the robot's centre).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from planner_service.ros2.messages import path_message, planar_pose, scan_fields, twist, twist_stamped, yaw_of
from planner_service.ros2.node import Node
from planner_service.ros2.tf import compose
from planner_service.ros2.wire import Wire

from . import clock
from .geometry import nearest_per_sector
from .latest_pose import LatestPose

GOAL_FRAMES = ("map", "")


class RosRobot(LatestPose):
    """Pose in, commands and plans out, goals in: the same interface as the JSON feeds."""

    def __init__(self, session, wire: Wire, stamped_cmd_vel: bool = False, on_pose=None):
        super().__init__(on_pose)
        self.node = Node(session, wire, "planner_controller")
        self.stamped = stamped_cmd_vel
        self.map_to_odom = (0.0, 0.0, 0.0)
        self.goal: tuple | None = None
        self.new_goal = threading.Event()
        cmd_type = "geometry_msgs/msg/TwistStamped" if stamped_cmd_vel else "geometry_msgs/msg/Twist"
        self.cmd = self.node.publisher("/cmd_vel", cmd_type)
        self.plan = self.node.publisher("/plan", "nav_msgs/msg/Path")
        self.node.subscribe("/odom", "nav_msgs/msg/Odometry", self._on_odom)
        self.node.subscribe("/tf", "tf2_msgs/msg/TFMessage", self._on_tf)
        self.node.subscribe("/goal_pose", "geometry_msgs/msg/PoseStamped", self._on_goal)
        self.stop_reason: str | None = None  # set by the navigator: the running drive stops for this reason
        self.hold_still = True  # ... and, with it set, only zero goes out from then on (a cancel)
        self.goal_pose_interrupts = True  # a /goal_pose replaces the running goal (not when Nav2's actions serve)
        self.scan: dict | None = None
        self.node.subscribe("/scan", "sensor_msgs/msg/LaserScan", self._on_scan)

    # ------------------------------------------------------------------ pose (PoseFeed's interface)

    def _on_odom(self, odom) -> None:
        values = planar_pose(odom.pose.pose.position, odom.pose.pose.orientation)
        if values is None:
            self.node.warn_once(self.node.wire.name("/odom"), "an odometry pose that is not finite")
            return
        x, y, heading = compose(self.map_to_odom, values)
        self.store({"x": x, "y": y, "yaw": heading, "v": float(odom.twist.twist.linear.x),
                    "w": float(odom.twist.twist.angular.z), "t": clock.monotonic()})

    def _on_tf(self, message) -> None:
        for t in message.transforms:
            if t.header.frame_id.lstrip("/") == "map" and t.child_frame_id.lstrip("/") == "odom":
                values = planar_pose(t.transform.translation, t.transform.rotation)
                if values is not None:
                    self.map_to_odom = values

    # ------------------------------------------------------------------ obstacles (field mode)

    def _on_scan(self, message) -> None:
        self.scan = scan_fields(message)

    def nearby_obstacles(self, x: float, y: float, up_to: float, sectors: int = 16) -> list[tuple[float, float]]:
        """ObstacleGeometry's answer from the newest scan: per sector, the offset (dx, dy) to the
        nearest return within ``up_to`` (beams that are NaN, inf or out of range are no return)."""
        scan, pose = self.scan, self.latest
        if scan is None or pose is None:
            return []
        ranges = scan["ranges"]
        angles = pose["yaw"] + scan["angle_min"] + np.arange(len(ranges)) * scan["angle_increment"]
        hit = np.isfinite(ranges) & (ranges >= scan["range_min"]) & (ranges < scan["range_max"]) & (ranges <= up_to)
        d = ranges[hit]
        return nearest_per_sector(d * np.cos(angles[hit]), d * np.sin(angles[hit]), d, sectors)

    # ------------------------------------------------------------------ goals

    def _on_goal(self, stamped) -> None:
        frame = stamped.header.frame_id
        p = stamped.pose
        if frame not in GOAL_FRAMES:
            self.node.warn_once(self.node.wire.name("/goal_pose"), f"a goal in frame {frame!r} (goals must be in "
                                                                   "frame 'map')")
            return
        if not (math.isfinite(p.position.x) and math.isfinite(p.position.y)):
            self.node.warn_once(self.node.wire.name("/goal_pose"), "a goal that is not finite")
            return
        yaw = yaw_of(p.orientation)
        self.goal = (p.position.x, p.position.y) + ((yaw,) if yaw is not None else ())
        self.new_goal.set()

    def interrupted(self) -> str | None:
        """Why the running drive must stop now (a new goal, a cancel), or None."""
        if self.stop_reason:
            return self.stop_reason
        if self.goal_pose_interrupts and self.new_goal.is_set():
            return "a new goal on /goal_pose replaced this one"
        return None

    def wait_goal(self, timeout: float | None = None) -> tuple | None:
        if not self.new_goal.wait(timeout):
            return None
        self.new_goal.clear()
        return self.goal

    # ------------------------------------------------------------------ out

    def send(self, v: float, w: float) -> None:
        self.cmd.publish(twist_stamped(v, w) if self.stamped else twist(v, w))

    def publish_plan(self, waypoints) -> None:
        self.plan.publish(path_message(waypoints))

    def close(self) -> None:
        self.node.close()
