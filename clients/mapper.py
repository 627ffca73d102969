"""``planner-mapper``: build an occupancy grid from a robot's scans and keep the service's copy fresh.

It subscribes to ``robot/<id>/scan`` (each scan carries the pose it was taken from; without one,
the newest ``robot/<id>/pose`` is used), folds every scan into a log-odds grid
(:mod:`clients.mapping`) and uploads the grid to the planning service as an OccupancyGrid under
``--name`` every ``--period`` seconds, so plans are made on the newest map. ``--save DIR`` writes
the map as map_server YAML + PGM every ``--save-every`` seconds and on exit.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from dataclasses import dataclass

from planner_service.ros2.flags import add_ros2_flags, wire_from_args
from planner_service.ros2.wire import Wire
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.daemon import StopSignals
from planner_service.service.zenoh_config import SessionSettings
from planner_service.service.zenoh_flags import add_session_flags, renamed_flags, session_settings
from planner_service.tools.program import run_program

from . import clock
from .mapping import GridSpec, OccupancyGridMapper

UPLOAD_WAIT = 5.0  # s an upload may take to reach every planning instance (then it is logged, not retried)


@dataclass(frozen=True)
class MapperSettings:
    """What ``planner-mapper`` (and ``planner-slam``) map with, built from the flags in ``main``."""

    name: str  # the map's name on the service
    size: tuple[float, float]  # metres
    origin: tuple[float, float]  # world position of the grid's bottom-left corner
    robot: str = "robot1"
    resolution: float = 0.05
    period: float = 1.0  # seconds between uploads
    save: str | None = None  # a folder: the map (YAML + PGM) saved there, periodically and on exit
    save_every: float = 10.0
    prefix: str = "planner"
    wire: Wire | None = None  # the ROS 2 face, if any

    def __post_init__(self):
        if not (self.resolution > 0 and all(v > 0 for v in self.size) and self.period > 0):
            raise ValueError("the resolution, the size and the upload period must be positive")

    def grid(self) -> GridSpec:
        width, height = (round(v / self.resolution) for v in self.size)
        return GridSpec(width, height, self.resolution, tuple(self.origin))


class MapperNode:
    def __init__(self, session, settings: MapperSettings):
        self.settings = settings
        self.lock = threading.Lock()
        self.pose = None
        self.client = PlannerClient(session=session, prefix=settings.prefix, timeout=30.0)
        self.uploads = 0
        self.stop_event = threading.Event()
        self.subs = self._start(session, settings.grid())
        self.ros = self._ros_face(session, settings.wire) if settings.wire is not None else None

    def _ros_face(self, session, wire):
        from .ros2_mapper import MapperRosFace

        return MapperRosFace(session, wire, self.fold_scan)

    def _start(self, session, spec: GridSpec) -> list:
        """Make the grid and subscribe to what folds into it; the subscriptions."""
        self.mapper = OccupancyGridMapper(spec)
        return [session.declare_subscriber(f"robot/{self.settings.robot}/pose", self._on_pose),
                session.declare_subscriber(f"robot/{self.settings.robot}/scan", self._on_scan)]

    def _on_pose(self, sample) -> None:
        try:
            p = json.loads(sample.payload.to_bytes())
            self.pose = (float(p["x"]), float(p["y"]), float(p["yaw"]))
        except (ValueError, KeyError, TypeError):
            pass

    def _on_scan(self, sample) -> None:
        try:
            scan = json.loads(sample.payload.to_bytes())
            pose = tuple(map(float, scan["pose"])) if "pose" in scan else self.pose
            if pose is None:
                return
            self.fold_scan(scan, pose)
        except (ValueError, KeyError, TypeError) as e:
            print(f"planner-mapper: ignored a bad scan ({type(e).__name__}: {e})", file=sys.stderr)

    def fold_scan(self, scan: dict, pose: tuple[float, float, float]) -> None:
        with self.lock:
            self.mapper.update(scan, pose)

    def upload(self) -> bool:
        with self.lock:
            if self.mapper.scans == 0:
                return False
            grid = self.mapper.occupancy_grid()
        if self.ros is not None:
            self.ros.publish(grid)
        try:
            self.client.upload_map(self.settings.name, occupancy_grid=grid, wait=UPLOAD_WAIT)
        except PlannerError as e:
            print(f"planner-mapper: upload failed: {e.code.value}: {e.message}", file=sys.stderr, flush=True)
            return False
        self.uploads += 1
        return True

    def save(self) -> None:
        if self.settings.save:
            with self.lock:
                path = self.mapper.save(self.settings.save, self.settings.name)
            print(f"planner-mapper: saved {path}", flush=True)

    def run(self) -> None:
        last_save = clock.monotonic()
        while not clock.wait(self.stop_event, self.settings.period):
            self.upload()
            if self.settings.save and clock.monotonic() - last_save >= self.settings.save_every:
                self.save()
                last_save = clock.monotonic()

    def close(self) -> None:
        self.stop_event.set()
        for sub in self.subs:
            sub.undeclare()
        if self.ros is not None:
            self.ros.close()
        self.client.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-mapper", description=__doc__.split("\n")[0])
    add_map_flags(p)
    add_ros2_flags(p)
    add_session_flags(p, "client", modes=("peer", "client"), listen=False)
    return p


def add_map_flags(p: argparse.ArgumentParser) -> None:
    """The flags of the grid, its uploads and its saving (shared with ``planner-slam``)."""
    p.add_argument("--robot", default="robot1")
    p.add_argument("--name", required=True, help="the map's name on the service")
    p.add_argument("--resolution", type=float, default=0.05)
    p.add_argument("--size", nargs=2, type=float, required=True, metavar=("W", "H"), help="metres")
    p.add_argument("--origin", nargs=2, type=float, required=True, metavar=("X", "Y"),
                   help="world position of the grid's bottom-left corner")
    p.add_argument("--period", type=float, default=1.0, help="seconds between uploads")
    p.add_argument("--save", metavar="DIR", help="save the map (YAML + PGM) here, periodically and on exit")
    p.add_argument("--save-every", type=float, default=10.0)
    p.add_argument("--prefix", default="planner")


def map_settings(args: argparse.Namespace) -> dict:
    """The MapperSettings fields the flags of ``add_map_flags`` (and ``--ros2``) give."""
    return {"name": args.name, "size": tuple(args.size), "origin": tuple(args.origin), "robot": args.robot,
            "resolution": args.resolution, "period": args.period, "save": args.save, "save_every": args.save_every,
            "prefix": args.prefix, "wire": wire_from_args(args)}


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(renamed_flags(sys.argv[1:] if argv is None else argv, "planner-mapper"))
    run_program("planner-mapper", lambda: run_node(MapperNode, MapperSettings(**map_settings(args)),
                                                   session_settings(args), "planner-mapper"))


def run_node(node_class, settings: MapperSettings, session: SessionSettings, prog: str) -> int:
    """Open the session, run the node's upload loop until SIGINT / SIGTERM, save, close."""
    clock.speed()  # a bad PLANNER_SIM_SPEED is reported before anything starts
    signals = StopSignals()
    session = session.open(timestamping=settings.wire is not None)
    node = node_class(session, settings)
    thread = threading.Thread(target=node.run, name=prog, daemon=True)
    thread.start()
    print(f"{prog} ready: robot {settings.robot!r} -> map {settings.name!r} "
          f"({node.mapper.spec.width} x {node.mapper.spec.height} cells)", flush=True)
    try:
        signals.wait()
    finally:
        node.stop_event.set()
        thread.join(5.0)  # its upload in flight finishes before the node leaves zenoh
        node.close()
        node.save()
        session.close()
    print(f"{prog} stopped after {node.mapper.scans} scans and {node.uploads} uploads", flush=True)
    return 0


if __name__ == "__main__":
    main()
