"""The back-out's trail (clients/back_out.py): what a robot the map puts on an obstacle retraces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clients.back_out import SPACING, Trail
from clients.control import CuspTracker, TrackerSettings


def trail_along(points, speed: float = 0.2) -> Trail:
    """A trail of poses driven at ``speed`` one after the other (a pose's time from the way so far)."""
    trail, t, last = Trail(max_speed=0.22), 0.0, None
    for x, y, yaw in points:
        t += math.dist(last, (x, y)) / speed if last else 0.0
        trail.add(x, y, yaw, t)
        last = (x, y)
    return trail


def test_the_way_back_retraces_the_last_stretch_reversing_and_leaves_the_rest_for_a_second():
    trail = trail_along((0.002 * i, 0.0, 0.0) for i in range(501))  # 1 m east, poses 2 mm apart
    assert all(math.dist(a[:2], b[:2]) >= SPACING - 1e-12 for a, b in zip(trail.poses, list(trail.poses)[1:]))
    back = trail.take_back(0.3)
    assert back[0, 0] == pytest.approx(1.0, abs=SPACING) and back[-1, 0] == pytest.approx(back[0, 0] - 0.3, abs=SPACING)
    assert np.all(np.diff(back[:, 0]) < 0) and np.all(back[:, 2] == 0.0), "westwards, still facing east"
    tracker = CuspTracker(back, TrackerSettings())
    assert tracker.cusps == 0 and tracker.stretches[0][1] == -1, "driven in reverse"
    again = trail.take_back(0.3)
    assert again[0, 0] == pytest.approx(back[-1, 0]) and again[-1, 0] == pytest.approx(back[-1, 0] - 0.3, abs=SPACING)


def test_a_trail_too_short_to_back_out_along_is_kept_and_refused():
    trail = trail_along([(0.0, 0.0, 0.0), (0.02, 0.0, 0.0), (0.04, 0.0, 0.0)])
    assert trail.take_back(0.3) is None
    assert len(trail.poses) == 3, "kept as it was"
    assert Trail(max_speed=0.22).take_back(0.3) is None


def test_a_stretch_driven_backwards_is_retraced_forwards():
    trail = trail_along((1.0 - 0.01 * i, 0.0, 0.0) for i in range(60))  # reversing west, facing east
    tracker = CuspTracker(trail.take_back(0.3), TrackerSettings())
    assert tracker.stretches[0][1] == +1


def test_the_way_back_stops_where_the_pose_jumped():
    """A localisation correction moves the pose 20 cm at once: the robot never drove that step,
    so the way back ends where the jump is."""
    trail = Trail(max_speed=0.22)
    for i in range(50):  # to x = 0.49 at 0.2 m/s ...
        trail.add(0.01 * i, 0.0, 0.0, 0.05 * i)
    for i in range(10):  # ... then from x = 0.69 a tick later (a jump) to 0.78
        trail.add(0.69 + 0.01 * i, 0.0, 0.0, 0.05 * (50 + i))
    back = trail.take_back(0.3)
    assert back[0, 0] == pytest.approx(0.78) and back[-1, 0] == pytest.approx(0.69)


def test_steps_as_long_as_the_robot_drives_between_two_late_poses_are_no_jump():
    """A loaded machine runs the control loop late: at 0.4 m/s, poses 0.2 s apart are 8 cm apart,
    and that is driven ground, not a jump."""
    trail = Trail(max_speed=0.4)
    for i in range(20):
        trail.add(0.08 * i, 0.0, 0.0, 0.2 * i)
    back = trail.take_back(0.3)
    assert back is not None and back[0, 0] - back[-1, 0] == pytest.approx(0.32)
