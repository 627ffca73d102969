"""The README's demos, run as ``make`` runs them: ``make demo`` (the classic drive, its picture and
recording) and ``make demo-nav2`` (the ROS 2 demo driven through NavigateToPose, the controller
planning through ComputePathToPose on the service's ROS face). ``make demo-ros2`` and ``make
demo-explore`` are run by test_ros2.py and test_mapping.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from planner_service.ros2.messages import decode

# The demos' drives at twice real time (the same drive: tests/test_drive.py drives it at three
# times), as a reader with PLANNER_SIM_SPEED=2 set would run them.
TWICE_REAL_TIME = {**os.environ, "PLANNER_SIM_SPEED": "2"}


def test_make_demo_drives_the_classic_query_and_writes_its_picture_and_recording(short_tmp):
    from mcap.reader import make_reader

    run = subprocess.run([sys.executable, "-m", "planner_service", "demo"], capture_output=True, text=True,
                         timeout=120, cwd=short_tmp, env=TWICE_REAL_TIME)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "reached the goal" in run.stdout and "max cross-track" in run.stdout
    assert (short_tmp / "demo.png").stat().st_size > 10_000
    with open(short_tmp / "demo.mcap", "rb") as f:
        channels = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert channels, "the recording has channels"


def test_demo_nav2_reaches_the_goal_through_navigate_to_pose(short_tmp):
    from rosbags.rosbag2 import Reader

    bag = short_tmp / "bag"
    run = subprocess.run([sys.executable, "-m", "planner_service", "demo", "--nav2", "--bag", str(bag)],
                         capture_output=True, text=True, timeout=120, cwd=short_tmp, env=TWICE_REAL_TIME)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["status"] == 4 and summary["reached"] and summary["max_cross_track"] <= 0.05
    assert summary["min_clearance"] > 0, "no collision"
    assert "m to go" in run.stdout, "the feedback's progress line"
    with Reader(bag) as reader:
        plan = next(raw for c, _, raw in reader.messages() if c.topic == "/plan")
    assert len(decode(plan, "nav_msgs/msg/Path").poses) > 10
