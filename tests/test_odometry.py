"""Wheel odometry like a real base (clients/odometry.py, planner-sim --odom-noise)."""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pytest
import zenoh

from clients.odometry import OdometryNoise, WheelOdometry
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import endpoint, free_port, wait_until

EXACT = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, wheel_radius_error=0, wheelbase_error=0)


def drive(odometry: WheelOdometry, poses) -> tuple[float, float, float]:
    for pose in poses:
        odometry.update(*pose)
    return odometry.x, odometry.y, odometry.yaw


def straight(length: float, step: float = 0.004):
    return [(s, 0.0, 0.0) for s in np.arange(step, length + step / 2, step)]


def test_without_errors_odometry_is_the_truth():
    path = [(0.5 * math.sin(t), 0.3 * t, math.remainder(0.7 * t, 2 * math.pi)) for t in np.linspace(0, 6, 600)]
    x, y, yaw = drive(WheelOdometry(0.0, 0.0, 0.0, EXACT, np.random.default_rng(0)), path[1:])
    assert (x, y) == pytest.approx(path[-1][:2], abs=1e-9)
    assert yaw == pytest.approx(path[-1][2], abs=1e-9)


def test_standing_still_does_not_drift():
    odometry = WheelOdometry(1.0, 2.0, 0.5, OdometryNoise(bias=3.0), np.random.default_rng(1))
    assert drive(odometry, [(1.0, 2.0, 0.5)] * 5000) == (1.0, 2.0, 0.5)


def test_systematic_errors_scale_distance_and_turns():
    noise = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, wheel_radius_error=0.01, wheelbase_error=0.02)
    x, _, _ = drive(WheelOdometry(0.0, 0.0, 0.0, noise, np.random.default_rng(0)), straight(2.0))
    assert x == pytest.approx(2.0 * 1.01, rel=1e-9)
    spin = [(0.0, 0.0, math.remainder(a, 2 * math.pi)) for a in np.linspace(0.01, math.pi / 2, 200)]
    _, _, yaw = drive(WheelOdometry(0.0, 0.0, 0.0, noise, np.random.default_rng(0)), spin)
    assert yaw == pytest.approx((math.pi / 2) / 1.02, rel=1e-9)
    doubled = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, wheel_radius_error=0.01, bias=2.0)
    x, _, _ = drive(WheelOdometry(0.0, 0.0, 0.0, doubled, np.random.default_rng(0)), straight(2.0))
    assert x == pytest.approx(2.0 * 1.02, rel=1e-9), "--odom-bias scales the systematic errors"


def test_random_errors_spread_with_distance_and_repeat_with_the_seed():
    def end(seed, length):
        noise = OdometryNoise(wheel_radius_error=0, wheelbase_error=0)
        return drive(WheelOdometry(0.0, 0.0, 0.0, noise, np.random.default_rng(seed)), straight(length, 0.0044))

    short = np.array([end(s, 1.0) for s in range(30)])
    far = np.array([end(s, 4.0) for s in range(30)])
    assert far[:, 1].std() > 2 * short[:, 1].std() > 0, "lateral error grows with the distance driven"
    assert np.median(far[:, 0]) == pytest.approx(4.0, abs=0.1), "zero-mean: no systematic part here"
    assert end(7, 2.0) == end(7, 2.0)


def test_driving_backwards_is_a_negative_translation_not_a_half_turn():
    back = [(-s, 0.0, 0.0) for s in np.arange(0.004, 1.0, 0.004)]
    x, y, yaw = drive(WheelOdometry(0.0, 0.0, 0.0, EXACT, np.random.default_rng(0)), back)
    assert (x, y, yaw) == pytest.approx((back[-1][0], 0.0, 0.0), abs=1e-9)


def test_sim_publishes_odometry_and_scans_carry_it(processes):
    connect = endpoint(free_port())
    processes.start("router", "--listen", connect)
    processes.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--odom-noise",
                    "--odom-bias", "4", "--seed", "3", "--robot", "odo", "--mode", "client", "--connect", connect,
                    module="clients.sim")
    odoms, poses, scans = [], [], []
    lock = threading.Lock()

    def keep(into):
        def on(sample):
            with lock:
                into.append(json.loads(sample.payload.to_bytes()))
        return on

    with zenoh.open(make_config(mode="client", connect=[connect])) as session:
        subs = [session.declare_subscriber("robot/odo/odom", keep(odoms)),
                session.declare_subscriber("robot/odo/pose", keep(poses)),
                session.declare_subscriber("robot/odo/scan", keep(scans))]
        wait_until(lambda: odoms and poses and scans or None, 10, "odometry, pose and scans")
        assert set(odoms[-1]) == {"x", "y", "yaw", "v", "w", "t"}

        def turned_and_drove():
            session.put("robot/odo/cmd_vel", json.dumps({"v": 0.15, "w": -0.45}))  # an arc clear of the cylinders
            with lock:
                return poses[-1]["yaw"] < -1.0 or None

        wait_until(turned_and_drove, 15, "the robot driving an arc")
        session.put("robot/odo/cmd_vel", json.dumps({"v": 0.0, "w": 0.0}))
        with lock:
            truth, odom = poses[-1], odoms[-1]
        assert not truth["collided"]
        assert math.dist((truth["x"], truth["y"]), (odom["x"], odom["y"])) > 0.001, "odometry is not the truth"
        assert any(s["pose"] == [o["x"], o["y"], o["yaw"]] for s in scans[-3:] for o in odoms[-40:]), \
            "each scan carries an odometry pose"
        for sub in subs:
            sub.undeclare()


def test_sim_records_a_sensor_log_a_replay_can_read(processes, short_tmp):
    log = short_tmp / "drive.jsonl"
    connect = endpoint(free_port())
    processes.start("router", "--listen", connect)
    sim = processes.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--odom-noise",
                          "--seed", "5", "--robot", "logged", "--mode", "client", "--connect", connect,
                          "--record-log", str(log), module="clients.sim")
    with zenoh.open(make_config(mode="client", connect=[connect])) as session:
        def scans_logged():
            session.put("robot/logged/cmd_vel", json.dumps({"v": 0.1, "w": 0.0}))
            return log.exists() and log.read_text().count('"scan"') >= 3 or None

        wait_until(scans_logged, 15, "scans in the log")
    processes.stop(sim)
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    kinds = {k for line in lines for k in line if k != "t"}
    assert kinds == {"odom", "truth", "scan"}
    scan = next(line["scan"] for line in lines if "scan" in line)
    assert {"angle_min", "angle_increment", "range_min", "range_max", "ranges", "pose"} <= set(scan)
    odoms = [line for line in lines if "odom" in line]
    assert all(b["t"] >= a["t"] for a, b in zip(odoms, odoms[1:]))
    last_odom = odoms[-1]["odom"]
    last_truth = [line for line in lines if "truth" in line][-1]["truth"]
    assert last_truth["x"] > -1.5
    assert math.dist((last_odom["x"], last_odom["y"]), (last_truth["x"], last_truth["y"])) < 0.1
