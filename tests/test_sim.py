"""The simulated robot: exact kinematics, limits, stale commands, collisions; and the real process."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from clients.geometry import ObstacleGeometry
from clients.sim import Limits, SimRobot, integrate
from planner_service.planning.maps import load_map
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, endpoint, free_port
from tests.conftest import box_map, write_map
from tests.exact_geometry import ExactObstacles


def test_integration_follows_closed_form_arcs():
    v, w = 0.2, 0.8
    r = v / w
    # A quarter turn to the left from the origin heading +x ends at (r, r) heading +y.
    x, y, yaw = integrate(0.0, 0.0, 0.0, v, w, (math.pi / 2) / w)
    assert (x, y, yaw) == pytest.approx((r, r, math.pi / 2))
    # Many small steps land where one exact step does (constant commands).
    xs = (0.3, -0.1, 1.0)
    for _ in range(1000):
        xs = integrate(*xs, v, -w, 0.005)
    assert xs == pytest.approx(integrate(0.3, -0.1, 1.0, v, -w, 5.0), abs=1e-9)
    # Straight line.
    along = 0.2 / math.sqrt(2)
    assert integrate(1.0, 2.0, math.pi / 4, 0.1, 0.0, 2.0) == pytest.approx((1 + along, 2 + along, math.pi / 4))


@pytest.fixture
def open_box(tmp_path):
    return ObstacleGeometry(load_map(write_map(tmp_path, "box", box_map(80, 40))))  # 4 m x 2 m


def test_commands_are_clipped_to_the_limits(open_box):
    robot = SimRobot(open_box, 1.0, 1.0, 0.0, limits=Limits(0.22, 2.84))
    robot.command(5.0, -10.0, now=0.0)
    assert (robot.v, robot.w) == (0.22, -2.84)
    robot.command(float("nan"), 0.0, now=0.0)
    assert (robot.v, robot.w) == (0.22, -2.84), "a NaN command is ignored"


def test_a_stale_command_stops_the_robot(open_box):
    robot = SimRobot(open_box, 1.0, 1.0, 0.0)
    robot.command(0.2, 0.0, now=0.0)
    for i in range(1, 50):
        robot.step(0.01, now=i * 0.01)
    moved = robot.x
    assert moved == pytest.approx(1.0 + 0.2 * 0.49)
    robot.step(0.2, now=0.7)  # 0.7 s after the command: stale
    assert robot.x == moved and robot.pose(0.7)["v"] == 0.0


def test_driving_into_a_wall_stops_and_reports_a_collision(open_box, tmp_path):
    robot = SimRobot(open_box, 3.5, 1.0, 0.0, radius=0.1)
    t = 0.0
    while t < 5.0 and not robot.collided:
        robot.command(0.2, 0.0, now=t)
        robot.step(0.01, now=t)
        t += 0.01
    assert robot.collided
    # It stopped just before contact with the right wall (x in [3.95, 4.0]) and stays stopped.
    assert 3.95 - 0.1 - 0.003 < robot.x <= 3.85
    exact = ExactObstacles(tmp_path / "box.yaml")
    assert exact.clearance(np.array([[robot.x, robot.y]]), up_to=0.2)[0] >= 0.1
    x = robot.x
    robot.command(0.2, 0.0, now=t)
    robot.step(0.1, now=t)
    assert robot.x == x and robot.pose(t)["collided"]


def test_the_simulator_process_drives_on_commands_and_stops_without_them():
    port = free_port()
    sim = Process("--map", "door", "--pose", "1.0", "1.5", "0.0", "--mode", "peer", "--listen", endpoint(port),
                  module="clients.sim").wait_ready()
    poses: list[dict] = []
    got = threading.Condition()

    def on_pose(sample):
        with got:
            poses.append(json.loads(sample.payload.to_bytes()))
            got.notify_all()

    try:
        with zenoh.open(make_config(mode="client", connect=[endpoint(port)])) as session:
            session.declare_subscriber("robot/robot1/pose", on_pose)
            cmd = session.declare_publisher("robot/robot1/cmd_vel")
            with got:
                assert got.wait_for(lambda: len(poses) >= 5, 10), "the sim publishes poses"
                first = dict(poses[-1])
            assert not first["collided"] and first["x"] == pytest.approx(1.0)
            # Drive while commands keep coming (10 Hz, as a controller does) ...
            for _ in range(10):
                cmd.put(json.dumps({"v": 0.2, "w": 0.0}))
                with got:
                    target = len(poses) + 5
                    got.wait_for(lambda target=target: len(poses) >= target, 5)  # 5 poses at 50 Hz = 0.1 s
            with got:
                moving = dict(poses[-1])
            assert moving["x"] > first["x"] + 0.1 and moving["v"] == pytest.approx(0.2)
            # ... and stop within half a second of the last one.
            with got:
                assert got.wait_for(lambda: poses[-1]["v"] == 0.0, 3), "stale commands stop the robot"
                stopped = dict(poses[-1])
            assert stopped["t"] - moving["t"] < 0.5 + 0.1
            rates = np.diff([p["t"] for p in poses[-20:]])
            assert np.median(rates) <= 1 / 20, "at least 20 poses a second"
    finally:
        assert sim.stop() == 0


def test_at_a_sim_speed_robot_time_runs_that_many_times_faster_with_the_same_physics(monkeypatch):
    """PLANNER_SIM_SPEED (clients/clock.py): the poses' robot time runs 4 x wall time, and the robot
    still covers v x robot time."""
    monkeypatch.setenv("PLANNER_SIM_SPEED", "4")
    port = free_port()
    sim = Process("--map", "door", "--pose", "1.0", "1.5", "0.0", "--mode", "peer", "--listen", endpoint(port),
                  module="clients.sim").wait_ready()
    poses: list[tuple[float, dict]] = []
    got = threading.Condition()

    def on_pose(sample):
        with got:
            poses.append((time.monotonic(), json.loads(sample.payload.to_bytes())))
            got.notify_all()

    try:
        with zenoh.open(make_config(mode="client", connect=[endpoint(port)])) as session:
            session.declare_subscriber("robot/robot1/pose", on_pose)
            cmd = session.declare_publisher("robot/robot1/cmd_vel")
            for _ in range(100):  # a command every 2 poses (25 Hz of robot time): 4 s of it, 1 s of wall time
                cmd.put(json.dumps({"v": 0.2, "w": 0.0}))
                with got:
                    target = len(poses) + 2
                    got.wait_for(lambda target=target: len(poses) >= target, 5)
            with got:
                moving = [(wall, pose) for wall, pose in poses if pose["v"] > 0.19]
        wall, robot = np.array([w for w, _ in moving]), np.array([pose["t"] for _, pose in moving])
        assert np.polyfit(wall, robot, 1)[0] == pytest.approx(4.0, rel=0.2), "robot seconds per wall second"
        first, last = moving[0][1], moving[-1][1]
        assert last["x"] - first["x"] == pytest.approx(0.2 * (last["t"] - first["t"]), abs=0.01)
    finally:
        assert sim.stop() == 0


@pytest.mark.parametrize("value", ["fast", "nan", "0", "1e9"])
def test_a_bad_sim_speed_is_refused_before_the_robot_starts(monkeypatch, value):
    monkeypatch.setenv("PLANNER_SIM_SPEED", value)
    run = subprocess.run([sys.executable, "-m", "clients.sim", "--map", "door", "--pose", "1", "1.5", "0",
                          "--connect", endpoint(free_port())], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.startswith("planner-sim: PLANNER_SIM_SPEED must be")
