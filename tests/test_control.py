"""Control laws in closed loop with the simulated robot's physics, in simulated time (no network)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clients.control import (
    CuspTracker,
    FieldController,
    FieldSettings,
    PathTracker,
    TrackerSettings,
    clip_command,
    feedback_linearization,
)
from clients.geometry import ObstacleGeometry
from clients.sim import SimRobot
from planner_service.planning import plan
from planner_service.protocol.requests import parse_plan_request
from tests.conftest import MAPS
from tests.exact_geometry import ExactObstacles


def test_feedback_linearization_gives_the_point_the_wanted_velocity():
    rng = np.random.default_rng(0)
    for _ in range(100):
        theta, eps = rng.uniform(-math.pi, math.pi), rng.uniform(0.02, 0.3)
        want = rng.uniform(-1, 1, 2)
        u, w = feedback_linearization(*want, theta, eps)
        # The point at eps ahead of the axle moves with (u cos - eps w sin, u sin + eps w cos).
        got = (u * math.cos(theta) - eps * w * math.sin(theta), u * math.sin(theta) + eps * w * math.cos(theta))
        assert got == pytest.approx(tuple(want))


def test_clipping_keeps_the_curvature():
    u, w = clip_command(0.5, 10.0, 0.22, 2.84)
    assert abs(w) <= 2.84 + 1e-12 and abs(u) <= 0.22 + 1e-12
    assert w / u == pytest.approx(10.0 / 0.5)
    assert clip_command(0.1, 1.0, 0.22, 2.84) == (0.1, 1.0)


def drive(robot: SimRobot, command, seconds: float, control_rate: float = 10.0, physics_rate: float = 100.0):
    """Closed loop in simulated time: control at 10 Hz, physics at 100 Hz. Returns the trajectory."""
    t, trajectory = 0.0, []
    steps = round(physics_rate / control_rate)
    while t < seconds:
        c = command(robot.x, robot.y, robot.yaw)
        trajectory.append((robot.x, robot.y, robot.yaw, c))
        if c.get("done"):
            break
        robot.command(c["v"], c["w"], t)
        for _ in range(steps):
            t += 1 / physics_rate
            robot.step(1 / physics_rate, t)
    return trajectory


def circle_path(radius=0.5, n=400):
    a = np.linspace(-math.pi / 2, math.pi, n)
    return np.column_stack((1.5 + radius * np.cos(a), 1.5 + radius * np.sin(a), a + math.pi / 2))


@pytest.fixture(scope="module")
def open_field(bundled_maps):
    return ObstacleGeometry(bundled_maps["cylinder_arena"])


@pytest.mark.parametrize("path", [
    np.column_stack((np.linspace(0.5, 3.0, 126), np.full(126, 1.0), np.zeros(126))),
    circle_path(),
], ids=["line", "three-quarter circle"])
def test_path_tracking_follows_closely_and_stops_at_the_end(path, open_field):
    tracker = PathTracker(path, TrackerSettings())
    robot = SimRobot(open_field, path[0, 0], path[0, 1], path[0, 2] + 0.3)  # starts 0.3 rad off
    trajectory = drive(robot, tracker.command, 60.0)
    assert trajectory[-1][3]["done"], "reaches the end"
    assert math.dist((robot.x, robot.y), path[-1, :2]) < 0.02
    errors = [c["cross_track"] for *_, c in trajectory[10:]]
    assert max(errors) < 0.03
    # No oscillation at the goal: once done it stays done where it stopped.
    assert tracker.command(robot.x, robot.y, robot.yaw)["done"]
    length = float(np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T)))
    assert len(trajectory) / 10.0 <= 1.3 * length / 0.22 + 1.0


@pytest.mark.parametrize("name", ["cylinder_arena", "two_cylinders"])
def test_the_rotated_field_reaches_the_goal_past_cylinders_on_the_line(bundled_maps, name):
    geometry = ObstacleGeometry(bundled_maps[name])
    robot = SimRobot(geometry, 1.0, 2.0, 0.0)
    drive(robot, FieldController(geometry, (5.0, 2.0), FieldSettings(), 0.0525).command, 60.0)
    assert not robot.collided
    assert math.dist((robot.x, robot.y), (5.0, 2.0)) < 0.1


def test_without_the_rotation_the_cylinder_on_the_line_stalls_the_robot(bundled_maps):
    geometry = ObstacleGeometry(bundled_maps["cylinder_arena"])
    robot = SimRobot(geometry, 1.0, 2.0, 0.0)
    drive(robot, FieldController(geometry, (5.0, 2.0), FieldSettings(rotation=0.0), 0.0525).command, 40.0)
    assert robot.x < 3.0 - 0.3 and abs(robot.y - 2.0) < 0.05, "stuck in front of the cylinder"


def test_a_reeds_shepp_plan_with_a_cusp_is_driven_backwards_then_forwards_to_its_goal(bundled_maps):
    """The robot faces away from a goal just behind it and to the side: the plan reverses 0.4 m,
    stops at the cusp, and drives forwards; driven in closed loop, judged by the exact checker."""
    world = bundled_maps["turtlebot3_world"]
    request = parse_plan_request({"map": "turtlebot3_world", "start": [-1.5, -1.5, math.pi], "goal": [-1.1, -1.6, 0.0],
                                  "planner": "rrtstar", "motion": "reeds_shepp", "robot_radius": 0.0825,
                                  "time_limit": 2.0, "seed": 3})
    reply = plan(request, {world.name: world}).reply
    assert reply.cusps, "the plan reverses"
    tracker = CuspTracker(reply.path, TrackerSettings(), reply.waypoints.direction)
    assert tracker.cusps == len(reply.cusps)
    robot = SimRobot(ObstacleGeometry(world), -1.5, -1.5, math.pi)
    trajectory = drive(robot, tracker.command, 60.0)
    assert trajectory[-1][3]["done"], "reaches the end"
    assert math.dist((robot.x, robot.y), (-1.1, -1.6)) < 0.02
    commands = [c for *_, c in trajectory]
    assert min(c["v"] for c in commands) < -0.05 and max(c["v"] for c in commands) > 0.05  # backwards, then forwards
    assert max(c["cross_track"] for c in commands) < 0.03
    xy = np.array([(x, y) for x, y, *_ in trajectory])
    assert ExactObstacles(MAPS / "turtlebot3_world.yaml").clearance(xy, 0.06).min() >= 0.0525  # the Burger's disc


def test_stopped_short_the_robot_holds_before_the_blocked_stretch_and_drives_on_when_told(open_field):
    """A validation's first_invalid (an index into the rest of the path) stops the robot the
    margin before the last clear waypoint, held there (not done); drive_on lets it finish."""
    path = np.column_stack((np.linspace(0.5, 3.0, 126), np.full(126, 1.0), np.zeros(126)))  # 2 cm apart
    tracker = CuspTracker(path, TrackerSettings())
    tracker.stop_short(75, 0.1)  # waypoint 75's stretch is blocked: 74 (x = 1.98) is the last clear one
    robot = SimRobot(open_field, 0.5, 1.0, 0.0)
    trajectory = drive(robot, tracker.command, 30.0)
    assert not any(c["done"] for *_, c in trajectory) and trajectory[-1][3]["held"]
    assert 1.98 - 0.1 - 0.02 <= max(x for x, *_ in trajectory) <= 1.98 - 0.1 + 0.005
    tracker.drive_on()
    assert drive(robot, tracker.command, 30.0)[-1][3]["done"] and robot.x == pytest.approx(3.0, abs=0.02)


def test_stopped_short_in_a_later_stretch_the_robot_drives_to_the_cusp_and_reverses_to_the_stop(open_field):
    """The blocked waypoint in the reversing stretch of a path with a cusp: the forward stretch is
    driven to its end, then the robot backs up to the stop and holds."""
    forward = np.column_stack((np.linspace(0.5, 1.5, 51), np.full(51, 1.0), np.zeros(51)))
    backward = np.column_stack((np.linspace(1.48, 0.5, 50), np.full(50, 1.0), np.zeros(50)))
    tracker = CuspTracker(np.vstack((forward, backward)), TrackerSettings())
    assert tracker.cusps == 1
    tracker.stop_short(51 + 30, 0.1)  # rest(): 51 forward points, then the reverse stretch from the cusp
    robot = SimRobot(open_field, 0.5, 1.0, 0.0)
    trajectory = drive(robot, tracker.command, 40.0)
    xs = [x for x, *_ in trajectory]
    assert max(xs) == pytest.approx(1.5, abs=0.02), "the forward stretch to its end"
    assert trajectory[-1][3]["held"] and 0.92 + 0.1 - 0.005 <= robot.x <= 0.92 + 0.1 + 0.02


def test_a_stop_within_the_margin_after_a_cusp_keeps_its_margin_before_the_cusp(open_field):
    """Blocked just after a cusp: the margin is not lost at the cusp (a stop before the reversing
    stretch begins), it is taken on the forward stretch, short of the cusp."""
    forward = np.column_stack((np.linspace(0.5, 1.5, 51), np.full(51, 1.0), np.zeros(51)))
    backward = np.column_stack((np.linspace(1.48, 0.5, 50), np.full(50, 1.0), np.zeros(50)))
    tracker = CuspTracker(np.vstack((forward, backward)), TrackerSettings())
    tracker.stop_short(51 + 3, 0.1)  # the reversing stretch's third waypoint: 4 cm after the cusp
    robot = SimRobot(open_field, 0.5, 1.0, 0.0)
    trajectory = drive(robot, tracker.command, 40.0)
    assert trajectory[-1][3]["held"] and tracker.current == 0, "held on the forward stretch"
    assert 1.5 - 0.06 - 0.02 <= max(x for x, *_ in trajectory) <= 1.5 - 0.06 + 0.005
