"""The ROS 2 face: ROS 2 messages over zenoh, for zenoh-bridge-ros2dds or rmw_zenoh (../shared/ROS2.md).

``messages`` (CDR with rosbags, conversions), ``wire`` (keys, hashes, attachments, tokens),
``node`` (publishers, subscriptions, services). No ROS installation is needed.
"""
