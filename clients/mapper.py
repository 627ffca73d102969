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
import time

from planner_service.ros2.flags import add_ros2_flags, wire_from_args
from planner_service.service.client import PlannerClient, PlannerError

from .mapping import GridSpec, OccupancyGridMapper


class MapperNode:
    def __init__(self, session, args):
        self.args = args
        width, height = (round(v / args.resolution) for v in args.size)
        self.lock = threading.Lock()
        self.pose = None
        self.client = PlannerClient(session=session, prefix=args.prefix, timeout=30.0)
        self.uploads = 0
        self.stop_event = threading.Event()
        self.subs = self._start(session, GridSpec(width, height, args.resolution, tuple(args.origin)))
        wire = wire_from_args(args)
        self.ros = self._ros_face(session, wire) if wire is not None else None

    def _ros_face(self, session, wire):
        from .ros2_mapper import MapperRosFace

        return MapperRosFace(session, wire, self.fold_scan)

    def _start(self, session, spec: GridSpec) -> list:
        """Make the grid and subscribe to what folds into it; the subscriptions."""
        self.mapper = OccupancyGridMapper(spec)
        return [session.declare_subscriber(f"robot/{self.args.robot}/pose", self._on_pose),
                session.declare_subscriber(f"robot/{self.args.robot}/scan", self._on_scan)]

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
            self.client.upload_map(self.args.name, occupancy_grid=grid)
        except PlannerError as e:
            print(f"planner-mapper: upload failed: {e.code}: {e.message}", file=sys.stderr, flush=True)
            return False
        self.uploads += 1
        return True

    def save(self) -> None:
        if self.args.save:
            with self.lock:
                path = self.mapper.save(self.args.save, self.args.name)
            print(f"planner-mapper: saved {path}", flush=True)

    def run(self) -> None:
        last_save = time.monotonic()
        while not self.stop_event.wait(self.args.period):
            self.upload()
            if self.args.save and time.monotonic() - last_save >= self.args.save_every:
                self.save()
                last_save = time.monotonic()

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
    p.add_argument("--connect", action="append", metavar="ENDPOINT")
    p.add_argument("--zenoh-mode", default="client", choices=["peer", "client"])


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    run_node(MapperNode, args, "planner-mapper")


def run_node(node_class, args, prog: str) -> None:
    """Open the session, run the node's upload loop until SIGINT / SIGTERM, save, close."""
    import zenoh

    from planner_service.service.daemon import StopSignals
    from planner_service.service.zenoh_config import make_config

    signals = StopSignals()
    session = zenoh.open(make_config(mode=args.zenoh_mode, connect=args.connect or [], timestamping=bool(args.ros2)))
    node = node_class(session, args)
    thread = threading.Thread(target=node.run, name=prog, daemon=True)
    thread.start()
    print(f"{prog} ready: robot {args.robot!r} -> map {args.name!r} "
          f"({node.mapper.spec.width} x {node.mapper.spec.height} cells)", flush=True)
    try:
        signals.wait()
    finally:
        node.close()
        thread.join(5.0)
        node.save()
        session.close()
    print(f"{prog} stopped after {node.mapper.scans} scans and {node.uploads} uploads", flush=True)


if __name__ == "__main__":
    main()
