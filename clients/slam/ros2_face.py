"""``planner-slam --ros2``: ``/odom`` (nav_msgs/Odometry) and ``/scan`` (sensor_msgs/LaserScan) in,
each at its header's time, ``/map`` out (transient local) with ``map -> odom`` on ``/tf``: the
correction SLAM makes to the odometry, so that map -> odom -> base_footprint is the SLAM pose (as
slam_toolbox publishes it). A real TurtleBot3's topics are enough, with no ROS installed.
"""

from __future__ import annotations

from planner_service.ros2.messages import occupancy_grid_message, planar_pose, scan_fields, tf_message, transform
from planner_service.ros2.node import Node
from planner_service.ros2.wire import Wire


def seconds(header) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


class SlamRosFace:
    def __init__(self, session, wire: Wire, feed, map_to_odom):
        """``feed(kind, t, message)`` queues an odometry pose or a scan for SLAM; ``map_to_odom()``
        is the current correction (x, y, yaw), or None before the first keyframe."""
        self.feed, self.map_to_odom = feed, map_to_odom
        self.node = Node(session, wire, "planner_slam")
        self.map = self.node.publisher("/map", "nav_msgs/msg/OccupancyGrid", transient_local=True)
        self.tf = self.node.publisher("/tf", "tf2_msgs/msg/TFMessage")
        self.node.subscribe("/odom", "nav_msgs/msg/Odometry", self._on_odom)
        self.node.subscribe("/scan", "sensor_msgs/msg/LaserScan", self._on_scan)

    def _on_odom(self, odom) -> None:
        pose = planar_pose(odom.pose.pose.position, odom.pose.pose.orientation)
        if pose is not None:
            self.feed("odom", seconds(odom.header), {"x": pose[0], "y": pose[1], "yaw": pose[2],
                                                     "v": float(odom.twist.twist.linear.x),
                                                     "w": float(odom.twist.twist.angular.z)})

    def _on_scan(self, message) -> None:
        self.feed("scan", seconds(message.header), scan_fields(message))

    def publish(self, grid: dict) -> None:
        self.map.publish(occupancy_grid_message(grid))
        correction = self.map_to_odom()
        if correction is not None:
            self.tf.publish(tf_message(transform(*map(float, correction), "map", "odom")))

    def close(self) -> None:
        self.node.close()
