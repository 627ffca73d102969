"""planner-slam: scan matching, the pose graph, loop closure, replay, bad input, and the live node."""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clients.lidar import Lidar, LidarSettings
from clients.mapping import GridSpec, OccupancyGridMapper
from clients.slam.graph_slam import GraphSlam, SlamSettings
from clients.slam.matcher import LikelihoodField, Match, SearchWindow, match_scan
from clients.slam.node import build_replay_parser, run_replay
from clients.slam.pose_graph import PoseGraph
from clients.slam.scan import BadScan, scan_points
from clients.slam.se2 import between, compose, transform
from clients.slam.sensor_replay import read_log, replay, score
from clients.slam.simulated_run import ROUTES, SCANNERS, Scanner, field_of_view, simulate_run, write_log
from clients.slam.tracking import TrackingRules, correct, release_loose_direction
from planner_service.planning.catalog import resolve_map
from planner_service.planning.maps import load_map
from planner_service.tools.trajectory_error import align, ate_rmse, rpe_per_metre


@pytest.fixture(scope="module")
def building():
    return resolve_map("building")


@pytest.fixture(scope="module")
def explore_log(tb3):
    return simulate_run(ROUTES["explore"], tb3, seed=0)


def lidar(tb3, noise=0.01):
    return Lidar(tb3.obstacles(), tb3.resolution, tb3.origin[:2], LidarSettings(noise=noise), seed=1)


# ---------------------------------------------------------------------------------- front end


@pytest.mark.parametrize("offset", [(0.2, -0.15, 0.2), (-0.25, 0.1, -0.25), (0.0, 0.0, 0.0), (0.12, 0.22, 0.05)])
def test_scan_matching_recovers_a_known_offset(tb3, offset):
    scanner = lidar(tb3)
    reference_pose, true_pose = (-1.5, -1.5, 0.0), np.array([-1.2, -1.35, 0.4])
    reference = transform(reference_pose, scan_points(scanner.scan(*reference_pose, 0.0)))
    points = scan_points(scanner.scan(*true_pose, 0.2))
    prior = true_pose + offset
    found = match_scan(points, prior, LikelihoodField(reference, margin=0.3), SearchWindow(0.3, 0.3))
    assert math.hypot(*(found.pose[:2] - true_pose[:2])) <= 0.03
    assert abs(math.remainder(found.pose[2] - true_pose[2], 2 * math.pi)) <= 0.01
    assert found.response > 0.7 and np.all(np.linalg.eigvalsh(found.covariance) > 0)


def test_a_wide_match_without_a_prior_finds_the_pose_a_metre_away(tb3):
    scanner = lidar(tb3)
    reference = transform((1.0, -1.6, 1.0), scan_points(scanner.scan(1.0, -1.6, 1.0, 0.0)))
    true_pose = np.array([1.5, -1.1, 1.4])
    found = match_scan(scan_points(scanner.scan(*true_pose, 0.0)), true_pose + (-0.9, 0.6, -0.4),
                       LikelihoodField(reference, margin=1.5), SearchWindow(1.5, 0.5, candidates=5), use_penalty=False)
    assert math.hypot(*(found.pose[:2] - true_pose[:2])) <= 0.03


def test_scan_points_skip_bad_beams_and_refuse_unusable_scans():
    scan = {"angle_min": 0.0, "angle_increment": math.pi / 2, "range_min": 0.1, "range_max": 3.5,
            "ranges": [1.0, float("nan"), float("inf"), 3.5, 0.0, 0.05, 2.0, -1.0]}
    points = scan_points(scan, thin=0)
    assert np.allclose(points, [[1.0, 0.0], [-2.0, 0.0]], atol=1e-9)  # beam 0 ahead, beam 6 at 3 pi: behind
    for change, why in (({"ranges": []}, "no beams"), ({"range_max": 0.05}, "not above"),
                        ({"angle_increment": float("nan")}, "angle_increment"), ({"ranges": "x"}, "ranges")):
        with pytest.raises(BadScan, match=why):
            scan_points({**scan, **change})


# ---------------------------------------------------------------------------------- back end


def test_pose_graph_jacobian_is_the_derivative_of_its_residuals():
    rng = np.random.default_rng(0)
    g = PoseGraph()
    for _ in range(5):
        g.add_pose(rng.normal(0, 1, 3))
    for i, j in ((0, 1), (1, 2), (2, 3), (3, 4), (0, 4), (1, 3)):
        g.add_edge(i, j, rng.normal(0, 1, 3), np.diag(rng.uniform(0.01, 0.1, 3)), "match")
    args = g._arrays()
    x = np.concatenate(g.poses)
    numeric = np.empty((3 * len(g.edges) + 3, len(x)))
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = 1e-6
        numeric[:, k] = (g._residuals(x + dx, *args) - g._residuals(x - dx, *args)) / 2e-6
    assert np.allclose(g._jacobian(x, *args).toarray(), numeric, atol=1e-5)


def test_a_loop_edge_pulls_a_drifted_square_back():
    truth, z_true = [np.zeros(3)], []
    for _ in range(4):
        for _ in range(10):
            z_true.append(np.array([0.5, 0.0, 0.0]))
            truth.append(compose(truth[-1], z_true[-1]))
        z_true[-1] = np.array([0.5, 0.0, math.pi / 2])
        truth[-1] = compose(truth[-2], z_true[-1])
    g = PoseGraph()
    g.add_pose(truth[0])
    for z in z_true:  # each step measured turning 0.02 rad too far
        g.add_edge(len(g.poses) - 1, len(g.poses), z + (0, 0, 0.02), np.diag([1e-4, 1e-4, 1e-4]), "odometry")
        g.add_pose(compose(g.poses[-1], z + (0, 0, 0.02)))
    before = math.hypot(*(g.poses[-1][:2] - truth[-1][:2]))
    g.add_edge(0, len(truth) - 1, between(truth[0], truth[-1]), np.diag([1e-4, 1e-4, 1e-4]), "loop")
    g.optimize()
    assert before > 1.0 and math.hypot(*(g.poses[-1][:2] - truth[-1][:2])) < 0.02
    assert np.allclose(g.poses[0], truth[0], atol=1e-3)  # the first pose holds the frame


def test_a_match_loose_along_a_corridor_keeps_the_odometry_along_it_and_gives_the_rest():
    predicted, predicted_cov = np.array([0.30, 0.0, 0.0]), np.diag([0.03 ** 2, 0.03 ** 2, 0.03 ** 2])
    corridor = np.diag([1.0 ** 2, 0.005 ** 2, 0.005 ** 2])  # loose along x
    rules = TrackingRules()
    tracked = correct(predicted, predicted_cov, Match(np.array([0.60, 0.02, 0.01]), 0.5, corridor), rules)
    assert tracked.used == "match"
    assert abs(tracked.pose[0] - 0.30) < 0.01  # along: the odometry
    assert abs(tracked.pose[1] - 0.02) < 0.002 and abs(tracked.pose[2] - 0.01) < 0.001  # across and heading: the match
    turned = Match(np.array([0.60, 0.02, 0.31]), 0.5, corridor)  # a 17 degree jump the odometry did not see
    assert correct(predicted, predicted_cov, turned, rules).used == "ruled out"
    clear = Match(np.array([0.60, 0.02, 0.31]), 0.9, corridor)  # ... unless the match is clear: a slip
    slipped = correct(predicted, predicted_cov, clear, rules)
    assert slipped.used == "match over odometry" and abs(slipped.pose[2] - 0.31) < 0.01
    weak = Match(np.array([0.32, 0.0, 0.0]), 0.1, np.diag([1e-4] * 3))
    assert correct(predicted, predicted_cov, weak, rules).used == "weak"


def test_a_loop_match_is_trusted_only_across_the_direction_it_cannot_tell():
    across = np.diag([0.02 ** 2, 0.02 ** 2, 0.01 ** 2])
    assert release_loose_direction(across, 0.2) is across
    c, s = math.cos(0.5), math.sin(0.5)
    rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    corridor = rotation @ np.diag([0.5 ** 2, 0.02 ** 2, 0.01 ** 2]) @ rotation.T  # an aisle at 0.5 rad
    released = release_loose_direction(corridor, 0.2)
    values, vectors = np.linalg.eigh(released[:2, :2])
    assert values[1] > 100 and abs(abs(vectors[:, 1] @ (c, s)) - 1) < 1e-9  # free along the aisle
    assert math.isclose(values[0], 0.02 ** 2) and released[2, 2] == corridor[2, 2]  # kept across, and the heading
    assert release_loose_direction(np.diag([0.5 ** 2, 0.4 ** 2, 0.01 ** 2]), 0.2) is None  # loose both ways


def test_a_half_scanner_in_look_alike_corridors_closes_the_building_loop(building):
    """The 180-degree scanner sees the corridor ahead only: a corner match once turned the estimate
    15 degrees, and closures slid a metre along the corridor, until odometry gated the one and
    the others were trusted only across the corridor."""
    s = score(replay(simulate_run(ROUTES["building_loop"], building, seed=0, scanner=SCANNERS["front180"])))
    assert s["odometry"]["end_error_m"] > 1.0
    assert s["slam"]["ate_rmse_m"] < 0.1 and s["slam"]["end_error_m"] < 0.2


def test_a_drifted_loop_is_closed_by_slam_and_the_end_error_drops(tb3):
    """Scan matching off (odometry only between keyframes), so only the loop closure can remove the drift."""
    events = simulate_run(ROUTES["ring"], tb3, seed=3)
    closed = replay(events, SlamSettings(min_match_response=2.0))
    left_open = replay(events, SlamSettings(min_match_response=2.0, loop_min_chain=10 ** 6))
    assert closed.slam.graph.loop_count >= 1 and left_open.slam.graph.loop_count == 0
    drifted, fixed = score(left_open)["slam"]["end_error_m"], score(closed)["slam"]["end_error_m"]
    assert drifted > 0.5 and fixed < 0.15 and fixed < drifted / 4


def test_a_false_loop_closure_is_refused_and_the_graph_is_left_as_it_was():
    """A closure to a look-alike place 1.5 m off, as tight as a real match, after a true one: the
    optimised graph's cost grows far beyond the chi-square bound, so it is refused and the poses
    and edges are what they were; the true closure was taken."""
    truth = [np.zeros(3)]
    for step in range(40):  # a 5 m square
        truth.append(compose(truth[-1], (0.5, 0.0, math.pi / 2 if step % 10 == 9 else 0.0)))
    slam = GraphSlam()
    graph = slam.graph
    graph.add_pose(truth[0])
    odometry_cov = np.diag([0.02 ** 2, 0.02 ** 2, 0.01 ** 2])
    for k in range(1, len(truth)):
        z = between(truth[k - 1], truth[k]) + (0.0, 0.0, 0.005)  # the heading drifts
        graph.add_edge(k - 1, k, z, odometry_cov, "odometry")
        graph.add_pose(compose(graph.poses[-1], z))
    tight = np.diag([0.02 ** 2, 0.02 ** 2, 0.005 ** 2])
    last = len(truth) - 1
    assert slam.add_loop(0, last, between(truth[0], truth[last]), tight) == ""
    assert graph.loop_count == 1
    poses, edges = [p.copy() for p in graph.poses], len(graph.edges)
    look_alike = between(truth[5], truth[25]) + (1.5, 0.0, 0.0)
    why = slam.add_loop(5, 25, look_alike, tight)
    assert "rejects it" in why or "breaks" in why
    assert len(graph.edges) == edges and all(np.array_equal(a, b) for a, b in zip(poses, graph.poses))
    assert slam.add_loop(5, 25, between(truth[5], truth[25]), tight) == ""  # the true one still fits


def test_loop_candidates_are_the_nearest_keyframe_of_each_visit_nearest_visits_first():
    """Along a corridor (keyframes 0.3 m apart), back the other way 0.08 m beside it, along it
    again 0.07 m to the other side, then a keyframe 2 mm beside x = 2.7 m once more: one candidate per
    earlier visit within loop_radius, each that visit's nearest keyframe (x = 2.7 m), the nearer
    visits first; at most loop_candidates of them; none beyond loop_radius."""
    out = [(0.3 * i, 0.0, 0.0) for i in range(20)]
    back = [(0.3 * i, 0.08, math.pi) for i in reversed(range(20))]
    again = [(0.3 * i, -0.07, 0.0) for i in range(20)]
    poses = np.array(out + back + again + [(2.7, 0.002, 0.0)], float)
    settings = dict(loop_radius=1.0, loop_min_chain=5)
    slam = GraphSlam(SlamSettings(**settings, loop_candidates=4))
    for pose in poses:
        slam.graph.add_pose(pose)
    k = len(poses) - 1
    old = poses[:k - slam.settings.loop_min_chain + 1, :2]  # the keyframes at least 5 back
    assert slam._loop_candidates(k, old) == [9, 49, 30]
    slam.settings = SlamSettings(**settings, loop_candidates=1)
    assert slam._loop_candidates(k, old) == [9]
    slam.settings = SlamSettings(loop_radius=0.003, loop_min_chain=5)
    assert slam._loop_candidates(k, old) == [9]
    slam.settings = SlamSettings(loop_radius=0.001, loop_min_chain=5)
    assert slam._loop_candidates(k, old) == []


def test_slam_beats_odometry_on_the_explore_drive(explore_log, tb3):
    run = replay(explore_log)
    s = score(run)
    assert s["odometry"]["end_error_m"] > 0.25  # the run drifts, or this says nothing
    assert s["slam"]["ate_rmse_m"] < 0.05 and s["slam"]["end_error_m"] < s["odometry"]["end_error_m"] / 4
    keyframes = run.slam.keyframes
    steps = [between(a.odom, b.odom) for a, b in zip(keyframes[:-1], keyframes[1:])]
    assert all(math.hypot(d[0], d[1]) >= 0.3 or abs(d[2]) >= 0.3 for d in steps)  # keyframes only when due


def test_turning_on_the_spot_makes_keyframes():
    slam = GraphSlam()
    scan = {"angle_min": 0.0, "angle_increment": 2 * math.pi / 360, "range_min": 0.1, "range_max": 3.5,
            "ranges": [2.0] * 360}
    for k in range(20):
        slam.add_odometry(k * 0.2, (0.0, 0.0, k * 0.1))
        slam.add_scan(k * 0.2, scan)
    assert len(slam.keyframes) >= 6  # 1.9 rad of turning, a keyframe every 0.3 rad


# ---------------------------------------------------------------------------------- replay


@pytest.mark.parametrize("scanner", ["hokuyo", "front180", "sparse90"])
def test_other_scanners_are_matched_too(tb3, scanner):
    s = score(replay(simulate_run(ROUTES["explore"], tb3, seed=4, scanner=SCANNERS[scanner])))
    assert s["slam"]["ate_rmse_m"] < 0.05 and s["slam"]["end_error_m"] < s["odometry"]["end_error_m"] / 3


def test_a_scanner_facing_forwards_reports_the_front_beams_in_angle_order():
    scan = {"angle_min": 0.0, "angle_increment": math.pi / 2,
            "ranges": [1.0, 2.0, 3.0, 4.0]}  # front, left, back, right
    front = field_of_view(scan, 180)
    assert front["ranges"] == [4.0, 1.0] and front["angle_min"] == -math.pi / 2 and front["angle_max"] == 0.0
    assert np.allclose(scan_points({**front, "range_min": 0.1, "range_max": 5.0}, thin=0), [[0.0, -4.0], [1.0, 0.0]])
    assert field_of_view(scan, 360) is scan


def test_replay_of_a_recorded_log_is_deterministic(explore_log, tmp_path):
    write_log(explore_log, tmp_path / "run.jsonl")
    outputs = []
    for name in ("a", "b"):
        args = build_replay_parser().parse_args([str(tmp_path / "run.jsonl"), "--out", str(tmp_path / name), "--truth"])
        assert run_replay(args) == 0
        outputs.append([(tmp_path / name / f).read_bytes() for f in ("trajectory.jsonl", "map.pgm", "map.yaml")])
    assert outputs[0] == outputs[1]
    lines = outputs[0][0].decode().splitlines()
    assert len(lines) == sum("scan" in e for e in explore_log)  # one estimate per scan
    assert set(json.loads(lines[0])) == {"t", "x", "y", "yaw"}
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["score"]["slam"]["ate_rmse_m"] < 0.05
    built = load_map(tmp_path / "a" / "map.yaml")
    assert built.resolution == 0.05 and (built.cells == 0).sum() > 1000  # a map_server map, mostly free


def test_a_scanner_mounted_off_centre_is_replayed_from_where_it_sits(tb3, tmp_path):
    mount = (-0.1, 0.0, 0.0)  # 10 cm behind the centre: a turn on the spot moves it
    events = simulate_run(ROUTES["ring"], tb3, seed=0, scanner=Scanner(LidarSettings(noise=0.01), mount=mount))
    write_log(events, tmp_path / "run.jsonl")
    ate = {}
    for name, flags in (("mounted", ["--scanner-mount", "-0.1", "0", "0"]), ("centred", [])):
        args = build_replay_parser().parse_args([str(tmp_path / "run.jsonl"), "--out", str(tmp_path / name), "--truth",
                                                 *flags])
        assert run_replay(args) == 0
        ate[name] = json.loads((tmp_path / name / "summary.json").read_text())["score"]["slam"]["ate_rmse_m"]
    assert ate["mounted"] < 0.015 and ate["centred"] > 2 * ate["mounted"]


def test_a_bad_log_line_is_named_and_the_replay_goes_on(explore_log, tmp_path):
    lines = [json.dumps(e) for e in explore_log[:400]]
    lines[2] = "{not json"
    lines[5] = json.dumps({"t": float("nan"), "odom": {"x": 0, "y": 0, "yaw": 0}})  # Python writes NaN
    lines[7] = json.dumps({"t": 1.0, "odom": {}, "scan": {}})
    (tmp_path / "bad.jsonl").write_text("\n".join(lines) + "\n")
    warnings = []
    events = list(read_log(tmp_path / "bad.jsonl", warn=warnings.append))
    assert len(events) == 397
    assert [w.split(": ")[0] for w in warnings] == [f"{tmp_path / 'bad.jsonl'}:{n}" for n in (3, 6, 8)]
    assert "not JSON" in warnings[0] and '"t"' in warnings[1] and "exactly one" in warnings[2]
    assert replay(events).slam.keyframes


# ---------------------------------------------------------------------------------- bad input


def test_bad_scans_and_odometry_are_skipped_and_a_jump_is_a_kidnapping(explore_log):
    said = []
    slam = GraphSlam(log=said.append)
    scans = [e for e in explore_log if "scan" in e]
    odoms = [e for e in explore_log if "odom" in e]
    slam.add_odometry(odoms[0]["t"], odoms[0]["odom"])
    first = slam.add_scan(scans[0]["t"], scans[0]["scan"])
    t = scans[1]["t"]
    for k, value in enumerate((float("nan"), float("inf"))):  # no returns: a pose from odometry, nothing matched
        assert slam.add_scan(t + k * 1e-3, {**scans[1]["scan"], "ranges": [value] * 360}) is not None
    huge = {**scans[1]["scan"], "range_max": 1e300, "ranges": [1e200] * 180 + [1e300] * 180}
    assert slam.add_scan(t + 0.005, huge) is not None  # no usable return: odometry only, and no huge grid
    mapper = OccupancyGridMapper(GridSpec(40, 40, 0.05, (-1.0, -1.0)))
    mapper.update(huge, (0.0, 0.0, 0.0))  # beams end at the grid's far corner, not at 1e300 m
    assert (mapper.occupancy() >= 0).sum() > 1000
    assert slam.add_scan(t + 0.01, {**scans[1]["scan"], "ranges": []}) is None
    assert slam.add_scan(t + 0.02, {**scans[1]["scan"], "range_max": 0.05}) is None
    assert slam.add_scan(scans[1]["t"] - 1.0, scans[1]["scan"]) is None  # out of time order
    assert not slam.add_odometry(math.nan, (0, 0, 0)) and not slam.add_odometry(1.0, ("x", 0, 0))
    # the odometry jumps 5 m: the estimate must not
    x, y, yaw = odoms[0]["odom"]["x"] + 5.0, odoms[0]["odom"]["y"], odoms[0]["odom"]["yaw"]
    assert slam.add_odometry(scans[1]["t"] + 0.5, (x, y, yaw))
    after = slam.current_pose()
    assert slam.kidnaps == 1 and any("kidnapping" in line for line in said)
    assert math.hypot(*(after[:2] - first[:2])) < 0.1
    gap = slam.add_odometry(scans[1]["t"] + 10.5, (x + 1.5, y, yaw))  # 1.5 m in 10 s: messages lost, not a kidnapping
    assert gap and slam.kidnaps == 1
    reasons = " | ".join(slam.skipped)
    for expected in ("no beams", "range_max", "out of time order", "finite"):
        assert expected in reasons


scan_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10), st.none(),
                        st.text(max_size=3))


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(["angle_min", "angle_increment", "range_min", "range_max", "ranges", "pose",
                                        "time"]),
                       st.one_of(scan_values, st.lists(scan_values, max_size=40)), max_size=7),
       st.floats(allow_nan=True, allow_infinity=True))
def test_any_scan_message_is_taken_or_skipped_never_a_crash(message, t):
    slam = GraphSlam()
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    pose = slam.add_scan(t, message)
    assert pose is None or np.isfinite(pose).all()
    assert slam.current_pose() is None or np.isfinite(slam.current_pose()).all()


# ---------------------------------------------------------------------------------- scoring


def test_ate_ignores_where_the_frame_sits_and_rpe_measures_drift():
    s = np.linspace(0, 10, 200)
    truth = np.column_stack((s, np.sin(s), np.zeros_like(s)))
    c, si = math.cos(0.7), math.sin(0.7)
    moved = truth[:, :2] @ np.array([[c, si], [-si, c]]) + (3.0, -2.0)
    assert ate_rmse(moved, truth) < 1e-9
    rotation, _ = align(moved, truth[:, :2])
    assert math.isclose(math.atan2(rotation[1, 0], rotation[0, 0]), -0.7, abs_tol=1e-9)
    assert math.isclose(ate_rmse(truth[:, :2] + (0.0, 0.1) * np.sign(np.sin(7 * s))[:, None], truth), 0.1, rel_tol=0.05)
    scaled = truth.copy()
    scaled[:, :2] *= 1.02
    assert math.isclose(rpe_per_metre(scaled, truth), 0.02, rel_tol=0.05)


# ---------------------------------------------------------------------------------- live


def test_the_slam_node_follows_the_robot_and_its_map_reaches_the_service_and_plans_validly(processes, tmp_path):
    import zenoh

    from planner_service.service.client import PlannerClient
    from planner_service.service.zenoh_config import make_config
    from planner_service.tools.processes import endpoint, free_port, wait_until
    from tests.exact_geometry import check_path

    connect = endpoint(free_port())
    processes.start("router", "--listen", connect)
    (tmp_path / "none").mkdir()
    processes.start("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--maps",
                    str(tmp_path / "none"), "--log-level", "warning")
    sim = processes.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--odom-noise",
                          "--odom-bias", "5", "--seed", "2", "--mode", "client", "--connect", connect,
                          module="clients.sim")
    node = processes.start("--name", "slam_built", "--size", "6", "6", "--origin", "-3", "-3", "--period", "0.3",
                           "--save", str(tmp_path), "--connect", connect, module="clients.slam.node")
    latest = {}
    uploads = threading.Semaphore(0)
    session = zenoh.open(make_config(mode="client", connect=[connect]))
    try:
        subs = [session.declare_subscriber(f"robot/robot1/{key}", lambda s, key=key: latest.__setitem__(
                    key, json.loads(s.payload.to_bytes()))) for key in ("pose", "slam_pose", "odom")]
        subs.append(session.declare_subscriber("planner/events/maps/slam_built", lambda _s: uploads.release()))
        cmd = session.declare_publisher("robot/robot1/cmd_vel")
        pace = threading.Event()

        def drove_far() -> bool:
            cmd.put(json.dumps({"v": 0.2, "w": 0.0}))
            pace.wait(0.1)  # the command rate, not a synchronisation
            return "slam_pose" in latest and latest["pose"]["x"] > -0.9

        wait_until(drove_far, 20, "the robot to drive 0.6 m")
        truth, estimate, odom = latest["pose"], latest["slam_pose"], latest["odom"]
        assert math.hypot(estimate["x"] - truth["x"], estimate["y"] - truth["y"]) < 0.05
        assert {"x", "y", "yaw", "v", "w", "t"} <= set(estimate) and odom["t"] >= estimate["t"] - 0.5
        processes.stop(sim)  # no more scans: the map stops changing
        for _ in range(2):  # two uploads after the last scan: the service has the final map
            assert uploads.acquire(timeout=10)
        request = {"start": [-1.45, -1.5, 0.0], "goal": [-0.95, -1.5], "motion": "holonomic",
                   "planner": "informed_rrtstar", "time_limit": 0.5}
        with PlannerClient(session=session, timeout=30) as client:
            reply = client.plan("slam_built", request["start"], request["goal"], motion="holonomic",
                                planner="informed_rrtstar", time_limit=0.5).wire()
        processes.stop(node)  # saves the map it uploaded and the trajectory
        check_path(reply, request, tmp_path / "slam_built.yaml")
        trajectory = [json.loads(line) for line in (tmp_path / "trajectory.jsonl").read_text().splitlines()]
        assert len(trajectory) > 10 and trajectory[-1]["x"] > -1.0
    finally:
        session.close()
