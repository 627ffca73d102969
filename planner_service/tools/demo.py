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


def drive(connect: str, *controller_args: str, timeout: float) -> Drive:
    """Run ``planner-controller`` as its own process until it stops; read what it wrote."""
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result.json"
        subprocess.run([sys.executable, "-m", "clients.controller", "--connect", connect, "--result", str(result),
                        "--timeout", str(timeout), *controller_args], timeout=timeout + 30, stdout=subprocess.DEVNULL)
        if not result.exists():
            raise SystemExit("planner-service demo: the controller stopped without a result")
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
    say(f"  min clearance    {s['min_clearance']:.3f} m (robot disc to the nearest obstacle)")
    say(f"  replans          {s['replans']}")
    say(f"  wrote {args.out} and {args.record}")
    print(json.dumps(s), file=sys.stderr)
    return 0 if result.reached else 1


def run_explore_demo(args) -> int:
    """Start with no map in the service; map with the simulated lidar while driving the classic query."""
    from planner_service.planning.catalog import resolve_map
    from planner_service.planning.maps import load_map
    from planner_service.tools.map_agreement import map_agreement

    out = Path(args.explore_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = lambda text: print(text, flush=True)  # noqa: E731
    with tempfile.TemporaryDirectory() as no_maps, Processes() as group:
        say("starting a router, a service with no map, the robot with a lidar and the mapper ...")
        connect, _ = router_and_instances(group, 1, "--maps", no_maps, "--workers", "2", "--log-level", "warning")
        group.start("--map", "turtlebot3_world", "--pose", *map(str, START), "--lidar", "--mode", "client",
                    "--connect", connect, module="clients.sim")
        mapper = group.start("--name", "explored", "--size", "6", "6", "--origin", "-3", "-3", "--save", str(out),
                             "--connect", connect, module="clients.mapper")
        say(f"exploring from {START[:2]} to {GOAL} through unknown space ...")
        result = drive(connect, "--map", "explored", "--local-map", "turtlebot3_world", "--unknown-is-free",
                       "--goal", *map(str, GOAL), "--seed", "1", "--time-limit", "0.5",
                       "--plot", str(out / "drive.png"), timeout=110)
        group.stop(mapper)  # it saves the map as it stops
    built = load_map(out / "explored.yaml")
    truth = resolve_map("turtlebot3_world")
    score = map_agreement(built, truth)
    picture = out / "explore.png"
    plot_explore(str(picture), built, truth, result)
    s = result.summary
    say("")
    say(f"  {result.reason}")
    say(f"  drive time       {s['drive_time']:.1f} s")
    say(f"  replans          {s['replans']} (each time the new map blocked the path)")
    say(f"  min clearance    {s['min_clearance']:.3f} m (on the true map)")
    say(f"  built map        occupied: {score.occupied_precision:.1%} precision, {score.occupied_recall:.1%} recall "
        f"of the surfaces seen; free: {score.free_agreement:.1%} of {score.free_cells} cells agree")
    say(f"  wrote {out / 'explored.yaml'}, {picture}")
    print(json.dumps({**s, "map": score.as_dict()}), file=sys.stderr)
    return 0 if result.reached else 1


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
