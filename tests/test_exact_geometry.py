"""The judge is judged: it rebuilds known curves from their waypoints and catches a clipped corner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import box_map, write_map
from tests.exact_geometry import check_path, curve_points


def drive(segments, start=(0.0, 0.0, 0.0), ds=1e-4):
    """Dense poses of a curve given as (curvature, length) segments, by small exact steps."""
    x, y, th = start
    poses = [(x, y, th)]
    for k, length in segments:
        for _ in range(int(round(length / ds))):
            if abs(k) < 1e-12:
                x, y = x + ds * math.cos(th), y + ds * math.sin(th)
            else:
                x, y = x + (math.sin(th + k * ds) - math.sin(th)) / k, y - (math.cos(th + k * ds) - math.cos(th)) / k
                th += k * ds
            poses.append((x, y, th))
    return np.array(poses)


@pytest.mark.parametrize("segments", [
    [(5.0, 0.3), (0.0, 0.4)],  # arc, then line
    [(0.0, 0.27), (-5.0, 0.5)],  # line, then arc
    [(5.0, 0.33), (-5.0, 0.41)],  # two opposite arcs
    [(5.0, 0.2), (0.0, 0.013), (5.0, 0.2)],  # a line shorter than the waypoint spacing: C S C in one piece
    [(-5.0, 0.2), (5.0, 0.02), (-5.0, 0.2)],  # an arc shorter than it: C C C in one piece
])
def test_the_curve_between_waypoints_is_rebuilt_where_the_word_switches(segments):
    dense = drive(segments)
    waypoints = dense[::500]  # 5 cm apart: the switches fall between waypoints
    points = curve_points(waypoints, 0.2, step=0.001)
    gap = np.min(np.hypot(points[:, None, 0] - dense[None, ::10, 0], points[:, None, 1] - dense[None, ::10, 1]), axis=1)
    assert gap.max() < 1e-3 + 1e-6, "every judged point lies on the true curve (within the dense curve's 1 mm)"


def test_a_path_that_clips_a_corner_is_caught(tmp_path):
    img = box_map(60, 60)
    img[20:40, 20:40] = 0  # a block, x and y from 1.0 to 2.0 m
    yaml_path = write_map(tmp_path, "block", img)
    request = {"start": [0.5, 1.5, 0.0], "goal": [2.5, 1.5], "motion": "holonomic", "robot_radius": 0.05}
    around = {"status": "exact", "length": 3.6, "path": [[0.5, 1.5, 0.0], [0.5, 2.1, 0], [2.5, 2.1, 0], [2.5, 1.5, 0]]}
    clipped = {"status": "exact", "length": 3.2,  # 3 cm over it
               "path": [[0.5, 1.5, 0.0], [0.5, 2.03, 0], [2.5, 2.03, 0], [2.5, 1.5, 0]]}
    for reply in (around, clipped):
        path = np.array(reply["path"])
        steps = max(1, math.ceil(np.max(np.hypot(*np.diff(path[:, :2], axis=0).T)) / 0.05))
        dense = np.concatenate([np.linspace(a, b, steps + 1)[:-1] for a, b in zip(path[:-1], path[1:])] + [path[-1:]])
        reply["path"] = dense.tolist()
        reply["length"] = float(np.sum(np.hypot(*np.diff(dense[:, :2], axis=0).T)))
    check_path(around, request, yaml_path)
    with pytest.raises(AssertionError, match="disc hits an obstacle"):
        check_path(clipped, request, yaml_path)
