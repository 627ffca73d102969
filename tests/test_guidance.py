"""The default planner's guide (planning/guidance.py): a corridor that joins start and goal
through free space, and a sampler that only proposes valid poses and still reaches everywhere."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_service.planning.clearance_margin import STEPS
from planner_service.planning.field_cache import FieldCache
from planner_service.planning.guidance import GRIDS, CoarseGrid, GuidedSampler, find_corridor, prefers_room, route_grid
from planner_service.planning.maps import load_map
from planner_service.planning.motion import make_motion_model
from planner_service.planning.validity import ValidityChecker
from planner_service.protocol.requests import DEFAULT_ROBOT_RADIUS
from tests.conftest import MAPS

RADIUS = 0.0525


@pytest.fixture(scope="module")
def maze():
    m = load_map(MAPS / "maze.yaml")
    field = m.clearance()
    checker = ValidityChecker(field, RADIUS, make_motion_model("dubins", 0.2, field.free_bounds), m.resolution)
    return m, field, checker


def test_the_corridor_joins_start_and_goal_through_free_cells(maze):
    _, field, _ = maze
    corridor = find_corridor(field, RADIUS, (0.4, 0.4), (3.6, 3.6))
    assert corridor is not None
    assert np.allclose(corridor.middle[0, :2], (0.4, 0.4)) and np.allclose(corridor.middle[-1, :2], (3.6, 3.6))
    grid = GRIDS.get(field, RADIUS)
    for a, b in zip(corridor.taut, corridor.taut[1:]):
        assert grid.line_free(tuple(a), tuple(b))
    # The serpentine is about 14.2 m long taut; the middle line is longer but not absurdly so.
    assert 14.0 < corridor.length < 15.5
    middle = np.linalg.norm(np.diff(corridor.middle[:, :2], axis=0), axis=1).sum()
    assert corridor.length < middle < 1.3 * corridor.length


@pytest.mark.parametrize(("name", "start", "goal", "room"), [
    ("forest", (0.5, 2.0), (5.5, 2.0), False),  # its shortest way passes between trees the roomy route goes round
    ("maze", (0.4, 0.4), (3.6, 3.6), True),  # one way through: the same route, pulled taut
    ("turtlebot3_world", (-1.5, -1.5), (1.5, 1.5), True),
])
def test_the_search_prefers_room_unless_that_route_is_a_detour(name, start, goal, room):
    """The route with room, pulled taut, against the shortest grid route pulled taut: a shortest
    path asked for in the forest would otherwise be led round the trees, 9% longer."""
    field = load_map(MAPS / f"{name}.yaml").clearance()
    shortest = find_corridor(field, DEFAULT_ROBOT_RADIUS, start, goal, room=False)
    roomy = find_corridor(field, DEFAULT_ROBOT_RADIUS, start, goal)
    assert prefers_room(roomy, shortest) is room
    assert (roomy.length > 1.05 * shortest.length) is not room


def test_the_guide_keeps_every_grid_a_margin_plan_asks_for_within_its_memory_budget():
    """A plan with a margin asks for a grid per margin step and one for the robot's own disc: on a
    small map all stay built for the next plan; on the largest (250 000 coarse cells each) the
    newest four, as many as before the budget."""
    built = []

    def build(field, radius):
        built.append(radius)
        return CoarseGrid.build(field, radius)

    grids = FieldCache(build, size=GRIDS.size, weigh=GRIDS.weigh, budget=GRIDS.budget)
    radii = [RADIUS + step * 0.05 for step in (0.0, *STEPS)]
    for name, kept in (("forest", len(radii)), ("warehouse", 4)):
        field = load_map(MAPS / f"{name}.yaml").clearance()
        for radius in radii:
            grids.get(field, radius)
        built.clear()
        for radius in reversed(radii):  # the newest first: what is kept is found before a rebuild pushes it out
            grids.get(field, radius)
        assert len(built) == len(radii) - kept, name


def test_a_passage_a_little_wider_than_the_disc_is_open_on_the_route_grid_and_a_wall_stays_shut():
    """The maze's stubs leave 0.0847 m beside the robot's disc (route_margin bisects it): the grid
    whose cells must be free all over closes the passage for a disc 0.076 m larger, the route grid
    does not, and its corridor's cells each hold a point with room for that disc. A sealed goal
    stays unreached on both."""
    field = load_map(MAPS / "maze.yaml").clearance()
    radius = DEFAULT_ROBOT_RADIUS + 0.0762
    strict = GRIDS.get(field, radius)
    start, goal = (0.4, 0.4), (3.6, 3.6)
    assert route_grid(field, radius, start, goal) is not strict
    corridor = find_corridor(field, radius, start, goal)
    assert corridor is not None
    ys, xs = corridor.middle[1:-1, 1], corridor.middle[1:-1, 0]
    k = field.resolution
    near = [max(field.at(x + dx * k, y + dy * k) for dx in range(-2, 3) for dy in range(-2, 3)) for x, y in zip(xs, ys)]
    assert min(near) > radius - 2 * k
    sealed = load_map(MAPS / "sealed.yaml").clearance()
    assert find_corridor(sealed, radius, (1.5, 1.5), (13.5, 13.5)) is None


def test_no_corridor_to_a_sealed_goal():
    sealed = load_map(MAPS / "sealed.yaml")
    assert find_corridor(sealed.clearance(), RADIUS, (1.5, 1.5), (13.5, 13.5)) is None


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), share=st.sampled_from([0.0, 0.2, 1.0]))
def test_the_sampler_never_proposes_an_invalid_pose(maze, seed, share):
    _, field, checker = maze
    corridor = find_corridor(field, RADIUS, (0.4, 0.4), (3.6, 3.6))
    sampler = GuidedSampler(corridor.middle, field, RADIUS, checker.pose_valid, np.random.default_rng(seed),
                            uniform_share=share)
    for _ in range(300):
        x, y, yaw = sampler.sample()
        assert checker.pose_valid(x, y), (x, y)
        assert -math.pi <= yaw <= math.pi


def test_the_sampler_reaches_all_of_the_free_space_not_only_the_corridor(maze):
    """Probabilistic completeness: a share of samples is uniform, so every part of the free space
    (here: every 0.5 m square with free room in it, dead ends included) gets samples."""
    _, field, checker = maze
    corridor = find_corridor(field, RADIUS, (0.4, 0.4), (3.6, 3.6))
    sampler = GuidedSampler(corridor.middle, field, RADIUS, checker.pose_valid, np.random.default_rng(1))
    poses = np.array([sampler.sample() for _ in range(20000)])
    hit = {(int(x // 0.5), int(y // 0.5)) for x, y, _ in poses}
    free_squares = set()
    for i in range(8):
        for j in range(8):
            xs, ys = np.meshgrid(np.linspace(i * 0.5, i * 0.5 + 0.5, 20), np.linspace(j * 0.5, j * 0.5 + 0.5, 20))
            if (field.at_many(xs.ravel(), ys.ravel()) > RADIUS + 0.05).any():
                free_squares.add((i, j))
    assert free_squares <= hit
    # ... while most samples stay near the corridor.
    near = sum(np.min(np.hypot(*(corridor.middle[:, :2] - p[:2]).T)) < 0.15 for p in poses[:2000])
    assert near > 0.6 * 2000


def test_a_handed_over_path_comes_first_and_in_order(maze):
    _, field, checker = maze
    path = np.array([[0.4, 0.4 + 0.1 * i, math.pi / 2] for i in range(20)])
    sampler = GuidedSampler(None, field, RADIUS, checker.pose_valid, np.random.default_rng(0), handed_over=path)
    drawn = [sampler.sample() for _ in range(len(path) * 3)]
    offered = [p for i, p in enumerate(drawn) if i == 0 or p != drawn[i - 1]]
    assert np.allclose(offered, path)
