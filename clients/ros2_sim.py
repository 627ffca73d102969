"""The simulator's ROS 2 face (``planner-sim --ros2``): like a TurtleBot3 Burger in Gazebo, it takes
``/cmd_vel`` (Twist, or TwistStamped with ``--stamped-cmd-vel``) and publishes ``/odom``
(Odometry, frame ``odom``, child ``base_footprint``), ``/tf`` (odom -> base_footprint) and, with a
lidar, ``/scan`` (LaserScan, frame ``base_scan``). The simulator's odometry is exact and its odom
frame is its world frame: a map -> odom transform, if anyone publishes one, is the identity.
The JSON keys of PROTOCOL.md keep working beside it.
"""

from __future__ import annotations

import math

from planner_service.ros2.messages import laser_scan, odometry, stamp, tf_message, transform
from planner_service.ros2.node import Node
from planner_service.ros2.wire import Wire


class SimRosFace:
    def __init__(self, session, wire: Wire, robot, now, stamped_cmd_vel: bool = False, lidar: bool = False):
        self.robot, self.now, self.stamped = robot, now, stamped_cmd_vel
        self.node = Node(session, wire, "planner_sim")
        self.odom = self.node.publisher("/odom", "nav_msgs/msg/Odometry")
        self.tf = self.node.publisher("/tf", "tf2_msgs/msg/TFMessage")
        self.scan = self.node.publisher("/scan", "sensor_msgs/msg/LaserScan") if lidar else None
        cmd_type = "geometry_msgs/msg/TwistStamped" if stamped_cmd_vel else "geometry_msgs/msg/Twist"
        self.node.subscribe("/cmd_vel", cmd_type, self.on_cmd_vel)

    def on_cmd_vel(self, message) -> None:
        t = message.twist if self.stamped else message
        v, w = float(t.linear.x), float(t.angular.z)
        if math.isfinite(v) and math.isfinite(w):  # NaN or inf: ignored, the robot stops when commands go stale
            self.robot.command(v, w, self.now())

    def on_pose(self, pose: dict) -> None:
        at = stamp()
        x, y, yaw = pose["x"], pose["y"], pose["yaw"]
        self.odom.publish(odometry(x, y, yaw, pose["v"], pose["w"], at))
        self.tf.publish(tf_message(transform(x, y, yaw, "odom", "base_footprint", at)))

    def on_scan(self, scan: dict) -> None:
        if self.scan is not None:
            self.scan.publish(laser_scan(scan))

    def close(self) -> None:
        self.node.close()
