"""Graph SLAM from wheel odometry and laser scans (``planner-slam``): the robot side's pose estimate.

- :mod:`.scan`: a LaserScan's usable returns as points in the robot's frame (or why none are);
- :mod:`.matcher`: correlative scan matching against a likelihood field, coarse to fine;
- :mod:`.pose_graph`: the SE(2) pose graph and its optimisation;
- :mod:`.graph_slam`: keyframes, matching, loop closure and the map, put together;
- :mod:`.sensor_replay`: reading a ``planner-sim --record-log`` file and replaying it offline;
- :mod:`.node`: ``planner-slam`` live on zenoh.
"""
