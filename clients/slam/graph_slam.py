"""Graph SLAM as one object fed odometry and scans in time order (live by ``planner-slam``, offline by
``planner-slam replay``): the front end picks keyframes and matches them, the back end keeps the pose
graph, closes loops and re-optimises, and the map is folded from the keyframes at their poses.

Front end. Every scan is tracked (:mod:`.tracking`): a Kalman filter on the robot's pose in the
map, predicted by odometry, corrected by the scan's match to a likelihood field of the last
``recent_keyframes`` keyframes (:mod:`.matcher`, a ``scan_window`` search around the prediction),
so a real base's steadily drifting odometry is pinned to the map scan after scan instead of
carrying the pose between keyframes. A scan becomes a keyframe when the odometry says the robot
moved ``keyframe_distance`` or turned ``keyframe_angle`` since the last one (heading counts: a
robot spinning on the spot still updates the map); its match searches the wider ``match_window``.
The keyframe joins the graph at its tracked pose with an odometry edge from the last keyframe (its
covariance scaled by :class:`OdometryTrust`, learnt from how far the odometry strays from the
matches over ten keyframes) and, when its match was used, a match edge with the tracked
uncertainty. The tracker's rules (a weak match unused, one that odometry rules out dropped unless
it is clear enough to say the wheels slipped, a direction a corridor leaves loose not measured)
are in :mod:`.tracking`. Every scan's pose is kept relative to its keyframe, so it moves with the
keyframe when the graph is optimised.

Back end. After each keyframe, older keyframes (at least ``loop_min_chain`` back in the graph)
within ``loop_radius`` of it are loop candidates: the nearest keyframe of each visit to the place,
up to ``loop_candidates`` visits, nearest first (a corridor passed the other way round, or a room
entered by another door, looks different from its other visits). Each one's neighbourhood is
matched against the new scan with a wide window and no odometry prior; the best match is the
closure, tried only when its response reaches ``loop_min_response`` and it pins the position down
to ``loop_max_sd`` in at least one direction; along a direction looser than that (a corridor or an
aisle, whose look-alike places can fool a wide search by a metre) the loop edge constrains nothing.
The graph is optimised with the closure (:mod:`.pose_graph`, Huber kernel), and the closure is kept
only when the optimised graph agrees with it (``add_loop``: its cost grows by no more than a
chi-square bound, and no earlier closure is broken); otherwise the graph is put back. Then the map
is rebuilt from every keyframe at its new pose.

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

from clients.mapping import GridSpec, OccupancyGridMapper, beam_reach

from .matcher import LikelihoodField, SearchWindow, match_scan
from .pose_graph import PoseGraph
from .scan import BadScan, scan_points, thin_points
from .se2 import between, compose, inverse, transform
from .tracking import (
    SLIPPED,
    Tracked,
    TrackingRules,
    correct,
    difference,
    predict,
    relative_covariance,
    release_loose_direction,
    world_covariance,
)

KEYFRAME_NOTES = {"ruled out": "a keyframe match that odometry rules out (odometry only)",
                  "match over odometry": "a keyframe match clear enough to overrule the odometry (the wheels slipped)"}


@dataclass(frozen=True)
class SlamSettings:
    keyframe_distance: float = 0.3  # [m]
    keyframe_angle: float = 0.3  # [rad]
    min_points: int = 30  # a scan with fewer usable returns is not matched
    recent_keyframes: int = 10  # the matcher's reference
    match_window: SearchWindow = SearchWindow(xy=0.3, yaw=0.3)
    min_match_response: float = 0.3
    match_gate: float = 16.3  # squared Mahalanobis innovation: chi-square, 3 dof, 99.9%
    loop_radius: float = 3.0  # [m], between the estimates
    loop_min_chain: int = 20  # keyframes back in the graph
    loop_neighbours: int = 3  # keyframes each side of the candidate in its reference
    loop_candidates: int = 4  # visits to the place tried, nearest first: the best match is the closure
    loop_window: SearchWindow = SearchWindow(xy=1.5, yaw=0.5, candidates=5)
    loop_min_response: float = 0.6
    loop_max_sd: float = 0.2  # [m]: a closure's position looser than this along a direction is not trusted along it
    loop_cooldown: int = 5  # keyframes after a closure before the next try
    loop_gate: float = 16.3  # a closure's squared Mahalanobis residual in the optimised graph: chi-square, 3 dof, 99.9%
    kidnap_distance: float = 1.0  # [m] of odometry in one step ...
    max_speed: float = 2.0  # [m/s] ... faster than this (a gap in the messages is not a kidnapping)
    resolution: float = 0.05  # of the map
    scanner_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the scanner on the robot (base -> scan frame)
    keyframe_weight: float = 2.0  # a keyframe's scan counts as this many: one look decides a cell
    match_every_scan: bool = True  # every scan tracked by its match to the recent keyframes, not odometry
    scan_window: SearchWindow = SearchWindow(xy=0.15, yaw=0.15)  # for the scans between keyframes
    loose_sd: float = 0.04  # [m]: a match looser than this along a direction says nothing along it
    overrule_response: float = 0.6  # a match this good overrules odometry that disagrees with it
    odometry_scale: float | None = None  # x the odometry edges' standard deviations; None: learnt (OdometryTrust)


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
        self.refused_loops = 0  # closures the optimised graph rejected
        self.times = ScanTimes()
        self._anchor = np.zeros(3)  # re-anchored odometry = anchor o raw odometry
        self._raw_odom: np.ndarray | None = None
        self._odom_t = -math.inf
        self._scan_t = -math.inf
        self._scans: list[tuple[float, int, np.ndarray]] = []  # t, keyframe, pose relative to it
        self._last_loop_try = -10 ** 9
        self._field: LikelihoodField | None = None  # the recent keyframes', for the next scans
        self.odometry_trust = OdometryTrust(fixed=settings.odometry_scale)
        self.tracking: Counter[str] = Counter()  # how each scan was tracked
        self._rules = TrackingRules(settings.min_match_response, settings.match_gate, settings.overrule_response,
                                    settings.loose_sd)
        self._last_scan: tuple[np.ndarray, Tracked] | None = None  # its odometry, and where it was tracked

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
        tracked = self._track(odom, points, keyframe)
        if keyframe:
            self._add_keyframe(t, odom, points, scan, tracked)
            tracked.pose = self.graph.poses[-1].copy()  # as the graph has it (a loop closure may have moved it)
        k = len(self.keyframes) - 1
        rel = between(self.graph.poses[k], tracked.pose)
        self._scans.append((t, k, rel))
        self._last_scan = (odom, tracked)
        elapsed = (time.perf_counter() - start) * 1e3
        self.times.per_scan.append(elapsed)
        if keyframe:
            self.times.keyframe.append(elapsed)
        return tracked.pose.copy()

    # -- output --------------------------------------------------------------------------------

    def current_pose(self) -> np.ndarray | None:
        """The last scan's pose composed with the odometry since."""
        if self._last_scan is None or self._raw_odom is None:
            return None
        last_odom, tracked = self._last_scan
        _, k, rel = self._scans[-1]
        return compose(compose(self.graph.poses[k], rel), between(last_odom, compose(self._anchor, self._raw_odom)))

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
        """A grid covering what the keyframes' beams mark (not a long-range scanner's limit: a
        SICK's 81.91 m would be 80 m of unknown all round)."""
        res = self.settings.resolution
        reach = max((beam_reach(k.scan) for k in self.keyframes), default=0.0) + res
        xy = np.array([p[:2] for p in self.graph.poses])
        low = np.floor((xy.min(axis=0) - reach) / res) * res
        high = np.ceil((xy.max(axis=0) + reach) / res) * res
        width, height = np.maximum(np.round((high - low) / res).astype(int), 1)
        return GridSpec(int(width), int(height), res, (float(low[0]), float(low[1])))

    def summary(self) -> dict:
        t = self.times
        median = lambda v: round(float(np.median(v)), 2) if v else None  # noqa: E731
        return {"scans": len(self._scans), "keyframes": len(self.keyframes), "loop_closures": self.graph.loop_count,
                "loops_refused": self.refused_loops,
                "loops_rejected_by_final_graph": self.loops_rejected(),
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

    def _track(self, odom: np.ndarray, points: np.ndarray, keyframe: bool) -> Tracked:
        """The scan's pose: the last scan's tracked forward by odometry, corrected by the scan's
        match to the recent keyframes (every scan, or with ``match_every_scan`` off keyframes only)."""
        s = self.settings
        if self._last_scan is None:
            return Tracked(odom.copy(), np.zeros((3, 3)), "first")
        last_odom, last = self._last_scan
        step = between(last_odom, odom)
        predicted, covariance = predict(last.pose, last.covariance, step,
                                        odometry_covariance(step) * self.odometry_trust.scale ** 2)
        if len(points) < s.min_points:
            if keyframe:
                self.skip("a keyframe scan with too few returns to match (odometry only)", quiet=True)
            return Tracked(predicted, covariance, "odometry")
        match = None
        if self._field is not None and (keyframe or s.match_every_scan):
            match = match_scan(points, predicted, self._field, s.match_window if keyframe else s.scan_window)
        tracked = correct(predicted, covariance, match, self._rules)
        self.tracking[tracked.used] += 1
        if keyframe and tracked.used in KEYFRAME_NOTES:
            self.skip(KEYFRAME_NOTES[tracked.used], quiet=True)
        return tracked

    def _add_keyframe(self, t: float, odom: np.ndarray, points: np.ndarray, scan: dict, tracked: Tracked) -> None:
        """A keyframe at its tracked pose: an odometry edge from the last one and, when its match
        was used, a match edge with the tracked uncertainty; then a loop closure is tried."""
        if not self.keyframes:
            self.graph.add_pose(tracked.pose)
            self.keyframes.append(Keyframe(t, odom, points, scan))
            self._fold(0)
            self._field = self._recent_field()
            return
        prev = len(self.keyframes) - 1
        motion = between(self.keyframes[prev].odom, odom)
        matched = between(self.graph.poses[prev], tracked.pose)
        if tracked.used.startswith("match"):
            self.odometry_trust.observe(motion, matched)
        motion_covariance = odometry_covariance(motion) * self.odometry_trust.scale ** 2
        if tracked.used == "match over odometry":
            motion_covariance = motion_covariance * SLIPPED
        k = self.graph.add_pose(tracked.pose)
        self.keyframes.append(Keyframe(t, odom, points, scan))
        self.graph.add_edge(prev, k, motion, motion_covariance, "odometry")
        if tracked.used.startswith("match"):
            matched_covariance = relative_covariance(self.graph.poses[prev], tracked.covariance)
            self.graph.add_edge(prev, k, matched, matched_covariance + np.diag([1e-8] * 3), "match")
        if not self._close_loop(k):
            self._fold(k)
        self._field = self._recent_field()

    def _recent_field(self) -> LikelihoodField | None:
        """The likelihood field of the last ``recent_keyframes`` keyframes at their poses."""
        s = self.settings
        recent = range(max(0, len(self.keyframes) - s.recent_keyframes), len(self.keyframes))
        reference = self._reference(recent)
        return LikelihoodField(reference, margin=s.match_window.xy) if len(reference) >= s.min_points else None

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
        candidates = self._loop_candidates(k, old)
        if not candidates:
            return False
        self._last_loop_try = k
        best = self._best_loop_match(k, candidates)
        if best is None:
            self.times.loop.append((time.perf_counter() - start) * 1e3)
            return False
        j, match, covariance = best
        moved = math.hypot(*(match.pose[:2] - self.graph.poses[k][:2]))
        refused = self.add_loop(j, k, between(self.graph.poses[j], match.pose),
                                            relative_covariance(self.graph.poses[j], covariance))
        if refused:
            self.refused_loops += 1
            self.log(f"loop refused: keyframe {k} matched keyframe {j} (response {match.response:.2f}, "
                     f"correction {moved:.2f} m) but {refused}")
        else:
            self.log(f"loop closed: keyframe {k} matched keyframe {j} (response {match.response:.2f}, "
                     f"correction {moved:.2f} m)")
            self._rebuild_map()
        self.times.loop.append((time.perf_counter() - start) * 1e3)
        return not refused

    def _loop_candidates(self, k: int, old: np.ndarray) -> list[int]:
        """Older keyframes within ``loop_radius`` of keyframe k to match it against: the nearest of
        each visit to the place (a run of keyframes in the sequence), the nearest visits first, at
        most ``loop_candidates`` (a place passed the other way round looks different from it)."""
        s = self.settings
        distance = np.hypot(*(old - self.graph.poses[k][:2]).T)
        near = np.flatnonzero(distance <= s.loop_radius)
        if not near.size:
            return []
        visits = np.split(near, np.flatnonzero(np.diff(near) > 2 * s.loop_neighbours + 1) + 1)
        nearest = [int(v[np.argmin(distance[v])]) for v in visits]
        return sorted(nearest, key=lambda j: distance[j])[:s.loop_candidates]

    def _best_loop_match(self, k: int, candidates: list[int]):
        """Keyframe k matched against each candidate's neighbourhood in the sequence, with a wide
        window and no odometry prior: (candidate, match, covariance) of the best match good
        enough to try (``loop_min_response``, pinned down in some direction), or None."""
        s = self.settings
        last_old = k - s.loop_min_chain
        best = None
        for j in candidates:
            neighbourhood = range(max(0, j - s.loop_neighbours), min(last_old, j + s.loop_neighbours) + 1)
            field_ = LikelihoodField(self._reference(neighbourhood), margin=s.loop_window.xy)
            match = match_scan(self.keyframes[k].points, self.graph.poses[k], field_, s.loop_window,
                               use_penalty=False)
            covariance = release_loose_direction(match.covariance, s.loop_max_sd)
            if match.response >= s.loop_min_response and covariance is not None and \
                    (best is None or match.response > best[1].response):
                best = j, match, covariance
        return best

    def add_loop(self, j: int, k: int, z: np.ndarray, covariance: np.ndarray) -> str:
        """Add a loop edge and optimise, unless the optimised graph says it does not belong: its
        cost (the sum of every edge's squared Mahalanobis residual) grew by more than
        ``loop_gate``, the chi-square bound of one 3-dof measurement (the chain and the earlier
        closures disagree with it: a look-alike place), or an earlier closure that agreed is pushed
        beyond that bound (the two cannot both be right, and the earlier one had the graph's
        agreement). Then the graph is put back as it was. Why it was refused, or "" when added."""
        before = self.graph.snapshot()
        cost = float(self.graph.chi2().sum())
        gate = self.settings.loop_gate * self._overconfidence(cost)
        agreed = self.graph.chi2("loop") <= gate
        self.graph.add_edge(j, k, z, covariance, "loop")
        self.graph.optimize()
        grown = float(self.graph.chi2().sum()) - cost
        broken = int(np.sum(agreed & (self.graph.chi2("loop")[:-1] > gate)))
        why = ""
        if grown > gate:
            why = f"the optimised graph rejects it (its cost grew by {grown:.1f} > {gate:.1f}, chi-square)"
        elif broken:
            why = f"it breaks {broken} earlier closure{'s' if broken > 1 else ''}"
        if why:
            self.graph.restore(before)
        return why

    def loops_rejected(self) -> int:
        """Accepted closures that the graph as it stands rejects (beyond the scaled gate)."""
        gate = self.settings.loop_gate * self._overconfidence(float(self.graph.chi2().sum()))
        return int(np.sum(self.graph.chi2("loop") > gate))

    def _overconfidence(self, cost: float) -> float:
        """How much the graph's own residuals exceed what its covariances promise: its cost per
        degree of freedom (the a-posteriori variance factor), never below 1. A real log's edges are
        more certain than they deserve (the matches' covariances most of all), so a bound for
        calibrated ones would refuse true closures: on FR079 it refused one, and the error over
        the relations rose from 0.047 to 0.057 m (measured)."""
        dof = 3 * len(self.graph.edges) - 3 * (len(self.graph.poses) - 1)
        return max(1.0, cost / dof) if dof > 0 else 1.0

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


class OdometryTrust:
    """How far to trust this robot's odometry, learnt from its scan matches.

    ``odometry_covariance`` is a good base's (a simulated Burger's). A real base's odometry errs in
    ways a per-step noise cannot say: FR079's heading drifts steadily, so step by step it looks
    fine while over a few metres it is several of its own standard deviations off. So the chain of
    the last ``span`` keyframes is compared, odometry against the matches, in units of the
    chain's standard deviations (summed as if its errors were random): the scale that makes the
    median of the last ``window`` such squared distances what it would be were the model right
    (chi-square, 3 dof) multiplies every odometry standard deviation, never below 1 (a good base
    keeps its model) nor above ``ceiling``. A median, so a few wrong matches do not move it.
    """

    CHI2_3_MEDIAN = 2.366

    def __init__(self, span: int = 10, window: int = 50, ceiling: float = 30.0, fixed: float | None = None):
        self.span, self.window, self.ceiling = span, window, ceiling
        self.fixed = fixed
        self._chain: list[tuple[np.ndarray, np.ndarray]] = []  # (odometry, matched) of the last keyframes
        self._samples: list[float] = []
        self.scale = 1.0 if fixed is None else fixed

    def observe(self, motion: np.ndarray, matched: np.ndarray) -> None:
        if self.fixed is not None:
            return
        self._chain = (self._chain + [(motion, matched)])[-self.span:]
        if len(self._chain) < self.span:
            return
        by_odometry, by_matches, covariance = np.zeros(3), np.zeros(3), np.zeros((3, 3))
        for odometry_step, matched_step in self._chain:
            covariance += world_covariance(by_odometry, odometry_covariance(odometry_step))
            by_odometry, by_matches = compose(by_odometry, odometry_step), compose(by_matches, matched_step)
        d = difference(by_odometry, by_matches)
        self._samples = (self._samples + [float(d @ np.linalg.solve(covariance, d))])[-self.window:]
        if len(self._samples) >= self.span:
            ratio = float(np.median(self._samples)) / self.CHI2_3_MEDIAN
            self.scale = float(np.clip(math.sqrt(ratio), 1.0, self.ceiling))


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


def pose_or_none(pose) -> np.ndarray | None:
    """(x, y, yaw) from {"x", "y", "yaw"} or a sequence of three, or None unless three finite numbers."""
    try:
        if isinstance(pose, dict):
            pose = (pose["x"], pose["y"], pose["yaw"])
        values = np.array([float(v) for v in pose])
    except (KeyError, TypeError, ValueError):
        return None
    return values if values.shape == (3,) and np.isfinite(values).all() else None
