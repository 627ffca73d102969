"""``planner-service bench --suite``: every case x motion x planner, seeded runs, one table.

The cases are data (``maps/suite.json``): a map, a start and a goal, and whether a path exists.
Each run is one seeded request planned in a fresh process (as ``bench`` does), with the best raw
length recorded over time. Per row: success, time to the first solution (median and worst),
length of the returned path at the time limit (median and worst) and its ratio to the case's
reference: for holonomic motion the any-angle reference (tools/reference_paths.py), for Dubins
motion the best known Dubins length (data, with how it was found). An unsolvable case checks that
the default answers ``no_solution`` within the time limit plus 0.2 s and says the goal is cut off.

``--plot DIR`` draws per case the median length against time for each planner (as OMPL's Planner
Arena does) and the map with one path per planner. ``--report F.json`` prints the markdown
tables of a saved run (the README's tables come from there).
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner_service.planning import seeding
from planner_service.planning.catalog import default_maps_dir, resolve_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import DEFAULT_PLANNER, parse_plan_request
from planner_service.tools.progress import Progress
from planner_service.tools.reference_paths import holonomic_reference

DEFAULT = DEFAULT_PLANNER  # what a request without "planner" gets
PLANNERS = (DEFAULT, "rrt", "rrtstar", "informed_rrtstar_unguided", "RRTConnect")
ABLATION = ("informed_rrtstar_corridor", "informed_rrtstar_connect")
MOTIONS = ("dubins", "holonomic")
CUT_OFF_SLACK = 0.2  # an unsolvable query must be answered within the time limit plus this
CURVE_POINTS = 60  # times at which the length-against-time curve is sampled
# The suite measures lengths against the shortest known: its requests ask for no clearance.
SHORTEST = {"clearance": {"weight": 0}}


@dataclass(frozen=True)
class Case:
    name: str
    map: str
    start: list
    goal: list
    solvable: bool
    about: str = ""
    dubins_reference: dict | None = None

    def request(self, **fields) -> dict:
        return {"map": self.map, "start": self.start, "goal": self.goal, **fields}


def suite_motions(args) -> list[str]:
    """``--motions``, or the suite's own: a car and a robot that turns in place."""
    return [m.strip() for m in (args.motions or "dubins,holonomic").split(",")]


def suite_file(maps_dir=None) -> Path:
    return Path(maps_dir or default_maps_dir()) / "suite.json"


def load_cases(path: Path) -> list[Case]:
    data = json.loads(path.read_text())
    return [Case(**case) for case in data["cases"]]


def one_run(request_dict: dict, occupancy_map, keep_path: bool) -> dict:
    """One seeded plan in a fresh process: what the suite keeps of it."""
    started = time.perf_counter()
    try:
        result = plan(parse_plan_request(request_dict), {occupancy_map.name: occupancy_map}, trace=True)
    except PlanningError as e:
        return {"ok": False, "code": e.code.value, "message": e.message,
                "elapsed": round(time.perf_counter() - started, 4)}
    reply = result.reply
    stats = reply.stats
    first = stats.first_solution_time
    if first is None:
        first = result.cost_trace[0][0] if result.cost_trace else reply.planning_time
    run = {"ok": True, "first": round(first, 5), "length": reply.length, "raw_length": stats.raw_length,
           "answered": round(time.perf_counter() - started, 4), "stopped": reply.stopped,
           "trace": [[round(t, 4), round(c, 4)] for t, c in (result.cost_trace or [])]}
    if keep_path:
        run["path"] = [[round(x, 3), round(y, 3)] for x, y, _ in reply.path.tolist()]
    return run


def summarize(case: Case, motion: str, planner: str, runs: list[dict], reference: float | None) -> dict:
    ok = [r for r in runs if r["ok"]]

    def med(key):
        return round(statistics.median(r[key] for r in ok), 5) if ok else None

    def worst(key):
        return round(max(r[key] for r in ok), 5) if ok else None

    row = {"case": case.name, "motion": motion, "planner": planner, "runs": len(runs), "success": len(ok),
           "first_median": med("first"), "first_worst": worst("first"),
           "length_median": med("length"), "length_worst": worst("length"), "reference": reference}
    if reference and ok:
        row["ratio_median"] = round(row["length_median"] / reference, 4)
        row["ratio_worst"] = round(row["length_worst"] / reference, 4)
    if ok and "answered" in ok[0]:
        row["answered_median"], row["answered_worst"] = med("answered"), worst("answered")
        row["converged"] = sum(r.get("stopped") == "converged" for r in ok)
    return row


def references(case: Case, occupancy_map, request: dict) -> dict:
    """The case's reference lengths: computed (holonomic) and recorded (Dubins)."""
    req = parse_plan_request(case.request(**request))
    field = occupancy_map.clearance(req.unknown_is_free)
    found = holonomic_reference(field, req.robot_radius, case.start[:2], case.goal[:2])
    out = {"holonomic": None, "holonomic_grid": None, "dubins": None}
    if found is not None:
        # The goal is a disc of goal_tolerance: the reference ends where its last segment enters it.
        last = float(np.linalg.norm(found.path[-1] - found.path[-2]))
        out["holonomic"] = round(found.length - min(req.goal_tolerance, last), 4)
        out["holonomic_grid"] = round(found.grid_length, 4)
    if case.dubins_reference:
        out["dubins"] = case.dubins_reference["length"]
    return out


def run_suite(args) -> int:
    if args.report:
        print(report(json.loads(Path(args.report).read_text())))
        return 0
    cases = load_cases(suite_file(args.maps))
    if args.cases:
        wanted = set(args.cases.split(","))
        cases = [c for c in cases if c.name in wanted]
    if args.update_references:
        return update_references(cases, args)
    planners = [p.strip() for p in args.planners.split(",")] if args.planners else \
        list(PLANNERS) + (list(ABLATION) if args.ablation else [])
    motions = suite_motions(args)
    # The planners' rows run to the time limit (what each reaches in it); the default runs once
    # more as a client sends it, stopping when its cost has converged (PROTOCOL.md, "converge").
    common = {"time_limit": args.time_limit, "converge": False, **SHORTEST}
    results = {"time_limit": args.time_limit, "runs": args.runs, "first_seed": args.first_seed, "cases": []}
    for case in cases:
        occupancy_map = resolve_map(case.map, args.maps)
        occupancy_map.clearance(False)  # built once, handed to every run
        refs = references(case, occupancy_map, common)
        print(f"{case.name}: {case.about}; references: holonomic {refs['holonomic']} m (16-connected grid "
              f"{refs['holonomic_grid']} m), Dubins {refs['dubins']} m", flush=True)
        entry = {"name": case.name, "map": case.map, "start": case.start, "goal": case.goal,
                 "solvable": case.solvable, "references": refs, "rows": [], "runs": {}}
        for motion in motions:
            for planner in (planners if case.solvable else [DEFAULT]):
                request = case.request(motion=motion, **common)
                if planner != DEFAULT:
                    request["planner"] = planner
                runs = run_many(f"{case.name} {motion} {planner}", request, occupancy_map, args)
                reference = refs["holonomic" if motion == "holonomic" else "dubins"]
                row = summarize(case, motion, planner, runs, reference) if case.solvable else \
                    cut_off_row(case, motion, runs, args.time_limit)
                entry["rows"].append(row)
                entry["runs"][f"{motion}/{planner}"] = runs
                if planner == DEFAULT and case.solvable:
                    converging = run_many(f"{case.name} {motion} {planner}, converging", {**request, "converge": True},
                                          occupancy_map, args)
                    entry["rows"].append(summarize(case, motion, CONVERGING, converging, reference))
        results["cases"].append(entry)
    print()
    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results))
        print(f"\nwrote {args.json}")
    if args.plot:
        from planner_service.tools.suite_plots import plot_suite

        for path in plot_suite(results, args.plot, args.maps):
            print(f"wrote {path}")
    return 0


REFERENCE_PLANNERS = (DEFAULT, "informed_rrtstar_unguided")
CONVERGING = f"{DEFAULT}, converging"  # the default as a client sends it (not a planner name)
ANSWER_TARGETS = {"maze": 0.3, "maze_narrow": 0.3, "warehouse": 0.5}  # issue 19's; 0.1 s for the others


def update_references(cases: list[Case], args) -> int:
    """Long Dubins runs per solvable case; the shortest path found becomes its reference (kept
    when an earlier reference is shorter), written into suite.json with how it was found."""
    path = suite_file(args.maps)
    data = json.loads(path.read_text())
    by_name = {c["name"]: c for c in data["cases"]}
    seeds = f"seeds {args.first_seed}-{args.first_seed + args.runs - 1}"
    for case in (c for c in cases if c.solvable):
        occupancy_map = resolve_map(case.map, args.maps)
        occupancy_map.clearance(False)
        best = None
        for planner in REFERENCE_PLANNERS:
            request = case.request(motion="dubins", planner=planner, time_limit=args.time_limit, **SHORTEST)
            for run in run_many(f"{case.name} dubins {planner} {args.time_limit:g} s", request, occupancy_map, args):
                if run["ok"] and (best is None or run["length"] < best[0]):
                    best = (run["length"], planner)
        old = by_name[case.name].get("dubins_reference")
        if best is None or (old and old["length"] <= best[0]):
            print(f"{case.name}: kept {old}")
            continue
        by_name[case.name]["dubins_reference"] = {
            "length": best[0], "found_by": f"shortest returned path of {args.runs} seeded runs ({seeds}) each of "
                                          f"{' and '.join(REFERENCE_PLANNERS)} with a {args.time_limit:g} s limit "
                                          f"(best: {best[1]}), {time.strftime('%Y-%m-%d')}"}
        print(f"{case.name}: Dubins reference {best[0]} m ({best[1]})")
    path.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


def run_many(label: str, request: dict, occupancy_map, args) -> list[dict]:
    progress = Progress(label, args.runs)
    runs = []
    for i in range(args.runs):
        seeded = dict(request, seed=args.first_seed + i)
        runs.append(seeding.in_fresh_process(one_run, seeded, occupancy_map, i == 0))
        progress.update(i + 1, ok=sum(r["ok"] for r in runs))
    progress.done()
    return runs


def cut_off_row(case: Case, motion: str, runs: list[dict], time_limit: float) -> dict:
    answered = [r for r in runs if not r["ok"] and r["code"] == "no_solution"]
    in_time = [r for r in answered if r["elapsed"] <= time_limit + CUT_OFF_SLACK]
    says_cut_off = [r for r in answered if "cut off" in r["message"]]
    return {"case": case.name, "motion": motion, "planner": DEFAULT, "runs": len(runs),
            "no_solution": len(answered), "in_time": len(in_time), "says_cut_off": len(says_cut_off),
            "elapsed_median": round(statistics.median(r.get("elapsed", 0.0) for r in runs), 4),
            "elapsed_worst": round(max(r.get("elapsed", 0.0) for r in runs), 4),
            "message": answered[0]["message"] if answered else None}


def report(results: dict) -> str:
    """The markdown tables: one for the solvable cases, one for the unsolvable ones, and targets."""
    lines = [f"{results['runs']} seeded runs per row, time limit {results['time_limit']} s; times in seconds, "
             "lengths in metres; ratio = length / reference (median, worst)", "",
             "| case | motion | planner | solved | first solution (median / worst) | length (median / worst) "
             "| reference | ratio (median / worst) |", "|---|---|---|---|---|---|---|---|"]
    unsolvable = []
    converging = []
    for case in results["cases"]:
        for r in case["rows"]:
            if r["planner"] == CONVERGING:
                converging.append(r)
                continue
            if "success" not in r:
                unsolvable.append(r)
                continue
            planner = f"**{r['planner']}** (default)" if r["planner"] == DEFAULT else r["planner"]
            lines.append(f"| {r['case']} | {r['motion']} | {planner} | {r['success']}/{r['runs']} | "
                         f"{fmt(r['first_median'], 3)} / {fmt(r['first_worst'], 3)} | "
                         f"{fmt(r['length_median'], 2)} / {fmt(r['length_worst'], 2)} | {fmt(r['reference'], 2)} | "
                         f"{fmt(r.get('ratio_median'), 3)} / {fmt(r.get('ratio_worst'), 3)} |")
    if unsolvable:
        lines += ["", "| case | motion | no_solution | within limit + 0.2 s | says cut off | "
                  "answered in (median / worst) |", "|---|---|---|---|---|---|"]
        for r in unsolvable:
            lines.append(f"| {r['case']} | {r['motion']} | {r['no_solution']}/{r['runs']} | {r['in_time']}/{r['runs']} "
                         f"| {r['says_cut_off']}/{r['runs']} | {fmt(r['elapsed_median'], 3)} / "
                         f"{fmt(r['elapsed_worst'], 3)} |")
    if converging:
        lines += ["", "The default as a client sends it, stopping when its cost has converged (answered in: the "
                  "whole request in the planning process):", "",
                  "| case | motion | solved | converged | answered in (median / worst) | ratio (median / worst) |",
                  "|---|---|---|---|---|---|"]
        for r in converging:
            lines.append(f"| {r['case']} | {r['motion']} | {r['success']}/{r['runs']} | {r.get('converged', 0)}/"
                         f"{r['success']} | {fmt(r.get('answered_median'), 3)} / {fmt(r.get('answered_worst'), 3)} | "
                         f"{fmt(r.get('ratio_median'), 3)} / {fmt(r.get('ratio_worst'), 3)} |")
    lines += ["", "Targets:"] + [f"- {line}" for line in targets(results)]
    return "\n".join(lines)


def targets(results: dict) -> list[str]:
    """Each of the issue's suite targets, met or missed, per case and motion."""
    out = []
    for case in results["cases"]:
        rows = {(r["motion"], r["planner"]): r for r in case["rows"]}
        for motion in MOTIONS:
            default = rows.get((motion, DEFAULT))
            if default is None:
                continue
            where = f"{case['name']}, {motion}"
            if "success" not in default:
                ok = default["in_time"] == default["says_cut_off"] == default["runs"]
                out.append(f"{mark(ok)} {where}: no_solution within the limit + 0.2 s saying the goal is cut "
                           f"off in {min(default['in_time'], default['says_cut_off'])}/{default['runs']} runs")
                continue
            need = default["runs"] - max(1, default["runs"] // 40)
            out.append(f"{mark(default['success'] >= need)} {where}: default solved {default['success']}/"
                       f"{default['runs']} (target {need})")
            connect = rows.get((motion, "RRTConnect"))
            if connect and connect["first_median"] and default["first_median"] is not None:
                ratio = default["first_median"] / connect["first_median"]
                extra = f", and <= 0.05 s: {default['first_median']:.3f} s" if case["name"] == "warehouse" else ""
                ok = ratio <= 2.0 and (case["name"] != "warehouse" or default["first_median"] <= 0.05)
                out.append(f"{mark(ok)} {where}: first solution {ratio:.2f} x RRT-Connect's median "
                           f"(target <= 2{extra})")
            fast = rows.get((motion, CONVERGING))
            if fast and fast.get("answered_median") is not None:
                limit = ANSWER_TARGETS.get(case["name"], 0.1)
                ok = fast["answered_median"] <= limit and (fast.get("ratio_median") or 0.0) <= 1.05
                out.append(f"{mark(ok)} {where}: converging, answered in {fast['answered_median']:.3f} s median at "
                           f"{fmt(fast.get('ratio_median'), 3)} x the reference (target <= {limit:g} s at <= 1.05)")
            if default.get("ratio_median") is not None:
                bound = 1.02 if motion == "holonomic" else 1.05
                out.append(f"{mark(default['ratio_median'] <= bound)} {where}: length {default['ratio_median']:.3f} x "
                           f"the reference (target <= {bound})")
    return out


def mark(ok: bool) -> str:
    return "met:" if ok else "MISSED:"


def fmt(value, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"
