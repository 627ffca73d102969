"""The ROS 2 face on loopback, checked by someone else's code.

rmw_zenoh mode: zenoh-ros2-sdk (an independent Python implementation of rmw_zenoh's wire, with
message definitions written to a temporary folder) plays the ROS 2 side: its publisher's /map
reaches the service, its service client calls /planner/get_plan and gets a path the exact-geometry
checker accepts, its subscriber receives /plan. bridge mode: a plain zenoh session with rosbags CDR
plays zenoh-bridge-ros2dds."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest
import zenoh

from planner_service.planning.maps import load_map
from planner_service.ros2.messages import (
    GET_PLAN,
    T,
    decode,
    encode,
    map_to_occupancy_grid,
    pose_stamped,
    twist,
    type_hash,
)
from planner_service.ros2.wire import Gid, Wire, qos_chunk
from planner_service.service.client import PlannerClient
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, Processes, wait_until
from tests.conftest import TB3_YAML
from tests.exact_geometry import check_path
from tests.ros2_definitions import DEFINITIONS, write_definitions

# Its module-scoped fixtures start processes: the whole module runs on one pytest-xdist worker.
pytestmark = pytest.mark.xdist_group("test_ros2")

START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5)


def serve_with_ros2(group: Processes, mode: str):
    from planner_service.tools.processes import endpoint, free_port

    connect = endpoint(free_port())
    group.start("router", "--listen", connect)
    group.start("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--ros2", mode,
                "--log-level", "info")
    return connect


def wait_for_map(connect: str, name: str = "map") -> dict:
    with PlannerClient(connect=[connect], timeout=10) as client:
        client.wait_for_service()
        return wait_until(lambda: next((m for m in client.maps() if m.name == name), None), 20,
                          f"map {name!r} installed from /map")


def plan_request_for_check(goal_tolerance: float = 0.1) -> dict:
    return {"start": list(START), "goal": list(GOAL), "motion": "dubins", "goal_tolerance": goal_tolerance}


def path_as_reply(path_msg) -> dict:
    """A nav_msgs/Path as the plan reply the exact-geometry checker judges (its length: the chords')."""
    waypoints = []
    for p in path_msg.poses:
        yaw = math.remainder(2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w), 2 * math.pi)
        waypoints.append([p.pose.position.x, p.pose.position.y, math.pi if yaw <= -math.pi else yaw])
    xy = np.array(waypoints)[:, :2]
    return {"status": "exact", "path": waypoints, "length": float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())}


# ------------------------------------------------------------------------------ rmw_zenoh


@pytest.fixture(scope="module")
def rmw():
    folder = Path(tempfile.mkdtemp(prefix="ps-", dir="/tmp"))
    # The SDK's own session: loopback only, no multicast (its defaults already say so; this says it here).
    os.environ["ZENOH_CONFIG_OVERRIDE"] = 'listen/endpoints=["tcp/127.0.0.1:0"];scouting/multicast/enabled=false'
    try:
        with Processes() as group:
            connect = serve_with_ros2(group, "rmw_zenoh")
            import zenoh_ros2_sdk as sdk

            sdk.get_registry(str(write_definitions(folder)))
            port = int(connect.rsplit(":", 1)[1])
            # The SDK keeps one session, opened by its first call that needs one: load_message_type
            # opens it to its default, tcp/127.0.0.1:7447 (another test's service, or nobody), and
            # every later router_port is then ignored. Opened here, to this module's router.
            sdk.ZenohSession.get_instance(router_port=port)
            yield sdk, port, connect, group
            sdk.ZenohSession.get_instance(router_port=port).close()
    finally:
        os.environ.pop("ZENOH_CONFIG_OVERRIDE", None)
        shutil.rmtree(folder)


def get_plan_client(sdk, port: int):
    """The SDK's GetPlan client, once its querier has matched the server (a ROS client's
    wait_for_service; the SDK's call does not wait for the server, it waits for an answer)."""
    sdk.load_message_type("nav_msgs/msg/Path")  # the SDK's service client does not load nested types itself
    request, response = DEFINITIONS["nav_msgs/srv/GetPlan.srv"].split("---\n")
    client = sdk.ROS2ServiceClient("/planner/get_plan", GET_PLAN, request_definition=request,
                                   response_definition=response, router_port=port, timeout=20)
    wait_until(lambda: client.querier.matching_status.matching, 10, "the SDK's client to see /planner/get_plan")
    return client


def start_ros_drive(group, connect: str, robot: str, result_file: Path):
    """The simulator at the classic start and a controller that takes one goal from /goal_pose,
    both on ROS topics only (their JSON robot ids differ, so /cmd_vel is the only link)."""
    sim = group.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--mode", "client",
                      "--connect", connect, "--ros2", "rmw_zenoh", "--robot", robot, module="clients.sim")
    controller = group.add(Process("--map", "map", "--local-map", "turtlebot3_world", "--mode", "client",
                                   "--connect", connect, "--ros2", "rmw_zenoh", "--goals", "1", "--robot",
                                   "unused", "--result", str(result_file), "--timeout", "60",
                                   module="clients.controller", ready="waiting for a goal"))
    return sim, controller


def sdk_grid(sdk, occupancy_map):
    """Our map as the SDK's own OccupancyGrid message fields."""
    ours = map_to_occupancy_grid(occupancy_map)
    return {"header": ours.header, "info": ours.info, "data": ours.data}


def test_rmw_zenoh_map_in_get_plan_and_plan_out(rmw):
    sdk, port, connect, _ = rmw
    received = []
    got_plan = threading.Event()

    def on_plan(msg):
        received.append(msg)
        got_plan.set()

    subscriber = sdk.ROS2Subscriber("/plan", "nav_msgs/msg/Path", on_plan, router_port=port)
    publisher = sdk.ROS2Publisher("/map", "nav_msgs/msg/OccupancyGrid", router_port=port)
    client = get_plan_client(sdk, port)
    try:
        tb3 = load_map(TB3_YAML)

        def publish_until_installed():
            publisher.publish(**sdk_grid(sdk, tb3))
            with PlannerClient(connect=[connect], timeout=5) as c:
                return next((m for m in c.maps() if m.name == "map"), None)

        info = wait_until(publish_until_installed, 20, "the SDK's /map installed")
        assert info.width == 384 and info.height == 384
        response = client.call(start=pose_stamped(*START), goal=pose_stamped(GOAL[0], GOAL[1], 0.0), tolerance=0.0)
        assert response is not None and len(response.plan.poses) > 10
        check_path(path_as_reply(response.plan), plan_request_for_check(), TB3_YAML)
        assert got_plan.wait(10), "the plan was not published on /plan"
        assert len(received[0].poses) == len(response.plan.poses)
    finally:
        for endpoint in (client, publisher, subscriber):
            endpoint.close()


def test_rmw_zenoh_nodes_appear_in_the_ros_graph(rmw):
    sdk, port, _, _ = rmw
    topics = dict(wait_until(lambda: [t for t in sdk.get_topic_names_and_types(router_port=port, timeout=1.0)
                                      if t[0] == "/plan"] or None, 10, "/plan in the graph"))
    assert topics["/plan"] == ["nav_msgs/msg/Path"]
    everything = dict(sdk.get_topic_names_and_types(router_port=port, timeout=1.0))
    assert everything.get("/map") == ["nav_msgs/msg/OccupancyGrid"]
    services = dict(sdk.get_service_names_and_types(router_port=port, timeout=1.0))
    assert services.get("/planner/get_plan") == [GET_PLAN]


def put(session, key: str, payload: bytes, **options) -> None:
    """A put that waits when the link is congested: zenoh's default drops the sample, and under load
    one of several maps sent back to back was dropped."""
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK, **options)


def test_rmw_zenoh_bad_samples_are_ignored_and_bad_requests_get_an_empty_plan(rmw):
    sdk, port, connect, group = rmw
    wire = Wire("rmw_zenoh")
    gid = Gid()
    key = wire.key("/map", "nav_msgs/msg/OccupancyGrid")
    with zenoh.open(make_config(mode="client", connect=[connect])) as session:
        put(session, key, b"\x00\x01\x00\x00garbage", attachment=gid.attachment())  # CDR that does not decode
        put(session, key.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64, b"\x00\x01\x00\x00", attachment=gid.attachment())
        grid = map_to_occupancy_grid(load_map(TB3_YAML))
        grid.info.width = 10  # data no longer width x height
        put(session, key, encode(grid, "nav_msgs/msg/OccupancyGrid"), attachment=gid.attachment())
        no_attachment = encode(map_to_occupancy_grid(load_map(TB3_YAML)), "nav_msgs/msg/OccupancyGrid")
        put(session, key, no_attachment)
        humble = key.rsplit("/", 1)[0] + "/TypeHashNotSupported"  # Humble's rmw_zenoh: accepted
        maze = map_to_occupancy_grid(load_map(TB3_YAML.parent / "maze.yaml"))
        put(session, humble, encode(maze, "nav_msgs/msg/OccupancyGrid"), attachment=gid.attachment())
        with PlannerClient(connect=[connect], timeout=5) as planner:
            def map_width():
                return next((m.width for m in planner.maps() if m.name == "map"), None)

            wait_until(lambda: map_width() == 80, 10, "the map of Humble's rmw_zenoh (no type hash) installed")
            put(session, key, encode(map_to_occupancy_grid(load_map(TB3_YAML)), "nav_msgs/msg/OccupancyGrid"),
                attachment=gid.attachment())
            wait_until(lambda: map_width() == 384, 10, "the world back")
    client = get_plan_client(sdk, port)
    try:
        in_wall = client.call(start=pose_stamped(-1.1, -1.1, 0.0), goal=pose_stamped(1.5, 1.5, 0.0), tolerance=0.0)
        assert in_wall is not None and len(in_wall.plan.poses) == 0, "a start in a wall gets an empty plan"
        odd_frame = pose_stamped(*START, frame="odom")
        assert len(client.call(start=odd_frame, goal=pose_stamped(1.5, 1.5, 0.0), tolerance=0.0).plan.poses) == 0
        good = client.call(start=pose_stamped(*START), goal=pose_stamped(GOAL[0], GOAL[1], 0.0), tolerance=0.0)
        assert len(good.plan.poses) > 10, "the service keeps serving after bad input"
    finally:
        client.close()
    server = next(p for p in group.running if "serve" in p.args)
    log = wait_until(lambda: server.output() if "type hash RIHS01_000" in server.output() else None, 10,
                     "the wrong type hash logged")
    for reason in ("not a CDR nav_msgs/msg/OccupancyGrid", "width x height", "33-byte attachment",
                   "in collision", "frame 'odom'"):
        assert reason in log, reason
    assert log.count("type hash RIHS01_000") == 1, "logged once"


# ------------------------------------------------------------------------------ bridge


def test_bridge_map_in_get_plan_and_plan_out(processes):
    """A plain zenoh session with rosbags CDR plays zenoh-bridge-ros2dds: keys are the ROS names."""
    connect = serve_with_ros2(processes, "bridge")
    plans = []
    with zenoh.open(make_config(mode="client", connect=[connect])) as session:
        session.declare_subscriber("plan", lambda s: plans.append(decode(s.payload.to_bytes(), "nav_msgs/msg/Path")))
        grid = encode(map_to_occupancy_grid(load_map(TB3_YAML)), "nav_msgs/msg/OccupancyGrid")

        def installed():
            put(session, "map", grid)
            with PlannerClient(connect=[connect], timeout=5) as c:
                return next((m for m in c.maps() if m.name == "map"), None)

        wait_until(installed, 20, "/map installed through the bridge's key")
        request = T["nav_msgs/srv/GetPlan_Request"](start=pose_stamped(*START),
                                                     goal=pose_stamped(GOAL[0], GOAL[1], 0.0), tolerance=0.0)
        replies = list(session.get("planner/get_plan", payload=encode(request, "nav_msgs/srv/GetPlan_Request"),
                                   timeout=20))
        assert len(replies) == 1 and replies[0].ok is not None
        response = decode(replies[0].ok.payload.to_bytes(), "nav_msgs/srv/GetPlan_Response")
        check_path(path_as_reply(response.plan), plan_request_for_check(), TB3_YAML)
        wait_until(lambda: plans or None, 10, "/plan published")
        assert len(plans[0].poses) == len(response.plan.poses)
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@/**/@ros2_lv/MP/**", timeout=5) if r.ok]
        assert any(t.endswith("/MP/plan/nav_msgs§msg§Path/:::") for t in tokens), tokens


def test_wire_keys_and_qos_chunks():
    assert Wire("bridge", namespace="/robot1").key("/cmd_vel", "geometry_msgs/msg/Twist") == "robot1/cmd_vel"
    assert Wire("rmw_zenoh", domain=3).key("/cmd_vel", "geometry_msgs/msg/Twist") == \
        "3/cmd_vel/geometry_msgs::msg::dds_::Twist_/" + type_hash("geometry_msgs/msg/Twist")
    assert type_hash("geometry_msgs/msg/Twist") == \
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"  # ROS2.md's table
    assert qos_chunk(10) == "::,10:,:,:,,"
    assert qos_chunk(1, transient_local=True) == ":1:,1:,:,:,,"
    assert len(Gid().attachment()) == 33
    with pytest.raises(ValueError):
        Wire("dds")
    with pytest.raises(ValueError):
        Wire("bridge", namespace="robot1/")


def test_rmw_zenoh_sim_drives_on_cmd_vel_and_publishes_odom_tf_and_scan(rmw):
    sdk, port, connect, group = rmw
    sim = group.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--mode", "client",
                      "--connect", connect, "--ros2", "rmw_zenoh", module="clients.sim")
    odoms, scans, tfs = [], [], []
    subscribers = [sdk.ROS2Subscriber("/odom", "nav_msgs/msg/Odometry", odoms.append, router_port=port),
                   sdk.ROS2Subscriber("/scan", "sensor_msgs/msg/LaserScan", scans.append, router_port=port),
                   sdk.ROS2Subscriber("/tf", "tf2_msgs/msg/TFMessage", tfs.append, router_port=port)]
    cmd = sdk.ROS2Publisher("/cmd_vel", "geometry_msgs/msg/Twist", router_port=port)
    try:
        wait_until(lambda: odoms and scans and tfs or None, 30, "odom, scan and tf from the simulator")
        assert odoms[-1].header.frame_id == "odom" and odoms[-1].child_frame_id == "base_footprint"
        assert odoms[-1].pose.pose.position.x == pytest.approx(-1.5, abs=1e-6)
        assert scans[-1].header.frame_id == "base_scan" and len(scans[-1].ranges) == 360
        assert tfs[-1].transforms[0].child_frame_id == "base_footprint"

        def moved():
            forward = twist(0.1, 0.0)
            cmd.publish(linear=forward.linear, angular=forward.angular)
            return odoms[-1].pose.pose.position.x > -1.45 or None

        wait_until(moved, 30, "the robot driving forward on /cmd_vel")
        assert any(o.twist.twist.linear.x == pytest.approx(0.1, abs=1e-6) for o in list(odoms)[-50:])
    finally:
        for endpoint in subscribers + [cmd]:
            endpoint.close()
        group.stop(sim)  # one robot on the module's ROS graph at a time


def test_rmw_zenoh_controller_drives_to_a_goal_pose_on_cmd_vel(rmw, short_tmp):
    """The whole loop on ROS 2 topics: the SDK's map and goal in, the controller's /cmd_vel driving
    the simulator (which reads only /cmd_vel), its /plan out; the drive reaches the goal."""
    sdk, port, connect, group = rmw
    publisher = sdk.ROS2Publisher("/map", "nav_msgs/msg/OccupancyGrid", router_port=port)
    goal_pub = sdk.ROS2Publisher("/goal_pose", "geometry_msgs/msg/PoseStamped", router_port=port)
    plans, commands = [], []
    plan_sub = sdk.ROS2Subscriber("/plan", "nav_msgs/msg/Path", plans.append, router_port=port)
    cmd_sub = sdk.ROS2Subscriber("/cmd_vel", "geometry_msgs/msg/Twist", commands.append, router_port=port)
    try:
        tb3 = load_map(TB3_YAML)
        wait_until(lambda: (publisher.publish(**sdk_grid(sdk, tb3)), wait_for_map(connect))[1], 20, "map")
        result_file = short_tmp / "drive.json"
        sim, controller = start_ros_drive(group, connect, "ros", result_file)
        goal = pose_stamped(0.5, -1.5, 0.0)
        wait_until(lambda: (goal_pub.publish(header=goal.header, pose=goal.pose),
                            plans or None)[1], 20, "a plan for the goal on /plan")
        code = controller.proc.wait(90)
        summary = json.loads(result_file.read_text())["summary"]
        assert code == 0 and summary["reached"], summary
        assert summary["max_cross_track"] <= 0.05
        assert max(c.linear.x for c in commands) > 0.1, "the SDK decodes the controller's /cmd_vel"
        group.stop(sim)
    finally:
        for endpoint in (publisher, goal_pub, plan_sub, cmd_sub):
            endpoint.close()


@pytest.mark.parametrize("node", ["clients.mapper", "clients.slam.node"])
def test_rmw_zenoh_mapper_maps_from_scan_and_odom_and_publishes_map_and_tf(rmw, node):
    """planner-mapper and planner-slam with --ros2: /scan and /odom alone (their JSON robot is nobody)."""
    sdk, port, connect, group = rmw
    sim = group.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--odom-noise",
                      "--mode", "client", "--connect", connect, "--ros2", "rmw_zenoh", "--robot", "mapping",
                      module="clients.sim")
    name = f"ros_built_{node.rsplit('.', 1)[-1]}"  # the service outlives each case: a map of its own
    mapper = group.start("--name", name, "--size", "5", "5", "--origin", "-2.5", "-2.5", "--period", "0.5",
                         "--connect", connect, "--ros2", "rmw_zenoh", "--robot", "nobody", module=node)
    maps, tfs = [], []
    subscribers = [sdk.ROS2Subscriber("/map", "nav_msgs/msg/OccupancyGrid", maps.append, router_port=port),
                   sdk.ROS2Subscriber("/tf", "tf2_msgs/msg/TFMessage", tfs.append, router_port=port)]
    try:
        grid = wait_until(lambda: maps[-1] if maps and (np.asarray(maps[-1].data) >= 65).sum() > 50 else None, 20,
                          "a /map with walls seen by the lidar")
        assert grid.info.width == 100 and grid.info.height == 100 and len(grid.data) == 100 * 100
        assert grid.header.frame_id == "map"
        wait_until(lambda: any(t.header.frame_id == "map" and t.child_frame_id == "odom"
                               for m in list(tfs) for t in m.transforms), 10, "map -> odom on /tf")
        wait_for_map(connect, name)  # the JSON upload goes on beside it
    finally:
        for endpoint in subscribers:
            endpoint.close()
        group.stop(mapper)
        group.stop(sim)


def test_demo_ros2_reaches_the_goal_and_writes_a_rosbag2_folder(short_tmp):
    """``make demo-ros2``: the loop on ROS 2 topics; the bag reads back (rosbags' reader, MCAP with
    ros2msg schemas) with every recorded topic in it."""
    import subprocess
    import sys

    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    bag = short_tmp / "bag"
    run = subprocess.run([sys.executable, "-m", "planner_service", "demo", "--ros2", "--bag", str(bag)],
                         capture_output=True, text=True, timeout=120, cwd=short_tmp,
                         env={**os.environ, "PLANNER_SIM_SPEED": "2"})  # twice real time: the same drive
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["reached"] and summary["max_cross_track"] <= 0.05
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        plan = next(raw for c, _, raw in reader.messages() if c.topic == "/plan")
    assert set(counts) == {"/map", "/plan", "/odom", "/cmd_vel", "/scan", "/tf"} and min(counts.values()) >= 1
    assert len(decode(plan, "nav_msgs/msg/Path").poses) > 10
    with open(next(bag.glob("*.mcap")), "rb") as f:
        assert {s.encoding for s in make_reader(f).get_summary().schemas.values()} == {"ros2msg"}


def test_serve_refuses_a_bad_ros_request_with_its_reason():
    import subprocess
    import sys

    from planner_service.tools.processes import endpoint, free_port

    run = subprocess.run([sys.executable, "-m", "planner_service", "serve", "--listen", endpoint(free_port()),
                          "--ros2", "rmw_zenoh", "--ros-request", '{"robot_radius": -1}'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and "--ros-request: robot_radius" in run.stderr


def test_rmw_zenoh_field_mode_avoids_what_scan_shows(rmw, short_tmp):
    """The potential-field exercise on ROS topics: a cylinder exactly on the start-goal line, seen
    only through /scan; the robot slides round it to the goal without touching it."""
    sdk, port, connect, group = rmw
    sim = group.start("--map", "cylinder_arena", "--pose", "1", "2", "0", "--lidar", "--mode", "client",
                      "--connect", connect, "--ros2", "rmw_zenoh", "--robot", "field", module="clients.sim")
    result_file = short_tmp / "field.json"
    import subprocess
    import sys

    code = subprocess.run([sys.executable, "-m", "clients.controller", "--map", "cylinder_arena", "--control", "field",
                           "--goal", "5", "2", "--mode", "client", "--connect", connect, "--ros2", "rmw_zenoh",
                           "--robot", "unused", "--result", str(result_file), "--timeout", "60"],
                          capture_output=True, timeout=90).returncode
    summary = json.loads(result_file.read_text())["summary"]
    assert code == 0 and summary["reached"], summary
    assert summary["min_clearance"] > 0.0, "the disc never touched the cylinder"
    group.stop(sim)


def test_a_late_subscriber_gets_the_last_map_and_a_namespace_prefixes_every_key(processes):
    """/map is transient local (a subscriber that comes later still gets the last one), and with
    --ros-namespace /robot1 the service's keys are robot1/... (bridge convention)."""
    from planner_service.ros2.node import Node
    from planner_service.tools.processes import endpoint, free_port

    connect = endpoint(free_port())
    processes.start("router", "--listen", connect)
    processes.start("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--ros2", "bridge",
                    "--ros-namespace", "/robot1")
    wire = Wire("bridge", namespace="/robot1")
    with zenoh.open(make_config(mode="client", connect=[connect], timestamping=True)) as session:
        node = Node(session, wire, "map_server")
        node.publisher("/map", "nav_msgs/msg/OccupancyGrid", transient_local=True).publish(
            map_to_occupancy_grid(load_map(TB3_YAML)))  # published once, before anyone listens
        late = []
        with zenoh.open(make_config(mode="client", connect=[connect])) as other:
            listener = Node(other, wire, "late")
            listener.subscribe("/map", "nav_msgs/msg/OccupancyGrid", late.append, transient_local=True)
            wait_until(lambda: late or None, 10, "the last /map for a late subscriber")
            listener.close()
        assert late[0].info.width == 384
        wait_for_map(connect)  # the service, under /robot1, got it too
        request = T["nav_msgs/srv/GetPlan_Request"](start=pose_stamped(*START),
                                                     goal=pose_stamped(GOAL[0], GOAL[1], 0.0), tolerance=0.0)
        replies = list(session.get("robot1/planner/get_plan", payload=encode(request, "nav_msgs/srv/GetPlan_Request"),
                                   timeout=20))
        assert len(decode(replies[0].ok.payload.to_bytes(), "nav_msgs/srv/GetPlan_Response").plan.poses) > 10
        node.close()


def test_a_new_goal_pose_replaces_the_running_one_and_a_goal_in_another_frame_is_ignored(rmw, short_tmp):
    sdk, port, connect, group = rmw
    publisher = sdk.ROS2Publisher("/map", "nav_msgs/msg/OccupancyGrid", router_port=port)
    goal_pub = sdk.ROS2Publisher("/goal_pose", "geometry_msgs/msg/PoseStamped", router_port=port)
    plans = []
    plan_sub = sdk.ROS2Subscriber("/plan", "nav_msgs/msg/Path", plans.append, router_port=port)
    try:
        wait_until(lambda: (publisher.publish(**sdk_grid(sdk, load_map(TB3_YAML))), wait_for_map(connect))[1], 20,
                   "map")
        result_file = short_tmp / "goals.json"
        sim, controller = start_ros_drive(group, connect, "goals", result_file)
        odd = pose_stamped(0.5, -1.5, 0.0, frame="odom")
        goal_pub.publish(header=odd.header, pose=odd.pose)  # ignored: goals are in frame map
        far = pose_stamped(1.5, 1.5, 0.0)
        wait_until(lambda: (goal_pub.publish(header=far.header, pose=far.pose), plans or None)[1], 20,
                   "a plan for the first goal")
        near = pose_stamped(-0.5, -1.6, 0.0)
        goal_pub.publish(header=near.header, pose=near.pose)  # replaces the far goal mid-drive
        code = controller.proc.wait(90)
        summary = json.loads(result_file.read_text())["summary"]
        assert code == 0 and summary["reached"], summary
        last = plans[-1].poses[-1].pose.position
        assert math.dist((last.x, last.y), (-0.5, -1.6)) <= 0.1, "the last plan goes to the new goal"
        assert "frame 'odom'" in controller.output()
        group.stop(sim)
    finally:
        for endpoint in (publisher, goal_pub, plan_sub):
            endpoint.close()


def test_compose_puts_an_odometry_pose_in_the_map_frame():
    from planner_service.ros2.tf import compose

    x, y, yaw = compose((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0))
    assert (x, y) == pytest.approx((1.0, 3.0)) and yaw == pytest.approx(math.pi / 2)
    assert compose((0.0, 0.0, 0.0), (0.3, -0.2, 1.0)) == pytest.approx((0.3, -0.2, 1.0))


def test_a_map_that_a_subscriber_missed_is_fetched_from_the_publishers_cache():
    """Reliable transient-local topics (/map) as rmw_zenoh sets them up: a subscriber that misses
    a sample hears of it from the publisher's heartbeat and fetches it from the publisher's cache.
    The loss is made certain by a publisher whose samples reach no other session (as a congested
    link drops a large /map); only its heartbeat and its cache do."""
    import zenoh.ext

    from planner_service.ros2.node import MISS_HEARTBEAT, Node, Publisher
    from planner_service.tools.processes import endpoint, free_port

    wire, typename = Wire("rmw_zenoh"), "nav_msgs/msg/OccupancyGrid"
    grid = map_to_occupancy_grid(load_map(TB3_YAML))
    connect = endpoint(free_port())
    with zenoh.open(make_config(mode="peer", listen=[connect], timestamping=True)) as server, \
            zenoh.open(make_config(mode="peer", connect=[connect], timestamping=True)) as robot:
        heard = []
        listener = Node(server, wire, "planner")
        listener.subscribe("/map", typename, heard.append, transient_local=True)
        map_server = Node(robot, wire, "map_server")
        raw = zenoh.ext.declare_advanced_publisher(
            robot, wire.key("/map", typename), cache=zenoh.ext.CacheConfig(max_samples=1),
            sample_miss_detection=zenoh.ext.MissDetectionConfig(sporadic_heartbeat=MISS_HEARTBEAT),
            publisher_detection=True, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        publisher = Publisher(raw, typename, Gid(), map_server.types)
        publisher.publish(grid)
        wait_until(lambda: heard or None, 10, "the first /map (from the cache: history or recovery)")
        grid.info.resolution = 0.1  # a second, different map
        publisher.publish(grid)  # the history query is long done: only a recovery brings this one
        wait_until(lambda: len(heard) > 1 or None, 10, "the second /map, recovered after its heartbeat")
        assert [round(m.info.resolution, 3) for m in heard] == [0.05, 0.1]
        raw.undeclare()
        map_server.close()
        listener.close()
