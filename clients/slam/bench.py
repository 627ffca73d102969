"""``planner-service bench --slam``: SLAM scored against the truth on simulated runs (it runs as
``python -m clients.slam.bench``: the code it measures is the robot side's).

For each route of :data:`~.simulated_run.ROUTES` (the explore demo's drive on turtlebot3_world,
a ring round its pillars, 43 m loops on the building floor and in the warehouse) and each seed, a
drive is simulated with odometry noise and a noisy lidar (the TurtleBot3's, or each of
``--scanners``), then replayed through :class:`~.graph_slam.GraphSlam` in this process, one thread:
ATE RMSE (after SE(2) alignment), RPE per metre, the end error, each for SLAM and for odometry
alone; the map's agreement with the true map; the time per scan, per keyframe and per loop
closure (search, optimisation and map rebuild), and the real-time factor at the lidar's 5 Hz.
Medians over the seeds and the worst seed, then each of issue 11's targets met or MISSED (for the
TurtleBot3's scanner; the others are reported beside it).
``--solvers`` also optimises each loop run's graph from its odometry-chained start with scipy
(the default) and with GTSAM (when installed), and reports both times and results.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from planner_service.planning.catalog import resolve_map
from planner_service.planning.maps import map_from_occupancy_grid
from planner_service.tools.map_agreement import map_agreement

from .graph_slam import SlamSettings
from .pose_graph import PoseGraph
from .se2 import compose
from .sensor_replay import replay, score
from .simulated_run import ROUTES, SCANNERS, simulate_run

SCAN_PERIOD_MS = 200.0  # 5 Hz
DEFAULT_SCANNER = "lds"  # the TurtleBot3's: issue 11's targets are for it


def run_once(route, seed: int, solvers: bool, settings: SlamSettings | None = None,
             scanner: str = DEFAULT_SCANNER) -> tuple[dict, object]:
    truth_map = resolve_map(route.map)
    events = simulate_run(route, truth_map, seed=seed, scanner=SCANNERS[scanner])
    run = replay(events, settings or SlamSettings())
    slam = run.slam
    built = slam.build_map(slam.map_spec())
    agreement = map_agreement(map_from_occupancy_grid(built.occupancy_grid(), "built"), truth_map)
    summary = slam.summary()
    result = {"route": route.name, "scanner": scanner, "seed": seed, **score(run), "map": agreement.as_dict(),
              "loop_closures": summary["loop_closures"], "keyframes": summary["keyframes"],
              "ms_per_scan_median": summary["ms_per_scan_median"], "ms_per_scan_p99": summary["ms_per_scan_p99"],
              "ms_per_keyframe_median": summary["ms_per_keyframe_median"],
              "ms_per_loop_closure_median": summary["ms_per_loop_closure_median"],
              "real_time_factor": round(len(slam.times.per_scan) * SCAN_PERIOD_MS / max(summary["ms_total"], 1e-9), 1)}
    if solvers and slam.graph.loop_count:
        result["solvers"] = compare_solvers(slam.graph)
    return result, run


def compare_solvers(graph: PoseGraph) -> dict:
    """Both solvers on the same graph, started from the poses chained along its sequential edges."""
    start = [graph.poses[0]]
    sequential = {e.j: e for e in graph.edges if e.j == e.i + 1}  # the last added (the match) wins
    for k in range(1, len(graph.poses)):
        start.append(compose(start[-1], sequential[k].z))
    out, solved = {}, {}
    for name, method in (("scipy", PoseGraph.optimize), ("gtsam", PoseGraph.optimize_gtsam)):
        g = PoseGraph()
        g.poses, g.edges = [p.copy() for p in start], graph.edges
        try:
            t0 = time.perf_counter()
            iterations = method(g)
            elapsed = (time.perf_counter() - t0) * 1e3
        except ImportError:
            out[name] = "not installed"
            continue
        solved[name] = np.array(g.poses)
        out[name] = {"ms": round(elapsed, 1), "iterations": iterations,
                     "max_difference_m": _max_distance(solved[name], np.array(graph.poses))}
    if len(solved) == 2:
        out["scipy_vs_gtsam_m"] = _max_distance(solved["scipy"], solved["gtsam"])
    out["nodes"], out["edges"] = len(graph.poses), len(graph.edges)
    return out


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    return round(float(np.hypot(*(a - b)[:, :2].T).max()), 4)


TARGETS = {  # route -> (measure, limit, above?)
    "explore": [("ATE RMSE", lambda r: r["slam"]["ate_rmse_m"], 0.05, False),
                ("odometry alone ends off", lambda r: r["odometry"]["end_error_m"], 0.3, True)],
    "building_loop": [("ATE RMSE", lambda r: r["slam"]["ate_rmse_m"], 0.10, False),
                      ("dead reckoning ends off", lambda r: r["odometry"]["end_error_m"], 1.0, True),
                      ("loop closures", lambda r: r["loop_closures"], 1, True),
                      ("path length", lambda r: r["path_length_m"], 40.0, True)],
}
TARGETS["warehouse_loop"] = TARGETS["building_loop"][:1] + TARGETS["building_loop"][2:]  # its odometry drifts less
COMMON = [("map agreement", lambda r: r["map"]["agreement"], 0.95, True),
          ("ms per scan (median)", lambda r: r["ms_per_scan_median"], 40.0, False)]


def report(results: list[dict]) -> bool:
    print("\n| route | seeds | ATE SLAM | ATE odometry | end error SLAM / odometry | RPE SLAM / odometry [m/m] "
          "| loops | map agreement | ms/scan | ms/keyframe | ms/loop closure | real time x |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    ok = True
    for name in dict.fromkeys(map(_group, results)):
        rs = [r for r in results if _group(r) == name]
        mw = lambda f, d=3, rs=rs: f"{np.median([f(r) for r in rs]):.{d}f} / {max(f(r) for r in rs):.{d}f}"  # noqa: E731
        print(f"| {name} | {len(rs)} | {mw(lambda r: r['slam']['ate_rmse_m'])} | "
              f"{mw(lambda r: r['odometry']['ate_rmse_m'])} | "
              f"{np.median([r['slam']['end_error_m'] for r in rs]):.3f} / "
              f"{np.median([r['odometry']['end_error_m'] for r in rs]):.3f} | "
              f"{np.median([r['slam']['rpe_per_m'] for r in rs]):.4f} / "
              f"{np.median([r['odometry']['rpe_per_m'] for r in rs]):.4f} | "
              f"{min(r['loop_closures'] for r in rs)}-{max(r['loop_closures'] for r in rs)} | "
              f"{np.median([r['map']['agreement'] for r in rs]):.1%} "
              f"(worst {min(r['map']['agreement'] for r in rs):.1%}) | "
              f"{mw(lambda r: r['ms_per_scan_median'], 2)} | {mw(lambda r: r['ms_per_keyframe_median'], 1)} | "
              f"{_loop_ms(rs)} | {np.median([r['real_time_factor'] for r in rs]):.0f} |")
    print("\n(median / worst over the seeds; ms per scan: the median scan of each run, then the median and the "
          "worst run)\n")
    for name in dict.fromkeys(map(_group, results)):
        rs = [r for r in results if _group(r) == name]
        if rs[0].get("scanner", DEFAULT_SCANNER) != DEFAULT_SCANNER:
            continue
        for label, f, limit, above in TARGETS.get(name, []) + COMMON:
            value = float(np.median([f(r) for r in rs]))
            met = value >= limit if above else value <= limit
            ok &= met
            print(f"  {name:<14} {label:<26} median {value:8.3f}  target {'>=' if above else '<='} {limit:<6} "
                  f"{'met' if met else 'MISSED'}")
    return ok


def _group(result: dict) -> str:
    """The route, and the scanner when it is not the TurtleBot3's."""
    scanner = result.get("scanner", DEFAULT_SCANNER)
    return result["route"] if scanner == DEFAULT_SCANNER else f"{result['route']} ({scanner})"


def _loop_ms(rs: list[dict]) -> str:
    values = [r["ms_per_loop_closure_median"] for r in rs if r["ms_per_loop_closure_median"] is not None]
    return f"{np.median(values):.0f} / {max(values):.0f}" if values else "-"


def print_solvers(results: list[dict]) -> None:
    rows = [r["solvers"] for r in results if "solvers" in r]
    if not rows:
        return
    apart = [r["scipy_vs_gtsam_m"] for r in rows if "scipy_vs_gtsam_m" in r]
    print("\nBoth solvers on each loop graph, from its odometry chain (the run itself optimised after each closure)"
          + (f"; their results differ by at most {max(apart):.4f} m" if apart else "") + ":")
    print("\n| solver | nodes | edges | time median / worst [ms] | iterations "
          "| max distance from the run's own poses |")
    print("|---|---|---|---|---|---|")
    for name in ("scipy", "gtsam"):
        done = [r for r in rows if isinstance(r[name], dict)]
        if not done:
            print(f"| {name} | | | not installed | | |")
            continue
        ms = [r[name]["ms"] for r in done]
        print(f"| {name} | {int(np.median([r['nodes'] for r in done]))} | {int(np.median([r['edges'] for r in done]))} "
              f"| {np.median(ms):.1f} / {max(ms):.1f} | {int(np.median([r[name]['iterations'] for r in done]))} "
              f"| {max(r[name]['max_difference_m'] for r in done):.4f} m |")


def plot_run(path_png: Path, run, route) -> None:
    from planner_service.tools.plot import plot_slam_paths

    truth_map = resolve_map(route.map)
    built = map_from_occupancy_grid(run.slam.build_map(run.slam.map_spec()).occupancy_grid(), "built")
    s = score(run)
    paths = {"true path": np.array(run.truth),
             f"odometry (ATE {s['odometry']['ate_rmse_m']:.2f} m)": np.array(run.odometry),
             f"SLAM (ATE {s['slam']['ate_rmse_m']:.3f} m)": np.array([p[1:] for p in run.slam.trajectory()])}
    xy = np.array(run.truth)[:, :2]
    view = (*(xy.min(axis=0) - 1.0), *(xy.max(axis=0) + 1.0))
    plot_slam_paths(str(path_png), built, truth_map, paths,
                    f"{route.name}: {s['path_length_m']:.1f} m, {run.slam.graph.loop_count} loop closures", view)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="planner-service bench --slam", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=10, help="seeds per route")
    p.add_argument("--routes", nargs="+", choices=sorted(ROUTES), default=list(ROUTES))
    p.add_argument("--scanners", nargs="+", choices=sorted(SCANNERS), default=[DEFAULT_SCANNER],
                   help="simulated scanners (targets are checked for lds, the TurtleBot3's)")
    p.add_argument("--solvers", action="store_true", help="also compare scipy and GTSAM on the loop graphs")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--plot", metavar="DIR", help="one picture per route (its first seed)")
    p.add_argument("--report", metavar="FILE.json", help="print the tables of a saved run (--json) instead")
    args = p.parse_args(argv)
    if args.report:
        results = json.loads(Path(args.report).read_text())
        ok = report(results)
        print_solvers(results)
        raise SystemExit(0 if ok else 1)
    results = []
    for name, scanner in [(n, s) for s in args.scanners for n in args.routes]:
        route = ROUTES[name]
        for seed in range(args.runs):
            t0 = time.perf_counter()
            result, run = run_once(route, seed, args.solvers, scanner=scanner)
            results.append(result)
            print(f"  {_group(result):<24} seed {seed:>2}: ATE {result['slam']['ate_rmse_m']:.3f} m (odometry ends "
                  f"{result['odometry']['end_error_m']:.2f} m off), {result['loop_closures']} loops, "
                  f"{time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
            if args.plot and seed == 0:
                Path(args.plot).mkdir(parents=True, exist_ok=True)
                suffix = "" if scanner == DEFAULT_SCANNER else f"_{scanner}"
                plot_run(Path(args.plot) / f"slam_{name}{suffix}.png", run, route)
    ok = report(results)
    print_solvers(results)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
