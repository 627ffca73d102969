"""``planner-service bench --mapping``: the costs of mapping as you go, measured here (it runs as
``python -m clients.mapping_bench``: the code it measures is the robot side's).

1. Per 360-beam scan: ray casting on turtlebot3_world and the log-odds update of a 400 x 400 grid,
   at poses along the classic query's diagonal (medians and p99); the map those scans make,
   scored against the true map.
2. Uploading a 400 x 400 OccupancyGrid and planning on it, against planning on a preloaded map:
   the same world (turtlebot3_world, padded to 400 x 400) and the same ``rrt`` request, so the
   difference is what the upload costs (transfer, parsing, the clearance field).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from planner_service.planning.catalog import resolve_map
from planner_service.planning.maps import map_from_occupancy_grid, occupancy_grid
from planner_service.protocol.limits import MAX_UPLOADS_PER_SECOND
from planner_service.service.client import PlannerClient
from planner_service.tools.map_agreement import map_agreement
from planner_service.tools.processes import Processes, endpoint, free_port

from .lidar import Lidar
from .mapping import GridSpec, OccupancyGridMapper

REQUEST = {"start": [-1.5, -1.5, 0.0], "goal": [1.5, 1.5], "planner": "rrt", "motion": "holonomic"}


def padded_grid(occupancy_map, size: int = 400) -> dict:
    """The map as an OccupancyGrid of size x size cells, unknown around it."""
    pad = (size - occupancy_map.width) // 2
    occ = np.full((size, size), -1, np.int8)
    occ[pad:pad + occupancy_map.height, pad:pad + occupancy_map.width] = occupancy_map.occupancy
    res = occupancy_map.resolution
    return occupancy_grid(occ, res, (occupancy_map.origin[0] - pad * res, occupancy_map.origin[1] - pad * res))


def scan_costs(runs: int) -> dict:
    truth = resolve_map("turtlebot3_world")
    lidar = Lidar(truth.obstacles(), truth.resolution, truth.origin[:2])
    mapper = OccupancyGridMapper(GridSpec(400, 400, 0.05, (-10.0, -10.0)))
    cast, update = [], []
    for t in np.linspace(0.0, 1.0, runs):
        x, y = -1.5 + 3.0 * t, -1.5 + 3.0 * t + 0.3 * np.sin(6 * t)  # between the pillars, roughly
        t0 = time.perf_counter()
        scan = lidar.scan(float(x), float(y), 0.8, 0.0)
        t1 = time.perf_counter()
        mapper.update(scan, (float(x), float(y), 0.8))
        t2 = time.perf_counter()
        cast.append((t1 - t0) * 1e3)
        update.append((t2 - t1) * 1e3)
    total = np.add(cast, update)
    built = map_agreement(map_from_occupancy_grid(mapper.occupancy_grid(), "built"), truth)
    return {"scans": runs, "map": built.as_dict(), "cast_median_ms": round(float(np.median(cast)), 3),
            "update_median_ms": round(float(np.median(update)), 3),
            "total_median_ms": round(float(np.median(total)), 3),
            "total_p99_ms": round(float(np.percentile(total, 99)), 3)}


UPLOAD_PACE = 1.0 / (MAX_UPLOADS_PER_SECOND - 1)  # [s] between uploads of the one map name


def upload_costs(runs: int) -> dict:
    grid = padded_grid(resolve_map("turtlebot3_world"))
    preloaded, uploaded, upload_only = [], [], []
    with Processes() as group:
        connect = endpoint(free_port())
        group.start("serve", "--listen", connect, "--workers", "1", "--log-level", "warning")
        with PlannerClient(connect=[connect], timeout=30) as client:
            client.wait_for_service()
            for _ in range(5):
                client.plan("turtlebot3_world", **REQUEST)
            for _ in range(runs):
                time.sleep(UPLOAD_PACE)  # under the service's upload rate (admission.py), not a measurement
                t0 = time.perf_counter()
                client.plan("turtlebot3_world", **REQUEST)
                t1 = time.perf_counter()
                client.upload_map("uploaded", occupancy_grid=grid)
                t2 = time.perf_counter()
                client.plan("uploaded", **REQUEST)
                t3 = time.perf_counter()
                preloaded.append((t1 - t0) * 1e3)
                upload_only.append((t2 - t1) * 1e3)
                uploaded.append((t3 - t1) * 1e3)
    return {"runs": runs, "plan_preloaded_median_ms": round(float(np.median(preloaded)), 2),
            "upload_median_ms": round(float(np.median(upload_only)), 2),
            "upload_and_plan_median_ms": round(float(np.median(uploaded)), 2),
            "extra_median_ms": round(float(np.median(uploaded) - np.median(preloaded)), 2)}


def report(results: dict) -> str:
    scans, uploads, m = results["scans"], results["uploads"], results["scans"]["map"]
    return "\n".join([
        "", "| measure | value | target |", "|---|---|---|",
        f"| ray casting, 360 beams (median) | {scans['cast_median_ms']:.2f} ms | |",
        f"| log-odds update, 400 x 400 grid (median) | {scans['update_median_ms']:.2f} ms | |",
        f"| both, per scan: median / p99 | {scans['total_median_ms']:.2f} / {scans['total_p99_ms']:.2f} ms | 5 ms |",
        f"| map from those scans: occupied precision / recall of the surfaces seen | "
        f"{m['occupied_precision']:.1%} / {m['occupied_recall']:.1%} | |",
        f"| map from those scans: free cells the true map calls free | {m['free_agreement']:.1%} of "
        f"{m['free_cells']} | 95% |",
        f"| plan on the preloaded map (median round trip) | {uploads['plan_preloaded_median_ms']:.1f} ms | |",
        f"| upload of a 400 x 400 grid (median round trip) | {uploads['upload_median_ms']:.1f} ms | |",
        f"| upload + plan on it (median) | {uploads['upload_and_plan_median_ms']:.1f} ms | |",
        f"| extra over the preloaded map | {uploads['extra_median_ms']:.1f} ms | 50 ms |"])


def run_mapping_bench(args) -> int:
    print("  ray casting and grid updates ...", file=sys.stderr, flush=True)
    scans = scan_costs(max(args.runs, 50))
    print("  uploads ...", file=sys.stderr, flush=True)
    uploads = upload_costs(min(args.runs, 40))
    print(report({"scans": scans, "uploads": uploads}))
    if args.json:
        Path(args.json).write_text(json.dumps({"scans": scans, "uploads": uploads}, indent=2))
    return 0


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="planner-service bench --mapping", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=40)
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    raise SystemExit(run_mapping_bench(p.parse_args(argv)))


if __name__ == "__main__":
    main()
