"""The suite's pictures: per case, the median length against time for each planner (OMPL's Planner
Arena's view) and the map with one path per planner, one row per motion model."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from planner_service.planning.catalog import resolve_map
from planner_service.tools.plot import draw_map

COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive")


def best_length_at(run: dict, times: np.ndarray) -> np.ndarray:
    """The run's best raw length at each time (inf before its first solution)."""
    out = np.full(times.shape, math.inf)
    if not run["ok"]:
        return out
    trace = run["trace"] or [[run["first"], run["raw_length"]]]
    for t, length in trace:
        out[times >= t] = np.minimum(out[times >= t], length)
    return out


def median_curve(runs: list[dict], times: np.ndarray) -> np.ndarray:
    """Median over runs; inf where fewer than half of the runs had a solution."""
    return np.median(np.array([best_length_at(r, times) for r in runs]), axis=0)


def plot_suite(results: dict, out_dir: str, maps_dir=None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    times = np.linspace(0.0, results["time_limit"], 200)
    for case in results["cases"]:
        if not case["solvable"]:
            continue
        motions = sorted({key.split("/")[0] for key in case["runs"]})
        fig = plt.figure(figsize=(13, 5.5 * len(motions)))
        occupancy_map = resolve_map(case["map"], maps_dir)
        for row, motion in enumerate(motions):
            curve_ax = fig.add_subplot(len(motions), 2, 2 * row + 1)
            map_ax = fig.add_subplot(len(motions), 2, 2 * row + 2)
            draw_map(map_ax, occupancy_map)
            reference = case["references"]["holonomic" if motion == "holonomic" else "dubins"]
            keys = [k for k in case["runs"] if k.startswith(motion + "/")]
            for colour, key in zip(COLOURS, keys):
                planner = key.split("/", 1)[1]
                runs = case["runs"][key]
                curve = median_curve(runs, times)
                shown = np.isfinite(curve)
                solved = sum(r["ok"] for r in runs)
                curve_ax.plot(times[shown], curve[shown], color=colour, label=f"{planner} ({solved}/{len(runs)})")
                lengths = [r["length"] for r in runs if r["ok"]]
                if lengths:  # the returned (simplified) path's median length, at the limit
                    curve_ax.plot([times[-1]], [float(np.median(lengths))], "o", color=colour)
                path = next((r.get("path") for r in runs if r["ok"] and r.get("path")), None)
                if path:
                    xy = np.array(path)
                    map_ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.4, label=planner)
            if reference:
                curve_ax.axhline(reference, color="black", ls="--", lw=1, label=f"reference {reference:.2f} m")
            curve_ax.set_title(f"{case['name']}, {motion}: median best length against time "
                               "(dot: returned path, simplified)")
            curve_ax.set_xlabel("time [s]")
            curve_ax.set_ylabel("length [m]")
            curve_ax.legend(fontsize=8)
            finite = [v for k in keys for v in median_curve(case["runs"][k], times) if math.isfinite(v)]
            if finite and reference:
                curve_ax.set_ylim(0.98 * min(min(finite), reference), min(max(finite), 1.6 * reference))
            start, goal = case["start"], case["goal"]
            map_ax.plot(start[0], start[1], "go", ms=7)
            map_ax.plot(goal[0], goal[1], "r*", ms=11)
            map_ax.set_title(f"{case['name']}, {motion}: the first seed's path per planner")
            map_ax.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        path = out / f"suite_{case['name']}.png"
        fig.savefig(path, dpi=90)
        written.append(path)
        plt.close(fig)
    return written
