"""Planning end to end in-process: real maps, real OMPL, paths judged by an independent check."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

from planner_service.planning.maps import load_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import DEFAULT_PREFERRED_CLEARANCE, parse_plan_request
from tests.conftest import CLASSIC, MAPS, TB3_YAML, box_map, sealed_room_pixels, write_map
from tests.exact_geometry import check_path

MOTIONS = ["holonomic", "dubins", "reeds_shepp"]
PLANNERS = ["rrt", "rrtstar", "informed_rrtstar"]


def run(maps, **fields):
    request = {**CLASSIC, **fields}
    return request, plan(parse_plan_request(request), maps)


@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("planner", PLANNERS)
def test_every_planner_and_motion_solves_the_classic_query(tb3, planner, motion):
    """The planners themselves (the shortest path: a margin's first try would take part of the
    short time limit; the clearance's own tests are below)."""
    request, result = run({tb3.name: tb3}, planner=planner, motion=motion, time_limit=0.3,
                          waypoint_spacing=0.02, clearance={"weight": 0})
    reply = result.reply.wire()
    assert reply["status"] == "exact"
    assert reply["map"] == "turtlebot3_world" and reply["motion"] == motion
    check_path(reply, request, TB3_YAML)
    assert reply["length"] >= math.dist(CLASSIC["start"][:2], CLASSIC["goal"]) - CLASSIC["goal_tolerance"]
    # The last planner's tree: the optimiser's, or its start alone where the first path took all the
    # time (the default's first path, its lattice search and hand-over, on a loaded machine)
    assert reply["stats"]["validity_checks"] > 0 and reply["stats"]["tree_size"] >= 1


@pytest.mark.parametrize("motion", MOTIONS)
def test_unsimplified_path_is_valid_too(tb3, motion):
    request, result = run({tb3.name: tb3}, planner="rrt", motion=motion, simplify=False)
    check_path(result.reply.wire(), request, TB3_YAML)
    assert result.reply.stats.raw_length == pytest.approx(result.reply.length)


def test_simplifying_never_lengthens_the_path(tb3):
    for seed in range(3):
        _, raw = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=seed, simplify=False)
        _, simple = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=seed)
        assert simple.reply.stats.raw_length == pytest.approx(raw.reply.length)
        assert simple.reply.length <= raw.reply.length + 1e-9


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_a_goal_with_heading_is_reached_with_that_heading(tb3, motion):
    request, result = run({tb3.name: tb3}, planner="rrt", motion=motion, goal=[1.5, 1.5, math.pi / 2],
                          time_limit=2.0)
    reply = result.reply.wire()
    check_path(reply, request, TB3_YAML)  # the arcs join the poses, so the heading is driven, not written
    assert abs(math.remainder(reply["path"][-1][2] - math.pi / 2, 2 * math.pi)) <= 0.1 + 1e-9


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_a_robot_facing_west_plans_from_yaw_pi_to_a_goal_facing_west(tb3, motion):
    """Yaw exactly pi (the start of an OccupancyGrid robot facing -x) is in the contract's
    (-pi, pi]; OMPL's SO2 takes [-pi, pi) and once refused it as an invalid start and goal."""
    request, result = run({tb3.name: tb3}, planner="rrt", motion=motion, start=[-1.5, -1.5, math.pi],
                          goal=[1.5, 1.5, math.pi], time_limit=2.0)
    reply = result.reply.wire()
    check_path(reply, request, TB3_YAML)
    assert abs(math.remainder(reply["path"][-1][2] - math.pi, 2 * math.pi)) <= 0.1 + 1e-9


def test_holonomic_headings_follow_the_travel_and_the_goal_heading_is_a_turn_in_place(tb3):
    _, result = run({tb3.name: tb3}, planner="rrt", motion="holonomic", goal=[1.5, 1.5, 2.0], seed=2)
    path = np.array(result.reply.path.tolist())
    travel = np.arctan2(np.diff(path[:, 1]), np.diff(path[:, 0]))
    # The start keeps its heading; every pose between faces along the travel, into the segment
    # that ends there (so at a corner the robot turns in place before going on).
    assert path[0, 2] == CLASSIC["start"][2] and abs(travel[0]) > 0.1
    facing = [min(abs(math.remainder(path[i, 2] - travel[i], 2 * math.pi)),
                  abs(math.remainder(path[i, 2] - travel[i - 1], 2 * math.pi))) for i in range(1, len(path) - 1)]
    assert max(facing) < 1e-6
    assert abs(math.remainder(path[-1, 2] - 2.0, 2 * math.pi)) < 1e-9
    assert abs(math.remainder(travel[-1] - 2.0, 2 * math.pi)) > 0.1, "this query arrives at another heading"


@pytest.mark.parametrize("motion", MOTIONS)
def test_same_seed_same_path(tb3, motion):
    _, a = run({tb3.name: tb3}, planner="rrt", motion=motion, seed=7)
    _, b = run({tb3.name: tb3}, planner="rrt", motion=motion, seed=7)
    _, c = run({tb3.name: tb3}, planner="rrt", motion=motion, seed=8)
    assert a.reply.path.tolist() == b.reply.path.tolist()
    assert a.reply.path.tolist() != c.reply.path.tolist()


def test_seeded_optimising_planner_is_reproducible_with_an_iteration_budget(tb3):
    fields = dict(planner="informed_rrtstar", motion="dubins", seed=3, max_iterations=300, time_limit=10)
    _, a = run({tb3.name: tb3}, **fields)
    _, b = run({tb3.name: tb3}, **fields)
    assert a.reply.path.tolist() == b.reply.path.tolist()
    assert a.reply.stats.iterations == 300


def test_target_length_stops_an_optimising_planner_early(tb3):
    fields = dict(planner="informed_rrtstar", motion="holonomic", seed=5, max_iterations=3000, time_limit=30,
                  simplify=False)
    _, early = run({tb3.name: tb3}, target_length=4.6, **fields)
    _, full = run({tb3.name: tb3}, **fields)
    assert early.reply.stats.raw_length <= 4.6 < full.reply.stats.raw_length + 0.4
    assert early.reply.stats.iterations < full.reply.stats.iterations == 3000
    assert early.time_to_target is not None and full.time_to_target is None


def test_planning_on_a_map_of_our_own_through_a_door(bundled_maps):
    request, result = run(bundled_maps, map="door", start=[1.0, 1.5, 0.0], goal=[5.0, 1.5], motion="dubins",
                          planner="rrtstar", time_limit=0.5)
    check_path(result.reply.wire(), request, MAPS / "door.yaml")
    xs = np.array(result.reply.path.tolist())[:, 0]
    crossing = np.array(result.reply.path.tolist())[np.argmin(np.abs(xs - 3.0))]
    assert 1.35 < crossing[1] < 1.65, "the only way through is the door"


@pytest.mark.parametrize("name, start, goal", [
    ("maze", [0.4, 0.4, 0.0], [3.6, 3.6]),
    ("forest", [0.5, 2.0, 0.0], [5.5, 2.0]),
])
def test_harder_maps(bundled_maps, name, start, goal):
    # RRT stops at its first path: the limit is a bound (about 3 s in the maze alone, more under the
    # suite's load), not the time taken
    request, result = run(bundled_maps, map=name, start=start, goal=goal, motion="reeds_shepp",
                          planner="rrt", time_limit=15.0)
    check_path(result.reply.wire(), request, MAPS / f"{name}.yaml")


@pytest.mark.parametrize("fields, code, words", [
    ({"map": "nowhere"}, ErrorCode.UNKNOWN_MAP, "no map named 'nowhere'"),
    ({"planner": "astar"}, ErrorCode.UNKNOWN_PLANNER, "unknown planner 'astar'"),
    ({"motion": "teleport"}, ErrorCode.UNKNOWN_PLANNER, "unknown motion model 'teleport'"),
    ({"start": [0.0, 0.0, 0.0]}, ErrorCode.START_INVALID, "in collision"),
    ({"start": [50.0, 0.0, 0.0]}, ErrorCode.START_INVALID, "outside map"),
    ({"goal": [1.1, 1.1]}, ErrorCode.GOAL_INVALID, "in collision"),
    ({"goal": [-30.0, 2.0]}, ErrorCode.GOAL_INVALID, "outside map"),
    ({"robot_radius": 0.6}, ErrorCode.START_INVALID, "robot radius 0.6"),
])
def test_errors_name_the_problem(tb3, fields, code, words):
    with pytest.raises(PlanningError) as info:
        run({tb3.name: tb3}, **fields)
    assert info.value.code is code
    assert words in info.value.message


@pytest.mark.parametrize("name, ompl_class", [("RRT", "RRT"), (" rrt ", "RRT"), ("rrtstar", "RRTstar"),
                                              ("RRTSTAR", "RRTstar"), ("informed_rrtstar", "InformedRRTstar"),
                                              ("informedrrtstar", "InformedRRTstar"), ("rrtconnect", "RRTConnect"),
                                              ("BITSTAR", "BITstar")])
def test_planner_names_are_accepted_case_insensitively(tb3, name, ompl_class):
    _, result = run({tb3.name: tb3}, planner=name, motion="holonomic", time_limit=0.2)
    assert result.reply.planner == ompl_class


def test_a_sealed_off_goal_gives_no_solution_within_the_time_limit(tmp_path):
    m = load_map(write_map(tmp_path, "sealed", sealed_room_pixels()))
    for planner in ("rrt", "informed_rrtstar"):
        t0 = time.perf_counter()
        with pytest.raises(PlanningError) as info:
            run({m.name: m}, map="sealed", start=[0.5, 1.0, 0.0], goal=[2.25, 1.0], planner=planner,
                motion="dubins", time_limit=0.5)
        assert info.value.code is ErrorCode.NO_SOLUTION
        assert "the goal's region is cut off from the start" in info.value.message
        assert time.perf_counter() - t0 < 5.0, "a sealed goal must never hang"


def test_no_solution_for_a_reachable_goal_says_it_is_reachable(tb3):
    with pytest.raises(PlanningError) as info:
        run({tb3.name: tb3}, planner="rrt", motion="dubins", time_limit=0.01, max_iterations=1)
    assert info.value.code is ErrorCode.NO_SOLUTION
    assert "reachable through free space for a robot that turns in place" in info.value.message


def test_approximate_answers_only_when_asked(tmp_path):
    m = load_map(write_map(tmp_path, "sealed", sealed_room_pixels()))
    _, result = run({m.name: m}, map="sealed", start=[0.5, 1.0, 0.0], goal=[2.25, 1.0], planner="rrt",
                    motion="holonomic", time_limit=0.3, allow_approximate=True)
    assert result.reply.status == "approximate"
    assert result.reply.goal_distance > 0.1


def test_unknown_is_free_plans_through_unknown_cells(tmp_path):
    img = box_map(60, 20)
    img[1:-1, 30] = 205  # an unknown band cutting the map in two
    band_yaml = write_map(tmp_path, "band", img)
    m = load_map(band_yaml)
    with pytest.raises(PlanningError) as info:
        run({m.name: m}, map="band", start=[0.5, 0.5, 0.0], goal=[2.5, 0.5], planner="rrt",
            motion="holonomic", time_limit=0.3)
    assert info.value.code is ErrorCode.NO_SOLUTION
    request, result = run({m.name: m}, map="band", start=[0.5, 0.5, 0.0], goal=[2.5, 0.5], planner="rrt",
                          motion="holonomic", time_limit=0.3, unknown_is_free=True)
    check_path(result.reply.wire(), request, band_yaml)


@pytest.mark.parametrize("motion", MOTIONS)
def test_a_start_that_meets_the_goal_is_answered_with_the_start_alone(tb3, motion):
    start = [-1.5, -1.5, -6.1e-5]  # a hair from heading 0: a car-like model would make a maneuver of it
    _, result = run({tb3.name: tb3}, planner="rrtstar", motion=motion, start=start, goal=[-1.47, -1.5])
    assert result.reply.status == "exact" and result.reply.length == 0.0
    assert result.reply.path.tolist() == [start]
    _, moving = run({tb3.name: tb3}, planner="rrt", motion=motion, start=start, goal=[-1.47, -1.5, 1.5])
    assert len(moving.reply.path.tolist()) > 1, "a goal heading it does not meet still needs a path"


def test_a_replan_with_a_still_valid_previous_path_answers_with_it_and_a_blocked_one_is_replanned(tb3):
    """The rest of the path the robot drives, sent back as previous_path: still valid, it is the
    answer at once (stopped: previous_path); one that runs through a wall is planned anew."""
    first = run({tb3.name: tb3}, planner="rrt", time_limit=2.0)[1].reply
    rest = first.path[20:]
    request, result = run({tb3.name: tb3}, start=rest[0].tolist(), previous_path=rest[1:].tolist())
    reply = result.reply.wire()
    check_path(reply, request, TB3_YAML)
    assert reply["stopped"] == "previous_path" and reply["length"] <= first.length
    blocked = (rest + (0.0, 0.6, 0.0)).tolist()  # the same shape 0.6 m north: through the pillars
    request, result = run({tb3.name: tb3}, start=rest[0].tolist(), previous_path=blocked)
    reply = result.reply.wire()
    check_path(reply, request, TB3_YAML)
    assert reply["stopped"] != "previous_path"


@pytest.mark.parametrize("previous_path", [[[0, 0]], [[0, 0, "x"]], [], [[0.0, 0.0, float("nan")]]])
def test_a_malformed_previous_path_is_an_invalid_request(previous_path):
    with pytest.raises(PlanningError) as e:
        parse_plan_request({**CLASSIC, "previous_path": previous_path})
    assert e.value.code is ErrorCode.INVALID_REQUEST and "previous_path" in e.value.message


# ------------------------------------------------------------------------------ clearance


@pytest.mark.parametrize("motion", MOTIONS)
def test_a_preferred_clearance_is_kept_along_the_whole_path_where_the_route_has_room(tb3, motion):
    """turtlebot3_world's classic query passes pillars 1-2 cm away by default; asked for 0.15 m,
    the whole curve (not only the waypoints, judged by the exact checker) keeps 0.15 m."""
    request, result = run({tb3.name: tb3}, motion=motion, clearance={"preferred": 0.15})
    reply = result.reply
    assert reply.clearance_margin == 0.15
    check_path(reply.wire(), request, TB3_YAML)
    check_path(with_margin(reply), {**request, "robot_radius": request["robot_radius"] + 0.15 - 1e-3}, TB3_YAML)
    assert reply.waypoints.clearance.min() >= 0.15 - 1e-3
    _, shortest = run({tb3.name: tb3}, motion=motion, clearance={"weight": 0})
    assert shortest.reply.waypoints.clearance.min() < 0.05 and shortest.reply.clearance_margin == 0.0


def test_where_the_widest_route_is_narrower_the_margin_is_nine_tenths_of_its_room():
    """The door map's only route is a 0.3 m door: 0.0975 m of room beside the robot's disc there
    (the field, cautious by a sub-cell, sees a little less). Asked for 0.5 m, the path goes
    through the door keeping 0.9 of what the field sees, and says how much it kept."""
    door = load_map(MAPS / "door.yaml")
    request = {**CLASSIC, "map": "door", "start": [1.0, 1.5, 0.0], "goal": [5.0, 1.5], "motion": "holonomic",
               "clearance": {"preferred": 0.5}}
    reply = plan(parse_plan_request(request), {"door": door}).reply
    room = 0.15 - CLASSIC["robot_radius"]
    assert 0.6 * room <= reply.clearance_margin <= 0.9 * room + 0.002
    check_path(reply.wire(), request, MAPS / "door.yaml")
    check_path(with_margin(reply), {**request, "robot_radius": request["robot_radius"] + reply.clearance_margin - 1e-3},
               MAPS / "door.yaml")


def with_margin(reply) -> dict:
    """The reply to judge for a disc the margin larger (its waypoints' clearances are the robot's own)."""
    return {**reply.wire(), "waypoints": None}


def test_a_request_without_clearance_keeps_the_default_and_weight_0_is_the_shortest_path(tb3):
    """By default a path keeps DEFAULT_PREFERRED_CLEARANCE where the route has room; weight 0 and
    preferred 0 both ask for the shortest path (the same path, seeded), whose cost is its length.
    A path that falls short of the preferred clearance costs more than its length: the integral
    of the shortfall times the weight, which the test computes from the reply's own waypoints."""
    _, default = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11, clearance=None)
    assert default.reply.clearance_margin == DEFAULT_PREFERRED_CLEARANCE
    assert default.reply.waypoints.clearance.min() >= DEFAULT_PREFERRED_CLEARANCE - 1e-3
    assert default.reply.cost == pytest.approx(default.reply.length, abs=1e-6)
    _, zero = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11, clearance={"preferred": 0.0})
    _, weightless = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11, clearance={"weight": 0})
    assert zero.reply.clearance_margin == weightless.reply.clearance_margin == 0.0
    assert np.array_equal(zero.reply.path, weightless.reply.path)
    assert weightless.reply.cost == weightless.reply.length
    request, priced = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11,
                          clearance={"preferred": 0.5, "weight": 2.0})
    reply = priced.reply
    short = np.maximum(0.0, 0.5 - reply.waypoints.clearance)
    steps = np.hypot(*np.diff(reply.path[:, :2], axis=0).T)
    assert short.max() > 0.1  # the classic query has no route with 0.5 m of room
    assert reply.cost == pytest.approx(reply.length + 2.0 * np.sum(0.5 * (short[1:] + short[:-1]) * steps), abs=1e-3)


def test_a_weight_too_small_to_pay_for_the_way_round_gets_the_shortest_path(tb3):
    """On the classic query the way round the pillars with 0.15 m to spare is about 0.58 m longer
    than the shortest, which runs about 0.14 m x m short of 0.15 m (the grid routes' estimate):
    worth it from a weight of about 4. At weight 1 the plan is the shortest path and says it kept
    no margin; at the default weight it keeps the margin."""
    _, cheap = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11, clearance={"weight": 1.0})
    assert cheap.reply.clearance_margin == 0.0 and cheap.reply.waypoints.clearance.min() < 0.05
    _, dear = run({tb3.name: tb3}, planner="rrt", motion="dubins", seed=11, clearance={"weight": 20.0})
    assert dear.reply.clearance_margin == 0.15


def test_a_way_round_through_cells_the_disc_fits_only_part_of_is_priced_at_the_margin_it_keeps():
    """The forest for the controller's disc (3 cm larger): the widest route leaves it 0.027 m of
    margin, and its corridor runs through coarse cells the disc fits only part of, so its taut line
    reads less clearance than the path planned with the margin keeps. Read as it is, the way round
    cost more than the shortest way at any weight, and the default kept no margin; it is priced at
    the margin it keeps."""
    from planner_service.planning.clearance_margin import clearance_margin

    forest = load_map(MAPS / "forest.yaml")
    request = parse_plan_request({"map": "forest", "start": [0.5, 2.0, 0.0], "goal": [5.5, 2.0],
                                  "robot_radius": 0.0825})
    assert clearance_margin(request, forest.clearance(False)) > 0.02


def test_a_margin_that_leaves_no_room_to_turn_is_made_smaller_and_the_reply_says_so(tmp_path):
    """A corridor 0.7 m wide and a goal behind the robot: a Dubins robot (turning radius 0.2 m)
    must turn round in it, which fits its own disc (0.4 m of the 0.595 m its centre may use) but
    not a disc 0.15 m larger (0.295 m). The plan keeps the clearance for a robot that turns in
    place; for the car it tries half the margin (0.445 m: room to turn), and the reply says so."""
    corridor = load_map(write_map(tmp_path, "corridor", box_map(80, 16)))
    request = {**CLASSIC, "map": "corridor", "start": [2.0, 0.4, 0.0], "goal": [1.0, 0.4],
               "clearance": {"preferred": 0.15}, "time_limit": 3.0}  # the half margin's plan in time, when loaded
    for motion, margin in (("holonomic", 0.15), ("dubins", 0.075)):
        reply = plan(parse_plan_request({**request, "motion": motion}), {"corridor": corridor}).reply
        assert reply.clearance_margin == margin, motion
        check_path(reply.wire(), {**request, "motion": motion}, tmp_path / "corridor.yaml")
        assert reply.waypoints.clearance.min() >= margin - 1e-3


def test_a_car_in_a_narrow_maze_keeps_more_than_half_the_margin(tmp_path):
    """The narrow maze's 0.5 m corridors leave a Dubins car no room to turn round its wall ends with
    the full margin; the margin is made smaller a tenth at a time, so the car keeps most of it (0.9
    of it when idle), where halving it at once kept 0.5. Judged by the exact-geometry checker for a
    disc the margin larger."""
    from planner_service.planning.clearance_margin import clearance_margin

    maze = load_map(MAPS / "maze_narrow.yaml")
    request = {"map": "maze_narrow", "start": [0.35, 0.35, 1.5708], "goal": [2.75, 0.4], "motion": "dubins",
               "time_limit": 3.0}  # the default clearance; the trials' window in time, when loaded
    full = clearance_margin(parse_plan_request(request), maze.clearance(False))
    reply = plan(parse_plan_request(request), {"maze_narrow": maze}).reply
    assert 0.5 * full < reply.clearance_margin < full
    radius = parse_plan_request(request).robot_radius
    check_path(with_margin(reply), {**request, "robot_radius": radius + reply.clearance_margin - 1e-3},
               MAPS / "maze_narrow.yaml")


def test_a_car_keeps_the_full_margin_where_the_passage_is_barely_wider_than_the_disc_with_it():
    """The maze's stubs leave its widest route 0.085 m beside the robot's disc; the margin is nine
    tenths of that, so the passage is 8 mm wider than the disc with the margin. The guide's coarse
    grid closed it (a coarse cell was free only where all its block is) and Hybrid-A*'s trial ended
    at once, or found a path whose primitives, checked at three points, the exact validator then
    refused: the car kept 0.7 of the margin. It keeps all of it, judged by the exact-geometry
    checker for a disc the margin larger."""
    from planner_service.planning.clearance_margin import clearance_margin

    maze = load_map(MAPS / "maze.yaml")
    for motion in ("dubins", "reeds_shepp"):
        request = {"map": "maze", "start": [0.4, 0.4, 0.0], "goal": [3.6, 3.6], "motion": motion, "time_limit": 3.0}
        full = clearance_margin(parse_plan_request(request), maze.clearance(False))
        reply = plan(parse_plan_request(request), {"maze": maze}).reply
        assert reply.clearance_margin == pytest.approx(full, abs=1e-4), motion  # the reply rounds it
        radius = parse_plan_request(request).robot_radius
        check_path(with_margin(reply), {**request, "robot_radius": radius + full - 1e-3}, MAPS / "maze.yaml")


def test_when_neither_the_margin_nor_the_robots_own_disc_gives_a_path_the_refusal_says_both_were_tried(tmp_path):
    """A corridor 0.45 m wide: a Dubins robot (turning radius 0.2 m) cannot turn round in it even
    with its own disc (its centre has 0.345 m), and the goal is behind it."""
    corridor = load_map(write_map(tmp_path, "narrow", box_map(80, 11)))
    request = {**CLASSIC, "map": "narrow", "start": [2.0, 0.275, 0.0], "goal": [1.0, 0.275], "motion": "dubins",
               "time_limit": 0.3, "clearance": {"preferred": 0.05}}
    with pytest.raises(PlanningError) as info:
        plan(parse_plan_request(request), {"narrow": corridor})
    assert info.value.code is ErrorCode.NO_SOLUTION
    assert "in 0.3 s" in info.value.message, info.value.message  # the request's time limit, not the rest
    # The margins tried, from the first (how many of the smaller ones fit in the time depends on the machine).
    assert re.search(r"first keeping a clearance margin of 0\.050(, 0\.025)?(, 0\.013)? m for up to 0\.12 s, "
                     "then without it", info.value.message), info.value.message
