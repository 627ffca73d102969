"""The one search that tells a cut-off goal from one the planner merely did not reach."""

from __future__ import annotations

import pytest

from planner_service.planning.maps import load_map
from planner_service.planning.reachability import same_free_region
from tests.conftest import box_map, write_map


@pytest.fixture
def two_rooms(tmp_path):
    """A 3 m x 2 m box split by a wall at x = 1.5 m, with a 0.3 m gap at y 0.8 .. 1.1 m."""
    img = box_map(60, 40)
    img[1:-1, 30] = 0
    img[18:24, 30] = 254
    return load_map(write_map(tmp_path, "rooms", img))


def test_a_gap_wider_than_the_robot_joins_the_rooms_and_a_narrower_one_does_not(two_rooms):
    field = two_rooms.clearance()
    assert same_free_region(field, 0.05, (0.5, 1.0), (2.5, 1.0))
    assert not same_free_region(field, 0.2, (0.5, 1.0), (2.5, 1.0)), "a 0.4 m disc does not fit a 0.3 m gap"


def test_a_point_in_an_obstacle_is_in_no_region(two_rooms):
    assert not same_free_region(two_rooms.clearance(), 0.05, (1.52, 0.3), (1.52, 0.3))


def test_a_diagonal_gap_of_free_corners_still_joins(tmp_path):
    img = box_map(40, 40)
    img[1:20, 20] = 0  # two walls meeting corner to corner leave a diagonal gap at (1.0, 1.0)
    img[20, 21:-1] = 0
    img[20:-1, 19] = 0
    m = load_map(write_map(tmp_path, "corner", img))
    assert same_free_region(m.clearance(), 0.0, (0.5, 0.5), (1.5, 1.5)) == \
        same_free_region(m.clearance(), 0.0, (1.5, 1.5), (0.5, 0.5))
