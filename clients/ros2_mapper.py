"""The mapper's ROS 2 face (``planner-mapper --ros2``): ``/scan`` and ``/odom`` in (each scan is
folded in at the newest odometry pose: known-pose mapping, exact with the simulator's odometry),
``/map`` out (transient local: a late subscriber gets the last one) with ``map -> odom`` on ``/tf``
(the identity: this mapper does not correct odometry). The JSON upload to the service goes on too.
"""

from __future__ import annotations

from planner_service.ros2.messages import occupancy_grid_message, planar_pose, scan_fields, tf_message, transform
from planner_service.ros2.node import Node
from planner_service.ros2.wire import Wire


class MapperRosFace:
    node_name = "planner_mapper"

    def __init__(self, session, wire: Wire, fold_scan):
        """``fold_scan(scan_fields, pose)`` adds one scan to the map."""
        self.fold_scan = fold_scan
        self.pose: tuple[float, float, float] | None = None
        self.node = Node(session, wire, self.node_name)
        self.map = self.node.publisher("/map", "nav_msgs/msg/OccupancyGrid", transient_local=True)
        self.tf = self.node.publisher("/tf", "tf2_msgs/msg/TFMessage")
        self.node.subscribe("/odom", "nav_msgs/msg/Odometry", self._on_odom)
        self.node.subscribe("/scan", "sensor_msgs/msg/LaserScan", self._on_scan)

    def _on_odom(self, odom) -> None:
        pose = planar_pose(odom.pose.pose.position, odom.pose.pose.orientation)
        if pose is not None:
            self.pose = pose

    def _on_scan(self, message) -> None:
        if self.pose is None:
            return  # no odometry yet: the scan cannot be placed
        self.fold_scan(scan_fields(message), self.pose)

    def map_to_odom(self) -> tuple[float, float, float] | None:
        """The correction published as map -> odom (None: nothing to publish yet)."""
        return 0.0, 0.0, 0.0

    def publish(self, grid: dict) -> None:
        self.map.publish(occupancy_grid_message(grid))
        correction = self.map_to_odom()
        if correction is not None:
            self.tf.publish(tf_message(transform(*map(float, correction), "map", "odom")))

    def close(self) -> None:
        self.node.close()
