"""``planner-service demo``: the whole system on loopback, start to finish, in under a minute.

A zenoh router, the planning service and the simulated robot at (-1.5, -1.5, 0) on
turtlebot3_world run as processes; the controller drives the robot to (1.5, 1.5) in path mode and
writes ``demo.png`` and ``demo.mcap``. Everything started is stopped again, whatever happens.
"""

from __future__ import annotations

import json
import sys

from .processes import Process, endpoint, free_port

START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5)


def run_demo(args) -> int:
    from clients.controller import build_parser, run

    router_port = free_port()
    connect = endpoint(router_port)
    started: list[Process] = []
    say = lambda text: print(text, flush=True)  # noqa: E731
    try:
        say(f"starting a zenoh router on {connect}, the planning service and the simulated robot ...")
        started.append(Process("router", "--listen", connect).wait_ready())
        started.append(Process("serve", "--mode", "client", "--connect", connect, "--workers", "2",
                               "--log-level", "warning").wait_ready())
        started.append(Process("--map", "turtlebot3_world", "--pose", *map(str, START), "--mode", "client",
                               "--connect", connect, module="clients.sim").wait_ready())
        say(f"driving from {START[:2]} to {GOAL} (path mode, Informed RRT*, Dubins) ...")
        controller_args = build_parser().parse_args(
            ["--map", "turtlebot3_world", "--goal", *map(str, GOAL), "--connect", connect, "--seed", "1",
             "--plot", args.out, "--record", args.record, "--timeout", "50"])
        result = run(controller_args)
    finally:
        for p in reversed(started):
            p.stop()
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
