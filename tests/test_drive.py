"""End to end on loopback: router, planning service, simulated robot and controller as processes."""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import sys
import threading
from dataclasses import dataclass

import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader

from clients.sim import BURGER_RADIUS
from planner_service.planning.maps import load_map, occupancy_grid
from planner_service.service.client import PlannerClient
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, Processes, free_port, router_and_instances
from tests.conftest import MAPS

# Its module-scoped fixtures start processes: the whole module runs on one pytest-xdist worker.
pytestmark = pytest.mark.xdist_group("test_drive")


@pytest.fixture(scope="module")
def network():
    with Processes() as group:
        connect, _ = router_and_instances(group, 1, "--workers", "2")
        yield connect


def sim(connect, map_name, pose, *extra):
    return Process("--map", map_name, "--pose", *map(str, pose), "--mode", "client", "--connect", connect, *extra,
                   module="clients.sim").wait_ready()


def controller(connect, *args, timeout=120):
    return subprocess.Popen([sys.executable, "-m", "clients.controller", "--connect", connect, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc, timeout=120):
    out, err = proc.communicate(timeout=timeout)
    lines = out.strip().splitlines()
    return proc.returncode, lines[0], json.loads(lines[-1]), err


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline (through its segments, not only its vertices)."""
    a, b = polyline[:-1, None, :2], polyline[1:, None, :2]
    ab, ap = b - a, points[None, :, :2] - a
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    return np.min(np.linalg.norm(ap - t[..., None] * ab, axis=-1), axis=0)


def test_drive_the_classic_query_on_turtlebot3_world(network, tmp_path):
    robot = sim(network, "turtlebot3_world", (-1.5, -1.5, 0.0))
    published = []
    try:
        png, mcap, log, result = (tmp_path / name for name in ("drive.png", "drive.mcap", "drive.jsonl", "drive.json"))
        with zenoh.open(make_config(mode="client", connect=[network])) as session:
            session.declare_subscriber("robot/robot1/pose",
                                       lambda s: published.append(json.loads(s.payload.to_bytes())))
            code, first, summary, err = finish(controller(
                network, "--map", "turtlebot3_world", "--goal", "1.5", "1.5", "--seed", "3", "--plot", str(png),
                "--record", str(mcap), "--log", str(log), "--result", str(result)))
    finally:
        robot.stop()
    assert code == 0, err
    assert summary["reached"] and "reached the goal" in first
    # Cross-track measured from what the simulator published, against the plan the controller followed.
    plan = np.array(json.loads(result.read_text())["plans"][0])
    driving = np.array([(p["x"], p["y"]) for p in published if p["v"] > 0.01])
    assert len(driving) >= 20 * 0.8 * summary["drive_time"]
    cross_track = distance_to_polyline(driving, plan)
    assert cross_track.max() <= 0.05
    assert abs(cross_track.max() - summary["max_cross_track"]) <= 0.01, "the tracker's own figure is honest"
    assert summary["min_clearance"] >= 0.01
    assert summary["drive_time"] <= 1.3 * summary["path_length"] / 0.22
    assert "left" in err and "cross-track" in err, "a progress line while driving"
    assert png.read_bytes()[:4] == b"\x89PNG"
    steps = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(steps) >= 8 * summary["drive_time"] and {"t", "x", "y", "v", "w", "cross_track"} <= set(steps[0])
    with open(mcap, "rb") as f:
        summary_section = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary_section.channels.values()}
    counts = {topics[k]: v for k, v in summary_section.statistics.channel_message_counts.items()}
    schemas = {c.topic: summary_section.schemas[c.schema_id].name for c in summary_section.channels.values()}
    assert schemas == {"/map": "foxglove.Grid", "/plan": "foxglove.PosesInFrame",
                       "/robot/pose": "foxglove.PoseInFrame", "/cmd_vel": "cmd_vel"}
    assert counts["/map"] == 1 and counts["/plan"] == 1 + summary["replans"]
    assert counts["/cmd_vel"] >= 8 * summary["drive_time"]
    assert counts["/robot/pose"] >= 20 * summary["drive_time"]


def test_a_drive_three_times_faster_than_real_time_is_the_same_drive(network, monkeypatch):
    """PLANNER_SIM_SPEED=3 for the simulator and the controller: the classic query still reaches its
    goal as closely tracked, in as many robot seconds."""
    monkeypatch.setenv("PLANNER_SIM_SPEED", "3")
    robot = sim(network, "turtlebot3_world", (-1.5, -1.5, 0.0))
    try:
        code, first, summary, err = finish(controller(network, "--map", "turtlebot3_world", "--goal", "1.5", "1.5",
                                                      "--seed", "3"))
    finally:
        robot.stop()
    assert code == 0 and summary["reached"], err
    assert summary["max_cross_track"] <= 0.05 and summary["min_clearance"] >= 0.01
    assert summary["drive_time"] <= 1.3 * summary["path_length"] / 0.22


def door_with_a_box() -> dict:
    """The door map as an OccupancyGrid, with a box in the second room on the line to the goal."""
    door = load_map(MAPS / "door.yaml")
    occupancy = door.occupancy.copy()
    occupancy[25:35, 75:85] = 100  # x in [3.75, 4.25], y in [1.25, 1.75] (row 0 is the top)
    return occupancy_grid(occupancy, door.resolution, door.origin)


def test_through_the_door_and_replanning_when_an_upload_blocks_the_path(network):
    robot = sim(network, "door", (1.0, 1.5, 0.0), "--max-speed", "0.4")
    commands = threading.Event()
    try:
        with zenoh.open(make_config(mode="client", connect=[network])) as session:
            session.declare_subscriber("robot/robot1/cmd_vel", lambda _s: commands.set())
            # The default planner, guided through the door: with plain RRT* at 0.5 s this drive once
            # ended under heavy load (6 test workers) with exit 1 before any replan, most likely no
            # first path in time.
            proc = controller(network, "--map", "door", "--goal", "5.0", "1.5", "--max-speed", "0.4",
                              "--time-limit", "1.0")
            assert commands.wait(30), "the controller starts driving"
            with PlannerClient(session=session) as client:
                client.wait_for_service()
                client.upload_map("door", MAPS / "door.yaml")  # the same map: the path stays valid
                client.upload_map("door", occupancy_grid=door_with_a_box())
                code, first, summary, err = finish(proc)
                client.upload_map("door", MAPS / "door.yaml")  # leave the module's service as it was
    finally:
        robot.stop()
    assert code == 0, f"{summary['reason']}\n{err}"
    assert summary["replans"] == 1 and "the new map blocks the path" in err
    assert summary["min_clearance"] >= 0.01


def test_field_mode_over_zenoh_slides_round_the_cylinder(network):
    robot = sim(network, "cylinder_arena", (1.0, 2.0, 0.0), "--max-speed", "0.4")
    try:
        code, first, summary, err = finish(controller(
            network, "--map", "cylinder_arena", "--goal", "5", "2", "--control", "field", "--max-speed", "0.4"))
    finally:
        robot.stop()
    assert code == 0, err
    assert summary["reached"] and summary["min_clearance"] > 0.0


@pytest.mark.parametrize("args, words", [
    (["--map", "door", "--goal", "3.0", "1.0", "--pose-timeout", "3"], "no plan: goal_invalid"),
    (["--map", "door", "--goal", "5", "1.5", "--robot", "nobody", "--pose-timeout", "1"], "no pose from robot"),
])
def test_the_controller_fails_with_a_one_line_reason(network, args, words):
    robot = sim(network, "door", (1.0, 1.5, 0.0))
    try:
        code, first, summary, err = finish(controller(network, *args))
    finally:
        robot.stop()
    assert code == 1 and words in first and not summary["reached"]


def read_stderr(proc: subprocess.Popen) -> tuple[queue.Queue, list[str]]:
    """The controller's stderr lines as they come (None when it ends), and every line so far."""
    lines, err = queue.Queue(), []

    def read() -> None:
        for line in proc.stderr:
            err.append(line)
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    return lines, err


def next_line(lines: queue.Queue, words: str, timeout: float = 30) -> None:
    """Read the controller's stderr lines (None: it ended) until one says ``words``."""
    seen = []
    while True:
        line = lines.get(timeout=timeout)
        if line is None:
            raise AssertionError(f"the controller ended before saying {words!r}:\n{''.join(seen[-30:])}")
        seen.append(line)
        if words in line:
            return


def shut(door_occupancy: np.ndarray) -> np.ndarray:
    """The door map's occupancy with its doorway (x 2.95 to 3.05, y 1.35 to 1.65) walled up."""
    door_occupancy[27:33, 59:61] = 100
    return door_occupancy


def door_closed() -> dict:
    """The door map with no way through."""
    door = load_map(MAPS / "door.yaml")
    return occupancy_grid(shut(door.occupancy.copy()), door.resolution, door.origin)


@dataclass
class DoorDrive:
    """A drive from the door map's first room to (5, 1.5) in the second, as it goes."""

    client: PlannerClient
    controller: subprocess.Popen
    poses: list  # what the simulator published
    lines: queue.Queue  # the controller's stderr lines as they come (read_stderr)
    err: list

    def finish(self) -> tuple[int, dict]:
        """Once the door map is back as the module had it: the exit code and the summary."""
        code = self.controller.wait(timeout=120)
        return code, json.loads(self.controller.stdout.read().strip().splitlines()[-1])


@contextlib.contextmanager
def driving_through_the_door(network):
    """The robot driving to the door: the drive, once the controller says it drives."""
    robot = sim(network, "door", (1.0, 1.5, 0.0), "--max-speed", "0.4")
    poses = []
    try:
        with zenoh.open(make_config(mode="client", connect=[network])) as session:
            session.declare_subscriber("robot/robot1/pose", lambda s: poses.append(json.loads(s.payload.to_bytes())))
            proc = controller(network, "--map", "door", "--goal", "5.0", "1.5", "--max-speed", "0.4")
            lines, err = read_stderr(proc)
            with PlannerClient(session=session) as client:
                client.wait_for_service()
                next_line(lines, "cross-track")
                yield DoorDrive(client, proc, poses, lines, err)
    finally:
        robot.stop()


def test_a_path_blocked_with_no_way_round_stops_the_robot_short_until_the_way_opens(network):
    """The door is shut by an upload while the robot drives to it: no new plan gets round, so
    the robot stops short of the door (not at it, and not into it, as it did when a failed replan
    kept the path), retries its replan while it waits, and drives on through once an upload
    opens the door again."""
    with driving_through_the_door(network) as drive:
        try:
            drive.client.upload_map("door", occupancy_grid=door_closed())
            next_line(drive.lines, "short of the blocked stretch")
            next_line(drive.lines, "replanning: the path ahead is blocked")  # at the stop, retrying
            next_line(drive.lines, "replanning failed")
            held_at = max(p["x"] for p in drive.poses)
        finally:
            drive.client.upload_map("door", MAPS / "door.yaml")  # open again (and as the module had it)
        next_line(drive.lines, "the path is clear again: driving on")
        code, summary = drive.finish()
    door_face = 2.95
    assert 2.4 < held_at <= door_face - BURGER_RADIUS - 0.05, "stopped short of the shut door, close to it"
    assert code == 0 and summary["reached"], "".join(drive.err)


def door_shut_with_a_post(x: float, y: float) -> dict:
    """The door map with its doorway walled up and a 0.35 m x 0.1 m post from 5 cm ahead of
    (x, y) along +x: on the disc of a robot driving east through (x, y) by the time the map
    reaches it."""
    door = load_map(MAPS / "door.yaml")
    occupancy = shut(door.occupancy.copy())
    height = door.occupancy.shape[0]
    rows = slice(height - round((y + 0.05) / door.resolution), height - round((y - 0.05) / door.resolution))
    occupancy[rows, round((x + 0.05) / door.resolution):round((x + 0.40) / door.resolution)] = 100
    return occupancy_grid(occupancy, door.resolution, door.origin)


def test_a_map_that_puts_an_obstacle_on_the_robot_makes_it_back_out_and_wait_there(network):
    """An upload puts a post on the robot as it drives (as SLAM noise can) and shuts the door:
    every plan from there fails start_invalid, so the robot backs out along the way it came; from
    there no plan gets through the shut door, so it waits where it backed out to (it has arrived
    nowhere, and its replans there get more time), and once an upload opens the door it plans round
    the post and reaches the goal."""
    with driving_through_the_door(network) as drive:
        try:
            here = drive.poses[-1]
            drive.client.upload_map("door", occupancy_grid=door_shut_with_a_post(here["x"], here["y"]))
            next_line(drive.lines, "backing out")
            reversing = len(drive.poses)
            next_line(drive.lines, "replanning failed (no_solution")  # backed out, and waiting
            assert drive.controller.poll() is None, "waiting, not ended"
        finally:
            drive.client.upload_map("door", MAPS / "door.yaml")
        code, summary = drive.finish()
    assert code == 0 and summary["reached"], "".join(drive.err)
    assert min(p["v"] for p in drive.poses[reversing:]) < -0.02, "it drove backwards"
    assert "start_invalid" in "".join(drive.err)
    assert "the path ahead is blocked (time limit 2 s)" in "".join(drive.err), "a held robot's replans get more time"


def test_driving_on_a_map_only_the_service_has(network):
    with PlannerClient(connect=[network]) as client:
        client.wait_for_service()
        client.upload_map("door_from_slam", MAPS / "door.yaml")
    robot = sim(network, "door", (1.0, 1.5, 0.0), "--max-speed", "0.4")
    try:
        code, first, summary, err = finish(controller(network, "--map", "door_from_slam", "--goal", "5.0", "1.5",
                                                      "--max-speed", "0.4", "--planner", "rrt"))
    finally:
        robot.stop()
    assert code == 0, err
    assert summary["reached"] and summary["min_clearance"] is None  # no local copy to measure it on


def test_the_live_foxglove_server_listens_on_loopback():
    import socket

    from clients.recording import Recorder

    port = free_port()
    recorder = Recorder(None, live_port=port)
    try:
        recorder.log_pose(1.0, 2.0, 0.5)
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
    finally:
        recorder.close()
