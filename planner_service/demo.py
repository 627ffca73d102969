"""``planner-service demo``: the whole system on loopback, start to finish, in under a minute.

A zenoh router, the planning service and the simulated robot at (-1.5, -1.5, 0) on
turtlebot3_world run as processes; the controller drives the robot to (1.5, 1.5) in path mode and
writes ``demo.png`` and ``demo.mcap``. Everything started is stopped again, whatever happens.
"""

from __future__ import annotations

import json
import sys

from .processes import Processes, router_and_instances

START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5)


def run_demo(args) -> int:
    from clients.controller import build_parser, run

    say = lambda text: print(text, flush=True)  # noqa: E731
    with Processes() as group:
        say("starting a zenoh router, the planning service and the simulated robot ...")
        connect, _ = router_and_instances(group, 1, "--workers", "2", "--log-level", "warning")
        group.start("--map", "turtlebot3_world", "--pose", *map(str, START), "--mode", "client",
                    "--connect", connect, module="clients.sim")
        say(f"driving from {START[:2]} to {GOAL} (path mode, Informed RRT*, Dubins) ...")
        controller_args = build_parser().parse_args(
            ["--map", "turtlebot3_world", "--goal", *map(str, GOAL), "--connect", connect, "--seed", "1",
             "--plot", args.out, "--record", args.record, "--timeout", "50"])
        result = run(controller_args)
    s = result.summary()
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
    import tempfile
    from pathlib import Path

    from clients.controller import build_parser, run
    from clients.mapping import agreement_with

    from .catalog import resolve_map
    from .maps import load_map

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
        controller_args = build_parser().parse_args(
            ["--map", "explored", "--local-map", "turtlebot3_world", "--unknown-is-free", "--goal",
             *map(str, GOAL), "--connect", connect, "--seed", "1", "--time-limit", "0.5", "--timeout", "110",
             "--plot", str(out / "drive.png")])
        result = run(controller_args)
        group.stop(mapper)  # it saves the map as it stops
    built = load_map(out / "explored.yaml")
    truth = resolve_map("turtlebot3_world")
    score, observed = agreement_with(built, truth)
    picture = out / "explore.png"
    plot_explore(str(picture), built, truth, result)
    s = result.summary()
    say("")
    say(f"  {result.reason}")
    say(f"  drive time       {s['drive_time']:.1f} s")
    say(f"  replans          {s['replans']} (each time the new map blocked the path)")
    say(f"  min clearance    {s['min_clearance']:.3f} m (on the true map)")
    say(f"  built map        {observed} cells observed, {score:.1%} agree with the true map")
    say(f"  wrote {out / 'explored.yaml'}, {picture}")
    print(json.dumps({**s, "map_agreement": round(score, 4), "observed_cells": observed}), file=sys.stderr)
    return 0 if result.reached else 1


def plot_explore(path_png: str, built, truth, result) -> None:
    """The built map and the true map side by side, with the plans and the driven path on both."""
    import matplotlib.pyplot as plt
    import numpy as np

    from .plot import draw_map, figure

    fig, axes = figure(2, 6.0)
    for ax, m, title in zip(axes, (built, truth), ("map built while driving", "true map")):
        draw_map(ax, m, (-2.6, -2.6, 2.6, 2.6))
        for k, plan in enumerate(result.plans):
            ax.plot(plan[:, 0], plan[:, 1], ":", color="tab:orange", lw=1, label="plans" if k == 0 else None)
        if result.trajectory:
            traj = np.array([(p[1], p[2]) for p in result.trajectory])
            ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:green", lw=2, label="driven")
        ax.set_title(title)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{result.reason}; {result.replans} replans", fontsize=10)
    fig.tight_layout()
    fig.savefig(path_png, dpi=100)
    plt.close(fig)
