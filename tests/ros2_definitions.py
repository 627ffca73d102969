"""ROS 2 message and service definitions, written to a folder for zenoh-ros2-sdk (the independent
rmw_zenoh implementation the tests use as the ROS side), which would otherwise fetch them with
git. Texts as in the ROS 2 sources (common_interfaces, rcl_interfaces), comments dropped."""

from __future__ import annotations

from pathlib import Path

DEFINITIONS = {
    "builtin_interfaces/msg/Time.msg": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header.msg": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point.msg": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Vector3.msg": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion.msg": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose.msg": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped.msg": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/msg/Twist.msg": "Vector3 linear\nVector3 angular\n",
    "nav_msgs/msg/Path.msg": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    "nav_msgs/msg/MapMetaData.msg": "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
                                    "uint32 height\ngeometry_msgs/Pose origin\n",
    "nav_msgs/msg/OccupancyGrid.msg": "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    "nav_msgs/srv/GetPlan.srv": "geometry_msgs/PoseStamped start\ngeometry_msgs/PoseStamped goal\nfloat32 tolerance\n"
                                "---\nnav_msgs/Path plan\n",
    "geometry_msgs/msg/TwistStamped.msg": "std_msgs/Header header\nTwist twist\n",
    "geometry_msgs/msg/PoseWithCovariance.msg": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/msg/TwistWithCovariance.msg": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/msg/Transform.msg": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/msg/TransformStamped.msg": "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    "tf2_msgs/msg/TFMessage.msg": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/msg/Odometry.msg": "std_msgs/Header header\nstring child_frame_id\n"
                                 "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    "sensor_msgs/msg/LaserScan.msg": "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
                                     "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n"
                                     "float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
    "service_msgs/msg/ServiceEventInfo.msg": "uint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\n"
                                             "uint8 RESPONSE_SENT = 2\nuint8 RESPONSE_RECEIVED = 3\nuint8 event_type\n"
                                             "builtin_interfaces/Time stamp\nchar[16] client_gid\n"
                                             "int64 sequence_number\n",
}


def write_definitions(folder: Path) -> Path:
    for relative, text in DEFINITIONS.items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder
