"""``planner-service bench --suite --clearance M``: what a preferred clearance keeps and costs.

For each solvable case of maps/suite.json and each motion, ``--runs`` plans of the default request
with ``clearance: {"preferred": M}`` and as many of the shortest path (``weight`` 0), alternated,
in this process (``--time-limit`` each, converging as a client's do). Per row: how many were
solved, the margin kept (how many fell back to none), the smallest clearance of the path (the
reply's exact waypoint clearances; worst run), the length against the case's reference
(tools/suite.py: any-angle for holonomic motion, the best known Dubins length) with and without
clearance, and the answer times. Issue 19's clearance target: smallest clearance >= 0.9 x
min(preferred, the widest route's room), length <= 1.10 x the reference.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from planner_service.planning.catalog import resolve_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import parse_plan_request
from planner_service.tools.progress import Progress
from planner_service.tools.suite import SHORTEST, load_cases, references, suite_file, suite_motions


def one_plan(case, occupancy_map, request: dict) -> dict:
    started = time.perf_counter()
    try:
        reply = plan(parse_plan_request(case.request(**request)), {occupancy_map.name: occupancy_map}).reply
    except PlanningError as e:
        return {"ok": False, "code": e.code.value, "answered": time.perf_counter() - started}
    return {"ok": True, "answered": time.perf_counter() - started, "length": reply.length,
            "smallest_clearance": float(reply.waypoints.clearance.min()), "margin": reply.clearance_margin}


def row(case, motion: str, reference: float | None, with_clearance: list, without: list) -> dict:
    kept, plain = [r for r in with_clearance if r["ok"]], [r for r in without if r["ok"]]

    def ratio(runs, pick):
        return round(pick(r["length"] for r in runs) / reference, 3) if runs and reference else None

    return {"case": case.name, "motion": motion, "reference": reference,
            "solved": len(kept), "runs": len(with_clearance), "solved_without": len(plain),
            "margin_median": round(statistics.median(r["margin"] for r in kept), 4) if kept else None,
            "fell_back": sum(1 for r in kept if r["margin"] == 0.0),
            "smallest_clearance_worst": round(min(r["smallest_clearance"] for r in kept), 4) if kept else None,
            "smallest_clearance_without_median":
                round(statistics.median(r["smallest_clearance"] for r in plain), 4) if plain else None,
            "length_ratio_median": ratio(kept, statistics.median), "length_ratio_worst": ratio(kept, max),
            "length_ratio_without_median": ratio(plain, statistics.median),
            "answered_median_s": round(statistics.median(r["answered"] for r in kept), 3) if kept else None,
            "answered_without_median_s": round(statistics.median(r["answered"] for r in plain), 3) if plain else None}


def run_clearance_bench(args) -> int:
    cases = [c for c in load_cases(suite_file(args.maps)) if c.solvable]
    if args.cases:
        cases = [c for c in cases if c.name in set(args.cases.split(","))]
    motions = suite_motions(args)
    common = {"time_limit": args.time_limit}
    rows = []
    progress, done = Progress("clearance: plans with and without", len(cases) * len(motions) * args.runs), 0
    for case in cases:
        occupancy_map = resolve_map(case.map, args.maps)
        refs = references(case, occupancy_map, common)
        for motion in motions:
            with_clearance, without = [], []
            for _ in range(args.runs):  # alternated: the machine's drift falls on both alike
                with_clearance.append(one_plan(case, occupancy_map, {**common, "motion": motion,
                                                                     "clearance": {"preferred": args.clearance}}))
                without.append(one_plan(case, occupancy_map, {**common, "motion": motion, **SHORTEST}))
                done += 1
                progress.update(done)
            reference = refs["dubins"] if motion == "dubins" else refs["holonomic"]
            rows.append(row(case, motion, reference, with_clearance, without))
    progress.done()
    results = {"preferred": args.clearance, "time_limit": args.time_limit, "runs": args.runs, "rows": rows}
    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def report(results: dict) -> str:
    lines = [f"clearance.preferred {results['preferred']} m, {results['runs']} runs per row and as many of the "
             f"shortest path (without: weight 0), time limit {results['time_limit']} s; lengths against the case's "
             "reference",
             "", "| case | motion | solved | margin (fell back) | smallest clearance, worst (without, median) | "
                 "length ratio median / worst (without) | answered median s (without) |",
             "|---|---|---|---|---|---|---|"]
    for r in results["rows"]:
        lines.append(f"| {r['case']} | {r['motion']} | {r['solved']}/{r['runs']} | {r['margin_median']} "
                     f"({r['fell_back']}) | {r['smallest_clearance_worst']} ({r['smallest_clearance_without_median']}) "
                     f"| {r['length_ratio_median']} / {r['length_ratio_worst']} ({r['length_ratio_without_median']}) "
                     f"| {r['answered_median_s']} ({r['answered_without_median_s']}) |")
    return "\n".join(lines)
