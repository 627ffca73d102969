"""``planner-service bench --answers``: how soon the default answers, over zenoh, as a robot sees it.

Issue 19's answer-time targets are for the reply's round trip over zenoh. One service (one worker,
127.0.0.1) answers each solvable case of maps/suite.json with car-like motion, the default request
as a client sends it (converging, with the default clearance), and again with ``clearance``
``{"weight": 0}`` (the shortest path): first one request (the worker then builds what it keeps per
map and goal: the coarse grid, its Dijkstra from the goal), then ``--runs`` more, as a robot
replanning to the same goal sends them. The first request is reported on its own; the rest give
the median and the worst round trip, the length against the case's best known Dubins length (the
shortest path's target) and the path's smallest clearance. ``bench --suite`` measures the
shortest path in a fresh process per run instead (nothing kept), the cold case.

Replans (issue 19: a replan with a still-valid ``previous_path``, median <= 20 ms): from the
default's path, ``--runs`` requests as the controller sends them as it drives: from a pose
further along at each (a tenth of the way, two tenths, ...; every other one 1 cm beside the path
and 0.02 rad off), with the rest of the path as ``previous_path``, rounded as the controller
rounds it. The map is unchanged, so each should come back as the previous path
(``stopped: previous_path``); the table says how many did.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

from planner_service.protocol.requests import PREVIOUS_PATH_DECIMALS
from planner_service.service.client import PlannerClient
from planner_service.tools.processes import Processes
from planner_service.tools.service_bench import start_service
from planner_service.tools.suite import SHORTEST, load_cases, suite_file

MOTIONS = ("dubins", "reeds_shepp")
# The request's clearance settings per row: the defaults, and the shortest path.
SHORTEST_ROW = "weight 0"
SETTINGS = {"default": {}, SHORTEST_ROW: SHORTEST}
# Issue 19: the median round trip [s] per case; on the open maps the shortest path also at a length
# <= LENGTH_TARGET x the best known.
TARGETS = {"classic": 0.1, "forest": 0.1, "building": 0.1, "maze": 0.3, "maze_narrow": 0.3, "warehouse": 0.5}
LENGTH_TARGET = 1.05
WITH_LENGTH = {"classic", "forest", "building"}
REPLAN_TARGET = 0.02  # [s] the median replan with a still-valid previous_path


def run_answer_bench(args) -> int:
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    if args.runs < 1:
        raise ValueError("bench --answers: --runs must be at least 1")
    cases = [c for c in load_cases(suite_file(args.maps)) if c.solvable and c.name in TARGETS]
    if args.cases:
        asked = [name.strip() for name in args.cases.split(",")]
        unknown = sorted(set(asked) - {c.name for c in cases})
        if unknown:
            raise ValueError(f"bench --answers: no such solvable case {', '.join(unknown)} (known: "
                             f"{', '.join(c.name for c in cases)})")
        cases = [c for c in cases if c.name in asked]
    rows, replans = [], []
    with Processes() as group:
        _, connect = start_service(group, "--workers", "1")
        with PlannerClient(connect=[connect], timeout=30) as client:
            client.wait_for_service()
            for case in cases:
                for motion in MOTIONS:
                    for setting in SETTINGS:
                        rows.append(measure(client, case, motion, setting, args.runs))
                        say(f"  {case.name} {motion} clearance {setting}: "
                            f"{ms(rows[-1]['answer_median_s'])} at the median")
                    replans.append(measure_replans(client, case, motion, args.runs))
                    say(f"  {case.name} {motion} replans: {ms(replans[-1]['replan_median_s'])} at the median")
    results = {"runs": args.runs, "rows": rows, "replans": replans}
    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def measure(client, case, motion: str, setting: str, runs: int) -> dict:
    request = case.request(motion=motion, **SETTINGS[setting])
    reference = (case.dubins_reference or {}).get("length")
    times, ratios, smallest, converged = [], [], [], 0
    first = None
    for i in range(runs + 1):
        t0 = time.perf_counter()
        reply = client.plan(**request)
        elapsed = time.perf_counter() - t0
        if i == 0:
            first = elapsed
            continue
        times.append(elapsed)
        ratios.append(reply.length / reference)
        smallest.append(float(reply.waypoints.clearance.min()))
        converged += reply.stopped == "converged"
    return {"case": case.name, "motion": motion, "clearance": setting, "runs": runs,
            "first_request_s": round(first, 4),
            "answer_median_s": round(statistics.median(times), 4), "answer_worst_s": round(max(times), 4),
            "ratio_median": round(statistics.median(ratios), 4), "ratio_worst": round(max(ratios), 4),
            "smallest_clearance_median": round(statistics.median(smallest), 4),
            "smallest_clearance_worst": round(min(smallest), 4), "converged": converged}


def measure_replans(client, case, motion: str, runs: int) -> dict:
    """The replans of the module's docstring, along the default's path."""
    request = case.request(motion=motion)
    path = client.plan(**request).path.round(PREVIOUS_PATH_DECIMALS)  # as the controller sends it
    times, kept = [], 0
    for i in range(1, runs + 1):
        k = min(len(path) - 1, len(path) * i // (runs + 1))
        x, y, yaw = path[k]
        aside = 0.01 * (i % 2)  # [m] to the left, and twice that in radians
        start = [x - aside * math.sin(yaw), y + aside * math.cos(yaw), yaw + 2 * aside]
        t0 = time.perf_counter()
        reply = client.plan(**{**request, "start": start, "previous_path": path[k:].tolist()})
        times.append(time.perf_counter() - t0)
        kept += reply.stopped == "previous_path"
    return {"case": case.name, "motion": motion, "runs": runs, "path_poses": len(path),
            "replan_median_s": round(statistics.median(times), 4), "replan_worst_s": round(max(times), 4),
            "previous_path_kept": kept}


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.0f} ms"


def report(results: dict) -> str:
    lines = ["", f"The default over zenoh (one worker; after a first request, {results['runs']} more; "
                 "clearance: the defaults, or weight 0, the shortest path):", "",
             "| case | motion | clearance | first request | answer (median / worst) | ratio (median / worst) "
             "| smallest clearance (median / worst) | converged |", "|---|---|---|---|---|---|---|---|"]
    for r in results["rows"]:
        lines.append(f"| {r['case']} | {r['motion']} | {r['clearance']} | {ms(r['first_request_s'])} | "
                     f"{ms(r['answer_median_s'])} / {ms(r['answer_worst_s'])} | "
                     f"{r['ratio_median']:.3f} / {r['ratio_worst']:.3f} | "
                     f"{r['smallest_clearance_median']:.3f} / {r['smallest_clearance_worst']:.3f} m | "
                     f"{r['converged']}/{r['runs']} |")
    lines += ["", "Targets (issue 19, the median answer; on classic, forest and building the shortest path's also "
                  "at its length):"]
    for r in results["rows"]:
        target = TARGETS[r["case"]]
        judged = r["clearance"] == SHORTEST_ROW and r["case"] in WITH_LENGTH
        ok = r["answer_median_s"] <= target and (not judged or r["ratio_median"] <= LENGTH_TARGET)
        length = f" at {r['ratio_median']:.3f} x the best known (<= {LENGTH_TARGET})" if judged else ""
        lines.append(f"- {'met' if ok else 'MISSED'}: {r['case']}, {r['motion']}, clearance "
                     f"{r['clearance']}: {ms(r['answer_median_s'])}{length} (target <= {ms(target)})")
    if results.get("replans"):
        lines += replan_report(results["replans"])
    return "\n".join(lines)


def replan_report(replans: list[dict]) -> list[str]:
    lines = ["", "Replans with the rest of the default's path as previous_path, from poses along it, rounded as the "
                 "controller sends it (target: the median <= 20 ms):", "",
             "| case | motion | path's poses | replan (median / worst) | answered with the previous path |",
             "|---|---|---|---|---|"]
    for r in replans:
        verdict = "met" if r["replan_median_s"] <= REPLAN_TARGET else "MISSED"
        lines.append(f"| {r['case']} | {r['motion']} | {r['path_poses']} | {ms(r['replan_median_s'])} / "
                     f"{ms(r['replan_worst_s'])} ({verdict}) | {r['previous_path_kept']}/{r['runs']} |")
    return lines
