"""``planner-service bench --ros2``: what the ROS 2 face costs, measured (issue #10's targets).

1. /map: decoding an OccupancyGrid's CDR and installing it as a map, exactly the service's work
   on a /map sample (decode, check, convert, put in the map store), in this process, for the
   384 x 384 TurtleBot3 world and the 2000 x 2000 warehouse; medians and worst cases.
2. Round trips to a real service on loopback whose ROS face plans with RRT (``serve
   --ros-request``), the bench and the service peers as rmw_zenoh's nodes are (the router tells
   them of each other; ComputePathToPose is also sent from a client-mode session, every message
   through the router), taken in turns so that all of them see the machine alike: GetPlan on
   ``/planner/get_plan`` (rmw_zenoh convention, with attachments, as a ROS 2 client sends them);
   ComputePathToPose (issue #20: send_goal, then get_result, as Nav2's behaviour tree calls them;
   bytes to bytes); and the same request on the JSON key, whose reply carries the worker's own
   time (``compute_time``: OMPL set-up, planning, simplification, waypoints). Each ROS round trip
   is set against the median of those worker times. RRT's time varies from plan to plan and its
   median from run to run (2.4 to 8.5 ms on one machine, 2026-12-18): a median taken in another
   stretch of the run, or in this process as before, put 0.5 to 4.5 ms of that drift into the
   overhead.
3. Cancel: a running RRT* goal (``converge`` off, 3 s) canceled, timed to the CANCELED status on
   ``_action/status``, then the time to the next goal's result, which needs the one worker that
   was running it.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time

import zenoh

from planner_service.planning.catalog import resolve_map
from planner_service.ros2.action_client import ActionClient
from planner_service.ros2.actions import CANCELED, EXECUTING, SUCCEEDED
from planner_service.ros2.messages import (
    GET_PLAN,
    T,
    decode,
    encode,
    map_to_occupancy_grid,
    occupancy_grid_to_map,
    pose_stamped,
    uuid_message,
)
from planner_service.ros2.node import Node
from planner_service.ros2.wire import Gid, Wire
from planner_service.service.client import PlannerClient
from planner_service.service.mapstore import MapStore
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Processes, endpoint, free_port, wait_until
from planner_service.tools.program import ProgramError
from planner_service.tools.service_bench import percentile

ROS_REQUEST = {"planner": "rrt", "motion": "holonomic", "converge": False, "time_limit": 3.0}
TO_POSE = "nav2_msgs/action/ComputePathToPose"
START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5)


def map_install_times(name: str, runs: int) -> dict:
    payload = encode(map_to_occupancy_grid(resolve_map(name)), "nav_msgs/msg/OccupancyGrid")
    store = MapStore()
    times = []
    try:
        for _ in range(runs):
            t0 = time.perf_counter()
            store.put(occupancy_grid_to_map(decode(payload, "nav_msgs/msg/OccupancyGrid"), "map"), fields=())
            times.append(time.perf_counter() - t0)
    finally:
        store.close()
    return {"map": name, "cdr_bytes": len(payload), "runs": runs, "median_ms": ms(statistics.median(times)),
            "worst_ms": ms(max(times))}


def ms(seconds: float) -> float:
    return round(seconds * 1000.0, 3)


def get_plan_call(session):
    """One GetPlan round trip as a ROS 2 client makes it: a function returning its seconds."""
    wire, gid = Wire("rmw_zenoh"), Gid()
    key = wire.key("/planner/get_plan", GET_PLAN)
    request = encode(T["nav_msgs/srv/GetPlan_Request"](start=pose_stamped(*START),
                                                       goal=pose_stamped(GOAL[0], GOAL[1], 0.0),
                                                       tolerance=0.0), "nav_msgs/srv/GetPlan_Request")

    def call() -> float:
        t0 = time.perf_counter()
        replies = list(session.get(key, payload=request, attachment=gid.attachment(), timeout=10.0))
        seconds = time.perf_counter() - t0
        response = decode(replies[0].ok.payload.to_bytes(), "nav_msgs/srv/GetPlan_Response")
        if not response.plan.poses:
            raise ProgramError("bench --ros2: GetPlan returned an empty plan")
        return seconds

    return call


def to_pose_goal(planner_id: str = ""):
    return T[f"{TO_POSE}_Goal"](goal=pose_stamped(GOAL[0], GOAL[1], 0.0), start=pose_stamped(*START),
                                planner_id=planner_id, use_start=True)


def compute_path_call(node: Node):
    """One ComputePathToPose goal (send_goal, then get_result, as Nav2's behaviour tree calls them),
    timed from the first request's bytes to the result's, as GetPlan's are: a function returning
    (seconds, seconds minus the planning time its result reports: the service's time from the goal
    to its path, queue, worker and pipe included). A C++ client's CDR takes microseconds; rosbags'
    decode of the result's Path takes this process about a millisecond, so it is left out."""
    prefix = "/compute_path_to_pose/_action"
    send = node.client(f"{prefix}/send_goal", f"{TO_POSE}_SendGoal")
    get_result = node.client(f"{prefix}/get_result", f"{TO_POSE}_GetResult")

    def call() -> tuple[float, float]:
        goal_id = uuid_message(os.urandom(16))
        send_request = node.types.encode(T[f"{TO_POSE}_SendGoal_Request"](goal_id=goal_id, goal=to_pose_goal()),
                                         f"{TO_POSE}_SendGoal_Request")
        result_request = node.types.encode(T[f"{TO_POSE}_GetResult_Request"](goal_id=goal_id),
                                           f"{TO_POSE}_GetResult_Request")
        t0 = time.perf_counter()
        accepted = send.call_cdr(send_request)
        answer = get_result.call_cdr(result_request, timeout=60.0)
        seconds = time.perf_counter() - t0
        response = node.types.decode(answer, f"{TO_POSE}_GetResult_Response")
        result = response.result
        if not node.types.decode(accepted, f"{TO_POSE}_SendGoal_Response").accepted:
            raise ProgramError("bench --ros2: ComputePathToPose refused a goal")
        if response.status != SUCCEEDED or not result.path.poses:
            raise ProgramError(f"bench --ros2: ComputePathToPose ended with status {response.status}: "
                               f"{result.error_msg}")
        return seconds, seconds - (result.planning_time.sec + result.planning_time.nanosec * 1e-9)

    return call


def json_call(client: PlannerClient):
    """One plan on the JSON key: a function returning (round trip, the worker's compute_time)."""
    def call() -> tuple[float, float]:
        t0 = time.perf_counter()
        reply = client.plan("map", START, GOAL, **ROS_REQUEST)
        return time.perf_counter() - t0, reply.stats.compute_time

    return call


def round_trips_in_turns(calls: dict, runs: int) -> dict[str, list]:
    """Each of ``calls`` once per round, ``runs`` rounds: what each returned, by name."""
    out = {name: [] for name in calls}
    for _ in range(runs):
        for name, call in calls.items():
            out[name].append(call())
    return out


def overheads(round_trips: list[float], worker: float) -> dict:
    return {"round_trip_p50_ms": ms(percentile(round_trips, 50)), "round_trip_p99_ms": ms(percentile(round_trips, 99)),
            "overhead_p50_ms": ms(percentile(round_trips, 50) - worker),
            "overhead_p99_ms": ms(percentile(round_trips, 99) - worker)}


def cancel_times(actions: ActionClient, runs: int) -> dict:
    """Cancel a running 3 s RRT* goal: until CANCELED is on the status topic, and until the next
    goal's result (the worker was replaced)."""
    canceled, next_result = [], []
    for _ in range(runs):
        goal_id = actions.send_goal(to_pose_goal("rrtstar"))
        if actions.wait_status(goal_id, {EXECUTING}, 5.0) is None:
            raise ProgramError("bench --ros2: the RRT* goal did not start executing")
        time.sleep(0.2)  # well inside its solve
        t0 = time.perf_counter()
        if actions.cancel(goal_id) != 0 or actions.wait_status(goal_id, {CANCELED}, 5.0) is None:
            raise ProgramError("bench --ros2: the running goal was not canceled")
        canceled.append(time.perf_counter() - t0)
        status, _ = actions.result(actions.send_goal(to_pose_goal()))
        next_result.append(time.perf_counter() - t0)
        if status != SUCCEEDED:
            raise ProgramError(f"bench --ros2: the goal after a cancel ended with status {status}")
    return {"runs": runs, "canceled_p50_ms": ms(percentile(canceled, 50)), "canceled_worst_ms": ms(max(canceled)),
            "next_result_p50_ms": ms(percentile(next_result, 50)), "next_result_worst_ms": ms(max(next_result))}


def run_ros2_bench(args) -> int:
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    results = {"map_install": [map_install_times("turtlebot3_world", args.runs),
                               map_install_times("warehouse", max(5, args.runs // 4))]}
    say("  /map decode + install measured; GetPlan, ComputePathToPose and JSON round trips in turns ...")
    world = resolve_map("turtlebot3_world")
    with Processes() as group:
        # As rmw_zenoh's default session has it: nodes are peers, the router only tells them of each
        # other (gossip), and they connect directly. A second session in client mode, every message
        # through the router, measures that topology in the same run.
        router = endpoint(free_port())
        group.start("router", "--listen", router)
        group.start("serve", "--mode", "peer", "--connect", router, "--listen", endpoint(free_port()),
                    "--workers", "1", "--log-level", "warning", "--ros2", "rmw_zenoh",
                    "--ros-request", json.dumps(ROS_REQUEST))
        with zenoh.open(make_config(mode="peer", connect=[router], timestamping=True)) as session, \
                zenoh.open(make_config(mode="client", connect=[router])) as routed:
            node, routed_node = Node(session, Wire("rmw_zenoh"), "bench"), Node(routed, Wire("rmw_zenoh"), "routed")
            node.publisher("/map", "nav_msgs/msg/OccupancyGrid", transient_local=True).publish(
                map_to_occupancy_grid(world))
            with PlannerClient(session=session, timeout=10) as client:
                client.wait_for_service()
                wait_until(lambda: any(m.name == "map" for m in client.maps()), 20, "/map installed")
                wait_until(lambda: list(session.info.peers_zid()), 20, "a direct link to the service")
                calls = {"get_plan": get_plan_call(session), "to_pose": compute_path_call(node),
                         "json": json_call(client), "to_pose_routed": compute_path_call(routed_node)}
                round_trips_in_turns(calls, 20)  # warm up: the worker maps the map, imports settle
                timed = round_trips_in_turns(calls, args.runs)
            actions = ActionClient(node, "/compute_path_to_pose", TO_POSE)
            say("  cancels ...")
            results["cancel"] = cancel_times(actions, max(3, args.runs // 10))
            routed_node.close()
            node.close()
    json_rtt, in_worker = zip(*timed["json"])
    json_overhead = [rtt - w for rtt, w in timed["json"]]
    to_pose, beyond_planning = zip(*timed["to_pose"])
    worker = statistics.median(in_worker)
    results["get_plan"] = {
        "runs": args.runs, "request": ROS_REQUEST, "worker_median_ms": ms(worker),
        **overheads(timed["get_plan"], worker),
        "json_round_trip_p50_ms": ms(percentile(json_rtt, 50)),
        "json_overhead_p50_ms": ms(percentile(json_overhead, 50)),
        "json_overhead_p99_ms": ms(percentile(json_overhead, 99))}
    results["compute_path_to_pose"] = {
        "runs": args.runs, **overheads(to_pose, worker),
        "beyond_planning_time_p50_ms": ms(percentile(beyond_planning, 50)),
        "beyond_planning_time_p99_ms": ms(percentile(beyond_planning, 99)),
        "through_the_router": overheads([seconds for seconds, _ in timed["to_pose_routed"]], worker)}
    print(report(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


def report(results: dict) -> str:
    lines = ["| /map | CDR bytes | decode + install, median | worst | target |", "|---|---|---|---|---|"]
    for r, target in zip(results["map_install"], (20, 150)):
        lines.append(f"| {r['map']} | {r['cdr_bytes']} | {r['median_ms']:.1f} ms | {r['worst_ms']:.1f} ms | "
                     f"<= {target} ms ({'met' if r['median_ms'] <= target else 'MISSED'}) |")
    g = results["get_plan"]
    lines += ["", f"Round trips in turns ({g['runs']} of each; RRT holonomic on the classic query; the worker's own "
                  f"time, median {g['worker_median_ms']:.2f} ms; the bench and the service are peers, as "
                  f"rmw_zenoh's nodes are, the router telling them of each other):", "",
              "| | round trip p50 / p99 | minus the worker's time, p50 / p99 | target |", "|---|---|---|---|",
              overhead_row("GetPlan", g, 2.0)]
    a, c = results["compute_path_to_pose"], results["cancel"]
    lines += [overhead_row("ComputePathToPose (send_goal + get_result)", a, 3.0)]
    if "through_the_router" in a:  # runs before 2026-12-18 went through the router alone
        lines.append(overhead_row("ComputePathToPose, every message through the router (client mode)",
                                  a["through_the_router"], 3.0))
    lines += ["",
              f"- the JSON key: round trip p50 {g['json_round_trip_p50_ms']:.2f} ms; minus each reply's own "
              f"compute_time p50 {g['json_overhead_p50_ms']:.2f} ms, p99 {g['json_overhead_p99_ms']:.2f} ms",
              f"- ComputePathToPose minus each result's planning_time (the service's time from the goal to its "
              f"path): p50 {a['beyond_planning_time_p50_ms']:.2f} ms, p99 {a['beyond_planning_time_p99_ms']:.2f} ms",
              f"- cancel of a running goal ({c['runs']}): CANCELED on the status topic p50 "
              f"{c['canceled_p50_ms']:.1f} ms, worst {c['canceled_worst_ms']:.1f} ms (target <= 100: "
              f"{'met' if c['canceled_worst_ms'] <= 100 else 'MISSED'}); the next goal's result "
              f"p50 {c['next_result_p50_ms']:.1f} ms, worst {c['next_result_worst_ms']:.1f} ms after the cancel"]
    return "\n".join(lines)


def overhead_row(what: str, r: dict, p50_target: float) -> str:
    met = r["overhead_p50_ms"] <= p50_target and r["overhead_p99_ms"] <= 10
    return (f"| {what} | {r['round_trip_p50_ms']:.2f} / {r['round_trip_p99_ms']:.2f} ms | "
            f"{r['overhead_p50_ms']:.2f} / {r['overhead_p99_ms']:.2f} ms | p50 <= {p50_target:g}, p99 <= 10 "
            f"({'met' if met else 'MISSED'}) |")
