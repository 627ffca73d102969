"""``planner-service bench``: the classic exercise's table, measured here.

Each run is one seeded request (seeds first_seed .. first_seed + runs - 1) planned in a fresh
process, so runs are independent and reproducible. Times: for ``rrt`` the time to the first
solution; for optimising planners the budget they used (or, with --target-length, the time until
the path was that short: ``time_to_target``). Lengths are the planner's raw path (as the exercise
measured) and, unless --no-simplify, the simplified path too. Figures are medians and means.

``--baseline`` also runs every planner with OMPL's own motion validator calling the Python state
check at each point at the same spacing (the naive way), in the same run, and prints the ratios:
figures from one machine at one time, comparable with each other.
"""

from __future__ import annotations

import json
import math
import statistics
import time

import numpy as np

from planner_service.planning import seeding
from planner_service.planning.catalog import resolve_map
from planner_service.planning.checks import check_request
from planner_service.planning.pipeline import Planning, plan
from planner_service.planning.problem import Problem
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import parse_plan_request
from planner_service.tools.progress import Progress


class PerStateProblem(Problem):
    """Motions checked by OMPL itself, which calls the Python state check at every point (the
    naive way): the baseline our motion validator is measured against."""

    def check_motions(self) -> None:
        self.si.setStateValidityCheckingResolution(self.checker.spacing / self.si.getMaximumExtent())


class PerStatePlanning(Planning):
    problem_class = PerStateProblem


def one_run(request_dict: dict, occupancy_map, per_state_baseline: bool = False) -> dict:
    """One seeded plan, in a process that has not planned yet (``in_fresh_process``)."""
    request = parse_plan_request(request_dict)
    try:
        if per_state_baseline:
            check_request(request, occupancy_map)
            seeding.seed_this_process(request.seed)
            result = PerStatePlanning(request, occupancy_map).run()
        else:
            result = plan(request, {occupancy_map.name: occupancy_map})
    except PlanningError as e:
        return {"ok": False, "code": e.code.value}
    reply = result.reply
    return {"ok": True, "time": reply.planning_time, "raw_length": reply.stats.raw_length,
            "length": reply.length, "time_to_target": result.time_to_target,
            "checks": reply.stats.validity_checks, "iterations": reply.stats.iterations}


def summarize(planner: str, motion: str, request: dict, runs: list[dict]) -> dict:
    ok = [r for r in runs if r["ok"]]

    def stat(key, fn):
        values = [r[key] for r in ok if r.get(key) is not None]
        return round(fn(values), 6) if values else None

    row = {"planner": planner, "motion": motion, "time_limit": request["time_limit"], "runs": len(runs),
           "success": len(ok), "time_mean": stat("time", statistics.fmean),
           "time_median": stat("time", statistics.median),
           "length_mean": stat("raw_length", statistics.fmean),
           "length_median": stat("raw_length", statistics.median)}
    if request.get("simplify", True):
        row["simplified_length_median"] = stat("length", statistics.median)
    if request.get("target_length") is not None:
        reached = [r for r in ok if r["time_to_target"] is not None]
        row["target_length"] = request["target_length"]
        row["target_reached"] = len(reached)
        row["time_to_target"] = stat("time_to_target", statistics.median)
    row["checks_median"] = stat("checks", statistics.median)
    row["iterations_median"] = stat("iterations", statistics.median)
    return row


def baseline_ratios(rows: list[dict]) -> list[str]:
    """One line per planner run both ways: how the arc validator compares with per-state checks."""
    lines = []
    by_key = {(r["planner"], r["motion"]): r for r in rows}
    for (planner, motion), ours in by_key.items():
        base = by_key.get((f"{planner} (per-state)", motion))
        if base is None or not ours["time_median"] or not base["time_median"]:
            continue
        if ours["time_median"] < 0.9 * ours["time_limit"]:  # stopped early: compare times
            lines.append(f"- {planner}, {motion}: {base['time_median'] / ours['time_median']:.2f}x faster than "
                         "per-state checks (median time, same run)")
        elif ours.get("iterations_median") and base.get("iterations_median"):
            lines.append(f"- {planner}, {motion}: {ours['iterations_median'] / base['iterations_median']:.2f}x the "
                         f"iterations of per-state checks in the same budget; median length "
                         f"{ours['length_median']:.3f} m against {base['length_median']:.3f} m")
    return (["", "Against the naive per-state validity callback:"] + lines) if lines else []


def markdown_table(rows: list[dict]) -> str:
    cols = [("planner", "planner"), ("motion", "motion"), ("success", "success"),
            ("time_mean", "time mean [s]"), ("time_median", "time median [s]"),
            ("length_mean", "length mean [m]"), ("length_median", "length median [m]")]
    if any("simplified_length_median" in r for r in rows):
        cols.append(("simplified_length_median", "simplified median [m]"))
    if any("time_to_target" in r for r in rows):
        cols.append(("time_to_target", "time to target median [s]"))
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for key, _ in cols:
            v = r.get(key)
            if key == "success":
                v = f"{r['success']}/{r['runs']}"
            elif isinstance(v, float):
                v = f"{v:.4f}" if "time" in key else f"{v:.3f}"
            cells.append("-" if v is None else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def validator_throughput(occupancy_map, request_dict: dict, motions: int = 3000, seed: int = 0) -> dict:
    """Point checks per second inside the motion validator, on random motions over the map."""
    from ompl import geometric as og

    from planner_service.planning.motion import make_motion_model
    from planner_service.planning.validity import ArcMotionValidator, ValidityChecker

    request = parse_plan_request(request_dict)
    field = occupancy_map.clearance(request.unknown_is_free)
    model = make_motion_model(request.motion, request.turning_radius, field.free_bounds)
    ss = og.SimpleSetup(model.space)
    checker = ValidityChecker(field, request.robot_radius, model, occupancy_map.resolution)
    validator = ArcMotionValidator(ss.getSpaceInformation(), checker)
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = field.free_bounds
    starts = []
    while len(starts) < motions:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if checker.pose_valid(x, y):
            starts.append(model.state(x, y, rng.uniform(-np.pi, np.pi)))
    pairs = []
    for s in starts:  # motions of up to 1 m, the length planners here extend by
        angle, d = rng.uniform(-np.pi, np.pi), rng.uniform(0.05, 1.0)
        x, y = model.xy(s)
        pairs.append((s, model.state(x + d * np.cos(angle), y + d * np.sin(angle), rng.uniform(-np.pi, np.pi))))
    t0 = time.perf_counter()
    valid = sum(validator.motion_valid(a, b) for a, b in pairs)
    elapsed = time.perf_counter() - t0
    # What a walk at the fixed spacing would have checked: the skip-ahead's saving.
    dense = sum(math.ceil(model.length(a, b) / checker.spacing) + 1 for a, b in pairs)
    return {"motion": model.name, "motions": motions, "valid": valid, "point_checks": validator.point_checks,
            "seconds": round(elapsed, 4), "checks_per_second": round(validator.point_checks / elapsed),
            "fixed_spacing_points_per_second": round(dense / elapsed),
            "us_per_motion": round(elapsed / motions * 1e6, 2)}


def report(saved: dict) -> str:
    """The tables of a run, from what it saves (``--json``)."""
    lines = [f"\n{saved['map']}: start {tuple(saved['start'])}, goal {tuple(saved['goal'])}, {saved['runs']} runs, "
             f"time limit {saved['time_limit']} s, robot radius {saved['robot_radius']} m\n",
             markdown_table(saved["results"]), *baseline_ratios(saved["results"])]
    for t in saved["validator"]:
        lines.append(f"\nmotion validator ({t['motion']}): {t['us_per_motion']:.1f} us per motion, "
                     f"{t['checks_per_second'] / 1e6:.2f} M point checks/s; a fixed-spacing walk would need "
                     f"{t['fixed_spacing_points_per_second'] / 1e6:.1f} M points/s for the same speed "
                     f"({t['motions']} random motions up to 1 m, {t['valid']} valid)")
    return "\n".join(lines)


def run_bench(args) -> int:
    from planner_service.tools.request_flags import request_from_args

    occupancy_map = resolve_map(args.map, args.maps)
    occupancy_map.clearance(args.unknown_is_free)  # built once, handed to every run
    rows, throughput = [], []
    motions = [m.strip() for m in args.motion.split(",") if m.strip()]
    planners = [p.strip() for p in (args.planners or "rrt,rrtstar,informed_rrtstar").split(",") if p.strip()]
    for motion in motions:
        for planner in planners:
            request = request_from_args(args, occupancy_map.name, planner=planner, motion=motion)
            parse_plan_request(request)  # a bad flag fails here, once
            for baseline in (False, True) if args.baseline else (False,):
                label = f"{planner} (per-state)" if baseline else planner
                runs = []
                progress = Progress(f"{label} {motion}", args.runs)
                for i in range(args.runs):
                    seeded = dict(request, seed=args.first_seed + i)
                    runs.append(seeding.in_fresh_process(one_run, seeded, occupancy_map, baseline))
                    progress.update(i + 1, ok=sum(r["ok"] for r in runs))
                progress.done()
                rows.append(summarize(label, motion, request, runs))
        if args.validator_bench:
            throughput.append(validator_throughput(occupancy_map, request_from_args(args, occupancy_map.name,
                                                                                    motion=motion)))
    saved = {"map": occupancy_map.name, "start": list(args.start), "goal": list(args.goal), "runs": args.runs,
             "time_limit": args.time_limit, "robot_radius": args.robot_radius, "results": rows,
             "validator": throughput}
    print(report(saved))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(saved, f, indent=2)
    return 0
