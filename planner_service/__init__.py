"""planner-service: motion planning for mobile robots on ROS occupancy maps (OMPL), served over zenoh."""

__version__ = "0.1.0"
