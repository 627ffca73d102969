"""Pose and motion validity on hand-made grids and on the real map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ompl import geometric as og

from planner_service.planning import dubins
from planner_service.planning.maps import load_map
from planner_service.planning.motion import make_motion_model
from planner_service.planning.validity import ArcMotionValidator, ValidityChecker, check_spacing
from tests.conftest import TB3_YAML, box_map, write_map
from tests.exact_geometry import ExactObstacles

MOTIONS = ["holonomic", "dubins", "reeds_shepp"]


def make_validator(occupancy_map, motion, radius, turning_radius=0.2):
    field = occupancy_map.clearance()
    model = make_motion_model(motion, turning_radius, field.free_bounds)
    ss = og.SimpleSetup(model.space)
    checker = ValidityChecker(field, radius, model, occupancy_map.resolution)
    return model, checker, ArcMotionValidator(ss.getSpaceInformation(), checker), ss


@pytest.fixture
def thin_wall(tmp_path):
    img = box_map(60, 20)  # 3 m x 1 m
    img[:, 30] = 0  # a wall one cell (5 cm) thick at x in [1.5, 1.55]
    return load_map(write_map(tmp_path, "wall", img))


def test_a_cusp_between_checked_points_that_dips_into_a_wall_is_invalid(tmp_path):
    """Found by the property tests: a Reeds-Shepp motion whose cusp, between two checked points
    closer than the check spacing, lies 0.8 mm inside the robot's radius of a wall. Splitting used
    to stop at that spacing with both ends clear; now an interval must be certified clear."""
    import base64
    import zlib

    img = np.frombuffer(zlib.decompress(base64.b64decode(
        "eJzty7ENAAAIA6D+f7Rx8wC7wk7SmK+iuq7ruq7ruq7runcLC5BICX4=")), np.uint8).reshape(60, 60)
    yaml_path = write_map(tmp_path, "world", img.copy())
    radius = 0.046875
    model, checker, validator, _ = make_validator(load_map(yaml_path), "reeds_shepp", radius, turning_radius=0.125)
    a = model.state(0.21838027325027237, 0.464324717379197, -0.7774872244367337)
    b = model.state(0.109375, 0.5, 0.39269908169872414)
    assert checker(a) and checker(b)
    curve = np.array([model.point_at(a, b, t) for t in np.linspace(0, 1, 2001)])
    assert ExactObstacles(yaml_path).clearance(curve, radius + 0.01).min() < radius  # truly touches the wall
    assert not validator.checkMotion(a, b)


@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("radius", [0.0, 0.0525])
def test_a_thin_wall_is_never_jumped(thin_wall, motion, radius):
    model, checker, validator, _ = make_validator(thin_wall, motion, radius)
    for y in np.linspace(0.2, 0.8, 13):
        a, b = model.state(0.3, y, 0.0), model.state(2.7, y, 0.0)
        assert checker(a) and checker(b)
        assert not validator.checkMotion(a, b)
        assert not validator.checkMotion(b, a) or motion == "dubins"  # Dubins b->a loops round


def test_spacing_is_half_the_radius_and_half_a_cell():
    assert check_spacing(0.05, 0.0525) == pytest.approx(0.025)
    assert check_spacing(0.05, 0.02) == pytest.approx(0.01)
    assert check_spacing(0.05, 0.0) == pytest.approx(0.025)


def test_a_disc_touching_a_wall_is_invalid(tmp_path):
    m = load_map(write_map(tmp_path, "box", box_map(40, 40)))  # walls are the outer cells
    model, checker, _, _ = make_validator(m, "holonomic", 0.1)
    # The left wall occupies x in [0, 0.05]: a disc of radius 0.1 at x touches it below x = 0.15.
    assert not checker(model.state(0.14, 1.0))
    assert not checker(model.state(0.15, 1.0))
    assert checker(model.state(0.15 + 0.02, 1.0))  # within the field's one-sub-cell margin


def test_passing_a_corner(tmp_path):
    img = box_map(60, 60)
    img[30:, 30:] = 0  # a block filling the bottom-right quarter, corner at (1.5, 1.5)
    m = load_map(write_map(tmp_path, "corner", img))
    model, _, validator, _ = make_validator(m, "holonomic", 0.1)
    # A segment along (1, 1) passing the corner at distance d on its free side, (-1, 1).
    for d, valid in ((0.08, False), (0.099, False), (0.13, True)):
        off = d / math.sqrt(2)
        a = model.state(1.5 - off - 0.6, 1.5 + off - 0.6)
        b = model.state(1.5 - off + 0.6, 1.5 + off + 0.6)
        assert validator.checkMotion(a, b) is valid, d


@pytest.mark.parametrize("motion", MOTIONS)
def test_validator_agrees_with_an_exact_dense_check(tb3, motion):
    radius = 0.0525
    model, checker, validator, _ = make_validator(tb3, motion, radius)
    exact = ExactObstacles(TB3_YAML)
    rng = np.random.default_rng(11)
    field = tb3.clearance()
    margin = field.resolution * math.sqrt(2) + 1e-6
    xmin, ymin, xmax, ymax = field.free_bounds
    tried = valid_seen = invalid_seen = 0
    while tried < 600:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if not checker.pose_valid(x, y):
            continue
        ang, d = rng.uniform(-math.pi, math.pi), rng.uniform(0.05, 2.0)
        a = model.state(x, y, rng.uniform(-math.pi, math.pi))
        b = model.state(x + d * math.cos(ang), y + d * math.sin(ang), rng.uniform(-math.pi, math.pi))
        if not checker(b):
            continue
        tried += 1
        n = max(2, math.ceil(model.length(a, b) / 0.005))
        pts = np.array([model.point_at(a, b, t) for t in np.linspace(0, 1, n + 1)])
        truth = exact.clearance(pts, up_to=radius + margin).min()
        result = validator.checkMotion(a, b)
        if result:
            valid_seen += 1
            assert truth >= radius, f"accepted a motion that hits an obstacle ({truth:.4f})"
        else:
            invalid_seen += 1
            assert truth < radius + margin, "refused a motion that is clear by more than the field's margin"
    assert valid_seen > 50 and invalid_seen > 50
    assert validator.point_checks > 0


def test_dubins_closed_form_matches_ompl_where_rounding_once_made_a_full_circle():
    # Found by the random-world property test: the last arc of LSL came out as 2 pi, not 0.
    rho = 0.3344134788581297
    a = (0.44887602924501996, 0.5707995269266615, -0.45951737390244385)
    b = (1.5695850207095792, 0.4862143396945281, -0.05082356404575594)
    model = make_motion_model("dubins", rho, (-5, -5, 5, 5))
    length = sum(dubins.shortest_word(*a, *b, rho)[1]) * rho
    assert length == pytest.approx(model.length(model.state(*a), model.state(*b)), abs=1e-9)
    assert length == pytest.approx(1.12733, abs=1e-5)


def random_motions(model, count: int, seed: int):
    """Motions from 1 cm to 20 m; some end with the start's heading (straight lines, ties
    between words), some where they start (turns on the spot)."""
    rng = np.random.default_rng(seed)
    for i in range(count):
        scale = 10 ** rng.uniform(-2, 1.3)
        p = rng.uniform(-1, 1, 6) * [scale, scale, math.pi, scale, scale, math.pi]
        if i % 10 == 0:
            p[5] = p[2]
        if i % 13 == 0:
            p[3:5] = p[:2]
        yield model.state(*p[:3]), model.state(*p[3:])


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_the_closed_forms_are_ompls_curves(motion):
    """The closed form picks OMPL's word (its length is OMPL's distance) and its poses are OMPL's
    interpolation: the validator checked the very curve the waypoints are taken from."""
    rho = 0.2
    model = make_motion_model(motion, rho, (-30, -30, 30, 30))
    ts = np.linspace(0.0, 1.0, 11)
    for a, b in random_motions(model, 1500, seed=5):
        assert sum(abs(u) for u in model.word(a, b)[1]) * rho == pytest.approx(model.length(a, b), abs=1e-9)
        ours, theirs = model.poses_at(a, b, ts), ompl_poses(model, a, b, ts)
        assert np.abs(ours[:, :2] - theirs[:, :2]).max() < 1e-9
        assert np.abs(np.remainder(ours[:, 2] - theirs[:, 2] + math.pi, 2 * math.pi) - math.pi).max() < 1e-9
        poses = model.sample(a, b, 0.05)
        assert np.hypot(*np.diff(poses[:, :2], axis=0).T).max() <= 0.05 + 1e-9


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_a_closed_form_that_leaves_ompls_curve_fails_loudly(motion):
    """Were OMPL to compute its curves otherwise, the waypoints would leave the curve the validator
    checked. Here the closed form works with a larger turning radius than OMPL's space: every word
    is checked against OMPL's curve, and the first that leaves it stops the plan with an error
    that says why, not a path."""
    model = make_motion_model(motion, 0.2, (-30, -30, 30, 30))
    a, b = model.state(0.0, 0.0, 0.0), model.state(1.0, 1.0, 1.5)
    model.word(a, b)
    model.turning_radius = 0.25
    with pytest.raises(RuntimeError, match="closed form leaves OMPL's curve"):
        model.sample(a, b, 0.05)


def test_of_two_equally_short_words_only_the_one_ompl_follows_passes_the_check():
    """A goal 1 m behind the start with the same heading: a Dubins car loops left or right, equally
    far. OMPL follows one; the other, as long, is another curve, and its middle gives it away."""
    model = make_motion_model("dubins", 0.2, (-30, -30, 30, 30))
    a, b = model.state(0.0, 0.0, 0.0), model.state(-1.0, 0.0, 0.0)
    tied = [w for w in dubins.candidates(0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.2)
            if sum(w[1]) * 0.2 == pytest.approx(model.length(a, b), abs=1e-9)]
    assert len(tied) == 2
    chosen = model.word(a, b)
    model.check_word(a, b, chosen, tied=True)
    with pytest.raises(RuntimeError, match="closed form leaves OMPL's curve"):
        model.check_word(a, b, next(w for w in tied if w != chosen), tied=True)


PROBE = 1e-5  # [m] along OMPL's curve, where the reference reads the steering at a pose


def ompl_poses(model, a, b, ts) -> np.ndarray:
    out = model.space.allocState()
    poses = []
    for t in ts:
        model.space.interpolate(a, b, float(t), out)
        poses.append((out.getX(), out.getY(), out.getYaw()))
    return np.array(poses)


def ompl_steering(model, a, b, ts) -> tuple[np.ndarray, np.ndarray]:
    """The reference: the curvature and direction of OMPL's curve read a PROBE on from each
    fraction (a PROBE back from the end)."""
    length = model.length(a, b)
    step = min(PROBE / length, 0.5)
    curvature, direction = [], []
    for t in ts:
        lo, hi = (t, t + step) if t + step <= 1.0 else (t - step, t)
        (x, y, yaw), (x2, y2, yaw2) = ompl_poses(model, a, b, [lo, hi])
        way = -1 if (x2 - x) * math.cos(yaw) + (y2 - y) * math.sin(yaw) < 0 else 1
        curvature.append(way * math.remainder(yaw2 - yaw, 2 * math.pi) / (step * length))
        direction.append(way)
    return np.array(curvature), np.array(direction)


@pytest.mark.parametrize("motion", ["dubins", "reeds_shepp"])
def test_the_waypoints_steering_is_ompls_curve_probed(motion):
    """Each waypoint's curvature and direction from the closed form's segments are what OMPL's
    curve does just after it, wherever no segment is shorter than the probe; a Reeds-Shepp path's
    direction flips only at a waypoint where OMPL's curve reverses."""
    rho = 0.2
    model = make_motion_model(motion, rho, (-30, -30, 30, 30))
    compared = flips = 0
    for a, b in random_motions(model, 400, seed=6):
        if min((abs(u) for u in model.word(a, b)[1] if u != 0.0), default=0.0) * rho <= 10 * PROBE:
            continue
        compared += 1
        word = model.word(a, b)
        ts = model._arc_lengths(word, 0.05) / sum(abs(u) for u in word[1])  # where drive takes its poses
        _, curvature, direction = model.drive(a, b, 0.05)
        probed_curvature, probed_direction = ompl_steering(model, a, b, ts)
        assert np.abs(curvature - probed_curvature).max() < 1e-3 / rho
        assert np.array_equal(direction, probed_direction)
        for i in np.flatnonzero(np.diff(direction)) + 1:
            flips += 1
            before = ompl_steering(model, a, b, [ts[i] - 2 * PROBE / model.length(a, b)])[1]
            assert before[0] == direction[i - 1] != direction[i]
    assert compared > 250
    assert flips > 100 if motion == "reeds_shepp" else flips == 0


def test_a_reeds_shepp_cusp_on_a_probe_boundary_becomes_a_waypoint():
    # Found by the random-world property test: the cusp fell exactly between two probe intervals.
    from tests.exact_geometry import curve_points

    rho = 0.07042775347671415
    model = make_motion_model("reeds_shepp", rho, (0, 0, 3, 3))
    a = model.state(2.75722355487065, 1.900646039240848, 2.885747323305534)
    b = model.state(2.885747323305534, 2.1851376063988925, 1.1780972450961724)
    poses = model.sample(a, b, 0.05)
    assert len(poses) == 10, "the 9 evenly spaced poses and the cusp"
    curve_points(poses, rho, step=0.001)  # raises if two poses cannot be joined by a drivable piece


def _drive_arc(pose, steer: int, length: float, radius: float):
    """The pose after ``length`` metres (negative: in reverse) on a full-lock arc (steer +1 left, -1 right)."""
    x, y, heading = pose
    cx, cy = x - steer * radius * math.sin(heading), y + steer * radius * math.cos(heading)
    heading += steer * length / radius
    return cx + steer * radius * math.sin(heading), cy - steer * radius * math.cos(heading), heading


def test_a_reverse_shorter_than_a_probe_interval_still_gives_both_its_cusps():
    """Forward, a fraction of a millimetre in reverse, forward again (as KPIECE's motions can be,
    found by the KPIECE test under load): both cusps inside one probe interval, so the direction at
    the probes never changes. They are waypoints all the same: every pair of waypoints is joined by
    a drivable piece."""
    from tests.exact_geometry import curve_points

    rho, rng, shortest_paths = 0.2, np.random.default_rng(0), 0
    model = make_motion_model("reeds_shepp", rho, (-5, -5, 5, 5))
    for _ in range(300):
        first, reverse, last = rng.uniform(0.01, 0.3), 10 ** rng.uniform(-6.5, -3.0), rng.uniform(0.01, 0.3)
        steer = rng.choice([-1, 1], 3)
        end = _drive_arc(_drive_arc(_drive_arc((0.0, 0.0, 0.0), steer[0], first, rho), steer[1], -reverse, rho),
                         steer[2], last, rho)
        a, b = model.state(0.0, 0.0, 0.0), model.state(*end)
        if abs(model.length(a, b) - (first + reverse + last)) > 1e-7:
            continue  # OMPL's shortest path is another one
        shortest_paths += 1
        poses, evenly_spaced = model.sample(a, b, 0.05), math.ceil(model.length(a, b) / 0.05 - 1e-9) + 1
        assert len(poses) == evenly_spaced + 2, "the evenly spaced poses and both cusps"
        curve_points(poses, rho, step=0.001)  # raises if two poses cannot be joined
    assert shortest_paths > 50


@settings(max_examples=200, deadline=None)
@given(lengths=st.lists(st.sampled_from([-0.45, -0.25, -0.15, -0.05, 0.05, 0.15, 0.25, 0.45]), min_size=3, max_size=5),
       spacing=st.sampled_from([0.01, 0.02, 0.05]))
def test_a_cusp_on_an_even_sample_gives_one_waypoint(lengths, spacing):
    """Round segment lengths put cusps on even samples (or a rounding away from one): the cusp is
    a waypoint, and no two waypoints are a sliver apart (a step of zero length)."""
    from planner_service.planning import curve_words

    rho = 0.2
    model = make_motion_model("reeds_shepp", rho, (-5, -5, 5, 5))
    word = ((1.0, 0.0, -1.0, 1.0, 0.0)[:len(lengths)], tuple(lengths))
    s = model._arc_lengths(word, spacing)
    assert np.diff(s).min() >= curve_words.SLIVER / rho
    for cusp in curve_words.cusps(lengths, curve_words.SLIVER / rho):
        assert np.abs(s - cusp).min() == 0.0
