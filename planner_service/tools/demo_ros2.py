"""``planner-service demo --ros2`` (and ``--nav2``): the whole loop on ROS 2 topics, rmw_zenoh
convention, loopback.

A zenoh router, the planning service and the simulated robot (both with ``--ros2 rmw_zenoh``) and
the controller run as processes; this process plays the rest of a ROS 2 system: a map server
(``/map``, transient local), RViz's "2D Goal Pose" (one goal on ``/goal_pose``) and ``ros2 bag
record``: /map, /plan, /odom, /cmd_vel, /scan and /tf go into a rosbag2 folder (MCAP storage,
ros2msg schemas, written by rosbags) that ``ros2 bag play`` and Foxglove open.

With ``--nav2`` it is driven as a Nav2 user drives: RViz's "Nav2 Goal" sends NavigateToPose to the
controller (``--navigate``), which asks the service for its path through ComputePathToPose
(``--ros-planner``), as Nav2's behaviour tree asks the planner server; the feedback is printed as
a progress line.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import threading
import time
from pathlib import Path

import zenoh

from planner_service.planning.catalog import resolve_map
from planner_service.ros2.action_client import ActionClient
from planner_service.ros2.messages import TYPES, T, map_to_occupancy_grid, pose_stamped
from planner_service.ros2.node import Node
from planner_service.ros2.wire import Wire
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import make_config
from planner_service.tools.demo import START, drive
from planner_service.tools.processes import Processes, router_and_instances, wait_until
from planner_service.tools.program import ProgramError

GOAL = (1.5, 1.5, 0.0)
RECORDED = {"/map": "nav_msgs/msg/OccupancyGrid", "/plan": "nav_msgs/msg/Path", "/odom": "nav_msgs/msg/Odometry",
            "/cmd_vel": "geometry_msgs/msg/Twist", "/scan": "sensor_msgs/msg/LaserScan",
            "/tf": "tf2_msgs/msg/TFMessage"}
GOAL_REPEAT = 2.0  # seconds between goal messages until the controller answers with a plan


class BagRecorder:
    """The raw CDR of each recorded topic, written as it arrives (rosbags' rosbag2 writer, MCAP)."""

    def __init__(self, session, wire: Wire, folder: Path):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if folder.exists():
            shutil.rmtree(folder)
        self.writer = Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.lock = threading.Lock()
        self.counts = dict.fromkeys(RECORDED, 0)
        self.subscribers = []
        for topic, msgtype in RECORDED.items():
            connection = self.writer.add_connection(topic, msgtype, typestore=TYPES)
            self.subscribers.append(session.declare_subscriber(
                wire.key_any_hash(topic, msgtype), self._writer_for(topic, connection)))

    def _writer_for(self, topic: str, connection):
        def write(sample: zenoh.Sample) -> None:
            with self.lock:
                if self.writer is not None:
                    self.writer.write(connection, time.time_ns(), sample.payload.to_bytes())
                    self.counts[topic] += 1
        return write

    def close(self) -> None:
        for subscriber in self.subscribers:
            subscriber.undeclare()
        with self.lock:
            self.writer.close()
            self.writer = None


@contextlib.contextmanager
def ros2_world(say, bag: Path, *serve_flags: str):
    """A router, the service and the simulated robot on ROS 2 (rmw_zenoh), and this process as a
    map server publishing /map and as ``ros2 bag record``: yields (the router's endpoint, the
    demo's node, the recorder); the recording is closed on the way out."""
    wire = Wire("rmw_zenoh")
    with Processes() as group:
        say("starting a zenoh router, the planning service and the simulated robot, all speaking ROS 2 (rmw_zenoh) ...")
        connect, _ = router_and_instances(group, 1, "--workers", "2", "--log-level", "warning", "--ros2", "rmw_zenoh",
                                          *serve_flags)
        group.start("--map", "turtlebot3_world", "--pose", *map(str, START), "--lidar", "--mode", "client",
                    "--connect", connect, "--ros2", "rmw_zenoh", "--robot", "ros2_demo", module="clients.sim")
        with zenoh.open(make_config(mode="client", connect=[connect], timestamping=True)) as session:
            node = Node(session, wire, "demo")
            recorder = BagRecorder(session, wire, bag)
            node.publisher("/map", "nav_msgs/msg/OccupancyGrid", transient_local=True).publish(
                map_to_occupancy_grid(resolve_map("turtlebot3_world")))
            _wait_for_the_service_to_have(session, "map")
            try:
                yield connect, node, recorder
            finally:
                recorder.close()
                node.close()


def _wait_for_the_service_to_have(session, name: str, timeout: float = 30.0) -> None:
    """As a user waits for RViz to show the map before sending a goal: a goal sent while the service
    is still loading /map would be refused ``unknown_map``."""
    def has_it() -> bool:
        try:
            return any(info.name == name for info in client.maps())
        except PlannerError:
            return False

    with PlannerClient(session=session) as client:  # the demo's own session, left open
        try:
            wait_until(has_it, timeout, f"the service to load /map as map {name!r}")
        except AssertionError as e:
            raise ProgramError(f"demo: {e} in {timeout:.0f} s") from None


def run_ros2_demo(args) -> int:
    say = lambda text: print(text, flush=True)  # noqa: E731
    bag = Path(args.bag)
    with ros2_world(say, bag) as (connect, node, recorder):
        goal_pub = node.publisher("/goal_pose", "geometry_msgs/msg/PoseStamped")
        planned = threading.Event()
        node.subscribe("/plan", "nav_msgs/msg/Path", lambda _path: planned.set())
        stop = threading.Event()

        def send_goal() -> None:  # as RViz would, once the controller listens
            while not stop.is_set() and not planned.is_set():
                goal_pub.publish(pose_stamped(*GOAL))
                planned.wait(GOAL_REPEAT)

        threading.Thread(target=send_goal, daemon=True).start()
        say(f"a goal {GOAL[:2]} on /goal_pose; the controller plans on /map and drives on /cmd_vel ...")
        try:
            result = drive(connect, "--map", "map", "--local-map", "turtlebot3_world", "--ros2", "rmw_zenoh",
                           "--goals", "1", "--robot", "unused", "--seed", "1", timeout=50)
        finally:
            stop.set()
    s = result.summary
    say("")
    say(f"  {result.reason}")
    _say_drive(say, s, recorder, bag)
    print(json.dumps({**s, "recorded": recorder.counts}), flush=True)
    return 0 if result.reached else 1


def _say_drive(say, s: dict, recorder: BagRecorder, bag: Path) -> None:
    clearance = "none measured" if s["min_clearance"] is None else f"{s['min_clearance']:.3f} m"
    say(f"  path length      {s['path_length']:.3f} m, drive time {s['drive_time']:.1f} s")
    say(f"  max cross-track  {s['max_cross_track']:.3f} m, min clearance {clearance}")
    say("  recorded         " + ", ".join(f"{topic} {n}" for topic, n in recorder.counts.items()))
    say(f"  wrote the rosbag2 folder {bag} (MCAP; ros2 bag play {bag}, or open it in Foxglove)")


NAVIGATE = "nav2_msgs/action/NavigateToPose"
# What the controller would ask for itself (its radius and margin, its spacing), set on the
# service's ROS face: a ROS goal carries none of it.
NAV2_REQUEST = {"robot_radius": 0.0825, "waypoint_spacing": 0.02, "goal_tolerance": 0.05, "seed": 1}


def run_nav2_demo(args) -> int:
    say = lambda text: print(text, flush=True)  # noqa: E731
    bag = Path(args.bag)
    with ros2_world(say, bag, "--ros-request", json.dumps(NAV2_REQUEST)) as (connect, node, recorder):
        outcome: dict = {}

        def controller() -> None:
            try:
                outcome["drive"] = drive(connect, "--map", "map", "--local-map", "turtlebot3_world", "--ros2",
                                         "rmw_zenoh", "--navigate", "--ros-planner", "--goals", "1", "--robot",
                                         "unused", timeout=50, quiet=True)
            except ProgramError as e:
                outcome["error"] = e

        thread = threading.Thread(target=controller, daemon=True)
        thread.start()
        actions = ActionClient(node, "/navigate_to_pose", NAVIGATE, on_feedback=_progress_line)
        try:
            status, error = _navigate(actions, say)
        finally:
            thread.join(timeout=60)
    print(flush=True)
    if "drive" not in outcome:
        raise outcome.get("error") or ProgramError("demo --nav2: the controller did not stop")
    s = outcome["drive"].summary
    say(f"  NavigateToPose ended with status {status} (4: succeeded), error_code {error[0]} {error[1]!r}")
    say(f"  {s['reason']}")
    _say_drive(say, s, recorder, bag)
    print(json.dumps({**s, "status": status, "recorded": recorder.counts}), flush=True)
    return 0 if status == 4 and s["reached"] else 1


def _navigate(actions: ActionClient, say) -> tuple[int, tuple[int, str]]:
    """Send the goal once the navigator answers, as RViz's Nav2 panel does; its end."""
    goal = T[f"{NAVIGATE}_Goal"](pose=pose_stamped(*GOAL), behavior_tree="")
    end = time.monotonic() + 30.0
    while True:
        try:
            goal_id = actions.send_goal(goal, timeout=1.0)
            break
        except TimeoutError:
            if time.monotonic() > end:
                raise ProgramError("demo --nav2: /navigate_to_pose did not answer in 30 s") from None
    if goal_id is None:
        raise ProgramError("demo --nav2: the navigator rejected the goal")
    say(f"NavigateToPose to {GOAL[:2]}: the controller asks /compute_path_to_pose, then drives on /cmd_vel ...")
    status, result = actions.result(goal_id, timeout=60.0)
    return status, (int(result.error_code), str(result.error_msg))


def _progress_line(_goal_id: bytes, feedback) -> None:
    p = feedback.current_pose.pose.position
    print(f"\r  {feedback.navigation_time.sec:3d} s  at ({p.x:5.2f}, {p.y:5.2f})  "
          f"{feedback.distance_remaining:5.2f} m to go, about {feedback.estimated_time_remaining.sec:3d} s  "
          f"replans {feedback.number_of_recoveries}", end="", flush=True)
