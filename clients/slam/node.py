"""``planner-slam``: graph SLAM on a live robot, beside (and like) ``planner-mapper``.

It subscribes to ``robot/<id>/odom`` (wheel odometry, ``planner-sim --odom-noise``) and
``robot/<id>/scan`` (scans carrying the odometry pose), runs :class:`~.graph_slam.GraphSlam` on
them in one worker thread, in arrival order, and publishes its pose estimate on
``robot/<id>/slam_pose`` (``{"x", "y", "yaw", "v", "w", "t"}``, at each odometry message: the
newest keyframe's pose composed with the odometry since) for a controller to drive on
(``planner-controller --pose-topic slam_pose``). The map (keyframes at their optimised poses,
rebuilt after each loop closure) is uploaded to the service under ``--name`` every ``--period``
seconds, as the mapper does; ``--save DIR`` also writes ``DIR/trajectory.jsonl``.

``--ros2 bridge|rmw_zenoh`` takes ``/odom`` and ``/scan`` instead and publishes ``/map`` and the
map -> odom correction on ``/tf`` (:mod:`.ros2_face`).

``planner-slam replay LOG --out DIR`` runs the same SLAM offline (:mod:`.sensor_replay`) over a
recorded log: a CARMEN log, a rosbag2 bag or JSON lines (:mod:`.logs`), and with ``--relations``
scores it as the field does (:mod:`.relations`); ``planner-slam evaluate TRAJECTORY --relations
FILE`` scores a trajectory it wrote.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clients.mapper import MapperNode, MapperSettings, add_map_flags, map_settings, run_node
from planner_service.ros2.flags import add_ros2_flags
from planner_service.service.zenoh_flags import add_session_flags, renamed_flags, session_settings
from planner_service.tools.program import run_program

from .graph_slam import GraphSlam, SlamSettings
from .logs import counted, open_log
from .relations import TOLERANCE, evaluate, read_relations, read_trajectory, score_lines
from .sensor_replay import replay, score, write_outputs, write_trajectory


@dataclass(frozen=True)
class SlamNodeSettings(MapperSettings):
    """The mapper's settings, and where the scanner sits on the robot."""

    scanner_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # base_footprint -> the scan's frame

    def slam(self) -> SlamSettings:
        return SlamSettings(resolution=self.resolution, scanner_mount=self.scanner_mount)


class SlamNode(MapperNode):
    settings: SlamNodeSettings

    def _start(self, session, spec) -> list:
        self.slam = GraphSlam(self.settings.slam(), map_spec=spec, log=self._log)
        self.inbox: queue.Queue = queue.Queue()
        self.pose_out = session.declare_publisher(f"robot/{self.settings.robot}/slam_pose")
        self.worker = threading.Thread(target=self._work, name="slam", daemon=True)
        self.worker.start()
        return [session.declare_subscriber(f"robot/{self.settings.robot}/odom", self._on_odom),
                session.declare_subscriber(f"robot/{self.settings.robot}/scan", self._on_scan)]

    @property
    def mapper(self):
        return self.slam.map

    def _log(self, line: str) -> None:
        print(f"planner-slam: {line}", file=sys.stderr, flush=True)

    def _ros_face(self, session, wire):
        from .ros2_face import SlamRosFace

        def map_to_odom():
            with self.lock:
                return self.slam.map_to_odom()

        return SlamRosFace(session, wire, lambda kind, t, message: self.inbox.put((kind, t, message)), map_to_odom)

    def _on_odom(self, sample) -> None:
        self._queue("odom", "t", sample)

    def _on_scan(self, sample) -> None:
        self._queue("scan", "time", sample)

    def _queue(self, kind: str, time_key: str, sample) -> None:
        try:
            message = json.loads(sample.payload.to_bytes())
            t = float(message[time_key])
        except (ValueError, TypeError, KeyError) as e:
            message, t = f"a {kind} message that is not JSON with a numeric {time_key!r} ({type(e).__name__})", None
        self.inbox.put((kind, t, message))

    def _work(self) -> None:
        while (item := self.inbox.get()) is not None:
            kind, t, message = item
            with self.lock:
                if t is None:
                    self.slam.skip(message)
                    continue
                if kind == "scan":
                    self.slam.add_scan(t, message)
                    continue
                known = self.slam.add_odometry(t, message)
                pose = self.slam.current_pose()
            if known and pose is not None:
                self.pose_out.put(json.dumps({"x": pose[0], "y": pose[1], "yaw": pose[2], "v": message.get("v", 0.0),
                                              "w": message.get("w", 0.0), "t": t}))

    def save(self) -> None:
        super().save()
        if self.settings.save:
            with self.lock:
                write_trajectory(self.slam, Path(self.settings.save) / "trajectory.jsonl")

    def close(self) -> None:
        self.inbox.put(None)
        self.worker.join(5.0)
        super().close()
        self.pose_out.undeclare()
        print(f"planner-slam: {json.dumps(self.slam.summary())}", flush=True)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-slam", description=__doc__.split("\n")[0],
                                epilog="offline: planner-slam replay LOG --out DIR, planner-slam evaluate "
                                       "TRAJECTORY --relations FILE (see their --help)")
    add_map_flags(p)
    add_scanner_flags(p)
    add_ros2_flags(p)
    add_session_flags(p, "client", modes=("peer", "client"), listen=False)
    return p


def add_scanner_flags(p: argparse.ArgumentParser, default: tuple | None = (0.0, 0.0, 0.0),
                      default_help: str = "at the centre, as planner-sim's") -> None:
    p.add_argument("--scanner-mount", nargs=3, type=_finite, default=default, metavar=("X", "Y", "YAW"),
                   help="the scanner's pose on the robot, base_footprint -> the scan's frame [m, m, rad] "
                        f"(a TurtleBot3 Burger's: -0.032 0 0, a Waffle's: -0.064 0 0; default: {default_help})")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


def build_replay_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-slam replay", description="run planner-slam offline over a sensor log")
    p.add_argument("log", metavar="LOG", help="a CARMEN log (.clf, .log), a rosbag2 folder or .mcap/.db3 file, or "
                                             "planner-sim's JSON lines; plain, .gz or .xz")
    p.add_argument("--out", required=True, metavar="DIR", help="trajectory.jsonl, map.yaml + map.pgm, summary.json")
    p.add_argument("--truth", action="store_true", help="score the trajectory against the log's truth lines")
    p.add_argument("--truth-map", metavar="MAP", help="score the map against this map (name or YAML path)")
    p.add_argument("--relations", metavar="FILE", help="score the trajectory on these relations (t1 t2 x y z roll "
                                                       "pitch yaw lines: Kuemmerle et al. 2009's metric)")
    p.add_argument("--scan-topic", metavar="TOPIC", help="a bag's LaserScan topic (default: its only one, else /scan)")
    p.add_argument("--odom-topic", metavar="TOPIC", help="a bag's Odometry topic (default: /odom, else its only "
                                                        "one, else odom -> base_footprint on /tf)")
    p.add_argument("--resolution", type=float, default=0.05, help="of the map [m]")
    add_scanner_flags(p, None, "the log's (a CARMEN log's laser lines, a bag's /tf_static), else at the centre")
    return p


def build_evaluate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-slam evaluate",
                                description="score a trajectory on relations (Kuemmerle et al. 2009's metric)")
    p.add_argument("trajectory", metavar="TRAJECTORY", help="a replay's trajectory.jsonl ({t, x, y, yaw} lines)")
    p.add_argument("--relations", required=True, metavar="FILE", help="t1 t2 x y z roll pitch yaw lines")
    p.add_argument("--tolerance", type=_finite, default=TOLERANCE, metavar="S",
                   help=f"match a relation's times to the nearest pose this close [s] (default {TOLERANCE})")
    p.add_argument("--json", metavar="FILE", help="also write the figures here")
    p.add_argument("--scanner-mount", nargs=3, type=_finite, metavar=("X", "Y", "YAW"),
                   help="score the scanner's poses, the trajectory's composed with this mount [m, m, rad] "
                        "(default: the trajectory's own poses, the robot's)")
    return p


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["replay"]:
        args = build_replay_parser().parse_args(argv[1:])
        run_program("planner-slam replay", lambda: run_replay(args))
    if argv[:1] == ["evaluate"]:
        args = build_evaluate_parser().parse_args(argv[1:])
        run_program("planner-slam evaluate", lambda: run_evaluate(args))
    args = build_parser().parse_args(renamed_flags(argv, "planner-slam"))
    run_program("planner-slam", lambda: run_slam_node(args))


def run_slam_node(args: argparse.Namespace) -> int:
    settings = SlamNodeSettings(**map_settings(args), scanner_mount=tuple(args.scanner_mount))
    return run_node(SlamNode, settings, session_settings(args), "planner-slam")


def run_replay(args) -> int:
    say = lambda line: print(f"planner-slam: {line}", file=sys.stderr, flush=True)  # noqa: E731
    progress = lambda n: (n == 100 or n % 500 == 0) and say(f"{n} scans ...")  # noqa: E731 - early, then steady
    relations = read_relations(args.relations) if getattr(args, "relations", None) else None
    log = open_log(args.log, getattr(args, "scan_topic", None), getattr(args, "odom_topic", None), warn=say)
    mount, mount_from = scanner_mount(args.scanner_mount, log)
    settings = SlamSettings(resolution=args.resolution, scanner_mount=mount)
    counts = Counter()
    run = replay(counted(log.events(), counts), settings, log=say, progress=progress)
    if not run.slam.keyframes:
        print(f"planner-slam replay: the log has no usable scan with odometry ({counts['scan']} scans, "
              f"{counts['odom']} odometry messages read)", file=sys.stderr)
        return 1
    summary = write_outputs(run, args.out)
    summary["log"] = {"path": str(args.log), "format": log.format, "found": log.notes, "scans": counts["scan"],
                      "scans_with_pose": summary["scans"], "odometry": counts["odom"],
                      "problems": dict(log.problems)}
    summary["scanner_mount"] = {"x": mount[0], "y": mount[1], "yaw": mount[2], "from": mount_from}
    if args.truth:
        try:
            summary["score"] = score(run)
        except ValueError as e:
            say(f"not scored: {e}")
    if args.truth_map:
        summary["map"] = _map_score(Path(args.out) / "map.yaml", args.truth_map)
    if relations is not None:
        trajectory = read_trajectory(Path(args.out) / "trajectory.jsonl")
        summary["relations"] = evaluate(trajectory, relations).as_dict()
        summary["relations"]["file"] = str(args.relations)
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2))
    print_summary(summary, args.out)
    return 0


def scanner_mount(given, log) -> tuple[tuple[float, float, float], str]:
    """The scanner's mount to replay with, and where it came from: the flag, the log, or neither."""
    if given is not None:
        mount = tuple(float(v) for v in given)
        if log.scanner_mount is not None and not np.allclose(mount, log.scanner_mount, atol=1e-4):
            return mount, f"--scanner-mount (the log says {_triple(log.scanner_mount)}: {log.mount_source})"
        return mount, "--scanner-mount"
    if log.scanner_mount is not None:
        return tuple(float(v) for v in log.scanner_mount), f"from the log: {log.mount_source}"
    return (0.0, 0.0, 0.0), f"at the robot's centre: no --scanner-mount, and {log.mount_source}"


def _triple(values) -> str:
    return " ".join(f"{float(v):g}" for v in values)


def run_evaluate(args) -> int:
    relations = read_relations(args.relations)
    trajectory = read_trajectory(args.trajectory)
    mount = None if args.scanner_mount is None else tuple(args.scanner_mount)
    result = evaluate(trajectory, relations, tolerance=args.tolerance, scanner_mount=mount).as_dict()
    result["file"] = str(args.relations)
    print(f"  trajectory       {args.trajectory}: {len(trajectory)} poses, scored "
          + ("as they are" if mount is None else f"at the scanner mounted at {_triple(mount)}"))
    for line in score_lines(result):
        print(f"  {line}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    if not result["scored"]:
        print("planner-slam evaluate: no relation's times are in the trajectory (is it this log's?)", file=sys.stderr)
        return 1
    return 0


def _map_score(built_yaml: Path, truth_name: str) -> dict:
    from planner_service.planning.catalog import resolve_map
    from planner_service.planning.maps import load_map
    from planner_service.tools.map_agreement import map_agreement

    return map_agreement(load_map(built_yaml), resolve_map(truth_name)).as_dict()


def print_summary(s: dict, out: str) -> None:
    if "log" in s:
        log = s["log"]
        problems = sum(log["problems"].values())
        print(f"  log              {log['format']}: {'; '.join(log['found'])}"
              + (f"; {problems} problems ({', '.join(f'{k} {n}' for k, n in log['problems'].items())})"
                 if problems else ""))
        print(f"  scans            {log['scans']} read, {log['scans_with_pose']} with a pose in the trajectory "
              f"({log['scans_with_pose'] / max(log['scans'], 1):.1%})")
        if s["skipped"]:  # the SLAM's counts: scans it skipped, and keyframes it left on odometry alone
            print(f"  SLAM counted     {'; '.join(f'{why}: {n}' for why, n in s['skipped'].items())}")
        m = s["scanner_mount"]
        print(f"  scanner mount    {m['x']:g} {m['y']:g} {m['yaw']:g} ({m['from']})")
    else:
        print(f"  scans            {s['scans']} ({sum(s['skipped'].values())} skipped)")
    print(f"  keyframes        {s['keyframes']}")
    print(f"  loop closures    {s['loop_closures']}")
    if s["kidnaps"]:
        print(f"  kidnappings      {s['kidnaps']}")
    loops = s["ms_per_loop_closure_median"]
    print(f"  time per scan    median {s['ms_per_scan_median']} ms, p99 {s['ms_per_scan_p99']} ms (keyframes "
          f"{s['ms_per_keyframe_median']} ms{'' if loops is None else f', loop closures {loops} ms'}; medians)")
    if "score" in s:
        sl, od = s["score"]["slam"], s["score"]["odometry"]
        print(f"  ATE RMSE         {sl['ate_rmse_m']:.3f} m (odometry alone {od['ate_rmse_m']:.3f} m)")
        print(f"  RPE              {sl['rpe_per_m']:.4f} m/m (odometry alone {od['rpe_per_m']:.4f} m/m)")
        print(f"  end error        {sl['end_error_m']:.3f} m (odometry alone {od['end_error_m']:.3f} m)")
    if "map" in s:
        m = s["map"]
        print(f"  map agreement    {m['agreement']:.1%} of the cells both maps decide (occupied precision "
              f"{m['occupied_precision']:.1%}, free {m['free_agreement']:.1%})")
    if "relations" in s:
        for line in score_lines(s["relations"]):
            print(f"  {line}")
    print(f"  wrote {out}/trajectory.jsonl, map.yaml, map.pgm, summary.json")


if __name__ == "__main__":
    main()
