"""Hybrid-A* (planning/lattice.py): a first path through a tight maze for car-like motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_service.planning.lattice import LatticeSearch
from planner_service.planning.maps import load_map
from planner_service.planning.motion import make_motion_model
from planner_service.planning.pipeline import plan
from planner_service.protocol.requests import parse_plan_request
from tests.conftest import MAPS
from tests.exact_geometry import check_path

NARROW = {"map": "maze_narrow", "start": [0.35, 0.35, 1.5708], "goal": [2.75, 0.4]}


def searched(field, model, start, goal, seconds: float):
    """The lattice search's path from start to goal (no goal heading, 0.1 m tolerance) within ``seconds``."""
    search = LatticeSearch(field, 0.0525, model, start, goal, None, 0.1)
    search.run(seconds)
    return search.path


@pytest.fixture(scope="module")
def maze():
    return load_map(MAPS / "maze_narrow.yaml")


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_the_search_drives_the_narrow_maze_with_the_turning_radius(maze, motion):
    field = maze.clearance()
    model = make_motion_model(motion, 0.2, field.free_bounds)
    nodes = searched(field, model, NARROW["start"], NARROW["goal"], 10.0)
    assert nodes is not None
    assert np.allclose(nodes[0], NARROW["start"]) and math.dist(nodes[-1][:2], NARROW["goal"]) <= 0.1 + 1e-9
    # Poses joined by the model's curves: the primitives' ends, then the shot to the goal (it ends at the
    # goal itself), clear all along with the room its check keeps (a primitive is checked at its points
    # only: the staged solve's exact validator judges the path).
    assert np.allclose(nodes[-1][:2], NARROW["goal"])
    subcell_diagonal = field.resolution * math.sqrt(2)
    shot = model.sample(model.state(*nodes[-2]), model.state(*nodes[-1]), 0.005)
    assert (field.at_many(shot[:, 0], shot[:, 1]) > 0.0525 + subcell_diagonal).all()
    poses = np.vstack((nodes[:-1], shot))
    assert (field.at_many(poses[:, 0], poses[:, 1]) > 0.0525).all()
    turns = np.abs(np.remainder(np.diff(poses[:, 2]) + np.pi, 2 * np.pi) - np.pi)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    moving = steps > 1e-6
    # no sharper than the turning radius: a chord c of an arc of radius r turns 2 asin(c / 2r)
    assert np.all(turns[moving] <= 2 * np.arcsin(np.minimum(1.0, steps[moving] / 0.4)) + 1e-6)


@settings(max_examples=20, deadline=None)
@given(start_yaw=st.floats(-math.pi, math.pi), reverse=st.booleans())
def test_every_node_is_where_its_primitives_drove_it_with_the_heading_it_keeps(maze, start_yaw, reverse):
    """A node's heading, kept as whole bins from the start's (its primitives' points come from a
    table rotated once), is its pose's yaw; and each node lies one primitive from its parent."""
    field = maze.clearance()
    model = make_motion_model("reeds_shepp" if reverse else "dubins", 0.2, field.free_bounds)
    search = LatticeSearch(field, 0.0525, model, [0.35, 0.35, start_yaw], NARROW["goal"], None, 0.1)
    search.run(10.0, expansions=150)
    step = 0.2 * search.bin_angle
    for (x, y, yaw), parent, heading in search.nodes[1:]:
        assert abs(math.remainder(yaw - (start_yaw + heading * search.bin_angle), 2 * math.pi)) < 1e-9
        (px, py, pyaw), _, _ = search.nodes[parent]
        turned = math.remainder(yaw - pyaw, 2 * math.pi)
        assert min(abs(turned - t) for t in (-search.bin_angle, 0.0, search.bin_angle)) < 1e-9
        chord = math.dist((x, y), (px, py))  # an arc of one bin, or a straight, of length `step`
        assert chord == pytest.approx(step if abs(turned) < 1e-9 else 2 * 0.2 * math.sin(search.bin_angle / 2))
        assert field.at(x, y) > 0.0525


def test_no_path_to_a_sealed_goal():
    sealed = load_map(MAPS / "sealed.yaml")
    field = sealed.clearance()
    model = make_motion_model("dubins", 0.2, field.free_bounds)
    assert searched(field, model, [1.5, 1.5, 0.0], [13.5, 13.5], 5.0) is None


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_the_lattice_planner_solves_the_narrow_maze_with_a_valid_path(maze, motion):
    # 10 s is a bound, not the time taken: it stops when its cost converges
    request = {**NARROW, "planner": "informed_rrtstar_lattice", "motion": motion, "time_limit": 10.0}
    reply = plan(parse_plan_request(request), {maze.name: maze}).reply.wire()
    check_path(reply, request, MAPS / "maze_narrow.yaml")


def test_the_search_taken_in_turns_finds_the_path_it_finds_in_one_go(maze):
    """LatticeSearch resumed in short turns (as the default runs it between RRT-Connect's turns)
    ends with the same path as one uninterrupted search."""
    field = maze.clearance()
    model = make_motion_model("dubins", 0.2, field.free_bounds)
    whole = searched(field, model, NARROW["start"], NARROW["goal"], 10.0)
    search = LatticeSearch(field, 0.0525, model, NARROW["start"], NARROW["goal"], None, 0.1)
    turns = 0
    while not search.run(0.002):
        turns += 1
    assert turns > 1 and np.array_equal(search.path, whole)


@pytest.mark.parametrize("motion, by", [("dubins", "lattice"), ("reeds_shepp", "lattice"), ("holonomic", "RRTConnect")])
def test_the_default_starts_car_like_motion_in_a_tight_maze_from_the_lattice(maze, motion, by):
    """The default request, reproducible (an iteration budget: no wall-clock turns), in the narrow
    maze: for car-like motion its first path is Hybrid-A*'s, for a robot that turns in place
    RRT-Connect's; the reply says which, and the path is valid."""
    request = {**NARROW, "motion": motion, "seed": 3, "max_iterations": 3000}
    reply = plan(parse_plan_request(request), {maze.name: maze}).reply.wire()
    check_path(reply, request, MAPS / "maze_narrow.yaml")
    assert reply["stats"]["first_path_by"] == by


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_a_time_limit_shorter_than_the_turns_still_answers_the_closest_path_when_allowed(maze, motion):
    """The turns end at the time limit; RRT-Connect's approximate path from them is the answer
    (it was once cleared between turns, and the request failed no_solution). The shortest path:
    a clearance margin's search would take much of so short a time."""
    request = {**NARROW, "motion": motion, "time_limit": 0.03, "allow_approximate": True, "clearance": {"weight": 0}}
    reply = plan(parse_plan_request(request), {maze.name: maze}).reply.wire()
    assert reply["status"] in ("approximate", "exact")
    check_path(reply, request, MAPS / "maze_narrow.yaml")


def test_a_start_whose_own_coarse_cell_is_shut_still_starts_the_search():
    """A start 0.14 m from an obstacle of turtlebot3_world, with the margin the default keeps there
    (0.081 m): the coarse grid joins it to the goal only from a neighbouring cell (a start beside a
    wall snaps to the nearest free one), but Hybrid-A* steps from the start's own cell, which that
    grid has shut: its search ended at once. The grid whose cells are free where the disc fits
    somewhere in them has the start's cell open, and the search finds a path, each motion of which
    the exact validator accepts."""
    from planner_service.planning.clearance_margin import clearance_margin
    from planner_service.planning.problem import Problem

    world = load_map(MAPS / "turtlebot3_world.yaml")
    request = parse_plan_request({"map": "turtlebot3_world", "start": [0.263, -0.854, 0.0], "goal": [1.5, 1.5],
                                  "motion": "dubins"})
    margin = clearance_margin(request, world.clearance(False))
    problem = Problem(request, world, margin).set_up()
    search = LatticeSearch(problem.field, problem.disc_radius, problem.model, request.start, request.goal[:2], None,
                           request.goal_tolerance)
    search.run(2.0)
    assert margin > 0.05 and search.path is not None
    states = [problem.model.state(*pose) for pose in search.path]
    assert all(problem.validator.motion_valid(a, b) for a, b in zip(states, states[1:]))
