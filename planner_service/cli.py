"""``planner-service``: the command line. It parses arguments and calls the library, nothing more."""

from __future__ import annotations

import argparse
import json
import os
import sys
from contextlib import nullcontext

from planner_service.protocol.limits import MAX_STORE_BYTES, MAX_UPLOADED_MAPS_MEMORY
from planner_service.ros2.flags import add_ros2_flags
from planner_service.service.zenoh_flags import add_session_flags, session_settings
from planner_service.tools.program import EXIT_ERROR, EXIT_OK, ProgramError, exit_code, leave
from planner_service.tools.request_flags import add_request_flags, request_from_args

EXIT_NO_SOLUTION = 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="planner-service", description="Motion planning for mobile robots: "
                                     "plan, benchmark, serve over zenoh, drive a simulated robot.",
                                     epilog="`sim`, `controller` and `mapper` are planner-sim, planner-controller "
                                            "and planner-mapper (see their --help).")
    sub = parser.add_subparsers(dest="command", required=True,
                                metavar="{plan,bench,serve,router,query,demo,sim,controller,mapper}")

    p = sub.add_parser("plan", help="plan one path, in this process")
    add_request_flags(p)
    p.add_argument("--seed", type=int)
    p.add_argument("--maps", help="folder of map YAML files (default: the bundled maps)")
    p.add_argument("--json", action="store_true", help="print exactly the PROTOCOL reply or error")
    p.add_argument("--plot", metavar="FILE.png", help="draw the map, tree, path, start and goal")
    p.set_defaults(run=cmd_plan)

    b = sub.add_parser("bench", help="the classic exercise's table: many seeded runs per planner")
    add_request_flags(b, single_planner=False, required=False)
    b.add_argument("--planners", help="comma-separated (default: rrt,rrtstar,informed_rrtstar; with --suite: "
                                      "the default request, rrt, rrtstar, informed_rrtstar_unguided, RRTConnect)")
    b.add_argument("--ros2", action="store_true",
                   help="measure the ROS 2 face instead: /map decode + install, GetPlan round trips")
    b.add_argument("--suite", action="store_true",
                   help="the benchmark suite instead: every case of maps/suite.json x motion x planner (with "
                        "--clearance M: the default request with and without that preferred clearance)")
    b.add_argument("--cases", help="with --suite: only these cases (comma-separated)")
    b.add_argument("--motions", help="with --suite: motion models (default dubins,holonomic; with --mazes: "
                                     "dubins,reeds_shepp)")
    b.add_argument("--mazes", type=int, metavar="N",
                   help="car-like motion in N random perfect mazes of 0.4 m corridors instead (seeds from "
                        "--first-seed; --maze-cells, --runs per maze, planner and motion)")
    b.add_argument("--maze-cells", type=int, default=6, help="with --mazes: cells along each side (0.5 m each)")
    b.add_argument("--scans", type=int, metavar="N", help="with --slam --real: only each log's first N scans")
    b.add_argument("--ablation", action="store_true",
                   help="with --suite: also each half of the default on its own; with --slam --real: FR079 again "
                        "with each part of the SLAM taken out in turn")
    b.add_argument("--plot", metavar="DIR", help="with --suite: length against time, and paths, per case")
    b.add_argument("--report", metavar="FILE.json", help="with --suite: print the tables of a saved run")
    b.add_argument("--update-references", action="store_true",
                   help="with --suite: long Dubins runs per case (--runs seeds, --time-limit each) to find the best "
                        "known Dubins length, written into suite.json")
    b.add_argument("--runs", type=int, default=40, help="runs per planner (with --service: round trips)")
    b.add_argument("--service", action="store_true",
                   help="measure the zenoh service instead: overhead, throughput, scale-out, memory")
    b.add_argument("--answers", action="store_true",
                   help="how soon the default answers over zenoh on the suite's cases, car-like motion, "
                        "as a robot replanning to a goal sees it (--runs per case)")
    b.add_argument("--mapping", action="store_true",
                   help="measure mapping instead: ray casting, grid updates, uploads")
    b.add_argument("--slam", action="store_true",
                   help="measure SLAM instead: simulated runs scored against the truth (--runs seeds per route; "
                        "--plot DIR, --json FILE, --solvers)")
    b.add_argument("--solvers", action="store_true",
                   help="with --slam: also compare scipy and GTSAM on the loop graphs")
    b.add_argument("--real", action="store_true",
                   help="with --slam: real robots' laser logs instead (data/slam: FR079 scored on its relations, "
                        "MIT CSAIL), each map as a picture with --plot DIR")
    b.add_argument("--scanners", nargs="+", metavar="NAME",
                   help="with --slam: simulated scanners (lds, the TurtleBot3's, by default; hokuyo, rplidar, "
                        "front180, sparse90)")
    b.add_argument("--chaos", action="store_true",
                   help="the whole drive under scripted faults instead: router down 2 s and 10 s, the service "
                        "killed, a 30%% loss window, an outage beyond the grace")
    b.add_argument("--soak", type=int, metavar="N",
                   help="with --service: N mixed requests from --clients clients, with an instance killed and "
                        "the router restarted mid-run (memory, answers, errors)")
    b.add_argument("--requests", type=int, default=200, help="with --service: requests per throughput run")
    b.add_argument("--clients", type=int, default=8, help="with --service: concurrent clients")
    b.add_argument("--repeats", type=int, default=7, help="with --service: throughput runs per service")
    b.add_argument("--big-map-side", type=int, default=2000, metavar="N",
                   help="with --service: the big map's side in cells (the figures are for 2000; less: a quick run)")
    b.add_argument("--first-seed", type=int, default=0)
    b.add_argument("--maps")
    b.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    b.add_argument("--no-validator-bench", dest="validator_bench", action="store_false")
    b.add_argument("--baseline", action="store_true",
                   help="also run each planner with a naive per-state Python validity callback, for a ratio")
    b.set_defaults(run=cmd_bench)

    s = sub.add_parser("serve", help="run the planning service on zenoh until SIGINT / SIGTERM")
    s.add_argument("--maps", help="folder of map YAML files to load (default: the bundled maps)")
    s.add_argument("--prefix", default="planner", help="key prefix (default: planner)")
    add_session_flags(s, "peer", serves=True)
    s.add_argument("--workers", type=int, help="planning processes (default: CPU cores)")
    s.add_argument("--queue", type=int, help="requests that may wait for a worker (default: 4 x workers)")
    s.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    s.add_argument("--id-file", help="write this instance's id to a file (for a container's health check)")
    add_ros2_flags(s)
    s.add_argument("--ros-map-name", default="map", help="with --ros2: the map each /map message replaces")
    s.add_argument("--ros-request", metavar="JSON", help="with --ros2: plan request fields every GetPlan uses, "
                                                           "e.g. '{\"robot_radius\": 0.105, \"motion\": \"dubins\"}'")
    s.add_argument("--protect-maps", action="store_true",
                   help="the maps loaded at start-up cannot be replaced by uploads (other names still can)")
    s.add_argument("--store", metavar="DIR", help="keep uploaded maps in this folder (map_server YAML + PGM) and "
                                                  "load them at start-up: they survive a restart")
    s.add_argument("--store-limit", type=float, default=MAX_STORE_BYTES / 2**20, metavar="MIB",
                   help="the most the store's maps may take on disk (default: %(default).0f MiB)")
    s.add_argument("--maps-memory", type=float, default=MAX_UPLOADED_MAPS_MEMORY / 2**20, metavar="MIB",
                   help="the most the uploaded maps may hold in memory (default: %(default).0f MiB)")
    s.set_defaults(run=cmd_serve)

    r = sub.add_parser("router", help="run a zenoh router (no separate zenohd needed)")
    add_session_flags(r, "router", modes=(), serves=True)
    r.set_defaults(run=cmd_router)

    q = sub.add_parser("query", help="ask a running service (prints the reply JSON)")
    q.add_argument("--prefix", default="planner")
    q.add_argument("--timeout", type=float, help="seconds to wait (default: time limit + 10)")
    add_session_flags(q, "client", modes=("peer", "client"), listen=False)
    qsub = q.add_subparsers(dest="query", required=True)
    qp = qsub.add_parser("plan", help="plan a path")
    add_request_flags(qp)
    qp.add_argument("--seed", type=int)
    qsub.add_parser("maps", help="list the maps")
    qm = qsub.add_parser("map", help="one map's info")
    qm.add_argument("name")
    qh = qsub.add_parser("health", help="the service's health")
    qh.add_argument("--instance", help="one instance's id (default: any instance)")
    qu = qsub.add_parser("upload", help="upload a map (YAML + image, or an OccupancyGrid JSON file)")
    qu.add_argument("--name", required=True)
    group = qu.add_mutually_exclusive_group(required=True)
    group.add_argument("--yaml", help="a map_server YAML file (its image is read beside it)")
    group.add_argument("--grid", help="a JSON file holding a nav_msgs/OccupancyGrid as PROTOCOL.md says")
    q.set_defaults(run=cmd_query)

    d = sub.add_parser("demo", help="router, service, simulated robot and controller on loopback: drive "
                                    "the classic query (demo.png, demo.mcap)")
    d.add_argument("--out", default="demo.png")
    d.add_argument("--record", default="demo.mcap")
    d.add_argument("--explore", action="store_true",
                   help="start with no map: map with the simulated lidar while driving (writes to --explore-dir)")
    d.add_argument("--explore-dir", default="explore")
    d.add_argument("--json", metavar="FILE", help="with --explore: also write the figures as JSON")
    d.add_argument("--known-poses", action="store_true",
                   help="with --explore: map at the simulator's true pose (planner-mapper) instead of SLAM from "
                        "drifting odometry (planner-slam)")
    d.add_argument("--ros2", action="store_true",
                   help="the loop on ROS 2 topics (rmw_zenoh): a goal on /goal_pose, driven on /cmd_vel; "
                        "records a rosbag2 folder (--bag)")
    d.add_argument("--nav2", action="store_true",
                   help="the ROS 2 loop driven as Nav2 users drive: NavigateToPose to the controller, which plans "
                        "through ComputePathToPose; records a rosbag2 folder (--bag)")
    d.add_argument("--bag", default="demo_ros2_bag", help="with --ros2 or --nav2: the rosbag2 folder to write (MCAP)")
    d.set_defaults(run=cmd_demo)
    return parser


ROBOT_COMMANDS = {"sim": "clients.sim", "controller": "clients.controller", "mapper": "clients.mapper"}


def run_robot_command(module: str, argv: list[str]) -> None:
    """``planner-service sim ...`` is ``planner-sim ...`` (one image entry point). The robot side is
    run as its own program, never imported: this package does not depend on ``clients``."""
    os.execv(sys.executable, [sys.executable, "-m", module, *argv])


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ROBOT_COMMANDS:
        run_robot_command(ROBOT_COMMANDS[argv[0]], argv[1:])
    args = build_parser().parse_args(argv)
    quiet_ompl()
    leave(run_command(args))


def run_command(args: argparse.Namespace) -> int:
    """The command's exit code: 0 done, 1 no_solution, 2 any other error (one line, no traceback)."""
    return exit_code("planner-service", lambda: _run_reporting_bugs(args))


def _run_reporting_bugs(args: argparse.Namespace) -> int:
    """A bug or an environment problem is said in one line too, not as a traceback."""
    from planner_service.protocol.errors import PlanningError

    try:
        return args.run(args)
    except (PlanningError, ProgramError, ValueError, OSError, KeyboardInterrupt):
        raise  # exit_code says these
    except Exception as e:  # noqa: BLE001
        print(f"planner-service: error: {type(e).__name__}: {' '.join(str(e).split())[:300]}", file=sys.stderr)
        return EXIT_ERROR


def quiet_ompl() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)


def cmd_plan(args: argparse.Namespace) -> int:
    from planner_service.planning.catalog import resolve_map
    from planner_service.planning.pipeline import plan
    from planner_service.protocol.errors import ErrorCode, PlanningError
    from planner_service.protocol.requests import parse_plan_request

    request = None
    occupancy_map = None
    try:
        occupancy_map = resolve_map(args.map, args.maps)
        request = parse_plan_request(request_from_args(args, occupancy_map.name))
        result = plan(request, {occupancy_map.name: occupancy_map}, want_tree=bool(args.plot))
    except PlanningError as e:
        if args.plot and request is not None and occupancy_map is not None:
            from planner_service.tools.plot import plot_plan

            plot_plan(args.plot, occupancy_map, request, None, error=f"{e.code.value}: {e.message}")
        if args.json:
            print(json.dumps(e.to_dict()))
        else:
            print(f"planner-service: {e.code.value}: {e.message}", file=sys.stderr)
        return EXIT_NO_SOLUTION if e.code is ErrorCode.NO_SOLUTION else EXIT_ERROR
    reply = result.reply
    if args.plot:
        from planner_service.tools.plot import plot_plan

        plot_plan(args.plot, occupancy_map, request, reply, result.tree_edges)
    if args.json:
        print(reply.to_json().decode())
    else:
        print(f"{reply.status} path on {reply.map}: {reply.length:.3f} m, {len(reply.path)} "
              f"waypoints, planned in {reply.planning_time:.3f} s by {reply.planner} "
              f"({reply.motion}); {reply.stats.validity_checks} validity checks"
              + (f"; picture: {args.plot}" if args.plot else ""))
    return EXIT_OK


def cmd_serve(args: argparse.Namespace) -> int:
    import logging

    from planner_service.service.daemon import serve

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    return serve(serve_settings(args))


def serve_settings(args: argparse.Namespace):
    from planner_service.ros2.flags import wire_from_args
    from planner_service.service.daemon import ServeSettings

    ros = None
    wire = wire_from_args(args)
    if wire is not None:
        from planner_service.service.ros2_face import RosFaceSettings, ros_request_fields

        ros = RosFaceSettings(wire, args.ros_map_name, ros_request_fields(args.ros_request))
    elif args.ros_request:
        raise ValueError("--ros-request needs --ros2")
    return ServeSettings(session=session_settings(args), maps_dir=args.maps, prefix=args.prefix,
                         workers=args.workers, queue=args.queue, id_file=args.id_file,
                         protect_maps=args.protect_maps, store=args.store, store_limit=int(args.store_limit * 2**20),
                         maps_memory=int(args.maps_memory * 2**20), ros=ros)


def cmd_router(args: argparse.Namespace) -> int:
    from planner_service.service.daemon import router

    return router(session_settings(args))


def cmd_query(args: argparse.Namespace) -> int:
    from planner_service.protocol.errors import ErrorCode, PlanningError
    from planner_service.service.client import PlannerClient

    with session_settings(args).open() as session:
        client = PlannerClient(session=session, prefix=args.prefix, timeout=args.timeout)
        try:
            body = _query(client, args)
        except PlanningError as e:  # the service's error, the client's own, or a map file that cannot be read
            print(json.dumps(e.to_dict()))
            return EXIT_NO_SOLUTION if e.code is ErrorCode.NO_SOLUTION else EXIT_ERROR
        finally:
            client.close()
    print(json.dumps(body))
    return EXIT_OK


def _query(client, args: argparse.Namespace) -> dict:
    """The reply to the query the flags ask for, as PROTOCOL.md writes it."""
    if args.query == "plan":
        client.wait_for_service(timeout=min(args.timeout or 5.0, 5.0))
        return client.plan_request(request_from_args(args, args.map)).wire()
    if args.query == "maps":
        return {"maps": [m.wire() for m in client.maps()]}
    if args.query == "map":
        return client.map_info(args.name).wire()
    if args.query == "health":
        return client.health(args.instance).wire()
    with open(args.grid) if args.grid else nullcontext() as f:
        grid = json.load(f) if f else None
    return client.upload_map(args.name, args.yaml, occupancy_grid=grid).wire()


def cmd_bench(args: argparse.Namespace) -> int:
    if args.chaos:
        from planner_service.tools.chaos_bench import run_chaos_bench

        return run_chaos_bench(args)
    if args.service and args.soak:
        from planner_service.tools.soak import run_soak

        return run_soak(args)
    if args.service:
        from planner_service.tools.service_bench import run_service_bench

        return run_service_bench(args)
    if args.answers:
        from planner_service.tools.answer_bench import run_answer_bench

        return run_answer_bench(args)
    if args.mapping:
        import subprocess  # the mapping bench measures robot-side code, so it runs robot-side

        flags = ["--runs", str(args.runs)] + (["--json", args.json] if args.json else [])
        return subprocess.call([sys.executable, "-m", "clients.mapping_bench", *flags])
    if args.slam:
        import subprocess  # robot-side code too

        outputs = (["--json", args.json] if args.json else []) + (["--plot", args.plot] if args.plot else [])
        if args.real:
            return subprocess.call([sys.executable, "-m", "clients.slam.real_bench", *outputs,
                                    *(["--ablation"] if args.ablation else []),
                                    *(["--scans", str(args.scans)] if args.scans else [])])
        flags = ["--runs", str(args.runs)] + outputs + (["--solvers"] if args.solvers else []) \
            + (["--scanners", *args.scanners] if args.scanners else [])
        return subprocess.call([sys.executable, "-m", "clients.slam.bench", *flags])
    if args.ros2:
        from planner_service.tools.ros2_bench import run_ros2_bench

        return run_ros2_bench(args)
    if args.mazes:
        from planner_service.tools.maze_bench import run_maze_bench

        return run_maze_bench(args)
    if args.suite and args.clearance is not None:
        from planner_service.tools.clearance_bench import run_clearance_bench

        return run_clearance_bench(args)
    if args.suite:
        from planner_service.tools.suite import run_suite

        return run_suite(args)
    if not (args.map and args.start and args.goal):
        raise ValueError("bench: --map, --start and --goal are required (or --suite, --service, --mapping, "
                         "--slam or --ros2)")
    from planner_service.tools.bench import run_bench

    return run_bench(args)


def cmd_demo(args: argparse.Namespace) -> int:
    if args.ros2 or args.nav2:
        from planner_service.tools.demo_ros2 import run_nav2_demo, run_ros2_demo

        return run_nav2_demo(args) if args.nav2 else run_ros2_demo(args)
    from planner_service.tools.demo import run_demo, run_explore_demo

    return run_explore_demo(args) if args.explore else run_demo(args)


if __name__ == "__main__":
    main()
