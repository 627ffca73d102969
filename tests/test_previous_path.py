"""A previous path sent back as a controller sends it (rounded waypoints) is followed as the curve
it was, not looped round waypoint by waypoint, and a replan on an unchanged map answers with it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_service.planning.maps import load_map
from planner_service.planning.motion import DubinsModel, make_motion_model
from planner_service.planning.pipeline import plan
from planner_service.planning.previous_path import RUN_DEVIATION, RUN_WORK, runs, waypoint_arcs
from planner_service.protocol.requests import PREVIOUS_PATH_DECIMALS as ROUNDING
from planner_service.protocol.requests import parse_plan_request
from tests.conftest import CLASSIC, MAPS
from tests.exact_geometry import check_path

CARS = ["dubins", "reeds_shepp"]
BOX = (-3.0, -3.0, 3.0, 3.0)
SPACING = 0.05  # [m] the reply's default waypoint spacing


def waypoints_of(model, poses: list[tuple[float, float, float]]) -> tuple[np.ndarray, float]:
    """The model's curves through ``poses`` sampled as a reply's waypoints are, and their length."""
    states = [model.state(*pose) for pose in poses]
    pieces = [model.sample(a, b, SPACING) for a, b in zip(states, states[1:])]
    waypoints = np.concatenate([pieces[0]] + [piece[1:] for piece in pieces[1:]])
    return waypoints, sum(model.length(a, b) for a, b in zip(states, states[1:]))


def rebuilt(model, waypoints: np.ndarray) -> tuple[list, list[int]]:
    poses = [model.state(*pose) for pose in waypoints]
    ends = runs(model, poses, waypoints)
    return [poses[i] for i in ends], ends


@pytest.mark.parametrize("motion", CARS)
def test_the_waypoints_arcs_add_up_to_the_curve_they_were_sampled_from(motion):
    """Exact on each arc and line; a piece across a switch from one to the other is off by
    micrometres (the curves here have eight such switches)."""
    model = make_motion_model(motion, 0.2, BOX)
    waypoints, length = waypoints_of(model, [(0.0, 0.0, 0.0), (0.5, 0.6, 2.5), (-0.4, 1.0, -1.0)])
    assert waypoint_arcs(waypoints).sum() == pytest.approx(length, abs=1e-4)


poses = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-math.pi, math.pi))


def apart(through: list[tuple[float, float, float]]) -> bool:
    """Each two poses at least 1 cm apart. The rounding moves a waypoint up to 0.07 mm aside and
    turns it up to 5e-5 rad, and on a motion of a few millimetres no curve about as long makes up
    for that (a Dubins car needs 7.5 mm to sidestep 0.07 mm; a Reeds-Shepp sidestep of 0.06 mm,
    rounded, ends 0.04 mm elsewhere): where such a motion ends the path, the runs stop before it,
    and a replan grows its tree along the part followed. Measured on paths ending with one: from
    0.5 mm to 1 cm, the end was not reached in 45 of 300 Reeds-Shepp and 2 of 300 Dubins paths;
    from 1 to 5 cm, in none of 400 each."""
    return all(math.dist(a[:2], b[:2]) >= 0.01 for a, b in zip(through, through[1:]))


@settings(max_examples=40, deadline=None)
@given(motion=st.sampled_from(CARS), through=st.lists(poses, min_size=2, max_size=4).filter(apart))
def test_rounded_waypoints_come_back_as_their_curves_without_loops(motion, through):
    """Rounded to 0.1 mm and 1e-4 rad, two waypoints 5 cm apart on a tightest turn cannot be joined
    by the model's curve without a loop; the runs rebuild the curves instead: all the way, as long
    as they were, and within RUN_DEVIATION of every waypoint."""
    model = make_motion_model(motion, 0.2, BOX)
    waypoints, length = waypoints_of(model, through)
    sent = waypoints.round(ROUNDING)
    states, ends = rebuilt(model, sent)
    assert ends[0] == 0 and ends[-1] == len(sent) - 1
    again = sum(model.length(a, b) for a, b in zip(states, states[1:]))
    assert again == pytest.approx(length, abs=2e-3 * len(ends))
    curve = np.concatenate([model.positions(a, b, 0.002)[:, :2] for a, b in zip(states, states[1:])])
    off = np.min(np.hypot(*(curve[None, :, :] - sent[:, None, :2]).transpose(2, 0, 1)), axis=1)
    assert off.max() <= RUN_DEVIATION + 2e-3


@pytest.mark.parametrize("motion", CARS)
def test_a_bend_round_a_point_is_not_straightened(motion):
    """A path 5 cm aside of the straight line over 3 m is only millimetres longer than the line:
    as long, within the rounding's gap, the line would be taken for it, but it passes too far from
    the waypoints at the bend."""
    model = make_motion_model(motion, 0.2, BOX)
    waypoints, _ = waypoints_of(model, [(-1.5, 0.0, 0.0), (0.0, 0.05, 0.0), (1.5, 0.0, 0.0)])
    states, _ = rebuilt(model, waypoints.round(ROUNDING))
    assert len(states) > 2
    curve = np.concatenate([model.positions(a, b, 0.002)[:, :2] for a, b in zip(states, states[1:])])
    assert np.min(np.hypot(*(curve - [0.0, 0.05]).T)) <= RUN_DEVIATION



@pytest.mark.parametrize("motion", CARS)
@pytest.mark.parametrize("sidestep", [0.01, 0.02, 0.05])
def test_a_long_path_with_a_sidestep_is_followed_to_its_end(motion, sidestep):
    """30 m straight with a sidestep of a few centimetres after 10 m (as a warehouse's aisles are):
    the curve from the first waypoint to any beyond the sidestep is as long as the waypoints' arcs
    within the rounding, but sidesteps elsewhere. Tried back from the farthest one by one, such
    ends spent the whole work budget on the first waypoint and the replan lost its path."""
    model = make_motion_model(motion, 0.2, (-1.0, -1.0, 31.0, 1.0))
    waypoints, length = waypoints_of(model, [(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.6, sidestep, 0.0),
                                             (30.6, sidestep, 0.0)])
    states, ends = rebuilt(model, waypoints.round(ROUNDING))
    assert ends[-1] == len(waypoints) - 1
    assert sum(model.length(a, b) for a, b in zip(states, states[1:])) == pytest.approx(length, abs=2e-3 * len(ends))

class CountedDubins(DubinsModel):
    """The Dubins model, counting the curves it measures and the poses it samples."""

    work = 0

    def length(self, s1, s2):
        self.work += 1
        return super().length(s1, s2)

    def poses_at(self, s1, s2, ts):
        self.work += len(ts)
        return super().poses_at(s1, s2, ts)


def test_a_path_whose_end_no_run_reaches_is_followed_as_far_as_it_goes_in_bounded_work():
    """40 m straight, then a last waypoint turned round (no curve reaches it in 5 cm): every
    waypoint before it would be tried as a run's end, each with a run to the end (minutes); the
    search stops within its budget, with the straight."""
    model = CountedDubins(0.2, (-50.0, -50.0, 50.0, 50.0))
    straight = np.column_stack([np.arange(800) * 0.05, np.zeros(800), np.zeros(800)])
    waypoints = np.vstack([straight, [40.0, 0.0, math.pi]])
    ends = runs(model, [model.state(*pose) for pose in waypoints], waypoints)
    assert ends[0] == 0 and ends[-1] == 799
    assert model.work <= 2 * RUN_WORK * len(waypoints)


@pytest.fixture(scope="module")
def maze():
    return load_map(MAPS / "maze.yaml")


@pytest.mark.parametrize("motion", CARS)
@pytest.mark.parametrize("where", ["turtlebot3_world", "maze"])
def test_a_car_replanning_with_the_rest_of_its_path_as_the_controller_sends_it_gets_that_path_back(
        tb3, maze, motion, where):
    """The default request, then a replan from a pose along its path (1 cm aside, 0.02 rad off)
    with the rest of it, rounded: the answer is that path, at once and as it was (not shortened
    again), exactly valid, and without the clearance margin's search (clearance_margin 0)."""
    maps = {tb3.name: tb3, maze.name: maze}
    query = CLASSIC if where == "turtlebot3_world" else {"map": "maze", "start": [0.4, 0.4, 0.0], "goal": [3.6, 3.6]}
    request = {**query, "motion": motion, "clearance": None, "seed": 4}
    first = plan(parse_plan_request(request), maps).reply
    sent = first.path.round(ROUNDING)
    k = len(sent) // 3
    x, y, yaw = sent[k]
    replan = {**request, "start": [x - 0.01 * math.sin(yaw), y + 0.01 * math.cos(yaw), yaw + 0.02],
              "previous_path": sent[k:].tolist()}
    reply = plan(parse_plan_request(replan), maps).reply
    assert reply.stopped == "previous_path" and reply.stats.first_path_by == "previous_path"
    assert reply.clearance_margin == 0.0
    check_path(reply.wire(), replan, MAPS / f"{where}.yaml")
    rest = float(np.hypot(*np.diff(sent[k:, :2], axis=0).T).sum())
    assert 0.99 * rest <= reply.length <= 1.01 * rest + 0.05  # the rest and the rejoining: no shortcut, no loop
    gaps = np.min(np.hypot(*(reply.path[None, :, :2] - sent[k:, None, :2]).transpose(2, 0, 1)), axis=1)
    assert gaps.max() <= 0.03 + RUN_DEVIATION  # each waypoint sent is on the answer (half its spacing, the rejoining)
