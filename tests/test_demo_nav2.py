"""``make demo-nav2``: the ROS 2 demo driven through NavigateToPose, the controller planning
through ComputePathToPose (--ros-planner) on the service's ROS face."""

from __future__ import annotations

import json
import subprocess
import sys

from planner_service.ros2.messages import decode


def test_demo_nav2_reaches_the_goal_through_navigate_to_pose(short_tmp):
    from rosbags.rosbag2 import Reader

    bag = short_tmp / "bag"
    run = subprocess.run([sys.executable, "-m", "planner_service", "demo", "--nav2", "--bag", str(bag)],
                         capture_output=True, text=True, timeout=120, cwd=short_tmp)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["status"] == 4 and summary["reached"] and summary["max_cross_track"] <= 0.05
    assert summary["min_clearance"] > 0, "no collision"
    assert "m to go" in run.stdout, "the feedback's progress line"
    with Reader(bag) as reader:
        plan = next(raw for c, _, raw in reader.messages() if c.topic == "/plan")
    assert len(decode(plan, "nav_msgs/msg/Path").poses) > 10
