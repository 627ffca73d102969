"""Nav2's planner server interface on the service's ROS 2 face, in both conventions, checked by a
client written from the wire (tests/ros2_action_client.py) with rosidl's own type hashes.

The service plans with ``converge`` off and a 5 s limit for the default planner (so a cancel has a
running solve to stop) and one worker (so a goal after a cancel shows the place was freed);
goals that must succeed ask for ``planner_id: rrt``, which answers at its first path."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass

import numpy as np
import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import DEFAULT_GOAL_TOLERANCE
from planner_service.ros2.messages import (
    T,
    encode,
    path_message,
    planar_pose,
    pose_stamped,
    tf_message,
    transform,
    type_hash,
    types_for,
    uuid_message,
)
from planner_service.ros2.nav2_codes import THROUGH_POSES_CODES, TO_POSE_CODES, nav2_code
from planner_service.service.nav2_planner import nav2_cost
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, Processes, endpoint, free_port, wait_until
from tests.conftest import TB3_YAML
from tests.exact_geometry import check_path
from tests.ros2_action_client import KILTED_HASHES, ROSIDL_HASHES, ActionClient, Attachment, wire_key
from tests.test_ros2 import path_as_reply

pytestmark = pytest.mark.xdist_group("test_ros2_actions")

TO_POSE, THROUGH = "nav2_msgs/action/ComputePathToPose", "nav2_msgs/action/ComputePathThroughPoses"
SUCCEEDED, CANCELED, ABORTED, UNKNOWN = 4, 5, 6, 0
START, GOAL = (-1.5, -1.5, 0.0), (1.5, 1.5, 0.0)
TF_HASH = "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"  # ROS2.md's table
SLOW = {"converge": False, "time_limit": 5.0}


@dataclass
class Face:
    mode: str
    distro: str
    session: zenoh.Session
    server: Process

    def __iter__(self):  # mode, session, server
        return iter((self.mode, self.session, self.server))


@pytest.fixture(scope="module", params=[("bridge", "jazzy"), ("rmw_zenoh", "jazzy"), ("rmw_zenoh", "kilted"),
                                        ("rmw_zenoh", "humble")], ids=lambda p: "-".join(p))
def face(request):
    """The service's ROS face in one convention and release, and a zenoh session on its router."""
    mode, distro = request.param
    with Processes() as group:
        connect = endpoint(free_port())
        group.start("router", "--listen", connect)
        server = group.start("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--ros2", mode,
                             "--ros-distro", distro, "--ros-map-name", "turtlebot3_world", "--ros-request",
                             json.dumps(SLOW), "--log-level", "info")
        with zenoh.open(make_config(mode="client", connect=[connect])) as session:
            yield Face(mode, distro, session, server)


def error_of(face: Face, result) -> tuple[int, str] | None:
    """(error_code, error_msg) of a result, or None on Humble, whose results carry neither."""
    return None if face.distro == "humble" else (result.error_code, result.error_msg)


@pytest.fixture
def to_pose(face):
    client = ActionClient(face.session, face.mode, "/compute_path_to_pose", TO_POSE, face.distro)
    wait_until(lambda: client.status.messages or _ping(client), 20, "the action server up")
    yield client
    client.close()


def _ping(client: ActionClient) -> bool:
    """A result request for a goal nobody sent: answered (status UNKNOWN) once the server is up."""
    try:
        return client.get_result(bytes(16), timeout=1.0)[0] == UNKNOWN
    except AssertionError:
        return False


def goals_field(face: Face, poses: list):
    """ComputePathThroughPoses' goals: a PoseStamped[] before Kilted, a nav_msgs/Goals from it."""
    if face.distro != "kilted":
        return poses
    return types_for("kilted").T["nav_msgs/msg/Goals"](header=pose_stamped(0, 0, 0).header, goals=poses)


def goal_message(goal=GOAL, start=START, planner_id="rrt", use_start=True, frame="map"):
    return T[f"{TO_POSE}_Goal"](goal=pose_stamped(*goal, frame=frame), start=pose_stamped(*start),
                                planner_id=planner_id, use_start=use_start)


def plan(client: ActionClient, **kw):
    goal_id, accepted = client.send_goal(goal_message(**kw))
    assert accepted
    return goal_id, *client.get_result(goal_id)


def publish_tf(face, *transforms) -> None:
    mode, session, _ = face
    key = wire_key(mode, "/tf", "tf2_msgs/msg/TFMessage", TF_HASH, face.distro)
    attachment = Attachment().next() if mode == "rmw_zenoh" else None
    session.put(key, encode(tf_message(*transforms), "tf2_msgs/msg/TFMessage"), attachment=attachment)


def test_our_action_type_hashes_are_the_ones_rosidl_generates():
    for typename, rosidl in ROSIDL_HASHES.items():
        assert type_hash(typename) == f"RIHS01_{rosidl}", typename
        assert types_for("kilted").type_hash(typename) == f"RIHS01_{rosidl}", typename
    for typename, rosidl in KILTED_HASHES.items():
        assert types_for("kilted").type_hash(typename) == f"RIHS01_{rosidl}", typename
    assert types_for("humble").type_hash(TO_POSE) == "TypeHashNotSupported"
    assert types_for("humble").fields(f"{TO_POSE}_Result") == ["path", "planning_time"]
    assert types_for("jazzy").fields("nav2_msgs/srv/IsPathValid_Request") == ["path"]


def test_a_goal_is_accepted_and_its_result_is_a_valid_path_with_status_updates(face, to_pose):
    goal_id, status, result = plan(to_pose)
    assert status == SUCCEEDED and error_of(face, result) in (None, (0, ""))
    request = {"start": list(START), "goal": list(GOAL), "motion": "dubins", "goal_tolerance": 0.1}
    check_path(path_as_reply(result.path), request, TB3_YAML)
    assert result.path.header.frame_id == "map"
    assert 0 < result.planning_time.sec + result.planning_time.nanosec * 1e-9 < 5
    wait_until(lambda: to_pose.statuses_of(goal_id)[-1:] == [SUCCEEDED] or None, 5, "succeeded on the status")
    assert to_pose.statuses_of(goal_id)[0] in (1, 2)  # accepted or executing first
    again = to_pose.get_result(goal_id)  # a late get_result: the result is kept
    assert again[0] == SUCCEEDED and len(again[1].path.poses) == len(result.path.poses)


def test_two_goals_at_once_both_succeed(to_pose):
    first, ok1 = to_pose.send_goal(goal_message())
    second, ok2 = to_pose.send_goal(goal_message(goal=(0.5, -1.5, 0.0)))
    assert ok1 and ok2
    (s1, r1), (s2, r2) = to_pose.get_result(first), to_pose.get_result(second)
    assert s1 == s2 == SUCCEEDED
    end = r2.path.poses[-1].pose.position
    assert math.dist((end.x, end.y), (0.5, -1.5)) <= 0.1 and len(r1.path.poses) != len(r2.path.poses)


@pytest.mark.parametrize("kw, code, words", [
    ({"start": (-1.1, -1.1, 0.0)}, TO_POSE_CODES.start_occupied, "start_invalid"),
    ({"start": (50.0, 50.0, 0.0)}, TO_POSE_CODES.start_outside_map, "start_invalid"),
    ({"goal": (-1.1, -1.1, 0.0)}, TO_POSE_CODES.goal_occupied, "goal_invalid"),
    ({"goal": (-50.0, 3.0, 0.0)}, TO_POSE_CODES.goal_outside_map, "goal_invalid"),
    ({"goal": (math.nan, 0.0, 0.0)}, TO_POSE_CODES.goal_outside_map, "not a finite pose"),
    ({"planner_id": "astar"}, TO_POSE_CODES.invalid_planner, "unknown_planner"),
    ({"use_start": False}, TO_POSE_CODES.tf_error, "map -> base_footprint"),
    ({"frame": "camera_link"}, TO_POSE_CODES.tf_error, "frame 'camera_link'"),
], ids=["start-occupied", "start-outside", "goal-occupied", "goal-outside", "nan", "planner", "no-tf", "frame"])
def test_each_refusal_aborts_with_nav2s_error_code_and_our_message(face, to_pose, kw, code, words):
    _, status, result = plan(to_pose, **kw)
    error = error_of(face, result)
    assert status == ABORTED and (error is None or (error[0] == code and words in error[1]))
    assert len(result.path.poses) == 0


def test_nav2_codes_for_the_causes_the_service_finds_late():
    cut_off = PlanningError(ErrorCode.NO_SOLUTION, "no path: the goal is in another piece of free space")
    ran_out = PlanningError(ErrorCode.NO_SOLUTION, "no path found in 1 s (rrt, dubins motion, robot radius 0.05 m)")
    assert nav2_code(cut_off, TO_POSE_CODES, True, True) == 208
    assert nav2_code(ran_out, TO_POSE_CODES, True, True) == 207
    assert nav2_code(ran_out, THROUGH_POSES_CODES, True, True) == 307
    assert nav2_code(PlanningError(ErrorCode.BUSY, "all busy"), TO_POSE_CODES, True, True) == 200


def test_without_use_start_the_path_starts_where_tf_puts_the_robot_and_odom_goals_are_transformed(face, to_pose):
    def plan_from_tf():
        publish_tf(face, transform(0.5, 0.0, 0.0, "map", "odom"), transform(-2.0, -1.5, 0.0, "odom", "base_footprint"))
        _, status, result = plan(to_pose, goal=(0.0, -1.5, 0.0), use_start=False, frame="odom")
        return (status, result) if status == SUCCEEDED else None

    status, result = wait_until(plan_from_tf, 10, "the transforms on /tf taken")
    first, last = result.path.poses[0].pose.position, result.path.poses[-1].pose.position
    assert math.dist((first.x, first.y), (-1.5, -1.5)) <= 1e-6, "the robot's pose: map -> odom -> base_footprint"
    assert math.dist((last.x, last.y), (0.5, -1.5)) <= 0.1, "the goal moved from odom into map"


def test_cancel_stops_a_running_goal_at_once_and_its_worker_serves_the_next(face, to_pose):
    goal_id, accepted = to_pose.send_goal(goal_message(planner_id=""))  # the default: a 5 s solve
    assert accepted
    wait_until(lambda: 2 in to_pose.statuses_of(goal_id) or None, 5, "executing")
    t0 = time.monotonic()
    response = to_pose.cancel(goal_id)
    assert response.return_code == 0 and bytes(response.goals_canceling[0].goal_id.uuid) == goal_id
    status, result = to_pose.get_result(goal_id)
    assert status == CANCELED and time.monotonic() - t0 < 4.0, "canceled before the solve's 5 s"
    wait_until(lambda: to_pose.statuses_of(goal_id)[-2:] == [3, CANCELED] or None, 5,
               "canceling, then canceled, on the status topic")
    _, status, _ = plan(to_pose)  # the one worker serves again
    assert status == SUCCEEDED
    assert to_pose.cancel(goal_id).return_code == 3, "a goal that has ended: ERROR_GOAL_TERMINATED"
    everything = to_pose.cancel(bytes(16))  # the zero id and stamp: every goal; none is running
    assert everything.return_code == 0 and len(everything.goals_canceling) == 0
    slow, _ = to_pose.send_goal(goal_message(planner_id=""))
    by_stamp = to_pose.cancel(bytes(16), sec=int(time.time()) + 1)  # every goal accepted up to a second from now
    assert by_stamp.return_code == 0 and [bytes(g.goal_id.uuid) for g in by_stamp.goals_canceling] == [slow]
    assert to_pose.get_result(slow)[0] == CANCELED
    assert to_pose.cancel(bytes(range(16))).return_code == 2, "ERROR_UNKNOWN_GOAL_ID"
    assert to_pose.get_result(bytes(range(16)))[0] == UNKNOWN


def test_bad_cdr_and_a_reused_goal_id_are_refused_and_the_server_goes_on(face, to_pose):
    mode, session, server = face
    key = wire_key(mode, "/compute_path_to_pose/_action/send_goal", f"{TO_POSE}_SendGoal", distro=face.distro)
    attachment = Attachment().next() if mode == "rmw_zenoh" else None
    replies = list(session.get(key, payload=b"\x00\x01\x00\x00\x07", attachment=attachment, timeout=5))
    assert replies and replies[0].err is not None and b"not a CDR" in replies[0].err.payload.to_bytes()
    goal_id, status, _ = plan(to_pose)
    assert status == SUCCEEDED
    assert to_pose.send_goal(goal_message(), goal_id=goal_id)[1] is False, "a goal id in use is rejected"
    wait_until(lambda: "already in use" in server.output() or None, 5, "the rejection logged")
    if mode == "rmw_zenoh" and face.distro != "humble":  # another type hash: no server of that type here
        wrong = key.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64
        assert not list(session.get(wrong, payload=b"\x00\x01\x00\x00", attachment=attachment, timeout=1))
        assert plan(to_pose)[1] == SUCCEEDED, "and the server goes on"


def test_a_path_through_poses_passes_each_in_order_and_no_poses_is_refused(face):
    mode, session, _ = face
    client = ActionClient(session, mode, "/compute_path_through_poses", THROUGH, face.distro)
    try:
        via = [(0.5, -1.5, 0.0), (1.5, 0.5, math.pi / 2)]
        goal = client.types.message(f"{THROUGH}_Goal", goals=goals_field(face, [pose_stamped(*p) for p in via]),
                                    start=pose_stamped(*START), planner_id="rrt", use_start=True)
        goal_id, accepted = client.send_goal(goal)
        status, result = client.get_result(goal_id)
        assert accepted and status == SUCCEEDED, error_of(face, result)
        xy = np.array([(p.pose.position.x, p.pose.position.y) for p in result.path.poses])
        # Each leg ends anywhere within the goal tolerance of its pose, so the path may pass its last
        # pose before it ends (once: the nearest point 0.003 m from it, the end 0.097 m past it).
        nearest = [int(np.argmin(np.hypot(*(xy - p[:2]).T))) for p in via]
        assert all(np.hypot(*(xy[i] - p[:2])) <= DEFAULT_GOAL_TOLERANCE for i, p in zip(nearest, via))
        assert nearest[0] < nearest[1] and np.hypot(*(xy[-1] - via[-1][:2])) <= DEFAULT_GOAL_TOLERANCE + 1e-9
        empty = client.types.message(f"{THROUGH}_Goal", goals=goals_field(face, []), start=pose_stamped(*START),
                                     planner_id="rrt", use_start=True)
        goal_id, _ = client.send_goal(empty)
        status, result = client.get_result(goal_id)
        error = error_of(face, result)
        assert status == ABORTED and (error is None or error[0] == THROUGH_POSES_CODES.no_viapoints_given)
    finally:
        client.close()


def test_is_path_valid_on_a_planned_path_and_on_one_through_a_wall(face, to_pose):
    mode, session, _ = face
    _, status, result = plan(to_pose)
    assert status == SUCCEEDED
    types = types_for(face.distro)

    def is_path_valid(path, max_cost=254):
        key = wire_key(mode, "/is_path_valid", "nav2_msgs/srv/IsPathValid", distro=face.distro)
        request = types.message("nav2_msgs/srv/IsPathValid_Request", path=path, max_cost=max_cost)
        attachment = Attachment().next() if mode == "rmw_zenoh" else None
        reply = list(session.get(key, payload=types.encode(request, "nav2_msgs/srv/IsPathValid_Request"),
                                 attachment=attachment, timeout=10))[0]
        return types.decode(reply.ok.payload.to_bytes(), "nav2_msgs/srv/IsPathValid_Response")

    valid = is_path_valid(result.path)
    assert valid.is_valid and len(valid.invalid_pose_indices) == 0
    through_wall = path_message([(-1.5, -1.5, 0.0), (-1.3, -1.3, 0.8), (-1.1, -1.1, 0.8), (-0.9, -0.9, 0.8)])
    response = is_path_valid(through_wall)
    assert not response.is_valid and list(response.invalid_pose_indices) == [2]
    if face.distro == "kilted":  # max_cost: any inflation cost at all, and a path near walls fails
        strict = is_path_valid(result.path, max_cost=1)
        assert not strict.is_valid and len(strict.invalid_pose_indices) > 0


def test_the_controllers_ros_planner_reads_where_a_path_is_blocked(face, to_pose):
    """``planner-controller --ros-planner`` checks its path through /is_path_valid: the first
    invalid pose is where it stops short (clients/controller.py); a valid path has none."""
    from clients.ros2_planner import RosPlanner, RosValidity
    from planner_service.ros2.node import Node
    from planner_service.ros2.wire import Wire

    node = Node(face.session, Wire(face.mode, distro=face.distro), "controller_test")
    try:
        planner = RosPlanner(node, timeout=10.0)
        _, status, result = plan(to_pose)
        assert status == SUCCEEDED
        through_wall = [(-1.5, -1.5, 0.0), (-1.3, -1.3, 0.8), (-1.1, -1.1, 0.8), (-0.9, -0.9, 0.8)]
        assert planner.validate("turtlebot3_world", through_wall, 0.0525, False) == RosValidity(False, 2)
        path = [planar_pose(p.pose.position, p.pose.orientation) for p in result.path.poses]  # arcs need headings
        assert planner.validate("turtlebot3_world", path, 0.0525, False) == RosValidity(True, None)
    finally:
        node.close()


def test_nav2_cost_follows_the_inflation_layer():
    cost = nav2_cost(np.array([0.0, 0.05, 0.0525, 0.1, 0.3, 0.56]), 0.0525)
    assert list(cost[:3]) == [254, 253, 253] and 0 < cost[4] < cost[3] < 253 and cost[5] == 0


def test_frame_tree_composes_through_the_lowest_common_ancestor_and_ignores_what_is_above():
    from planner_service.ros2.tf import FrameTree, compose, inverse

    tree, now = FrameTree(max_age=2.0), time.monotonic()
    tree.set("map", "odom", (1.0, 0.5, 0.3), now)
    tree.set("/odom", "base_footprint", (0.2, -0.1, 1.0), now)  # a leading / is the same frame
    tree.set("base_footprint", "base_scan", (-0.03, 0.0, 0.0), None)  # static: never stale
    tree.set("base_footprint", "camera", (0.1, 0.0, math.pi / 2), None)
    tree.set("earth", "map", (5.0, 5.0, 0.0), now - 10.0)  # stale, above every lookup but one
    assert tree.lookup("map", "base_footprint") == pytest.approx(compose((1.0, 0.5, 0.3), (0.2, -0.1, 1.0)))
    assert tree.lookup("odom", "map") == pytest.approx(inverse((1.0, 0.5, 0.3)))
    assert tree.lookup("camera", "base_scan") == pytest.approx(compose(inverse((0.1, 0.0, math.pi / 2)),
                                                                       (-0.03, 0.0, 0.0)), abs=1e-12)
    assert tree.lookup("earth", "odom") is None, "a stale link on the way: no transform"
    assert tree.lookup("map", "nowhere") is None
    x, y, yaw = tree.transform((1.0, 0.0, 0.0), "odom", "map")
    assert (x, y) == pytest.approx(compose((1.0, 0.5, 0.3), (1.0, 0.0, 0.0))[:2])


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 40), frame=st.text(st.characters(codec="ascii", exclude_categories=["Cc"]), max_size=11),
       sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 999_999_999), status=st.integers(0, 6),
       planning=st.floats(0, 100), seed=st.integers(0, 2**32 - 1), distro=st.sampled_from(["humble", "jazzy"]))
def test_the_direct_path_cdr_is_what_rosbags_writes(n, frame, sec, nanosec, status, planning, seed, distro):
    from planner_service.ros2.path_cdr import path_cdr, plan_result_response_cdr

    rng = np.random.default_rng(seed)
    waypoints = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    at = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    path = path_message(waypoints.tolist(), frame, at)
    assert path_cdr(waypoints, frame, sec, nanosec) == encode(path, "nav_msgs/msg/Path")
    assert path_cdr(waypoints, frame, sec, nanosec) == encode(T["nav_msgs/srv/GetPlan_Response"](plan=path),
                                                              "nav_msgs/srv/GetPlan_Response")
    types = types_for(distro)
    whole = math.floor(planning)
    result = types.message(f"{TO_POSE}_Result", path=path, planning_time=T["builtin_interfaces/msg/Duration"](
        sec=whole, nanosec=int((planning - whole) * 1e9)), error_code=207, error_msg=frame)
    response = T[f"{TO_POSE}_GetResult_Response"](status=status, result=result)
    ours = plan_result_response_cdr(status, waypoints, frame, sec, nanosec, planning,
                                    *((207, frame) if distro == "jazzy" else (None, None)))
    assert ours == types.encode(response, f"{TO_POSE}_GetResult_Response")


@settings(max_examples=60, deadline=None)
@given(goals=st.lists(st.tuples(st.binary(min_size=16, max_size=16), st.integers(-2**31, 2**31 - 1),
                                st.integers(0, 2**32 - 1), st.integers(0, 6)), max_size=30))
def test_the_direct_status_array_cdr_is_what_rosbags_writes_and_reads_back(goals):
    from planner_service.ros2.status_cdr import goal_status_array_cdr, goal_status_cdr, read_goal_status_array

    ours = goal_status_array_cdr([goal_status_cdr(*goal) for goal in goals])
    array = T["action_msgs/msg/GoalStatusArray"](status_list=[T["action_msgs/msg/GoalStatus"](
        goal_info=T["action_msgs/msg/GoalInfo"](goal_id=uuid_message(goal_id),
                                                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)),
        status=status) for goal_id, sec, nanosec, status in goals])
    assert ours == encode(array, "action_msgs/msg/GoalStatusArray")
    assert read_goal_status_array(ours) == [(goal_id, status) for goal_id, _, _, status in goals]
    if goals:
        with pytest.raises(ValueError):
            read_goal_status_array(ours[:-1])


def test_ended_goals_beyond_the_kept_number_are_forgotten_oldest_first(monkeypatch):
    """One session serving and calling (its own queryables answer it): five goals that succeed at
    once, with three kept; the two oldest then get UNKNOWN, as rcl_action answers an expired goal,
    and the status array lists the three kept."""
    from planner_service.ros2 import actions
    from planner_service.ros2.action_client import ActionClient as ToolsActionClient
    from planner_service.ros2.node import Node
    from planner_service.ros2.status_cdr import read_goal_status_array
    from planner_service.ros2.wire import Wire

    monkeypatch.setattr(actions, "KEPT_GOALS", 3)
    action = "nav2_msgs/action/ComputePathToPose"
    with zenoh.open(make_config(mode="peer", listen=[endpoint(free_port())], timestamping=True)) as session:
        node = Node(session, Wire("rmw_zenoh"), "expiry")
        server = actions.ActionServer(node, "/plan_now", action,
                                      lambda goal: goal.succeed(goal.server.empty_result()))
        client = ToolsActionClient(node, "/plan_now", action)
        arrays = []
        node.subscribe("/plan_now/_action/status", "action_msgs/msg/GoalStatusArray", arrays.append,
                       transient_local=True, read=read_goal_status_array)
        ids = [client.send_goal(goal_message()) for _ in range(5)]
        # The newest first: the server answers it once it has ended (it may end after send_goal
        # returns), and by then the two oldest are forgotten.
        statuses = [client.result(goal_id)[0] for goal_id in reversed(ids)][::-1]
        assert statuses == [actions.UNKNOWN] * 2 + [actions.SUCCEEDED] * 3
        assert [g.goal_id for g in server.goals()] == ids[2:]
        wait_until(lambda: arrays and arrays[-1] == [(goal_id, actions.SUCCEEDED) for goal_id in ids[2:]], 5,
                   "a status array of the three kept goals")
        node.close()
