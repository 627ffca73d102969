"""``planner-service demo``: the whole system on loopback, start to finish, in under a minute.

A zenoh router, the planning service and the simulated robot at (-1.5, -1.5, 0) on
turtlebot3_world run as processes; the controller drives the robot to (1.5, 1.5) in path mode and
writes ``demo.png`` and ``demo.mcap``. Everything started is stopped again, whatever happens.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner_service.tools.processes import Processes, router_and_instances
from planner_service.tools.program import ProgramError

START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5)


@dataclass
class Drive:
    """What the controller reported (its ``--result`` file)."""

    summary: dict
    plans: list[np.ndarray]
    trajectory: np.ndarray  # rows t, x, y, speed

    @property
    def reached(self) -> bool:
        return bool(self.summary["reached"])

    @property
    def reason(self) -> str:
        return self.summary["reason"]


def drive(connect: str, *controller_args: str, timeout: float, quiet: bool = False) -> Drive:
    """Run ``planner-controller`` as its own process until it stops; read what it wrote (``quiet``:
    without its progress lines)."""
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result.json"
        subprocess.run([sys.executable, "-m", "clients.controller", "--connect", connect, "--result", str(result),
                        "--timeout", str(timeout), *controller_args], timeout=timeout + 30, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL if quiet else None)
        if not result.exists():
            raise ProgramError("demo: the controller stopped without a result")
        data = json.loads(result.read_text())
    return Drive(data["summary"], [np.array(p) for p in data["plans"]], np.array(data["trajectory"]).reshape(-1, 4))


def run_demo(args) -> int:
    say = lambda text: print(text, flush=True)  # noqa: E731
    with Processes() as group:
        say("starting a zenoh router, the planning service and the simulated robot ...")
        connect, _ = router_and_instances(group, 1, "--workers", "2", "--log-level", "warning")
        group.start("--map", "turtlebot3_world", "--pose", *map(str, START), "--mode", "client",
                    "--connect", connect, module="clients.sim")
        say(f"driving from {START[:2]} to {GOAL} (path mode, Informed RRT*, Dubins) ...")
        result = drive(connect, "--map", "turtlebot3_world", "--goal", *map(str, GOAL), "--seed", "1",
                       "--plot", args.out, "--record", args.record, timeout=50)
    s = result.summary
    say("")
    say(f"  {result.reason}")
    say(f"  plan time        {s['plan_time']:.3f} s")
    say(f"  path length      {s['path_length']:.3f} m")
    say(f"  drive time       {s['drive_time']:.1f} s  ({s['drive_time'] / max(s['path_length'] / 0.22, 1e-9):.2f} x "
        f"path length / max speed)")
    say(f"  max cross-track  {s['max_cross_track']:.3f} m")
    if s["min_clearance"] is not None:
        say(f"  min clearance    {s['min_clearance']:.3f} m (robot disc to the nearest obstacle)")
    say(f"  replans          {s['replans']}")
    say(f"  wrote {args.out} and {args.record}")
    print(json.dumps(s), file=sys.stderr)
    return 0 if result.reached else 1


def explore_report(saved: dict) -> str:
    """The explore demo's figures as the docs show them (docs/make_tables.py)."""
    m, slam = saved["map"], saved["localisation"] == "slam"
    how = "SLAM from drifting odometry (the default)" if slam else "`--known-poses` (the mapper, true poses)"
    lines = ["| measure | value | target |", "|---|---|---|",
             f"| explore demo with {how}: {saved['reason']} | in {saved['drive_time']:.1f} s, "
             f"{saved['replans']} replans | under 2 minutes |"]
    if slam:
        lines.append(f"| truly from the goal; min clearance on the true map | {saved['true_goal_distance']:.3f} m; "
                     f"{saved['min_clearance']:.3f} m | |")
        lines.append(f"| SLAM: ATE; end error; odometry alone's end error | {saved['ate_slam']:.3f} m; "
                     f"{saved['end_slam']:.3f} m; {saved['end_odometry']:.3f} m | |")
    lines.append(f"| its built map: cells both maps decide that agree; occupied precision / recall | "
                 f"{m['agreement']:.1%}; {m['occupied_precision']:.1%} / {m['occupied_recall']:.1%} | |")
    lines.append(f"| its built map: free cells the true map calls free | {m['free_agreement']:.1%} of "
                 f"{m['free_cells']} | 95% |")
    return "\n".join(lines)


def run_explore_demo(args) -> int:
    """Start with no map in the service; build it while driving the classic query: with SLAM from
    drifting odometry (the default), or at the simulator's true pose with ``--known-poses``."""
    from planner_service.planning.catalog import resolve_map
    from planner_service.planning.maps import load_map
    from planner_service.tools.map_agreement import map_agreement

    out = Path(args.explore_dir)
    out.mkdir(parents=True, exist_ok=True)
    slam = not args.known_poses
    say = lambda text: print(text, flush=True)  # noqa: E731
    sensing = ["--odom-noise", "--odom-bias", str(EXPLORE_ODOM_BIAS), "--seed", "1",
               "--record-log", str(out / "sensors.jsonl")] if slam else []
    with tempfile.TemporaryDirectory() as no_maps, Processes() as group:
        odometry = " and drifting odometry" if slam else ""
        say(f"starting a router, a service with no map, the robot with a lidar{odometry} "
            f"and {'planner-slam' if slam else 'the mapper (true poses)'} ...")
        connect, _ = router_and_instances(group, 1, "--maps", no_maps, "--workers", "2", "--log-level", "warning")
        group.start("--map", "turtlebot3_world", "--pose", *map(str, START), "--lidar", *sensing, "--mode", "client",
                    "--connect", connect, module="clients.sim")
        mapper = group.start("--name", "explored", "--size", "6", "6", "--origin", "-3", "-3", "--save", str(out),
                             "--connect", connect, module="clients.slam.node" if slam else "clients.mapper")
        say(f"exploring from {START[:2]} to {GOAL} through unknown space"
            f"{', driving on the SLAM pose' if slam else ''} ...")
        result = drive(connect, "--map", "explored", "--local-map", "turtlebot3_world", "--unknown-is-free",
                       "--goal", *map(str, GOAL), "--seed", "1", "--time-limit", "0.5",
                       *(["--pose-topic", "slam_pose"] if slam else []),
                       "--plot", str(out / "drive.png"), timeout=110)
        group.stop(mapper)  # it saves the map (and the SLAM trajectory) as it stops
    built = load_map(out / "explored.yaml")
    truth = resolve_map("turtlebot3_world")
    score = map_agreement(built, truth)
    picture = out / "explore.png"
    s = result.summary
    say("")
    say(f"  {result.reason}{' (by the SLAM estimate)' if slam else ''}")
    say(f"  drive time       {s['drive_time']:.1f} s")
    say(f"  replans          {s['replans']} (each time the new map blocked the path)")
    figures = {}
    if slam:
        figures = slam_figures(out, truth)
        plot_slam_explore(str(picture), built, truth, figures)
        say(f"  true end         {figures['true_goal_distance']:.3f} m from the goal")
        say(f"  min clearance    {figures['min_clearance']:.3f} m (true path on the true map)")
        say(f"  SLAM             ATE {figures['ate_slam']:.3f} m, ends {figures['end_slam']:.3f} m off; odometry alone "
            f"ends {figures['end_odometry']:.3f} m off")
    else:
        plot_explore(str(picture), built, truth, result)
        say(f"  min clearance    {s['min_clearance']:.3f} m (on the true map)")
    say(f"  built map        {score.agreement:.1%} of the cells both maps decide agree; occupied: "
        f"{score.occupied_precision:.1%} precision, {score.occupied_recall:.1%} recall of the surfaces seen; "
        f"free: {score.free_agreement:.1%} of {score.free_cells} cells")
    say(f"  wrote {out / 'explored.yaml'}, {picture}")
    record = {"localisation": "slam" if slam else "known_poses", **s, "map": score.as_dict(),
              **{k: v for k, v in figures.items() if k != "paths"}}
    print(json.dumps(record), file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2))
    return 0 if result.reached else 1


EXPLORE_ODOM_BIAS = 5.0  # x the default systematic odometry error: odometry alone ends ~0.3 m off here


def slam_figures(out: Path, truth) -> dict:
    """The true, odometry and SLAM paths of the run (from the simulator's log and planner-slam's
    trajectory), and how far apart they are."""
    from planner_service.planning.clearance import ClearanceField
    from planner_service.protocol.requests import PlanRequest
    from planner_service.tools.trajectory_error import at_times, ate_rmse, end_error

    true_path, odometry = [], []
    for line in (out / "sensors.jsonl").read_text().splitlines():
        event = json.loads(line)
        for key, rows in (("truth", true_path), ("odom", odometry)):
            if key in event:
                rows.append((event["t"], event[key]["x"], event[key]["y"]))
    true_path, odometry = np.array(true_path), np.array(odometry)
    estimates = map(json.loads, (out / "trajectory.jsonl").read_text().splitlines())
    slam = np.array([(p["t"], p["x"], p["y"]) for p in estimates])
    truth_at_scans = at_times(slam[:, 0], true_path)
    clearance = ClearanceField.from_map(truth).at_many(true_path[:, 1], true_path[:, 2])
    return {"paths": {"true": true_path[:, 1:], "odometry": odometry[:, 1:], "SLAM": slam[:, 1:]},
            "ate_slam": ate_rmse(slam[:, 1:], truth_at_scans), "end_slam": end_error(slam[:, 1:], truth_at_scans),
            "end_odometry": end_error(odometry[:, 1:], true_path[:, 1:]),
            "true_goal_distance": float(np.hypot(*(true_path[-1, 1:] - GOAL))),
            "min_clearance": float(clearance.min() - PlanRequest.model_fields["robot_radius"].default)}


def plot_slam_explore(path_png: str, built, truth, figures: dict) -> None:
    from planner_service.tools.plot import plot_slam_paths

    paths = figures.pop("paths")
    labels = {"true": "true path", "odometry": f"odometry (ends {figures['end_odometry']:.2f} m off)",
              "SLAM": f"SLAM (ATE {figures['ate_slam']:.3f} m)"}
    plot_slam_paths(path_png, built, truth, {labels[k]: v for k, v in paths.items()},
                    "explore with SLAM: the robot drove on the SLAM pose", (-2.6, -2.6, 2.6, 2.6))


def plot_explore(path_png: str, built, truth, result: Drive) -> None:
    """The built map and the true map side by side, with the plans and the driven path on both."""
    import matplotlib.pyplot as plt

    from planner_service.tools.plot import draw_map, figure

    fig, axes = figure(2, 6.0)
    for ax, m, title in zip(axes, (built, truth), ("map built while driving", "true map")):
        draw_map(ax, m, (-2.6, -2.6, 2.6, 2.6))
        for k, plan in enumerate(result.plans):
            ax.plot(plan[:, 0], plan[:, 1], ":", color="tab:orange", lw=1, label="plans" if k == 0 else None)
        if len(result.trajectory):
            ax.plot(result.trajectory[:, 1], result.trajectory[:, 2], "-", color="tab:green", lw=2, label="driven")
        ax.set_title(title)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{result.reason}; {result.summary['replans']} replans", fontsize=10)
    fig.tight_layout()
    fig.savefig(path_png, dpi=100)
    plt.close(fig)
