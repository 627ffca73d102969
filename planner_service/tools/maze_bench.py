"""``planner-service bench --mazes N``: car-like motion in tight mazes the planner has never seen.

Issue 19's tight mazes: random perfect mazes (one route between any two cells, depth-first
carving, seeded) of 0.5 m cells with 0.1 m walls, so 0.4 m corridors, where a 0.2 m turning
radius (the default) fits a U-turn only at a junction. Start in the top-left cell heading east,
goal in the bottom-right one. Each maze x planner x motion gets ``--runs`` seeded plans at
``--time-limit``, in this process. A maze that no planner solves with a motion is reported as
such (most likely no car-like path exists from that start heading) and not counted against the
planners. Per planner and motion: solved over the runs on mazes some planner solved, the first
path's time and the answer's, median and worst.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

from planner_service.planning.maps import FREE, OCCUPIED, OccupancyMap, map_from_cells
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import parse_plan_request
from planner_service.tools.progress import Progress

PLANNERS = ("informed_rrtstar", "informed_rrtstar_lattice", "RRTConnect")
CELL, WALL, RESOLUTION = 0.5, 0.1, 0.02  # [m]


def perfect_maze(cells: int, seed: int) -> tuple[OccupancyMap, list[float], list[float]]:
    """A ``cells`` x ``cells`` perfect maze (depth-first carving from the top-left cell), its start
    and its goal."""
    rng = np.random.default_rng(seed)
    step, wall = round(CELL / RESOLUTION), round(WALL / RESOLUTION)
    side = cells * step + wall
    grid = np.full((side, side), OCCUPIED, np.uint8)

    def open_between(a: tuple[int, int], b: tuple[int, int]) -> None:
        (r0, r1), (c0, c1) = sorted((a[0], b[0])), sorted((a[1], b[1]))
        grid[wall + r0 * step:(r1 + 1) * step, wall + c0 * step:(c1 + 1) * step] = FREE

    seen, stack = {(0, 0)}, [(0, 0)]
    open_between((0, 0), (0, 0))
    while stack:
        r, c = stack[-1]
        fresh = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                 if 0 <= r + dr < cells and 0 <= c + dc < cells and (r + dr, c + dc) not in seen]
        if not fresh:
            stack.pop()
            continue
        nxt = fresh[rng.integers(len(fresh))]
        open_between((r, c), nxt)
        seen.add(nxt)
        stack.append(nxt)
    occupancy = np.where(grid == FREE, 0, 100).astype(np.int8)
    name = f"maze{cells}x{cells}_seed{seed}"
    world = map_from_cells(grid, occupancy, RESOLUTION, (0.0, 0.0, 0.0), name, name)
    centre, top = WALL + (CELL - WALL) / 2, side * RESOLUTION
    return world, [centre, top - centre, 0.0], [top - centre, centre]


def one_plan(world: OccupancyMap, start, goal, planner: str, motion: str, time_limit: float, seed: int) -> dict:
    request = {"map": world.name, "start": start, "goal": goal, "planner": planner, "motion": motion,
               "time_limit": time_limit, "seed": seed}
    started = time.perf_counter()
    try:
        reply = plan(parse_plan_request(request), {world.name: world}).reply
    except PlanningError as e:
        return {"ok": False, "code": e.code.value, "answered": time.perf_counter() - started}
    return {"ok": True, "answered": time.perf_counter() - started, "first": reply.stats.first_solution_time,
            "length": reply.length}


def run_maze_bench(args) -> int:
    planners = args.planners.split(",") if args.planners else list(PLANNERS)
    motions = [m.strip() for m in (args.motions or "dubins,reeds_shepp").split(",")]
    if args.mazes < 1 or args.maze_cells < 2 or args.runs < 1:
        raise ValueError("bench --mazes: at least 1 maze of 2 x 2 cells and 1 run")
    world, start, goal = perfect_maze(args.maze_cells, args.first_seed)
    for _ in range(2):  # not timed: the first seeded plan runs here, the second starts the forkserver the rest use
        one_plan(world, start, goal, "RRTConnect", "holonomic", 0.05, 0)
    runs: dict[tuple[str, str, str], list[dict]] = {}
    progress, done = Progress("mazes: seeded plans", args.mazes * len(planners) * len(motions) * args.runs), 0
    for maze_seed in range(args.first_seed, args.first_seed + args.mazes):
        world, start, goal = perfect_maze(args.maze_cells, maze_seed)
        for planner in planners:
            for motion in motions:
                outcomes = runs.setdefault((world.name, planner, motion), [])
                for seed in range(args.runs):
                    outcomes.append(one_plan(world, start, goal, planner, motion, args.time_limit, seed))
                    done += 1
                    progress.update(done)
    progress.done()
    results = summarize(runs, planners, motions, args)
    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def summarize(runs: dict, planners: list[str], motions: list[str], args) -> dict:
    mazes = sorted({maze for maze, _, _ in runs})
    unsolved = {motion: [m for m in mazes if not any(o["ok"] for p in planners for o in runs[m, p, motion])]
                for motion in motions}
    rows = []
    for planner in planners:
        for motion in motions:
            counted = [o for m in mazes if m not in unsolved[motion] for o in runs[m, planner, motion]]
            solved = [o for o in counted if o["ok"]]
            firsts = [o["first"] for o in solved if o["first"] is not None]
            answers = [o["answered"] for o in counted]
            rows.append({"planner": planner, "motion": motion, "solved": len(solved), "runs": len(counted),
                         "per_maze": [sum(o["ok"] for o in runs[m, planner, motion]) for m in mazes],
                         "first_median_s": _round(statistics.median(firsts)) if firsts else None,
                         "first_worst_s": _round(max(firsts)) if firsts else None,
                         "answered_median_s": _round(statistics.median(answers)) if answers else None,
                         "answered_worst_s": _round(max(answers)) if answers else None})
    return {"mazes": mazes, "cells": args.maze_cells, "corridor_m": CELL - WALL, "runs": args.runs,
            "time_limit": args.time_limit, "unsolved_by_every_planner": unsolved, "rows": rows}


def _round(seconds: float) -> float:
    return round(seconds, 4)


def report(results: dict) -> str:
    lines = [f"{len(results['mazes'])} random perfect mazes of {results['cells']} x {results['cells']} cells, "
             f"{results['corridor_m']:.1f} m corridors; {results['runs']} seeded runs each at "
             f"{results['time_limit']:g} s"]
    for motion, mazes in results["unsolved_by_every_planner"].items():
        if mazes:
            lines.append(f"- {motion}: solved by no planner, not counted: {', '.join(mazes)}")
    lines += ["", "| planner | motion | solved | per maze | first path median / worst | answer median / worst |",
              "|---|---|---|---|---|---|"]
    for r in results["rows"]:
        lines.append(f"| {r['planner']} | {r['motion']} | {r['solved']}/{r['runs']} | {r['per_maze']} | "
                     f"{_ms(r['first_median_s'])} / {_ms(r['first_worst_s'])} | "
                     f"{_ms(r['answered_median_s'])} / {_ms(r['answered_worst_s'])} |")
    return "\n".join(lines)


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * 1e3:.0f} ms"
