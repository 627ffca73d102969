"""An independent judge of paths, sharing no code with the package: it reads the map itself
(YAML with PyYAML, the image with OpenCV, classified by map_server's rules) and knows nothing of
the planner's clearance field or motion validator.

Obstacle cells are squares; the robot is a disc; a point is clear when the exact Euclidean
distance from it to every obstacle square (and to the outside of the map) is at least the radius.
Candidate squares are found with scipy's KD-tree over their centres. Paths are judged along the
curve the robot drives between waypoints: the straight segment for holonomic motion, the
circular arc (or line) the two poses define for Dubins and Reeds-Shepp motion.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import yaml
from scipy.spatial import cKDTree


def read_map(yaml_path: str | Path, unknown_is_free: bool = False):
    """(blocked cells, resolution, origin x, origin y) of a map_server map, row 0 at the top.
    Occupancy is 1 - value / max (value / max with negate); > occupied_thresh is occupied,
    < free_thresh free, between unknown (a blocked cell unless unknown_is_free)."""
    yaml_path = Path(yaml_path)
    meta = yaml.safe_load(yaml_path.read_text())
    assert meta.get("mode", "trinary") in ("trinary", "scale"), "the judge reads trinary and scale maps"
    image = cv2.imread(str(yaml_path.parent / meta["image"]), cv2.IMREAD_UNCHANGED)
    if image.ndim == 3:
        image = image[:, :, :3].mean(axis=2) if image.shape[2] >= 3 else image[:, :, 0]
    shade = image.astype(np.float64) / (65535.0 if image.dtype == np.uint16 else 255.0)
    occ = shade if meta.get("negate", 0) else 1.0 - shade
    occupied = occ > meta.get("occupied_thresh", 0.65)
    free = occ < meta.get("free_thresh", 0.196)
    blocked = occupied if unknown_is_free else ~free
    return blocked, float(meta["resolution"]), float(meta["origin"][0]), float(meta["origin"][1])


class ExactObstacles:
    def __init__(self, yaml_path: str | Path, unknown_is_free: bool = False):
        blocked, res, x0, y0 = read_map(yaml_path, unknown_is_free)
        rows, cols = np.nonzero(blocked)
        height, width = blocked.shape
        self.half = res / 2.0
        self.centres = np.column_stack((x0 + (cols + 0.5) * res, y0 + (height - rows - 0.5) * res))
        self.tree = cKDTree(self.centres) if len(self.centres) else None
        self.bounds = (x0, y0, x0 + width * res, y0 + height * res)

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


def densify(path: np.ndarray, step: float = 0.001) -> np.ndarray:
    """Points along the polyline of ``path`` at most ``step`` apart."""
    path = np.asarray(path, float)[:, :2]
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(np.hypot(*(b - a)) / step))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def curve_points(path: np.ndarray, turning_radius: float, step: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """Points along the curve a car-like robot drives through the poses of ``path``, at most ``step``
    apart, and the extra clearance each must have.

    Between two poses 5 cm apart the curve is one arc or line: the circle tangent to the first
    pose's heading (or its reverse, when the robot backs up) through the second point, whose end
    heading is the second pose's. Where it is not (a Dubins word switches from arc to line between
    the two), the robot drives some curve of radius >= turning_radius joining them: it strays from
    the chord by at most the sagitta of that radius, which the chord's points must keep clear too.
    """
    points, extra = [path[:1, :2]], [np.zeros(1)]
    for (x1, y1, t1), (x2, y2, t2) in zip(path[:-1], path[1:]):
        d = math.hypot(x2 - x1, y2 - y1)
        if d < 1e-12:
            continue
        chord = math.atan2(y2 - y1, x2 - x1)
        backwards = abs(math.remainder(chord - t1, 2 * math.pi)) > math.pi / 2
        heading = t1 + math.pi if backwards else t1
        phi = math.remainder(chord - heading, 2 * math.pi)
        n = max(1, math.ceil(d / step))
        if abs(math.remainder(heading + 2 * phi - (t2 + math.pi if backwards else t2), 2 * math.pi)) < 1e-5:
            s = np.linspace(0.0, 1.0, n + 1)[1:]
            if abs(phi) < 1e-9:
                xs, ys = x1 + s * (x2 - x1), y1 + s * (y2 - y1)
            else:  # the arc turning by 2 phi, of radius d / (2 sin phi)
                rho = d / (2 * math.sin(phi))
                a = heading + 2 * phi * s
                xs, ys = x1 + rho * (np.sin(a) - math.sin(heading)), y1 - rho * (np.cos(a) - math.cos(heading))
            points.append(np.column_stack((xs, ys)))
            extra.append(np.zeros(n))
        else:
            sagitta = turning_radius - math.sqrt(turning_radius ** 2 - d * d / 4) if d <= 2 * turning_radius else d
            points.append(densify(np.array([[x1, y1], [x2, y2]]), step)[1:])
            extra.append(np.full(len(points[-1]), sagitta))
    return np.concatenate(points), np.concatenate(extra)


def check_path(reply: dict, request: dict, map_yaml: str | Path, *, step: float = 0.001) -> None:
    """Assert everything PROTOCOL.md promises of a plan reply's path, on the map of ``map_yaml``."""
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
    motion = request.get("motion", "dubins")
    turning_radius = request.get("turning_radius", 0.2)
    if motion == "holonomic":
        points = densify(path, step)
        extra = np.zeros(len(points))
    else:
        points, extra = curve_points(path, turning_radius, step)
    obstacles = ExactObstacles(map_yaml, request.get("unknown_is_free", False))
    needed = radius + extra
    clear = obstacles.clearance(points, float(np.max(needed)) + step)
    worst = int(np.argmin(clear - needed))
    assert clear[worst] >= needed[worst], \
        f"disc hits an obstacle at {points[worst]}: clearance {clear[worst]:.4f} < {needed[worst]:.4f}"
    if motion in ("dubins", "reeds_shepp"):
        check_curvature(path, turning_radius, forward_only=motion == "dubins")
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
