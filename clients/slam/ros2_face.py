"""``planner-slam --ros2``: ``/odom`` (nav_msgs/Odometry) and ``/scan`` (sensor_msgs/LaserScan) in,
each at its header's time, ``/map`` out (transient local) with ``map -> odom`` on ``/tf``: the
correction SLAM makes to the odometry, so that map -> odom -> base_footprint is the SLAM pose (as
slam_toolbox publishes it). A real TurtleBot3's topics are enough, with no ROS installed. The
mapper's face with SLAM's inputs and correction.
"""

from __future__ import annotations

from clients.ros2_mapper import MapperRosFace
from planner_service.ros2.messages import planar_pose, scan_fields
from planner_service.ros2.wire import Wire


def seconds(header) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


class SlamRosFace(MapperRosFace):
    node_name = "planner_slam"

    def __init__(self, session, wire: Wire, feed, map_to_odom):
        """``feed(kind, t, message)`` queues an odometry pose or a scan for SLAM; ``map_to_odom()``
        is the current correction (x, y, yaw), or None before the first keyframe."""
        self.feed, self.map_to_odom = feed, map_to_odom
        super().__init__(session, wire, fold_scan=None)

    def _on_odom(self, odom) -> None:
        pose = planar_pose(odom.pose.pose.position, odom.pose.pose.orientation)
        if pose is not None:
            self.feed("odom", seconds(odom.header), {"x": pose[0], "y": pose[1], "yaw": pose[2],
                                                     "v": float(odom.twist.twist.linear.x),
                                                     "w": float(odom.twist.twist.angular.z)})

    def _on_scan(self, message) -> None:
        self.feed("scan", seconds(message.header), scan_fields(message))
