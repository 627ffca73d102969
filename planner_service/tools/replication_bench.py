"""The replication part of ``planner-service bench --service``: one map on every instance.

Three instances (``--workers 1``, each with its own ``--store``) behind a router:

1. an upload, then plans on that map: the first plan on each instance (asked of it directly),
   then ``runs`` plans through the client library's load sharing; how many succeed;
2. a fourth instance joins: from its liveliness token to a successful plan on every current map
   on it, and how long its catch-up with the others took (its log);
3. every instance SIGKILLed right after an upload, then restarted on the same stores: is the map
   back, with the same hash and version, on each;
4. uploads of a 2000 x 2000 map (the warehouse, as YAML + PNG and as an OccupancyGrid) until
   every instance serves it (the client library's wait): the time, median and worst.
"""

from __future__ import annotations

import json
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

from planner_service.planning.catalog import default_maps_dir
from planner_service.planning.maps import load_map, occupancy_grid
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, Processes, endpoint, free_port

DOOR_PLAN = {"start": [1.0, 1.5, 0.0], "goal": [5.0, 1.5], "planner": "rrt", "motion": "holonomic"}


def serve(connect: str, store: Path) -> Process:
    return Process("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--store", str(store),
                   "--log-level", "info")


def instance_of(process: Process) -> str:
    line = next(line for line in process.lines if "planner-service ready" in line)
    return line.split("instance ", 1)[1].split(",", 1)[0]


def boxed_door(column: int) -> dict:
    door = load_map(Path(default_maps_dir()) / "door.yaml")
    occupancy = door.occupancy.copy()
    occupancy[10:14, column:column + 3] = 100
    return occupancy_grid(occupancy, door.resolution, door.origin)


def plans_ok(session: zenoh.Session, instance: str, names: list[str]) -> list[bool]:
    """A plan on each map, asked of one instance directly: whether each succeeded."""
    ok = []
    for name in names:
        body = json.dumps({"map": name, **DOOR_PLAN}).encode()
        replies = list(session.get(f"planner/instances/{instance}/plan", payload=body, timeout=20))
        ok.append(bool(replies) and replies[0].ok is not None)
    return ok


def run_replication_bench(runs: int, say, big_map_side: int = 2000) -> dict:
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp, Processes() as group:
        stores = [Path(tmp) / f"store{i}" for i in range(4)]
        connect = endpoint(free_port())
        group.start("router", "--listen", connect)
        instances = [group.add(serve(connect, s)) for s in stores[:3]]
        ids = [instance_of(p) for p in instances]
        with PlannerClient(connect=[connect], timeout=30) as client, \
                zenoh.open(make_config(mode="client", connect=[connect])) as session:
            client.wait_for_service(3)
            say("  replication: upload, then plans on every instance ...")
            client.upload_map("bench_shared", occupancy_grid=boxed_door(40))
            first = [plans_ok(session, i, ["bench_shared"])[0] for i in ids]
            shared = []
            for _ in range(runs):
                try:
                    shared.append(client.plan("bench_shared", DOOR_PLAN["start"], DOOR_PLAN["goal"],
                                              planner="rrt", motion="holonomic").status == "exact")
                except PlannerError:
                    shared.append(False)
            results["after_upload"] = {"first_plan_ok": sum(first), "instances": len(ids), "plans_ok": sum(shared),
                                       "plans": len(shared)}

            say("  replication: a late joiner ...")
            client.upload_map("bench_second", occupancy_grid=boxed_door(60))
            started = time.monotonic()
            late = group.add(serve(connect, stores[3]))
            client.wait_for_service(4)
            joined = time.monotonic()
            served = plans_ok(session, instance_of(late), ["bench_shared", "bench_second"])
            ready = time.monotonic()
            results["late_joiner"] = {"maps_ok": sum(served), "maps": len(served),
                                      "join_to_served_s": round(ready - joined, 3),
                                      "start_to_ready_s": round(joined - started, 3),
                                      "catch_up_s": _catch_up_time(late)}

            say("  replication: every instance SIGKILLed after an upload, restarted on its store ...")
            info = client.upload_map("bench_kept", occupancy_grid=boxed_door(80))
        for p in [*instances, late]:
            p.proc.send_signal(signal.SIGKILL)
            group.stop(p)
        instances = [group.add(serve(connect, s)) for s in stores]
        with PlannerClient(connect=[connect], timeout=30) as client:
            client.wait_for_service(4)
            back = [client.map_info("bench_kept", instance_of(p)) for p in instances]
            results["restart"] = {"instances": len(back),
                                  "identical": sum((b.version, b.hash) == (info.version, info.hash) for b in back)}
            say(f"  replication: {big_map_side} x {big_map_side} uploads until every instance serves them ...")
            results["big_map"] = big_map_uploads(client, len(instances), repeats=3 if runs >= 20 else 1,
                                                 side=big_map_side)
    return results


def _catch_up_time(process: Process) -> float | None:
    line = next((line for line in process.lines if "caught up with the live instances in" in line), None)
    return float(line.split(" in ", 1)[1].split(" s", 1)[0]) if line else None


def big_map_uploads(client: PlannerClient, instances: int, repeats: int = 3, side: int = 2000) -> dict:
    """Uploads of the warehouse (2000 x 2000) or, for a quick run, of its top-left corner of
    ``side`` x ``side`` cells, as YAML + image and as an OccupancyGrid."""
    with tempfile.TemporaryDirectory(prefix="bench-corner-") as corner:
        warehouse = Path(default_maps_dir()) / "warehouse.yaml"
        if side < 2000:
            import cv2

            image = cv2.imread(str(warehouse.with_name("warehouse.png")), cv2.IMREAD_GRAYSCALE)
            cv2.imwrite(str(Path(corner) / "corner.png"), image[:side, :side])
            resolution = load_map(warehouse).resolution
            warehouse = Path(corner) / "corner.yaml"
            warehouse.write_text(f"image: corner.png\nresolution: {resolution}\norigin: [0, 0, 0]\n")
        return _uploads(client, warehouse, instances, repeats)


def _uploads(client: PlannerClient, map_yaml: Path, instances: int, repeats: int) -> dict:
    world = load_map(map_yaml)
    grid = occupancy_grid(world.occupancy, world.resolution, world.origin)
    out = {}
    for form, upload in (("yaml_png", lambda name: client.upload_map(name, map_yaml, wait=30)),
                         ("occupancy_grid", lambda name: client.upload_map(name, occupancy_grid=grid, wait=30))):
        times = []
        for i in range(repeats):
            t0 = time.perf_counter()
            upload(f"big_{form}_{i}")
            times.append(time.perf_counter() - t0)
        out[form] = {"median_s": round(float(np.median(times)), 3), "worst_s": round(max(times), 3),
                     "instances": instances, "cells": world.width * world.height}
    return out


def _side(big: dict) -> str:
    side = round(big["yaml_png"]["cells"] ** 0.5)
    return f"{side} x {side}"


def report(r: dict) -> list[str]:
    a, late, restart, big = r["after_upload"], r["late_joiner"], r["restart"], r["big_map"]
    catch_up = f", catch-up {late['catch_up_s']:.3f} s" if late["catch_up_s"] is not None else ""
    return [
        f"| after an upload: first plan on each of {a['instances']} instances / plans through the client | "
        f"{a['first_plan_ok']}/{a['instances']} / {a['plans_ok']}/{a['plans']} | 100% |",
        f"| a late joiner: token to a plan on every current map ({late['maps']}) | "
        f"{late['join_to_served_s']:.3f} s, {late['maps_ok']}/{late['maps']} ok (start to ready "
        f"{late['start_to_ready_s']:.2f} s{catch_up}) | <= 1 s |",
        f"| every instance SIGKILLed after an upload, restarted on its store: same hash and version | "
        f"{restart['identical']}/{restart['instances']} | all |",
        f"| a {_side(big)} upload on every one of {big['yaml_png']['instances']} instances, YAML + PNG: "
        "median / worst | "
        f"{big['yaml_png']['median_s']:.2f} / {big['yaml_png']['worst_s']:.2f} s | <= 3 s |",
        f"| the same as an OccupancyGrid ({big['occupancy_grid']['cells'] / 1e6:.1f} M values of JSON): "
        "median / worst | "
        f"{big['occupancy_grid']['median_s']:.2f} / {big['occupancy_grid']['worst_s']:.2f} s | <= 3 s |",
    ]


if __name__ == "__main__":  # a quick run on its own
    print(json.dumps(run_replication_bench(int(sys.argv[1]) if len(sys.argv) > 1 else 12,
                                           lambda t: print(t, file=sys.stderr)), indent=2))
