"""The suite's any-angle reference (tools/reference_paths.py) against lengths worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner_service.planning.maps import load_map
from planner_service.tools.reference_paths import FreeSpace, holonomic_reference
from tests.conftest import box_map, write_map


@pytest.fixture
def open_box(tmp_path):
    """4 m x 3 m, walls all round, nothing inside."""
    return load_map(write_map(tmp_path, "open", box_map(80, 60)))


@pytest.fixture
def one_wall(tmp_path):
    """4 m x 3 m with a wall from the floor up to y = 2.0 m at x = 2.0 .. 2.1 m."""
    img = box_map(80, 60)
    img[20:59, 40:42] = 0  # rows 20.. are y < 2.0 m (row 0 is the top, y = 3 m)
    return load_map(write_map(tmp_path, "wall", img))


def test_a_straight_line_in_the_open_is_its_own_length(open_box):
    ref = holonomic_reference(open_box.clearance(), 0.1, (0.5, 0.5), (3.5, 2.5))
    assert ref.length == pytest.approx(math.dist((0.5, 0.5), (3.5, 2.5)), abs=1e-9)
    assert len(ref.path) == 2
    assert ref.grid_length >= ref.length


def test_one_corner_without_radius_is_two_straight_legs(one_wall):
    """Round the wall's top corner (2.0, 2.0) or (2.1, 2.0): the legs meet there."""
    start, goal = (1.0, 0.5), (3.1, 0.5)
    expected = math.dist(start, (2.0, 2.0)) + 0.1 + math.dist((2.1, 2.0), goal)
    ref = holonomic_reference(one_wall.clearance(), 0.0, start, goal)
    # The field keeps the path off the corners by up to a sub-cell's diagonal (1.8 cm).
    assert expected <= ref.length <= expected + 0.05


def test_one_corner_with_a_radius_wraps_the_rounded_corner(one_wall):
    """A disc of radius r keeps r from the wall's two top corners: a tangent leg up to the circle
    round the first corner, an arc over it, 0.1 m along the top, an arc and a leg down (the
    query is symmetric about the wall, so both halves are alike)."""
    r = 0.2
    start, goal = (1.0, 0.5), (3.1, 0.5)
    d = math.dist(start, (2.0, 2.0))
    leg = math.sqrt(d * d - r * r)
    heading = math.atan2(1.5, 1.0) + math.asin(r / d)  # the leg's heading; the arc turns it to level
    expected = 2 * leg + 0.1 + 2 * r * heading
    ref = holonomic_reference(one_wall.clearance(), r, start, goal)
    # Never shorter than the true path; longer by at most what the cautious field adds (it counts
    # a point as up to a 1.25 cm sub-cell's diagonal nearer than it is) and the polyline's corners.
    assert expected - 1e-6 <= ref.length <= expected + 0.05


def test_the_reference_path_is_free_and_no_longer_than_the_grid_path(one_wall):
    field = one_wall.clearance()
    ref = holonomic_reference(field, 0.1, (1.0, 0.5), (3.1, 0.5))
    space = FreeSpace(field, 0.1)
    for a, b in zip(ref.path, ref.path[1:]):
        assert space.visible(a, b)
    assert ref.length <= ref.grid_length
    assert np.allclose(ref.path[0], (1.0, 0.5)) and np.allclose(ref.path[-1], (3.1, 0.5))


def test_no_reference_when_the_goal_is_walled_off(tmp_path):
    img = box_map(80, 60)
    img[1:-1, 40:42] = 0
    m = load_map(write_map(tmp_path, "split", img))
    assert holonomic_reference(m.clearance(), 0.05, (1.0, 1.5), (3.0, 1.5)) is None
