"""The clearance field is a true lower bound of the distance to obstacles, and a tight one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_service.planning.maps import load_map
from tests.conftest import TB3_YAML, write_map
from tests.exact_geometry import ExactObstacles


def single_obstacle_map(tmp_path, size=21, resolution=0.05):
    img = np.full((size, size), 254, np.uint8)
    img[size // 2, size // 2] = 0
    return load_map(write_map(tmp_path, "one", img, resolution=resolution))


def test_distance_to_a_single_obstacle_square(tmp_path):
    m = single_obstacle_map(tmp_path)
    field = m.clearance()
    # The obstacle is the square [0.5, 0.55] x [0.5, 0.55]; probe points along +x.
    for d in (0.05, 0.1, 0.2):
        x, y = 0.55 + d, 0.525
        value = field.at(x, y)
        assert value <= d + 1e-6, "never optimistic"
        assert value >= d - field.resolution * math.sqrt(2) - 1e-6, "at most one sub-cell diagonal low"
    assert field.at(0.52, 0.52) == 0.0, "inside the obstacle"


def test_outside_the_map_is_an_obstacle(tmp_path):
    m = single_obstacle_map(tmp_path)
    field = m.clearance()
    assert field.at(-0.01, 0.5) == 0.0
    assert field.at(0.5, 1.2) == 0.0
    assert field.at(0.02, 0.2) <= 0.02 + 1e-6  # 2 cm from the left edge of the map
    assert field.at_many(np.array([-5.0, 100.0, 0.3]), np.array([0.3, 0.3, 1e9])).tolist() == [0, 0, 0]


@pytest.mark.parametrize("unknown_is_free", [False, True])
def test_field_is_a_lower_bound_of_the_exact_clearance_everywhere(tb3, unknown_is_free):
    field = tb3.clearance(unknown_is_free)
    exact = ExactObstacles(TB3_YAML, unknown_is_free)
    rng = np.random.default_rng(3)
    pts = np.column_stack((rng.uniform(-2.6, 2.6, 4000), rng.uniform(-2.6, 2.6, 4000)))
    values = field.at_many(pts[:, 0], pts[:, 1])
    truth = exact.clearance(pts, up_to=0.5)
    near = truth < 0.5
    assert np.all(values[near] <= truth[near] + 1e-6), "the field must never be optimistic"
    assert np.all(values[near] >= truth[near] - field.resolution * math.sqrt(2) - 1e-6)
    scalar = [field.at(x, y) for x, y in pts[:50]]
    assert np.allclose(scalar, values[:50])


def test_unknown_cells_are_obstacles_unless_asked(tb3):
    # The pillars' insides are unknown (grey) in this SLAM map: a point there is blocked only
    # when unknown counts as obstacle. Find such a cell far from occupied ones.
    exact_known = ExactObstacles(TB3_YAML, unknown_is_free=True)
    rows, cols = np.nonzero(tb3.cells == 2)
    xs = tb3.origin[0] + (cols + 0.5) * tb3.resolution
    ys = tb3.origin[1] + (tb3.height - rows - 0.5) * tb3.resolution
    inside = (np.abs(xs) < 2) & (np.abs(ys) < 2)
    pts = np.column_stack((xs[inside], ys[inside]))
    best = pts[np.argmax(exact_known.clearance(pts, up_to=1.0))]
    assert tb3.clearance(False).at(*best) == 0.0
    assert tb3.clearance(True).at(*best) > 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0005, 0.3))
def test_a_replys_exact_clearance_is_the_distance_to_the_nearest_obstacle_square(tmp_path_factory, seed, density):
    """The waypoints' clearance (planning/exact_clearance.py) against the independent checker, at
    points anywhere in and around a random grid: near walls, far from the few obstacles of a
    sparse grid (where many centres tie for nearest), outside the map."""
    rng = np.random.default_rng(seed)
    img = np.where(rng.random((rng.integers(5, 60), rng.integers(5, 60))) < density, 0, 254).astype(np.uint8)
    yaml_path = write_map(tmp_path_factory.mktemp("grid"), "grid", img)
    exact = load_map(yaml_path).exact_clearance()
    xmin, ymin, xmax, ymax = exact.bounds
    pts = np.column_stack((rng.uniform(xmin - 0.2, xmax + 0.2, 500), rng.uniform(ymin - 0.2, ymax + 0.2, 500)))
    assert np.allclose(exact.at(pts), ExactObstacles(yaml_path).clearance(pts, up_to=10.0), atol=1e-9)
