"""``planner-service bench --slam --real``: SLAM on real robots' laser logs, scored as the field
scores it (it runs as ``python -m clients.slam.real_bench``).

Each log of ``data/slam/`` (the Freiburg building 079 and MIT CSAIL logs of Kuemmerle et al. 2009,
see its NOTICE) is replayed through :class:`~.graph_slam.GraphSlam` in this process, one thread,
as ``planner-slam replay`` does. A log with relations beside it (``NAME.relations``) is scored on
them: the mean translational and rotational error of every relation, for our SLAM and for the
log's odometry alone, beside the published figures of other methods. Every log reports its loop
closures (accepted, refused by the consistency test, and accepted ones the final graph rejects:
the target is none), its time and how many times faster than the log's own duration it replayed,
and writes its map as a picture. ``--ablation`` replays FR079 again with one part of the front or
back end taken out at a time, to show what each part buys.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from .graph_slam import SlamSettings
from .logs import open_log
from .relations import evaluate, read_relations
from .sensor_replay import replay

DATA = Path(__file__).resolve().parents[2] / "data" / "slam"
LOGS = {"fr079": "fr079.clf.xz", "mit-csail": "mit-csail.clf.xz"}
PUBLISHED = {  # Kuemmerle et al. 2009, table I (mean translational error [m], rotational [deg])
    "fr079": [("scan matching alone", 0.258, 1.6), ("RBPF (GMapping)", 0.061, 0.6), ("graph mapping", 0.056, 0.5)],
}
TARGETS = {"fr079": (0.045, 0.6)}  # issue 18: translational [m], rotational [deg]
ABLATION = {  # what each variant takes out
    "every part": {},
    "keyframes only (no per-scan tracking)": {"match_every_scan": False},
    "odometry trust not learnt": {"odometry_scale": 1.0},
    "loop closures tried against the nearest visit only": {"loop_candidates": 1},
    "no loop consistency test": {"loop_gate": float("inf")},
    "no loop closures": {"loop_radius": 0.0},
}


def run_log(name: str, path: Path, overrides: dict | None = None, say=lambda line: None,
            picture: Path | None = None, scans: int | None = None) -> dict:
    log = open_log(path, warn=say)
    mount = tuple(float(v) for v in log.scanner_mount) if log.scanner_mount is not None else (0.0, 0.0, 0.0)
    settings = dataclasses.replace(SlamSettings(scanner_mount=mount), **(overrides or {}))
    events = first_scans(log.events(), scans)
    scans = [e for e in events if "scan" in e]
    duration = float(scans[-1]["t"] - scans[0]["t"]) if len(scans) > 1 else 0.0
    t0 = time.perf_counter()
    run = replay(events, settings, progress=lambda n: n % 1000 == 0 and say(f"  {name}: {n} scans ..."))
    elapsed = time.perf_counter() - t0
    slam = run.slam
    summary = slam.summary()
    result = {"log": name, "file": path.name, "scans": len(scans), "scans_with_pose": summary["scans"],
              "keyframes": summary["keyframes"], "log_duration_s": round(duration, 1), "replay_s": round(elapsed, 1),
              "faster_than_real_time": round(duration / elapsed, 1) if elapsed > 0 else None,
              "ms_per_scan_median": summary["ms_per_scan_median"], "ms_per_scan_p99": summary["ms_per_scan_p99"],
              "loop_closures": summary["loop_closures"], "loops_refused": summary["loops_refused"],
              "loops_rejected_by_final_graph": summary["loops_rejected_by_final_graph"],
              "settings": {k: v for k, v in (overrides or {}).items()}}
    relations_file = path.parent / f"{name}.relations"
    if relations_file.exists():
        relations = read_relations(relations_file)
        trajectory = slam.trajectory()
        result["relations"] = evaluate(trajectory, relations).as_dict()
        times = [t for t, *_ in trajectory]
        odometry = [(t, *pose) for t, pose in zip(times, run.odometry) if pose is not None]
        result["odometry_relations"] = evaluate(odometry, relations).as_dict()
    if picture is not None:
        plot_map(picture, slam, f"{name}: {summary['keyframes']} keyframes, {summary['loop_closures']} loop closures")
        result["picture"] = picture.name
    return result


def first_scans(events, count: int | None) -> list[dict]:
    """The events up to the ``count``-th scan (all with None)."""
    kept, seen = [], 0
    for event in events:
        if "scan" in event:
            if count is not None and seen >= count:
                break
            seen += 1
        kept.append(event)
    return kept


def plot_map(path_png: Path, slam, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = slam.build_map(slam.map_spec())
    occupancy = grid.occupancy().astype(float)
    image = np.where(occupancy < 0, 0.8, 1.0 - occupancy / 100.0)
    s = grid.spec
    extent = (s.origin[0], s.origin[0] + s.width * s.resolution, s.origin[1], s.origin[1] + s.height * s.resolution)
    fig, ax = plt.subplots(figsize=(10, 8))
    ax.imshow(image, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    rows, cols = np.nonzero(occupancy >= 0)
    if len(rows):  # the picture is what the beams reached, not the whole grid
        ax.set_xlim(s.origin[0] + (cols.min() - 20) * s.resolution, s.origin[0] + (cols.max() + 20) * s.resolution)
        ax.set_ylim(s.origin[1] + (rows.min() - 20) * s.resolution, s.origin[1] + (rows.max() + 20) * s.resolution)
    path = np.array([pose[1:3] for pose in slam.trajectory()])
    ax.plot(path[:, 0], path[:, 1], color="tab:blue", linewidth=0.6, alpha=0.7, label="SLAM trajectory")
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right")
    fig.tight_layout()
    path_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path_png, dpi=110)
    plt.close(fig)


def report(results: list[dict], ablation: list[dict]) -> bool:
    ok = True
    for r in results:
        print(f"\n{r['log']} ({r['file']}): {r['scans']} scans, {r['scans_with_pose']} posed, {r['keyframes']} "
              f"keyframes; replayed in {r['replay_s']:.0f} s, {r['faster_than_real_time']:.1f}x the log's "
              f"{r['log_duration_s']:.0f} s; {r['ms_per_scan_median']:.1f} ms per scan "
              f"(p99 {r['ms_per_scan_p99']:.0f}); "
              f"loop closures {r['loop_closures']} accepted, {r['loops_refused']} refused, "
              f"{r['loops_rejected_by_final_graph']} rejected by the final graph")
        ok &= r["loops_rejected_by_final_graph"] == 0 and r["faster_than_real_time"] >= 10
        if "relations" in r:
            print(f"\n| {r['log']}, over the {r['relations']['relations']} relations | translation [m] "
                  "| rotation [deg] |")
            print("|---|---|---|")
            for label, rel in (("ours", r["relations"]), ("odometry alone (measured)", r["odometry_relations"])):
                print(f"| {label} | {rel['translation_m']['mean']:.3f} +- {rel['translation_m']['sd']:.3f} | "
                      f"{rel['rotation_deg']['mean']:.2f} +- {rel['rotation_deg']['sd']:.2f} |")
            for label, t, rot in PUBLISHED.get(r["log"], []):
                print(f"| {label} (published) | {t:.3f} | {rot:.1f} |")
            if r["log"] in TARGETS:
                t_max, r_max = TARGETS[r["log"]]
                t, rot = r["relations"]["translation_m"]["mean"], r["relations"]["rotation_deg"]["mean"]
                met = t <= t_max and rot <= r_max and r["relations"]["scored"] == r["relations"]["relations"]
                ok &= met
                print(f"\n  target: <= {t_max} m and <= {r_max} deg, every relation scored: "
                      f"{'met' if met else 'MISSED'} ({t:.4f} m, {rot:.3f} deg, "
                      f"{r['relations']['scored']} of {r['relations']['relations']})")
    if ablation:
        print("\n| FR079, one part taken out | translation [m] | rotation [deg] | loops accepted / refused | "
              "replay [s] |")
        print("|---|---|---|---|---|")
        for name, r in zip(ABLATION, ablation):
            rel = r["relations"]
            print(f"| {name} | {rel['translation_m']['mean']:.3f} | {rel['rotation_deg']['mean']:.2f} | "
                  f"{r['loop_closures']} / {r['loops_refused']} | {r['replay_s']:.0f} |")
    return ok


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="planner-service bench --slam --real", description=__doc__.split("\n")[0])
    p.add_argument("--logs", nargs="+", choices=sorted(LOGS), default=list(LOGS))
    p.add_argument("--ablation", action="store_true", help="FR079 again with each part taken out in turn")
    p.add_argument("--scans", type=int, metavar="N", help="only the first N scans of each log (a quick look)")
    p.add_argument("--plot", metavar="DIR", help="each log's map as DIR/slam_real_NAME.png")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--report", metavar="FILE.json", help="print the tables of a saved run (--json) instead")
    args = p.parse_args(argv)
    if args.report:
        saved = json.loads(Path(args.report).read_text())
        raise SystemExit(0 if report(saved["logs"], saved["ablation"]) else 1)
    say = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    results = []
    for name in args.logs:
        say(f"replaying {name} ...")
        picture = Path(args.plot) / f"slam_real_{name}.png" if args.plot else None
        results.append(run_log(name, DATA / LOGS[name], say=say, picture=picture, scans=args.scans))
    ablation = []
    if args.ablation:
        for label, overrides in ABLATION.items():
            say(f"ablation: {label} ...")
            ablation.append(results[0] if not overrides and args.logs[0] == "fr079"
                            else run_log("fr079", DATA / LOGS["fr079"], overrides, say=say, scans=args.scans))
    ok = report(results, ablation)
    if args.json:
        Path(args.json).write_text(json.dumps({"logs": results, "ablation": ablation}, indent=2, default=str))
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
