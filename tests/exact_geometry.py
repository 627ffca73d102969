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
        near = self.tree.query_ball_point(points, reach)
        counts = np.fromiter(map(len, near), int, len(near))
        if counts.sum() == 0:
            return np.minimum(result, up_to)
        owner = np.repeat(np.arange(len(points)), counts)
        d = np.abs(self.centres[np.concatenate(near).astype(int)] - points[owner]) - self.half
        to_square = np.hypot(np.maximum(d[:, 0], 0), np.maximum(d[:, 1], 0))
        nearest = np.full(len(points), up_to)
        np.minimum.at(nearest, owner, to_square)
        return np.minimum(result, nearest)


def densify(path: np.ndarray, step: float = 0.001) -> np.ndarray:
    """Points along the polyline of ``path`` at most ``step`` apart."""
    path = np.asarray(path, float)[:, :2]
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(np.hypot(*(b - a)) / step))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


CUSP_PRECISION = 1e-8  # metres


def arc_points(x, y, heading, curvature, length, n):
    """n points after (x, y) along an arc of ``curvature`` (0: a line) driven ``length`` along ``heading``."""
    s = np.linspace(0.0, length, n + 1)[1:]
    if abs(curvature) < 1e-12:
        return np.column_stack((x + s * math.cos(heading), y + s * math.sin(heading)))
    a = heading + curvature * s
    return np.column_stack((x + (np.sin(a) - math.sin(heading)) / curvature,
                            y - (np.cos(a) - math.cos(heading)) / curvature))


def turn(angle: float) -> float:
    """An angle in [0, 2 pi), a rounding error short of a full turn counting as none."""
    a = angle % (2 * math.pi)
    return 0.0 if a > 2 * math.pi - 1e-9 else a


def shortest_forward_path(p1, h1, p2, h2, r):
    """The shortest forward path of radius >= r from pose (p1, h1) to (p2, h2) (Dubins), built from
    the turning circles and their tangents: (length, [(x, y, heading, curvature, length), ...])."""
    p1, p2 = np.asarray(p1, float), np.asarray(p2, float)
    left = lambda p, h: p + r * np.array([-math.sin(h), math.cos(h)])  # noqa: E731 - circle centres
    right = lambda p, h: p + r * np.array([math.sin(h), -math.cos(h)])  # noqa: E731
    on = lambda c, h, k: c - np.array([-math.sin(h), math.cos(h)]) / k  # noqa: E731 - a circle's point at heading h
    words = []
    for k1, k2 in ((1, 1), (-1, -1), (1, -1), (-1, 1)):  # C S C: a tangent between the two circles
        c1 = (left if k1 > 0 else right)(p1, h1)
        c2 = (left if k2 > 0 else right)(p2, h2)
        gap = c2 - c1
        dist, towards = float(np.hypot(*gap)), math.atan2(gap[1], gap[0])
        if k1 == k2:
            hs, straight = towards, dist
        elif dist >= 2 * r:
            hs, straight = towards + k1 * math.asin(2 * r / dist), math.sqrt(dist * dist - 4 * r * r)
        else:
            continue
        a1, a2 = turn(k1 * (hs - h1)) * r, turn(k2 * (h2 - hs)) * r
        t1 = on(c1, hs, k1 / r)
        t2 = t1 + straight * np.array([math.cos(hs), math.sin(hs)])
        words.append((a1 + straight + a2, [(*p1, h1, k1 / r, a1), (*t1, hs, 0.0, straight), (*t2, hs, k2 / r, a2)]))
    for k in (1, -1):  # C C C: a third circle touching both
        c1, c2 = ((left if k > 0 else right)(p, h) for p, h in ((p1, h1), (p2, h2)))
        gap = c2 - c1
        dist = float(np.hypot(*gap))
        if dist > 4 * r or dist < 1e-12:
            continue
        towards = math.atan2(gap[1], gap[0])
        for side in (1, -1):
            c3 = c1 + 2 * r * np.array([math.cos(towards + side * math.acos(dist / (4 * r))),
                                        math.sin(towards + side * math.acos(dist / (4 * r)))])
            m1, m2 = (c1 + c3) / 2, (c3 + c2) / 2
            hm1 = math.atan2(*(m1 - c1)[::-1]) + k * math.pi / 2
            hm2 = math.atan2(*(m2 - c3)[::-1]) - k * math.pi / 2
            a1, a2, a3 = turn(k * (hm1 - h1)) * r, turn(-k * (hm2 - hm1)) * r, turn(k * (h2 - hm2)) * r
            words.append((a1 + a2 + a3, [(*p1, h1, k / r, a1), (*m1, hm1, -k / r, a2), (*m2, hm2, k / r, a3)]))
    return min(words, key=lambda w: w[0])


def curve_points(path: np.ndarray, turning_radius: float, step: float = 0.001,
                 spacing: float = 0.05, forward_only: bool = False) -> np.ndarray:
    """Points along the curve a car-like robot drives through the poses of ``path``, at most ``step``
    apart.

    Between two poses a few centimetres apart the curve is one arc or line (the circle tangent to
    the first pose's heading, or its reverse when the robot backs up, through the second point,
    ending at the second pose's heading) or, where a Dubins or Reeds-Shepp word switches segments
    between them, the shortest forward path of radius >= turning_radius between the two poses in
    their travel direction, which must be no longer than the waypoint ``spacing`` (as PROTOCOL's
    waypoints are laid; Reeds-Shepp cusps are waypoints). Each piece turns no tighter than
    ``turning_radius`` (checked, or built so), and with ``forward_only`` drives forwards.
    """
    points = [path[:1, :2]]
    for (x1, y1, t1), (x2, y2, t2) in zip(path[:-1], path[1:]):
        d = math.hypot(x2 - x1, y2 - y1)
        if d < 1e-12:
            continue
        chord = math.atan2(y2 - y1, x2 - x1)
        backwards = abs(math.remainder(chord - t1, 2 * math.pi)) > math.pi / 2
        h1, h2 = (t1 + math.pi, t2 + math.pi) if backwards else (t1, t2)
        phi = math.remainder(chord - h1, 2 * math.pi)
        n = max(1, math.ceil(d / step))
        assert not (backwards and forward_only), "a Dubins path must drive forwards along its heading"
        if abs(math.remainder(h1 + 2 * phi - h2, 2 * math.pi)) < 1e-5:  # one arc, or a line
            curvature = 2 * math.sin(phi) / d
            # Waypoints at cusps are found by bisection, to about CUSP_PRECISION: a circle through
            # points known to eps over a chord d has its curvature misread by about 8 eps / d^2.
            slack = 1e-6 + 8 * CUSP_PRECISION * turning_radius / d ** 2
            assert abs(curvature) * turning_radius <= 1 + slack, "turns tighter than the turning radius"
            points.append(arc_points(x1, y1, h1, curvature, abs(2 * phi * d / (2 * math.sin(phi)))
                                     if abs(phi) > 1e-9 else d, n))
            continue
        # Where the word switches between the two: part of a shortest path is itself a shortest
        # path, so the piece is the shortest forward one between its poses (in its travel direction).
        length, segments = shortest_forward_path((x1, y1), h1, (x2, y2), h2, turning_radius)
        assert length <= spacing + 1e-6, f"no curve of radius >= {turning_radius} joins waypoints {(x1, y1)} and " \
                                         f"{(x2, y2)} within the waypoint spacing ({length:.4f} m)"
        piece = np.vstack([arc_points(x, y, h, k, s, max(1, math.ceil(s / step))) for x, y, h, k, s in segments])
        assert np.hypot(*(piece[-1] - (x2, y2))) < 1e-6, "the rebuilt piece must end at its waypoint"
        points.append(piece)
    return np.concatenate(points)


def check_path(reply: dict, request: dict, map_yaml: str | Path, *, step: float = 0.001) -> None:
    """Assert everything PROTOCOL.md promises of a plan reply's path, on the map of ``map_yaml``."""
    path = np.asarray(reply["path"], float)
    start, goal = request["start"], request["goal"]
    assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 1
    obstacles = ExactObstacles(map_yaml, request.get("unknown_is_free", False))
    if reply.get("waypoints") is not None:
        check_driving_notes(reply, path, obstacles, request.get("robot_radius", 0.0525),
                            request.get("motion", "dubins"), request.get("turning_radius", 0.2))
    if len(path) == 1:  # already at the goal: the start alone
        assert reply["length"] == 0.0 and math.dist(path[0, :2], goal[:2]) <= request.get("goal_tolerance", 0.1)
        path = np.vstack([path, path])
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
    else:
        points = curve_points(path, turning_radius, step, request.get("waypoint_spacing", 0.05),
                              forward_only=motion == "dubins")
    clear = obstacles.clearance(points, radius + step)
    worst = int(np.argmin(clear))
    assert clear[worst] >= radius, f"disc hits an obstacle at {points[worst]}: clearance {clear[worst]:.4f} < {radius}"
    if motion in ("dubins", "reeds_shepp"):
        check_curvature(path, turning_radius, forward_only=motion == "dubins")
    # The reported length is the curve's: no shorter than the chords, and no longer than the
    # longest curve of radius >= turning_radius through them (2 r asin(c / 2r) a chord c).
    assert steps.sum() <= reply["length"] + 1e-6
    if motion == "holonomic":
        longest = steps.sum()
    else:
        longest = np.sum(2 * turning_radius * np.arcsin(np.minimum(1.0, steps / (2 * turning_radius))))
    assert reply["length"] <= longest + 1e-6, f"length {reply['length']} but the curve is at most {longest}"


def check_driving_notes(reply: dict, path: np.ndarray, obstacles, radius: float, motion: str,
                        turning_radius: float) -> None:
    """The reply's waypoint notes: clearance within 1 mm of the exact one (measured here up to
    0.5 m), curvature 1/r on arcs and 0 on lines (0 everywhere for holonomic paths), direction the
    way each step goes against the pose's heading, cusps exactly where it flips."""
    notes = reply["waypoints"]
    clearance, curvature = np.asarray(notes["clearance"]), np.asarray(notes["curvature"])
    direction = np.asarray(notes["direction"], int)
    assert len(clearance) == len(curvature) == len(direction) == len(path)
    judged = obstacles.clearance(path[:, :2], 0.5 + radius)
    measured = judged < 0.5 + radius - 1e-9  # beyond that the judge says only "at least"
    exact = judged - radius
    assert np.all(np.abs(clearance[measured] - exact[measured]) <= 1e-3), "clearance off by more than 1 mm"
    assert np.all(clearance[~measured] >= 0.5 - 1e-3)
    if motion == "holonomic":
        assert np.all(curvature == 0) and np.all(direction == 1)
    else:
        k = np.abs(curvature)
        assert np.all((k < 1e-3) | (np.abs(k - 1 / turning_radius) < 1e-3 / turning_radius)), "curvature not 0 or 1/r"
        step = np.diff(path[:, :2], axis=0)  # (a holonomic path's corners turn on the spot: no heading to go by)
        # A cusp is located to a few micrometres (and the direction probed 10 um along): steps
        # shorter than a tenth of a millimetre say nothing about the direction.
        moving = np.hypot(step[:, 0], step[:, 1]) > 1e-4
        along = step[:, 0] * np.cos(path[:-1, 2]) + step[:, 1] * np.sin(path[:-1, 2])
        assert np.all(np.sign(along[moving]) == direction[:-1][moving]), "direction disagrees with the steps"
    flips = [i for i in range(1, len(path) - 1) if direction[i] != direction[i - 1]]
    assert reply.get("cusps", []) == flips
    if motion == "dubins":
        assert not flips


def check_curvature(path: np.ndarray, turning_radius: float, forward_only: bool) -> None:
    """Heading follows the motion, between any two waypoints (what curve_points cannot rebuild
    included): a curve of radius >= turning_radius keeps its chord close to its end headings."""
    d = np.diff(path[:, :2], axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    moving = ds > 1e-9
    # The displacement points along the robot's heading (forward) or against it (reverse): a curve
    # of length L and radius >= r keeps its chord within L / r of the heading at either end.
    longest = 2 * turning_radius * np.arcsin(np.minimum(1.0, ds / (2 * turning_radius)))
    least = np.cos(np.minimum(longest / turning_radius, np.pi / 2))[moving] - 1e-6
    for end in (path[:-1, 2], path[1:, 2]):
        along = (d[:, 0] * np.cos(end) + d[:, 1] * np.sin(end))[moving] / ds[moving]
        if forward_only:
            assert np.all(along >= least), "a Dubins path must drive forwards along its heading"
        else:
            assert np.all(np.abs(along) >= least), "the path must drive along its heading (either way)"
