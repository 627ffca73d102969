"""An independent judge of paths, sharing no code with the planner's clearance field or validator.

Obstacle cells are squares; the robot is a disc; a point is clear when the exact Euclidean
distance from it to every obstacle square (and to the outside of the map) is at least the radius.
Candidate squares are found with scipy's KD-tree over their centres.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from planner_service.planning.maps import FREE, OCCUPIED


class ExactObstacles:
    def __init__(self, occupancy_map, unknown_is_free: bool = False):
        cells = occupancy_map.cells
        blocked = cells == OCCUPIED if unknown_is_free else cells != FREE
        rows, cols = np.nonzero(blocked)
        res = occupancy_map.resolution
        x0, y0 = occupancy_map.origin[0], occupancy_map.origin[1]
        height = cells.shape[0]
        self.half = res / 2.0
        self.centres = np.column_stack((x0 + (cols + 0.5) * res, y0 + (height - rows - 0.5) * res))
        self.tree = cKDTree(self.centres) if len(self.centres) else None
        self.bounds = occupancy_map.bounds

    def clearance(self, points: np.ndarray, up_to: float) -> np.ndarray:
        """Exact clearance of each point where it is below ``up_to``; elsewhere a value >= ``up_to``."""
        points = np.atleast_2d(np.asarray(points, float))[:, :2]
        xmin, ymin, xmax, ymax = self.bounds
        edge = np.minimum.reduce([points[:, 0] - xmin, xmax - points[:, 0],
                                  points[:, 1] - ymin, ymax - points[:, 1]])
        result = np.maximum(edge, 0.0)
        if self.tree is None:
            return result
        reach = up_to + self.half * math.sqrt(2.0)
        for i, near in enumerate(self.tree.query_ball_point(points, reach)):
            if not near:
                result[i] = min(result[i], up_to)
                continue
            d = np.abs(self.centres[near] - points[i]) - self.half
            result[i] = min(result[i], float(np.min(np.hypot(np.maximum(d[:, 0], 0), np.maximum(d[:, 1], 0)))))
        return result


def densify(path: np.ndarray, step: float = 0.01) -> np.ndarray:
    """Points along the polyline of ``path`` at most ``step`` apart."""
    path = np.asarray(path, float)[:, :2]
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(np.hypot(*(b - a)) / step))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def check_path(reply: dict, request: dict, occupancy_map, *, step: float = 0.01) -> None:
    """Assert everything PROTOCOL.md promises of a plan reply's path."""
    path = np.asarray(reply["path"], float)
    assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2
    start, goal = request["start"], request["goal"]
    assert np.allclose(path[0, :2], start[:2]), "the path must start at the start"
    assert math.isclose(math.remainder(path[0, 2] - start[2], 2 * math.pi), 0.0, abs_tol=1e-9)
    assert np.all(path[:, 2] > -math.pi) and np.all(path[:, 2] <= math.pi), "yaw must be in (-pi, pi]"
    steps = np.hypot(np.diff(path[:, 0]), np.diff(path[:, 1]))
    assert steps.max() <= request.get("waypoint_spacing", 0.05) + 1e-9, "waypoints too far apart"
    if reply["status"] == "exact":
        end_error = math.hypot(path[-1, 0] - goal[0], path[-1, 1] - goal[1])
        assert end_error <= request.get("goal_tolerance", 0.1) + 1e-9, f"ends {end_error:.3f} m from goal"
    radius = request.get("robot_radius", 0.0525)
    obstacles = ExactObstacles(occupancy_map, request.get("unknown_is_free", False))
    clear = obstacles.clearance(densify(path, step), radius)
    assert clear.min() >= radius, f"disc hits an obstacle: clearance {clear.min():.4f} < {radius}"
    motion = request.get("motion", "dubins")
    if motion in ("dubins", "reeds_shepp"):
        check_curvature(path, request.get("turning_radius", 0.2), forward_only=motion == "dubins")
    # The reported length is the curve's; the waypoints' chords can only be a little shorter.
    assert steps.sum() <= reply["length"] + 1e-6
    assert steps.sum() >= reply["length"] * 0.995 - 1e-6


def check_curvature(path: np.ndarray, turning_radius: float, forward_only: bool) -> None:
    """Heading follows the motion and turns no faster than 1 / turning_radius per metre."""
    d = np.diff(path[:, :2], axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    moving = ds > 1e-9
    heading = np.array([math.remainder(b - a, 2 * math.pi) for a, b in zip(path[:-1, 2], path[1:, 2])])
    # An arc of radius rho turning by dtheta has chord 2 rho sin(dtheta / 2); a wider arc, a longer one.
    tightest_chord = 2 * turning_radius * np.sin(np.minimum(np.abs(heading), np.pi) / 2)
    assert np.all(ds[moving] >= tightest_chord[moving] * (1 - 1e-6) - 1e-6), \
        "turns tighter than the turning radius"
    # The displacement points along the robot's heading (forward) or against it (reverse).
    mid = path[:-1, 2] + heading / 2
    along = (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid))[moving] / ds[moving]
    if forward_only:
        assert np.all(along > 0.99), "a Dubins path must drive forwards along its heading"
    else:
        assert np.all(np.abs(along) > 0.99), "the path must drive along its heading (either way)"
