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

``planner-slam replay LOG.jsonl --out DIR`` runs the same SLAM offline (:mod:`.sensor_replay`).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from clients.mapper import MapperNode, MapperSettings, add_map_flags, map_settings, run_node
from planner_service.ros2.flags import add_ros2_flags
from planner_service.service.zenoh_flags import add_session_flags, renamed_flags, session_settings
from planner_service.tools.program import run_program

from .graph_slam import GraphSlam, SlamSettings
from .sensor_replay import read_log, replay, score, write_outputs, write_trajectory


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
                                epilog="offline: planner-slam replay LOG.jsonl --out DIR "
                                       "(see planner-slam replay --help)")
    add_map_flags(p)
    add_scanner_flags(p)
    add_ros2_flags(p)
    add_session_flags(p, "client", modes=("peer", "client"), listen=False)
    return p


def add_scanner_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scanner-mount", nargs=3, type=_finite, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "YAW"),
                   help="the scanner's pose on the robot, base_footprint -> the scan's frame [m, m, rad] "
                        "(a TurtleBot3 Burger's: -0.032 0 0, a Waffle's: -0.064 0 0; default: at the centre, "
                        "as planner-sim's)")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


def build_replay_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-slam replay", description="run planner-slam offline over a sensor log")
    p.add_argument("log", metavar="LOG.jsonl")
    p.add_argument("--out", required=True, metavar="DIR", help="trajectory.jsonl, map.yaml + map.pgm, summary.json")
    p.add_argument("--truth", action="store_true", help="score the trajectory against the log's truth lines")
    p.add_argument("--truth-map", metavar="MAP", help="score the map against this map (name or YAML path)")
    p.add_argument("--resolution", type=float, default=0.05, help="of the map [m]")
    add_scanner_flags(p)
    return p


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["replay"]:
        args = build_replay_parser().parse_args(argv[1:])
        run_program("planner-slam replay", lambda: run_replay(args))
    args = build_parser().parse_args(renamed_flags(argv, "planner-slam"))
    run_program("planner-slam", lambda: run_slam_node(args))


def run_slam_node(args: argparse.Namespace) -> int:
    settings = SlamNodeSettings(**map_settings(args), scanner_mount=tuple(args.scanner_mount))
    return run_node(SlamNode, settings, session_settings(args), "planner-slam")


def run_replay(args) -> int:
    if not Path(args.log).is_file():
        print(f"planner-slam replay: no log file {args.log}", file=sys.stderr)
        return 2
    say = lambda line: print(f"planner-slam: {line}", file=sys.stderr, flush=True)  # noqa: E731
    progress = lambda n: n % 500 == 0 and say(f"{n} scans ...")  # noqa: E731
    settings = SlamSettings(resolution=args.resolution, scanner_mount=tuple(args.scanner_mount))
    run = replay(read_log(args.log), settings, log=say, progress=progress)
    if not run.slam.keyframes:
        print("planner-slam replay: the log has no usable scan with odometry", file=sys.stderr)
        return 1
    summary = write_outputs(run, args.out)
    if args.truth:
        try:
            summary["score"] = score(run)
        except ValueError as e:
            say(f"not scored: {e}")
    if args.truth_map:
        summary["map"] = _map_score(Path(args.out) / "map.yaml", args.truth_map)
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2))
    print_summary(summary, args.out)
    return 0


def _map_score(built_yaml: Path, truth_name: str) -> dict:
    from planner_service.planning.catalog import resolve_map
    from planner_service.planning.maps import load_map
    from planner_service.tools.map_agreement import map_agreement

    return map_agreement(load_map(built_yaml), resolve_map(truth_name)).as_dict()


def print_summary(s: dict, out: str) -> None:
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
    print(f"  wrote {out}/trajectory.jsonl, map.yaml, map.pgm, summary.json")


if __name__ == "__main__":
    main()
