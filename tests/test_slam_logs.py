"""planner-slam replay on real log formats (CARMEN, rosbag2, JSON lines) and the relations metric
of Kuemmerle et al. 2009, on small excerpts written here and on the first scans of FR079."""

from __future__ import annotations

import gzip
import json
import lzma
import math
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from clients.slam.graph_slam import SlamSettings
from clients.slam.logs import MAX_WARNINGS, open_log
from clients.slam.node import build_evaluate_parser, build_replay_parser, run_evaluate, run_replay
from clients.slam.relations import Relation, evaluate, read_relations, read_trajectory
from clients.slam.se2 import between, compose
from clients.slam.sensor_replay import replay
from clients.slam.simulated_run import Route, simulate_run, write_log
from planner_service.planning.catalog import resolve_map
from planner_service.ros2.messages import (
    TYPES,
    T,
    encode,
    laser_scan,
    map_to_occupancy_grid,
    odometry,
    path_message,
    stamp,
    tf_message,
    transform,
    twist,
)
from planner_service.tools.demo_ros2 import RECORDED
from planner_service.tools.program import exit_code

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "data" / "slam"


def events_of(log) -> list[dict]:
    return list(log.events())


def kinds(events) -> Counter:
    return Counter(next(k for k in ("scan", "odom", "truth") if k in e) for e in events)


# ---------------------------------------------------------------------------------- CARMEN


def flaser(t: float, ranges, odom, mount=(-0.04, 0.0, 0.0), kind="FLASER") -> str:
    laser = compose(odom, mount)
    values = " ".join(f"{r:.2f}" if isinstance(r, float) else str(r) for r in ranges)
    return (f"{kind} {len(ranges)} {values} {laser[0]:.6f} {laser[1]:.6f} {laser[2]:.6f} "
            f"{odom[0]:.6f} {odom[1]:.6f} {odom[2]:.6f} {t:.6f} host {t + 0.01:.6f}")


def odom_line(t: float, pose) -> str:
    return f"ODOM {pose[0]:.6f} {pose[1]:.6f} {pose[2]:.6f} 0.3 0.0 0.0 {t:.6f} host {t + 0.01:.6f}"


CARMEN_HEADER = ["# CARMEN Logfile", "# message formats defined: PARAM SYNC ODOM FLASER RLASER",
                 "PARAM robot_frontlaser_offset -0.04 0.0 host 0.0", "PARAM robot_front_laser_max 50.0 0.0 host 0.0",
                 "PARAM laser_front_laser_resolution 1.0 0.0 host 0.0"]


def carmen_text(scans: int = 4, beams: int = 181) -> str:
    lines = list(CARMEN_HEADER)
    for k in range(scans):
        t, pose = 100.0 + 0.2 * k, (1.0 + 0.05 * k, 2.0, 0.5 + 0.01 * k)
        ranges = [2.0 + 0.01 * i for i in range(beams)]
        ranges[3], ranges[4], ranges[5] = 81.91, 50.0, 49.99  # no return, at the maximum, just inside it
        lines += [odom_line(t + 0.05, pose), flaser(t, ranges, pose)]  # the ODOM line 50 ms late, before the scan
        if k == 0:
            lines.append("TRUEPOS 1.0 2.0 0.5 1.0 2.0 0.5 100.1 host 100.2")
    return "\n".join(lines) + "\n"


def test_a_carmen_log_gives_scans_with_their_odometry_mount_and_limits(tmp_path):
    (tmp_path / "run.clf").write_text(carmen_text())
    log = open_log(tmp_path / "run.clf")
    events = events_of(log)
    assert log.format == "carmen" and log.problems == Counter()
    assert kinds(events) == {"scan": 4, "odom": 4, "truth": 1}
    assert [e["t"] for e in events] == sorted(e["t"] for e in events)  # the late ODOM lines put back in time order
    assert log.scanner_mount == (-0.04, 0.0, 0.0) and "FLASER lines" in log.mount_source
    scan = next(e for e in events if "scan" in e)
    s = scan["scan"]
    assert scan["t"] == s["time"] == 100.0  # the ipc timestamp
    assert s["angle_min"] == -math.pi / 2 and s["angle_increment"] == pytest.approx(math.radians(1.0))
    assert s["angle_max"] == pytest.approx(math.pi / 2) and s["range_max"] == 50.0
    assert math.isinf(s["ranges"][3]) and math.isinf(s["ranges"][4]) and s["ranges"][5] == 49.99
    assert s["pose"] == pytest.approx([1.0, 2.0, 0.5])  # the odometry on the line, not the laser's pose
    assert next(e for e in events if "truth" in e)["truth"] == {"x": 1.0, "y": 2.0, "yaw": 0.5}


def test_the_carmen_defaults_by_beam_count_and_the_param_mount_when_the_lines_disagree(tmp_path):
    lines = [line for line in CARMEN_HEADER if "resolution" not in line and "laser_max" not in line]
    for k in range(5):  # a corrected log: the laser poses are not the odometry's plus a fixed mount
        pose = (0.1 * k, 0.0, 0.0)
        lines.append(flaser(10.0 + 0.2 * k, [3.0] * 361, pose, mount=(0.05 * k, 0.02 * k, 0.0)))
    (tmp_path / "corrected.log").write_text("\n".join(lines) + "\n")
    log = open_log(tmp_path / "corrected.log")
    s = next(e for e in events_of(log) if "scan" in e)["scan"]
    assert s["angle_increment"] == pytest.approx(math.radians(0.5)) and s["angle_max"] == pytest.approx(math.pi / 2)
    assert s["range_max"] == 81.91  # no PARAM robot_front_laser_max: a SICK's no-return value
    assert log.scanner_mount == (-0.04, 0.0, 0.0) and "disagree" in log.mount_source and "PARAM" in log.mount_source


def test_robotlaser1_lines_carry_their_own_angles_and_maximum(tmp_path):
    robot, mount = (3.0, -1.0, 1.2), (0.15, 0.05, 0.1)
    laser = compose(robot, mount)
    ranges = [1.0, 2.0, 31.0, 30.0, 4.0]
    line = ("ROBOTLASER1 0 -0.5 0.4 0.1 30.0 0.01 0 5 " + " ".join(map(str, ranges)) + " 2 7 8 "
            f"{laser[0]} {laser[1]} {laser[2]} {robot[0]} {robot[1]} {robot[2]} 0.2 0.0 0.55 0.05 0.0 "
            "55.5 host 55.6")
    (tmp_path / "robot.clf").write_text(f"{line}\n{line.replace('55.5 host', '55.7 host')}\n")
    log = open_log(tmp_path / "robot.clf")
    events = events_of(log)
    s = events[0]["scan"]
    assert kinds(events) == {"scan": 2} and events[0]["t"] == 55.5 and events[1]["t"] == 55.7
    assert (s["angle_min"], s["angle_increment"], s["range_max"]) == (-0.5, 0.1, 30.0)
    assert list(s["ranges"][:2]) == [1.0, 2.0] and np.isinf(s["ranges"][2:4]).all() and s["ranges"][4] == 4.0
    assert s["pose"] == pytest.approx(robot) and log.scanner_mount == pytest.approx(mount, abs=1e-4)


def mit_excerpt(scans: int) -> str:
    """The MIT CSAIL log's first lines, up to its ``scans``-th FLASER line."""
    out, n = [], 0
    with lzma.open(DATA / "mit-csail.clf.xz", "rt") as f:
        for line in f:
            out.append(line)
            n += line.startswith("FLASER")
            if n >= scans:
                break
    return "".join(out)


def test_a_carmen_log_without_odom_lines_replays_from_the_laser_lines(tmp_path):
    (tmp_path / "csail.clf").write_text(mit_excerpt(40))
    log = open_log(tmp_path / "csail.clf")
    events = events_of(log)
    assert kinds(events) == {"scan": 40} and log.scanner_mount == (0.0, 0.0, 0.0)
    assert any("no ODOM lines" in note for note in log.notes)
    s = events[0]["scan"]
    assert len(s["ranges"]) == 361 and s["angle_increment"] == pytest.approx(math.radians(0.5))
    assert np.isinf(s["ranges"]).sum() > 10  # its 81.91 m beams: no return
    run = replay(events, SlamSettings())
    assert len(run.slam.trajectory()) == 40 and run.slam.keyframes


@pytest.mark.parametrize("name, packer", [("run.clf.gz", gzip.compress), ("run.log.xz", lzma.compress),
                                          ("run.txt", lambda b: b), ("run.xz", gzip.compress)])
def test_compressed_logs_are_told_by_their_magic_not_their_name(tmp_path, name, packer):
    (tmp_path / name).write_bytes(packer(carmen_text().encode()))
    (tmp_path / "plain.clf").write_text(carmen_text())
    log = open_log(tmp_path / name)
    got, plain = events_of(log), events_of(open_log(tmp_path / "plain.clf"))
    assert log.format == "carmen" and len(got) == len(plain) == 9
    assert all(a["t"] == b["t"] for a, b in zip(got, plain))


def test_json_lines_gzipped_replay_as_today(tmp_path):
    events = simulate_run(Route("short", "turtlebot3_world", ((-1.5, -1.5), (-0.4, -1.5))), resolve_map(
        "turtlebot3_world"), seed=0)
    write_log(events, tmp_path / "run.jsonl")
    (tmp_path / "run.jsonl.gz").write_bytes(gzip.compress((tmp_path / "run.jsonl").read_bytes()))
    log = open_log(tmp_path / "run.jsonl.gz")
    assert log.format == "json" and log.scanner_mount is None
    assert kinds(events_of(log)) == kinds(events)
    args = build_replay_parser().parse_args([str(tmp_path / "run.jsonl.gz"), "--out", str(tmp_path / "out"),
                                             "--truth"])
    assert run_replay(args) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["score"]["slam"]["ate_rmse_m"] < 0.05 and summary["log"]["format"] == "json"
    assert summary["scanner_mount"]["from"].startswith("at the robot's centre")


# ---------------------------------------------------------------------------------- rosbag2


def stamped_transform(parent: str, child: str, xyz, rpy, at):
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    q = T["geometry_msgs/msg/Quaternion"](x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy,
                                          z=cr * cp * sy - sr * sp * cy, w=cr * cp * cy + sr * sp * sy)
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=at, frame_id=parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](
            x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])), rotation=q))


def write_bag(folder: Path, messages, storage: str = "mcap") -> Path:
    """A rosbag2 folder of (topic, type, receipt time [s], message), written by rosbags as the demo does."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    connections = {}
    with Writer(folder, version=8, storage_plugin=plugin) as writer:
        for topic, msgtype, t, message in sorted(messages, key=lambda m: m[2]):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPES)
            writer.write(connections[topic], int(t * 1e9), encode(message, msgtype))
    return folder


T0 = 1_700_000_000.0


def turtlebot_messages(odom_on_tf: bool = False, scan_frame: str = "base_scan", upside_down: bool = False):
    """What ``ros2 bag record /scan /odom /tf /tf_static`` gets from a TurtleBot3 Burger driving
    straight at 0.2 m/s: odometry at 20 Hz, scans at 5 Hz stamped 0.1 s before they arrive, a
    NaN beam, and the Burger's lidar 3.2 cm behind base_link on /tf_static."""
    messages = [("/tf_static", "tf2_msgs/msg/TFMessage", T0, tf_message(
        stamped_transform("base_footprint", "base_link", (0, 0, 0.010), (0, 0, 0), stamp(T0)),
        stamped_transform("base_link", scan_frame, (-0.032, 0.0, 0.172), (math.pi if upside_down else 0, 0, 0.0),
                          stamp(T0))))]
    for k in range(41):
        t = T0 + 0.05 * k
        x = 0.2 * 0.05 * k
        if odom_on_tf:
            messages.append(("/tf", "tf2_msgs/msg/TFMessage", t + 0.002,
                             tf_message(transform(x, 0.0, 0.0, "odom", "base_footprint", stamp(t)))))
        else:
            messages.append(("/odom", "nav_msgs/msg/Odometry", t + 0.002, odometry(x, 0.0, 0.0, 0.2, 0.0, stamp(t))))
    for k in range(9):
        t = T0 + 0.2 * k + 0.025  # between two odometry messages
        ranges = np.full(360, 2.0)
        ranges[0], ranges[1] = np.nan, -1.0
        messages.append(("/scan", "sensor_msgs/msg/LaserScan", t + 0.1, laser_scan(
            {"angle_min": -math.pi, "angle_max": math.pi, "angle_increment": 2 * math.pi / 360, "range_min": 0.12,
             "range_max": 3.5, "ranges": ranges}, frame=scan_frame, at=stamp(t))))
    return messages


@pytest.mark.parametrize("kind", ["folder-mcap", "folder-db3", "mcap-file"])
def test_a_turtlebot_bag_gives_scans_odometry_and_the_lidar_mount(tmp_path, kind):
    folder = write_bag(tmp_path / "bag", turtlebot_messages(), "db3" if kind == "folder-db3" else "mcap")
    path = folder
    if kind == "mcap-file":
        path = tmp_path / "lone.mcap"
        shutil.copy(next(folder.glob("*.mcap")), path)
    said = []
    log = open_log(path, warn=said.append)
    events = events_of(log)
    assert log.format == "rosbag2" and kinds(events) == {"scan": 9, "odom": 41}
    assert log.scanner_mount == pytest.approx((-0.032, 0.0, 0.0), abs=1e-6) and "/tf_static" in log.mount_source
    assert [e["t"] for e in events] == sorted(e["t"] for e in events)  # by header stamp, not arrival
    scan = next(e for e in events if "scan" in e)
    assert scan["t"] == pytest.approx(T0 + 0.025, abs=1e-6) and scan["scan"]["time"] == scan["t"]
    assert scan["scan"]["pose"] == pytest.approx([0.005, 0.0, 0.0], abs=1e-6)  # odometry interpolated to the stamp
    assert np.isinf(scan["scan"]["ranges"][:2]).all() and scan["scan"]["ranges"][2] == 2.0
    assert any("NaN or negative" in line for line in said)


def test_odometry_from_tf_and_a_lidar_mounted_upside_down(tmp_path):
    folder = write_bag(tmp_path / "bag", turtlebot_messages(odom_on_tf=True, scan_frame="laser", upside_down=True))
    log = open_log(folder)
    events = events_of(log)
    assert kinds(events) == {"scan": 9, "odom": 41} and any("/tf odom -> base_footprint" in n for n in log.notes)
    assert log.scanner_mount == pytest.approx((-0.032, 0.0, 0.0), abs=1e-6) and "upside down" in log.mount_source
    s = next(e for e in events if "scan" in e)["scan"]
    assert s["angle_min"] == pytest.approx(math.pi) and s["angle_increment"] == pytest.approx(-2 * math.pi / 360)


def test_the_demo_bag_replays(tmp_path):
    """A bag written as ``make demo-ros2`` writes it (its topics and types, rosbags' writer, MCAP,
    the simulator's message builders) from a simulated drive: it replays, one pose per scan."""
    world = resolve_map("turtlebot3_world")
    run = simulate_run(Route("demo", "turtlebot3_world", ((-1.5, -1.5), (-0.5, -1.5), (-0.5, -0.6))), world, seed=0)
    messages = [("/map", RECORDED["/map"], T0, map_to_occupancy_grid(world)),
                ("/plan", RECORDED["/plan"], T0, path_message([(-1.5, -1.5, 0.0), (-0.5, -1.5, 0.0)]))]
    for e in run:
        t = T0 + e["t"]
        if "odom" in e:
            o = e["odom"]
            messages.append(("/odom", RECORDED["/odom"], t, odometry(o["x"], o["y"], o["yaw"], 0.2, 0.0, stamp(t))))
            messages.append(("/tf", RECORDED["/tf"], t, tf_message(transform(o["x"], o["y"], o["yaw"], "odom",
                                                                              "base_footprint", stamp(t)))))
            messages.append(("/cmd_vel", RECORDED["/cmd_vel"], t, twist(0.2, 0.0)))
        elif "scan" in e:
            messages.append(("/scan", RECORDED["/scan"], t, laser_scan(e["scan"], at=stamp(t))))
    write_bag(tmp_path / "demo_ros2_bag", messages)
    args = build_replay_parser().parse_args([str(tmp_path / "demo_ros2_bag"), "--out", str(tmp_path / "out")])
    assert run_replay(args) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    scans = sum("scan" in e for e in run)
    assert summary["log"]["scans"] == summary["log"]["scans_with_pose"] == scans
    assert len((tmp_path / "out" / "trajectory.jsonl").read_text().splitlines()) == scans
    assert "no transform from base_footprint to the scan's frame base_scan" in summary["scanner_mount"]["from"]
    estimate = read_trajectory(tmp_path / "out" / "trajectory.jsonl")[-1]
    truth = next(e["truth"] for e in reversed(run) if "truth" in e)
    assert math.hypot(estimate[1] - truth["x"], estimate[2] - truth["y"]) < 0.1


# ---------------------------------------------------------------------------------- relations


def square(n: int = 40):
    """(t, x, y, yaw) round a 2 m square, turning 90 degrees at each corner."""
    poses, pose = [], np.zeros(3)
    for k in range(n):
        poses.append((float(k), *pose))
        pose = compose(pose, (0.2, 0.0, math.pi / 2 if k % 10 == 9 else 0.0))
    return poses


def relations_of(trajectory, pairs) -> list[Relation]:
    poses = {t: np.array(p) for t, *p in trajectory}
    out = []
    for a, b in pairs:
        d = between(poses[a], poses[b])
        out.append(Relation(a, b, float(d[0]), float(d[1]), float(d[2])))
    return out


def test_relations_of_the_true_trajectory_score_zero():
    truth = square()
    relations = relations_of(truth, [(0, 1), (5, 15), (9, 10), (0, 39), (12, 33)])
    s = evaluate(truth, relations).as_dict()
    assert s["scored"] == s["relations"] == 5 and s["translation_m"]["mean"] == 0 and s["rotation_deg"]["max"] == 0


def test_a_known_offset_and_turn_give_their_error_in_the_frame_at_t1():
    heading = math.pi / 2 + 0.1
    relations = [Relation(0.0, 1.0, 1.0, 0.0, heading), Relation(1.0, 2.0, 0.0, 1.0, -math.pi / 2)]
    trajectory = [(0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.0, heading), (2.0, 1.0 - 0.3, 1.0, 0.0)]
    s = evaluate(trajectory, relations)
    c, sn = math.cos(heading), math.sin(heading)
    seen = (c * -0.3 + sn * 1.0, -sn * -0.3 + c * 1.0)  # the move (-0.3, 1) in the frame at t = 1
    assert s.errors[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert s.errors[1] == pytest.approx([seen[0], seen[1] - 1.0, -0.1])
    d = s.as_dict()
    norms = np.hypot(s.errors[:, 0], s.errors[:, 1])
    assert d["translation_m"]["mean"] == pytest.approx(norms.mean(), abs=1e-4)
    assert d["translation_m"]["sd"] == pytest.approx(norms.std(), abs=1e-4)
    assert d["translation_sq_m2"]["mean"] == pytest.approx((norms ** 2).mean(), abs=1e-5)
    assert d["rotation_deg"]["mean"] == pytest.approx(np.degrees(np.abs(s.errors[:, 2])).mean(), abs=1e-3)


def test_the_yaw_error_is_wrapped_near_a_half_turn():
    relations = [Relation(0.0, 1.0, 0.0, 0.0, 3.13)]
    s = evaluate([(0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, -3.13)], relations).as_dict()
    assert s["rotation_deg"]["mean"] == pytest.approx(math.degrees(2 * math.pi - 6.26), abs=1e-3)  # 1.2, not 358.8
    assert s["rotation_sq_deg2"]["mean"] == pytest.approx(math.degrees(2 * math.pi - 6.26) ** 2, abs=1e-2)


def test_times_match_within_the_tolerance_and_the_rest_are_counted_unscored():
    truth = square()
    relations = relations_of(truth, [(0, 1), (2, 3), (4, 5)]) + [Relation(50.0, 51.0, 0.2, 0.0, 0.0)]
    nudged = [(t + (0.003 if t == 2 else 0.02 if t == 5 else 0.0), *p) for t, *p in truth]
    s = evaluate(nudged, relations)
    assert s.scored == 2 and s.relations == 4 and [r.t1 for r in s.unmatched] == [4.0, 50.0]


def test_the_scanner_frame_is_the_trajectory_composed_with_the_mount():
    spin = [(float(k), 0.0, 0.0, k * 0.5) for k in range(4)]  # turning on the spot: the mount moves
    mount = (-0.1, 0.0, 0.0)
    scanner = [(t, *compose((x, y, yaw), mount)) for t, x, y, yaw in spin]
    relations = relations_of(scanner, [(0, 2), (1, 3)])
    assert evaluate(spin, relations, scanner_mount=mount).as_dict()["translation_m"]["max"] < 1e-9
    assert evaluate(spin, relations).as_dict()["translation_m"]["mean"] > 0.05


def test_a_bad_relations_line_is_named(tmp_path):
    (tmp_path / "r.relations").write_text("1 2 0.1 0 0 0 0 0.01\n# a comment\n\n3 4 0.1 0 0 0 0\n")
    with pytest.raises(ValueError, match=r"r\.relations:4: a relation is 8 numbers"):
        read_relations(tmp_path / "r.relations")


# ---------------------------------------------------------------------------------- FR079

SEGMENT = 250  # scans: about 75 s of the log, 51 relations inside it


@pytest.fixture(scope="module")
def fr079_segment(tmp_path_factory):
    """The first SEGMENT scans of FR079 (and its ODOM and PARAM lines) as a .clf.xz, and the relations inside them."""
    folder = tmp_path_factory.mktemp("fr079")
    out, scans = [], 0
    with lzma.open(DATA / "fr079.clf.xz", "rt") as f:
        for line in f:
            if line.startswith("FLASER"):
                if scans == SEGMENT:
                    break
                scans += 1
                end = float(line.split()[-3])
            out.append(line)
    (folder / "fr079_start.clf.xz").write_bytes(lzma.compress("".join(out).encode()))
    inside = [line for line in (DATA / "fr079.relations").read_text().splitlines()
              if line.strip() and max(float(v) for v in line.split()[:2]) <= end]
    (folder / "start.relations").write_text("\n".join(inside) + "\n")
    return folder


def test_fr079s_start_replays_with_a_pose_per_scan_and_scores_under_its_bound(fr079_segment, tmp_path, capsys):
    out = tmp_path / "out"
    args = build_replay_parser().parse_args([str(fr079_segment / "fr079_start.clf.xz"), "--out", str(out),
                                             "--relations", str(fr079_segment / "start.relations")])
    assert run_replay(args) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["log"]["scans"] == summary["log"]["scans_with_pose"] == SEGMENT
    assert summary["scanner_mount"]["x"] == pytest.approx(-0.04) and "the log" in summary["scanner_mount"]["from"]
    r = summary["relations"]
    assert r["scored"] == r["relations"] == 51 and "51 of 51 scored" in printed
    # measured (m, deg): 0.030 +- 0.016 and 0.77 +- 1.48 with the SLAM of f0b5f9f; 0.023 and 0.26 matching
    # every scan; odometry alone 0.029 and 1.10; the scans mirrored (a geometry bug) 0.034 and 2.7
    assert r["translation_m"]["mean"] < 0.04 and r["rotation_deg"]["mean"] < 1.0
    odometry = [(e["t"], *e["scan"]["pose"]) for e in open_log(fr079_segment / "fr079_start.clf.xz").events()
                if "scan" in e]
    alone = evaluate(odometry, read_relations(fr079_segment / "start.relations")).as_dict()
    assert r["rotation_deg"]["mean"] < alone["rotation_deg"]["mean"]
    # planner-slam evaluate on the written trajectory says the same
    evaluated = tmp_path / "evaluated.json"
    eargs = build_evaluate_parser().parse_args([str(out / "trajectory.jsonl"), "--relations",
                                                str(fr079_segment / "start.relations"), "--json", str(evaluated)])
    assert run_evaluate(eargs) == 0
    assert {k: v for k, v in json.loads(evaluated.read_text()).items() if k != "file"} == \
        {k: v for k, v in r.items() if k != "file"}


# ---------------------------------------------------------------------------------- bad input


def test_bad_carmen_lines_are_named_and_counted_and_the_rest_replays(tmp_path):
    lines = carmen_text(scans=30).splitlines()
    good = len(lines)
    assert lines[6].startswith("FLASER") and lines[9].startswith("FLASER")
    lines[6] = "FLASER 181 1.0 2.0"  # cut short
    lines[9] = lines[9].replace(" 2.06 ", " x.y ")  # a range that is not a number
    lines += ["hello world"] * 12 + ["ODOM 1 2"]
    ranges = [2.0] * 181
    ranges[10], ranges[11] = "nan", "-1.0"
    lines.append(flaser(200.0, ranges, (3.0, 2.0, 0.5)))
    lines.append(flaser(150.0, [2.0] * 181, (3.0, 2.0, 0.5)))  # time going backwards by 50 s
    (tmp_path / "bad.clf").write_text("\n".join(lines) + "\n")
    said = []
    log = open_log(tmp_path / "bad.clf", warn=said.append)
    events = events_of(log)
    where = f"{tmp_path / 'bad.clf'}:"
    assert said[0].startswith(f"{where}7: skipped: FLASER with 181 beams needs 192 fields")
    assert said[1].startswith(f"{where}10: skipped: FLASER: 'x.y' is not a number")
    assert all(line.startswith(where) for line in said[:MAX_WARNINGS])
    assert "problems in all" in said[-1] and "not shown" in said[-1]
    assert log.problems["malformed lines"] == 2 + 12 + 1 and log.problems["scans with NaN or negative ranges"] == 1
    assert log.problems["messages back in time"] == 1
    nan_scan = next(e for e in events if e["t"] == 200.0)["scan"]
    assert np.isinf(nan_scan["ranges"][10:12]).all()
    assert kinds(events)["scan"] == 30 - 2 + 1 and good > 30
    assert replay(events, SlamSettings(scanner_mount=log.scanner_mount)).slam.keyframes


def test_backwards_time_is_said_and_out_of_order_lines_are_put_back(tmp_path):
    lines = list(CARMEN_HEADER)
    for k in range(6):
        lines.append(flaser(10.0 + 0.2 * k, [2.0] * 181, (0.1 * k, 0.0, 0.0)))
    lines[-1], lines[-2] = lines[-2], lines[-1]  # 0.2 s out of order: put back
    lines.append(flaser(5.0, [2.0] * 181, (0.7, 0.0, 0.0)))  # 6 s back: skipped
    (tmp_path / "time.clf").write_text("\n".join(lines) + "\n")
    said = []
    events = events_of(open_log(tmp_path / "time.clf", warn=said.append))
    assert [e["t"] for e in events] == pytest.approx([10.0, 10.2, 10.4, 10.6, 10.8, 11.0])
    assert len(said) == 1 and said[0].startswith(f"{tmp_path / 'time.clf'}:{len(lines)}: skipped: time goes backwards")


def test_a_zero_angle_increment_skips_that_scan_only(tmp_path):
    messages = turtlebot_messages()
    topic, msgtype, t, message = next(m for m in messages if m[0] == "/scan")
    message.angle_increment = 0.0
    folder = write_bag(tmp_path / "bag", messages)
    said = []
    log = open_log(folder, warn=said.append)
    events = events_of(log)
    assert kinds(events) == {"scan": 8, "odom": 41}
    assert any("/scan message 1: skipped: a scan with angle_increment 0" in line for line in said)


def test_a_bag_without_a_scan_topic_names_the_topics_it_has(tmp_path):
    folder = write_bag(tmp_path / "bag", [m for m in turtlebot_messages() if m[0] != "/scan"])
    with pytest.raises(ValueError, match=r"no sensor_msgs/msg/LaserScan topic.*/odom \(nav_msgs/msg/Odometry\).*"
                                         r"/tf_static \(tf2_msgs/msg/TFMessage\)"):
        open_log(folder)
    with pytest.raises(ValueError, match="the odometry topic /wheel is not in it"):
        open_log(write_bag(tmp_path / "bag2", turtlebot_messages()), odom_topic="/wheel")
    with pytest.raises(ValueError, match="the scan topic /odom is nav_msgs/msg/Odometry"):
        open_log(tmp_path / "bag2", scan_topic="/odom")


def test_a_cut_short_xz_log_replays_up_to_where_it_ends(tmp_path):
    packed = lzma.compress(carmen_text(scans=200).encode())
    (tmp_path / "cut.clf.xz").write_bytes(packed[:len(packed) // 2])
    said = []
    log = open_log(tmp_path / "cut.clf.xz", warn=said.append)
    events = events_of(log)
    assert 20 < kinds(events)["scan"] < 200 and log.problems["cut short"] == 1
    assert "the file ends here" in said[-1]


def test_unreadable_and_unknown_logs_are_one_line_errors_exit_2(tmp_path):
    from mcap.writer import Writer as McapWriter

    (tmp_path / "notes.clf").write_text("these are not the logs you are looking for\n")
    (tmp_path / "empty.log").write_bytes(b"")
    (tmp_path / "folder").mkdir()
    (tmp_path / "old.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    with open(tmp_path / "foxglove.mcap", "wb") as f:  # an MCAP file, but not a ROS 2 one
        writer = McapWriter(f)
        writer.start(profile="", library="test")
        channel = writer.register_channel("/pose", "json", writer.register_schema("pose", "jsonschema", b"{}"))
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    for name, why in (("missing.clf", "no such file"), ("notes.clf", "not a log this reads"),
                      ("empty.log", r"empty.log: the file is empty \(a log is"), ("folder", "not a rosbag2 bag"),
                      ("foxglove.mcap", "not a ROS 2 one"), ("old.bag", "a ROS 1 bag")):
        with pytest.raises(ValueError, match=why):
            open_log(tmp_path / name)
        args = build_replay_parser().parse_args([str(tmp_path / name), "--out", str(tmp_path / "out")])
        assert exit_code("planner-slam replay", lambda: run_replay(args)) == 2  # noqa: B023
    run = subprocess.run([sys.executable, "-m", "clients.slam.node", "replay", str(tmp_path / "notes.clf"), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert run.stderr.startswith("planner-slam replay: ") and "not a log this reads" in run.stderr
