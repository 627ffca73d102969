"""Riding through outages, on 127.0.0.1: the router restarted mid-drive, the service killed and
restarted, an outage longer than the grace, and every robot-side program rejoining a restarted
router. Each fault lasts a set time (the scenario's, not a wait for something to happen)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from planner_service.service.client import PlannerClient
from planner_service.service.zenoh_config import make_config
from planner_service.tools.lossy_link import LossyUdpLink
from planner_service.tools.processes import Process, endpoint, free_port, wait_until
from tests.conftest import MAPS
from tests.exact_geometry import ExactObstacles

BURGER_RADIUS = 0.0525

DOOR_DRIVE = ["--map", "door", "--goal", "5.0", "1.5", "--max-speed", "0.4", "--planner", "rrt", "--timeout", "60"]


def router(processes, connect: str) -> Process:
    return processes.start("router", "--listen", connect)


def service(processes, connect: str) -> Process:
    return processes.start("serve", "--mode", "client", "--connect", connect, "--workers", "1")


def sim(processes, connect: str, *extra: str) -> Process:
    return processes.start("--map", "door", "--pose", "1.0", "1.5", "0.0", "--max-speed", "0.4",
                           "--connect", connect, *extra, module="clients.sim")


def kill(processes, process: Process) -> None:
    process.proc.send_signal(signal.SIGKILL)
    processes.stop(process)


def start_controller(connect: str, result, log, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "clients.controller", "--connect", connect, *DOOR_DRIVE,
                             "--result", str(result), "--log", str(log), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def driving(connect: str) -> threading.Event:
    """Set once the robot's pose shows it moving (a session of its own, which rejoins too)."""
    moving = threading.Event()
    session = zenoh.open(make_config(mode="client", connect=[connect]))

    def on_pose(sample):
        if json.loads(sample.payload.to_bytes())["v"] > 0.05:
            moving.set()

    session.declare_subscriber("robot/robot1/pose", on_pose)
    moving.session = session  # closed by the caller
    return moving


class Said:
    """The controller's stderr, read as it comes: ``wait_for(text)`` until a line says it."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[str] = []
        self._said = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc) -> None:
        for line in proc.stderr:
            with self._said:
                self.lines.append(line)
                self._said.notify_all()

    def wait_for(self, text: str, timeout: float = 30.0) -> bool:
        with self._said:
            return self._said.wait_for(lambda: any(text in line for line in self.lines), timeout)

    def text(self) -> str:
        self._thread.join(10)
        return "".join(self.lines)


def outcome(proc: subprocess.Popen, said: Said, result, log, timeout: float = 90) -> tuple[int, dict, list[dict], str]:
    proc.wait(timeout=timeout)
    steps = [json.loads(line) for line in log.read_text().splitlines()]
    return proc.returncode, json.loads(result.read_text())["summary"], steps, said.text()


def never_drove_blind(steps: list[dict]) -> None:
    """Judged on what went out: no command but zero while the pose was stale when it was sent."""
    assert all(s["pose_age"] <= 1.0 for s in steps if s["v"] or s["w"]), "a command on a stale pose"


def never_touched(truth_log) -> None:
    """The simulator's true path, judged by the exact-geometry checker: the disc touched nothing."""
    truth = [line["truth"] for line in map(json.loads, truth_log.read_text().splitlines()) if "truth" in line]
    xy = np.array([(p["x"], p["y"]) for p in truth])
    assert len(xy) > 100 and ExactObstacles(MAPS / "door.yaml").clearance(xy, BURGER_RADIUS + 0.01).min() \
        >= BURGER_RADIUS


ROS = ["--ros2", "rmw_zenoh"]


@pytest.mark.parametrize("down, ros", [(2.0, False), (10.0, False), (2.0, True)],
                         ids=["2s", "10s", "2s-ros2"])
def test_a_drive_rides_through_a_router_restart(processes, tmp_path, down, ros):
    """With --ros2 the controller knows the robot only by /odom and /cmd_vel (its JSON robot is
    nobody): /cmd_vel stops during the outage and resumes after it."""
    connect = endpoint(free_port())
    first = router(processes, connect)
    service(processes, connect)
    truth = tmp_path / "sensors.jsonl"
    sim(processes, connect, "--record-log", str(truth), *(ROS if ros else []))
    moving = driving(connect)
    result, log = tmp_path / "drive.json", tmp_path / "drive.jsonl"
    proc = start_controller(connect, result, log, *(ROS + ["--robot", "nobody"] if ros else []))
    said = Said(proc)
    try:
        assert moving.wait(30), "the drive started"
        kill(processes, first)
        time.sleep(down)  # the outage: its length is the scenario
        router(processes, connect)
        code, summary, steps, err = outcome(proc, said, result, log)
    finally:
        proc.kill()
        moving.session.close()
    assert code == 0 and summary["reached"], err[-2000:]
    assert summary["outages"] >= 1 and down - 0.5 <= summary["outage_time"] <= down + 3.0, summary
    assert "waiting for the pose" in err and "the pose is back" in err
    never_drove_blind(steps)
    never_touched(truth)


def test_a_drive_rides_through_a_lossy_link(processes, tmp_path):
    """The simulator and the controller each reach the router through a link that drops 30% of
    the datagrams each way (zenoh over UDP: a drop is a lost message), from when the robot starts
    moving to the end of the drive (zenoh's session handshake is not retried: a session opens on
    a good link)."""
    tcp, udp = free_port(), free_port()
    processes.start("router", "--listen", f"tcp/127.0.0.1:{tcp}", "--listen", f"udp/127.0.0.1:{udp}")
    connect = f"tcp/127.0.0.1:{tcp}"
    service(processes, connect)
    moving = driving(connect)
    with LossyUdpLink(udp, seed=1) as to_sim, LossyUdpLink(udp, seed=2) as to_controller:
        truth = tmp_path / "sensors.jsonl"
        simulator = sim(processes, to_sim.endpoint, "--record-log", str(truth))
        result, log = tmp_path / "drive.json", tmp_path / "drive.jsonl"
        proc = start_controller(to_controller.endpoint, result, log)
        said = Said(proc)
        try:
            assert moving.wait(30)
            to_sim.loss = to_controller.loss = 0.3
            code, summary, steps, err = outcome(proc, said, result, log)
        finally:
            proc.kill()
            moving.session.close()
            to_sim.loss = 0.0
            processes.stop(simulator)  # while its link is there: its goodbyes cross it
        dropped = to_sim.dropped + to_controller.dropped
    assert code == 0 and summary["reached"], err[-2000:]
    assert dropped > 100, "the links did drop"
    never_drove_blind(steps)
    never_touched(truth)


def test_an_outage_longer_than_the_grace_stops_the_robot_and_says_why(processes, tmp_path):
    connect = endpoint(free_port())
    gone = router(processes, connect)
    service(processes, connect)
    sim(processes, connect)
    moving = driving(connect)
    result, log = tmp_path / "drive.json", tmp_path / "drive.jsonl"
    proc = start_controller(connect, result, log, "--outage-grace", "2")
    said = Said(proc)
    try:
        assert moving.wait(30)
        kill(processes, gone)  # and not back
        code, summary, steps, err = outcome(proc, said, result, log, timeout=30)
    finally:
        proc.kill()
        moving.session.close()
    assert code == 1 and not summary["reached"]
    assert "longer than the 2 s outage grace: stopped" in summary["reason"]
    never_drove_blind(steps)


def test_a_drive_goes_on_when_the_service_is_killed_and_a_first_plan_waits_for_one(processes, tmp_path):
    """The controller starts before any planning instance (its first plan is retried within the
    grace); mid-drive the instance is SIGKILLed (the drive goes on, on its path) and restarted."""
    connect = endpoint(free_port())
    router(processes, connect)
    sim(processes, connect)
    moving = driving(connect)
    result, log = tmp_path / "drive.json", tmp_path / "drive.jsonl"
    proc = start_controller(connect, result, log)
    said = Said(proc)
    try:
        assert said.wait_for("waiting for the planning service"), "the first plan found no instance"
        instance = service(processes, connect)
        assert moving.wait(30)
        kill(processes, instance)
        service(processes, connect)
        code, summary, steps, err = outcome(proc, said, result, log)
    finally:
        proc.kill()
        moving.session.close()
    assert code == 0 and summary["reached"], err[-2000:]
    assert "waiting for the planning service" in err
    never_drove_blind(steps)


def test_every_robot_side_program_rejoins_a_restarted_router(processes, tmp_path):
    """The simulator (JSON and ROS 2 keys), planner-slam and planner-mapper keep publishing and
    subscribing once the router is back; SLAM's graph is kept (its next map is a newer version)."""
    from planner_service.ros2.wire import Wire

    connect = endpoint(free_port())
    first = router(processes, connect)
    service(processes, connect)
    sim(processes, connect, "--lidar", "--odom-noise", "--ros2", "rmw_zenoh")
    processes.start("--name", "slam_map", "--size", "6", "4", "--origin", "0", "0", "--period", "0.5",
                    "--connect", connect, module="clients.slam.node")
    processes.start("--name", "mapper_map", "--size", "6", "4", "--origin", "0", "0", "--period", "0.5",
                    "--connect", connect, module="clients.mapper")
    odom_key = Wire("rmw_zenoh").key("/odom", "nav_msgs/msg/Odometry")
    keys = {"robot/robot1/pose", "robot/robot1/odom", "robot/robot1/scan", "robot/robot1/slam_pose", odom_key}
    with PlannerClient(connect=[connect], timeout=10) as client:
        client.wait_for_service()
        before = wait_until(lambda: versions(client), 20, "both maps uploaded")
        slam_poses = []
        kill(processes, first)
        time.sleep(2.0)  # the outage
        router(processes, connect)
        with zenoh.open(make_config(mode="client", connect=[connect])) as session:
            heard: dict[str, int] = {}
            for key in keys:
                session.declare_subscriber(key, lambda s, k=key: heard.__setitem__(k, heard.get(k, 0) + 1))
            session.declare_subscriber("robot/robot1/slam_pose",
                                       lambda s: slam_poses.append(json.loads(s.payload.to_bytes())["t"]))
            publisher = session.declare_publisher("robot/robot1/cmd_vel")
            wait_until(lambda: set(heard) == keys, 20, f"every key again (heard {sorted(heard)})")
            moved = threading.Event()
            session.declare_subscriber("robot/robot1/pose", lambda s: json.loads(s.payload.to_bytes())["v"] > 0.05
                                       and moved.set())
            wait_until(lambda: publisher.put(json.dumps({"v": 0.1, "w": 0.0})) or moved.is_set(), 10,
                       "the simulator to take commands again")
        client.wait_for_service()
        after = wait_until(lambda: (v := versions(client)) and all(v[k] != before[k] for k in v) and v, 20,
                           "newer maps from SLAM and the mapper")
    assert set(after) == {"slam_map", "mapper_map"}
    assert slam_poses == sorted(slam_poses) and len(set(slam_poses)) == len(slam_poses), "nothing published twice"


def versions(client: PlannerClient) -> dict | None:
    try:
        got = {m.name: m.version for m in client.maps() if m.name in ("slam_map", "mapper_map")}
    except Exception:  # noqa: BLE001 - the router is back but the instance not yet routed: ask again
        return None
    return got if len(got) == 2 else None
