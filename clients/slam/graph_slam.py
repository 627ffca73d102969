"""Graph SLAM as one object fed odometry and scans in time order (live by ``planner-slam``, offline by
``planner-slam replay``): the front end picks keyframes and matches them, the back end keeps the pose
graph, closes loops and re-optimises, and the map is folded from the keyframes at their poses.

Front end. A scan becomes a keyframe when the odometry says the robot moved ``keyframe_distance``
or turned ``keyframe_angle`` since the last one (heading counts: a robot spinning on the spot
still updates the map). Its points are matched against a likelihood field of the last
``recent_keyframes`` keyframes, starting from the odometry's guess (:mod:`.matcher`). The new
keyframe gets an odometry edge from the last one, and a scan-match edge with the match's
covariance when the match is good (enough points, response >= ``min_match_response``, and not
ruled out by the odometry: within ``match_gate``, a chi-square bound on their Mahalanobis
distance); otherwise it stands on odometry alone. Its pose is the two edges' information-weighted
mean (the graph's own optimum on a chain), so along a corridor, where the match is loose, the
odometry holds it. Every other scan's pose is its keyframe's pose composed with the odometry since it.

Back end. After each keyframe, older keyframes (at least ``loop_min_chain`` back in the graph)
within ``loop_radius`` of it are loop candidates; the nearest one's neighbourhood is matched
against the new scan with a wide window and no odometry prior, and the closure is accepted only
when the response reaches ``loop_min_response`` and the match pins the position down to
``loop_max_sd`` in at least one direction; along a direction looser than that (a corridor or an
aisle, whose look-alike places can fool a wide search by a metre) the loop edge constrains nothing.
Then the whole graph is optimised (:mod:`.pose_graph`, Huber kernel) and the map rebuilt from
every keyframe at its new pose.

Bad input never stops it: a scan it cannot use is skipped and counted (the first of each kind is
logged), data out of time order is skipped, and odometry that jumps more than ``kidnap_distance``
in one step, faster than ``max_speed``, is taken as a kidnapping: logged, and the odometry
re-anchored so the estimate continues from where it was, for the scan matcher to correct.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from clients.mapping import GridSpec, OccupancyGridMapper

from .matcher import LikelihoodField, Match, SearchWindow, match_scan
from .pose_graph import PoseGraph
from .scan import BadScan, scan_points, thin_points
from .se2 import between, compose, inverse, transform, wrap

FREE_VARIANCE = 1e4  # [m^2]: a measurement this loose constrains nothing


@dataclass(frozen=True)
class SlamSettings:
    keyframe_distance: float = 0.3  # [m]
    keyframe_angle: float = 0.3  # [rad]
    min_points: int = 30  # a scan with fewer usable returns is not matched
    recent_keyframes: int = 10  # the matcher's reference
    match_window: SearchWindow = SearchWindow(xy=0.3, yaw=0.3)
    min_match_response: float = 0.3
    match_gate: float = 16.3  # squared Mahalanobis distance from the odometry: chi-square, 3 dof, 99.9%
    loop_radius: float = 3.0  # [m], between the estimates
    loop_min_chain: int = 20  # keyframes back in the graph
    loop_neighbours: int = 3  # keyframes each side of the candidate in its reference
    loop_window: SearchWindow = SearchWindow(xy=1.5, yaw=0.5, candidates=5)
    loop_min_response: float = 0.6
    loop_max_sd: float = 0.2  # [m]: a closure's position looser than this along a direction is not trusted along it
    loop_cooldown: int = 5  # keyframes after a closure before the next try
    kidnap_distance: float = 1.0  # [m] of odometry in one step ...
    max_speed: float = 2.0  # [m/s] ... faster than this (a gap in the messages is not a kidnapping)
    resolution: float = 0.05  # of the map
    scanner_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the scanner on the robot (base -> scan frame)
    keyframe_weight: float = 2.0  # a keyframe's scan counts as this many: one look decides a cell


@dataclass
class Keyframe:
    t: float
    odom: np.ndarray  # re-anchored odometry pose when it was taken
    points: np.ndarray  # robot frame (the scanner's mount applied), thinned
    scan: dict  # as received, for the map


@dataclass
class ScanTimes:
    """Milliseconds per scan, and the back end's share."""

    per_scan: list[float] = field(default_factory=list)
    keyframe: list[float] = field(default_factory=list)
    loop: list[float] = field(default_factory=list)  # closure search + optimisation + map rebuild


class GraphSlam:
    def __init__(self, settings: SlamSettings = SlamSettings(), map_spec: GridSpec | None = None,
                 log=lambda line: None):
        self.settings = settings
        self.log = log
        self.graph = PoseGraph()
        self.keyframes: list[Keyframe] = []
        self.map = OccupancyGridMapper(map_spec) if map_spec else None
        self.skipped: Counter[str] = Counter()
        self.kidnaps = 0
        self.times = ScanTimes()
        self._anchor = np.zeros(3)  # re-anchored odometry = anchor o raw odometry
        self._raw_odom: np.ndarray | None = None
        self._odom_t = -math.inf
        self._scan_t = -math.inf
        self._scans: list[tuple[float, int, np.ndarray]] = []  # t, keyframe, pose relative to it
        self._last_loop_try = -10 ** 9

    # -- input ---------------------------------------------------------------------------------

    def add_odometry(self, t: float, pose) -> bool:
        """Take an odometry pose (x, y, yaw); False when it was skipped."""
        raw = pose_or_none(pose)
        if raw is None or not math.isfinite(t):
            return self.skip("odometry that is not three finite numbers and a finite time")
        if t < self._odom_t:
            return self.skip("odometry out of time order")
        if self._raw_odom is not None:
            jump = math.hypot(*(raw[:2] - self._raw_odom[:2]))
            if jump > self.settings.kidnap_distance and jump > self.settings.max_speed * (t - self._odom_t):
                self.kidnaps += 1
                self.log(f"odometry jumped {jump:.2f} m in one step at t={t:.2f} s: taken as a kidnapping, "
                         "odometry re-anchored at the current estimate")
                self._anchor = compose(compose(self._anchor, self._raw_odom), inverse(raw))
        self._raw_odom, self._odom_t = raw, t
        return True

    def add_scan(self, t: float, scan: dict) -> np.ndarray | None:
        """Take a scan (LaserScan fields; its ``pose``, when present, is the odometry at the scan);
        the pose estimate at the scan, or None when it was skipped."""
        start = time.perf_counter()
        if not math.isfinite(t):
            self.skip("a scan without a finite time")
            return None
        if t <= self._scan_t:
            self.skip("a scan out of time order")
            return None
        if isinstance(scan, dict) and "pose" in scan and not self.add_odometry(t, scan["pose"]):
            return None
        if self._raw_odom is None:
            self.skip("a scan before any odometry")
            return None
        try:
            points = transform(self.settings.scanner_mount, scan_points(scan))
        except BadScan as e:
            self.skip(f"a bad scan ({e})")
            return None
        self._scan_t = t
        odom = compose(self._anchor, self._raw_odom)
        keyframe = self._keyframe_due(odom)
        if keyframe:
            self._add_keyframe(t, odom, points, scan)
        k = len(self.keyframes) - 1
        self._scans.append((t, k, between(self.keyframes[k].odom, odom)))
        elapsed = (time.perf_counter() - start) * 1e3
        self.times.per_scan.append(elapsed)
        if keyframe:
            self.times.keyframe.append(elapsed)
        return self.pose_at(k, odom)

    # -- output --------------------------------------------------------------------------------

    def pose_at(self, k: int, odom: np.ndarray) -> np.ndarray:
        return compose(self.graph.poses[k], between(self.keyframes[k].odom, odom))

    def current_pose(self) -> np.ndarray | None:
        if not self.keyframes or self._raw_odom is None:
            return None
        return self.pose_at(len(self.keyframes) - 1, compose(self._anchor, self._raw_odom))

    def map_to_odom(self) -> np.ndarray | None:
        """The correction T with estimate = T o raw odometry (ROS's map -> odom), or None yet."""
        pose = self.current_pose()
        return None if pose is None else compose(pose, inverse(self._raw_odom))

    def trajectory(self) -> list[tuple[float, float, float, float]]:
        """(t, x, y, yaw) at every scan taken, at the optimised keyframe poses."""
        return [(t, *compose(self.graph.poses[k], rel)) for t, k, rel in self._scans]

    def build_map(self, spec: GridSpec) -> OccupancyGridMapper:
        mapper = OccupancyGridMapper(spec)
        for keyframe, pose in zip(self.keyframes, self.graph.poses):
            mapper.update(keyframe.scan, self._scanner_pose(pose), self.settings.keyframe_weight)
        return mapper

    def map_spec(self) -> GridSpec:
        """A grid covering every keyframe's reach."""
        res = self.settings.resolution
        reach = max(float(k.scan["range_max"]) for k in self.keyframes)
        xy = np.array([p[:2] for p in self.graph.poses])
        low = np.floor((xy.min(axis=0) - reach) / res) * res
        high = np.ceil((xy.max(axis=0) + reach) / res) * res
        width, height = np.round((high - low) / res).astype(int)
        return GridSpec(int(width), int(height), res, (float(low[0]), float(low[1])))

    def summary(self) -> dict:
        t = self.times
        median = lambda v: round(float(np.median(v)), 2) if v else None  # noqa: E731
        return {"scans": len(self._scans), "keyframes": len(self.keyframes), "loop_closures": self.graph.loop_count,
                "kidnaps": self.kidnaps, "skipped": dict(self.skipped),
                "ms_per_scan_median": median(t.per_scan),
                "ms_per_scan_p99": round(float(np.percentile(t.per_scan, 99)), 2) if t.per_scan else None,
                "ms_per_keyframe_median": median(t.keyframe), "ms_per_loop_closure_median": median(t.loop),
                "ms_total": round(float(np.sum(t.per_scan)), 1)}

    # -- front end -----------------------------------------------------------------------------

    def _keyframe_due(self, odom: np.ndarray) -> bool:
        if not self.keyframes:
            return True
        d = between(self.keyframes[-1].odom, odom)
        return math.hypot(d[0], d[1]) >= self.settings.keyframe_distance or abs(d[2]) >= self.settings.keyframe_angle

    def _add_keyframe(self, t: float, odom: np.ndarray, points: np.ndarray, scan: dict) -> None:
        s = self.settings
        if not self.keyframes:
            self.graph.add_pose(odom)
            self.keyframes.append(Keyframe(t, odom, points, scan))
            self._fold(len(self.keyframes) - 1)
            return
        prev = len(self.keyframes) - 1
        motion = between(self.keyframes[prev].odom, odom)
        guess = compose(self.graph.poses[prev], motion)
        match = self._match_recent(points, guess) if len(points) >= s.min_points else None
        if len(points) < s.min_points:
            self.skip("a keyframe scan with too few returns to match (odometry only)", quiet=True)
        motion_covariance = odometry_covariance(motion)
        rel = motion
        if match is not None:
            matched = between(self.graph.poses[prev], match.pose)
            matched_covariance = relative_covariance(self.graph.poses[prev], match.covariance)
            if disagreement(motion, motion_covariance, matched, matched_covariance) > s.match_gate:
                self.skip("a keyframe match that odometry rules out (odometry only)", quiet=True)
                match = None
            else:
                rel = fuse(motion, motion_covariance, matched, matched_covariance)
        k = self.graph.add_pose(compose(self.graph.poses[prev], rel))
        self.keyframes.append(Keyframe(t, odom, points, scan))
        self.graph.add_edge(prev, k, motion, motion_covariance, "odometry")
        if match is not None:
            self.graph.add_edge(prev, k, matched, matched_covariance, "match")
        if not self._close_loop(k):
            self._fold(k)

    def _match_recent(self, points: np.ndarray, guess: np.ndarray) -> Match | None:
        s = self.settings
        recent = range(max(0, len(self.keyframes) - s.recent_keyframes), len(self.keyframes))
        reference = self._reference(recent)
        if len(reference) < s.min_points:
            return None
        match = match_scan(points, guess, LikelihoodField(reference, margin=s.match_window.xy), s.match_window)
        return match if match.response >= s.min_match_response else None

    def _reference(self, keyframes) -> np.ndarray:
        clouds = [transform(self.graph.poses[k], self.keyframes[k].points) for k in keyframes]
        return thin_points(np.vstack(clouds), 0.03) if clouds else np.zeros((0, 2))

    # -- back end ------------------------------------------------------------------------------

    def _close_loop(self, k: int) -> bool:
        s = self.settings
        if k - self._last_loop_try < s.loop_cooldown or k < s.loop_min_chain or \
                len(self.keyframes[k].points) < s.min_points:
            return False
        start = time.perf_counter()
        old = np.array([p[:2] for p in self.graph.poses[:k - s.loop_min_chain + 1]])
        distance = np.hypot(*(old - self.graph.poses[k][:2]).T)
        j = int(np.argmin(distance))
        if distance[j] > s.loop_radius:
            return False
        self._last_loop_try = k
        last_old = k - s.loop_min_chain
        neighbourhood = range(max(0, j - s.loop_neighbours), min(last_old, j + s.loop_neighbours) + 1)
        field_ = LikelihoodField(self._reference(neighbourhood), margin=s.loop_window.xy)
        match = match_scan(self.keyframes[k].points, self.graph.poses[k], field_, s.loop_window, use_penalty=False)
        covariance = release_loose_direction(match.covariance, s.loop_max_sd)
        if match.response < s.loop_min_response or covariance is None:
            self.times.loop.append((time.perf_counter() - start) * 1e3)
            return False
        rel = between(self.graph.poses[j], match.pose)
        self.graph.add_edge(j, k, rel, relative_covariance(self.graph.poses[j], covariance), "loop")
        moved = math.hypot(*(match.pose[:2] - self.graph.poses[k][:2]))
        self.graph.optimize()
        self.log(f"loop closed: keyframe {k} matched keyframe {j} (response {match.response:.2f}, "
                 f"correction {moved:.2f} m)")
        self._rebuild_map()
        self.times.loop.append((time.perf_counter() - start) * 1e3)
        return True

    # -- map -----------------------------------------------------------------------------------

    def _fold(self, k: int) -> None:
        if self.map is not None:
            pose = self._scanner_pose(self.graph.poses[k])
            self.map.update(self.keyframes[k].scan, pose, self.settings.keyframe_weight)

    def _scanner_pose(self, robot_pose: np.ndarray) -> tuple[float, float, float]:
        return tuple(compose(robot_pose, self.settings.scanner_mount))

    def _rebuild_map(self) -> None:
        if self.map is not None:
            self.map = self.build_map(self.map.spec)

    def skip(self, reason: str, quiet: bool = False) -> bool:
        if not self.skipped[reason] and not quiet:
            self.log(f"skipped {reason} (logged once; the summary counts them)")
        self.skipped[reason] += 1
        return False


def odometry_covariance(motion: np.ndarray) -> np.ndarray:
    """Position: 10% of the distance plus 5 mm (the motion model's random part is 7% at its
    defaults, alpha3 = 0.005; the rest is room for the systematic part). Tight on the spot, so a
    keyframe made by turning keeps its position: with 2 cm there, the warehouse aisles' worst ATE
    was 0.10 m instead of 0.06 m (measured). Heading: 5% of the turn and 0.05 rad per metre, plus
    0.02 rad."""
    distance, turn = math.hypot(motion[0], motion[1]), abs(motion[2])
    sxy = 0.005 + 0.1 * distance
    syaw = 0.02 + 0.05 * turn + 0.05 * distance
    return np.diag([sxy ** 2, sxy ** 2, syaw ** 2])


def fuse(a: np.ndarray, covariance_a: np.ndarray, b: np.ndarray, covariance_b: np.ndarray) -> np.ndarray:
    """The information-weighted mean of two measurements of one relative pose: what the graph's
    optimum is on a chain, so a keyframe keeps the odometry where its match is loose (along a corridor)."""
    gain = covariance_a @ np.linalg.inv(covariance_a + covariance_b)
    fused = a + gain @ _difference(a, b)
    fused[2] = wrap(fused[2])
    return fused


def disagreement(a: np.ndarray, covariance_a: np.ndarray, b: np.ndarray, covariance_b: np.ndarray) -> float:
    """The squared Mahalanobis distance between two measurements of one relative pose."""
    d = _difference(a, b)
    return float(d @ np.linalg.solve(covariance_a + covariance_b, d))


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(b, float) - a
    d[2] = wrap(d[2])
    return d


def release_loose_direction(covariance: np.ndarray, max_sd: float) -> np.ndarray | None:
    """A loop match's covariance with its position left free along a direction looser than
    ``max_sd`` (a corridor or an aisle that looks alike along it: the best of its look-alike
    places may be the wrong one, but the match still fixes the position across it and the
    heading), or None when the position is that loose both ways (no information to trust)."""
    values, vectors = np.linalg.eigh(covariance[:2, :2])
    if values[0] > max_sd ** 2:
        return None
    if values[1] <= max_sd ** 2:
        return covariance
    released = covariance.copy()
    along = vectors[:, 1]
    released[:2, :2] += FREE_VARIANCE * np.outer(along, along)
    return released


def relative_covariance(frame: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """A world-frame pose covariance expressed in ``frame`` (rotated; the frame itself taken as exact)."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    rotation = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return rotation @ covariance @ rotation.T


def pose_or_none(pose) -> np.ndarray | None:
    """(x, y, yaw) from {"x", "y", "yaw"} or a sequence of three, or None unless three finite numbers."""
    try:
        if isinstance(pose, dict):
            pose = (pose["x"], pose["y"], pose["yaw"])
        values = np.array([float(v) for v in pose])
    except (KeyError, TypeError, ValueError):
        return None
    return values if values.shape == (3,) and np.isfinite(values).all() else None
