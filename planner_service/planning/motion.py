"""Motion models: what a configuration is and what a motion between two of them looks like.

Each model owns its OMPL state space and knows, for a motion between two states, its length and
its actual geometry (poses along it), which the motion validator walks and the final path is
interpolated from:

- ``dubins``: forward only, curvature at most 1 / turning_radius (OMPL ``DubinsStateSpace``);
- ``reeds_shepp``: forward and reverse, same curvature bound (``ReedsSheppStateSpace``);
- ``holonomic``: straight segments in the plane (``RealVectorStateSpace(2)``); the heading is
  free, so the path's yaw is the direction of travel.
"""

from __future__ import annotations

import math

import numpy as np
from ompl import base as ob

from planner_service.planning import dubins
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import MOTIONS


def normalize_angle(a: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.remainder(a, 2.0 * math.pi)
    return math.pi if a == -math.pi else a


def ompl_angle(a: float) -> float:
    """An angle in [-pi, pi), what OMPL's SO2 space takes (it refuses pi itself as out of bounds)."""
    a = math.remainder(a, 2.0 * math.pi)
    return -math.pi if a >= math.pi else a


def check_motion_name(name: str) -> str:
    """Our name for a motion model (``reeds-shepp`` and ``ReedsShepp`` are ``reeds_shepp``)."""
    key = name.strip().lower().replace("-", "_")
    key = "reeds_shepp" if key == "reedsshepp" else key
    if key not in MOTIONS:
        raise PlanningError(ErrorCode.UNKNOWN_PLANNER,
                            f"unknown motion model {name!r}; known: {', '.join(MOTIONS)}")
    return key


def make_motion_model(name: str, turning_radius: float, bounds: tuple[float, float, float, float]):
    key = check_motion_name(name)
    if key == "dubins":
        return DubinsModel(turning_radius, bounds)
    if key == "reeds_shepp":
        return ReedsSheppModel(turning_radius, bounds)
    return HolonomicModel(bounds)


def _bounds(xmin, ymin, xmax, ymax) -> ob.RealVectorBounds:
    b = ob.RealVectorBounds(2)
    b.setLow(0, xmin)
    b.setHigh(0, xmax)
    b.setLow(1, ymin)
    b.setHigh(1, ymax)
    return b


PROBE = 1e-5  # [m] along the curve, where the steering at a pose is read


class _SE2Model:
    """Shared by Dubins and Reeds-Shepp: SE(2) states, curves from OMPL's space."""

    has_heading = True

    def __init__(self, space, turning_radius: float, bounds):
        self.space = space
        self.turning_radius = turning_radius
        space.setBounds(_bounds(*bounds))
        self._scratch = space.allocState()

    def state(self, x: float, y: float, yaw: float = 0.0):
        s = self.space.allocState()
        s.setX(float(x))
        s.setY(float(y))
        s.setYaw(ompl_angle(float(yaw)))
        return s

    @staticmethod
    def xy(s) -> tuple[float, float]:
        return s.getX(), s.getY()

    def length(self, s1, s2) -> float:
        return self.space.distance(s1, s2)

    def point_at(self, s1, s2, t: float) -> tuple[float, float]:
        """Position at fraction t of the motion's length (OMPL's own interpolation)."""
        out = self._scratch
        self.space.interpolate(s1, s2, t, out)
        return out.getX(), out.getY()

    def fractions(self, s1, s2, spacing: float) -> list[float]:
        """Where ``sample`` takes its poses, as fractions of the motion's length."""
        n = max(1, math.ceil(self.length(s1, s2) / spacing - 1e-9))
        return [i / n for i in range(n + 1)]

    def sample(self, s1, s2, spacing: float) -> np.ndarray:
        """Poses (N x 3) along the motion, at most ``spacing`` apart, both ends included."""
        return self.poses_at(s1, s2, self.fractions(s1, s2, spacing))

    def positions(self, s1, s2, spacing: float) -> np.ndarray:
        """Poses along the motion at most ``spacing`` apart, for a coarse clearance check: as
        ``sample`` but without the cusps a Reeds-Shepp sample searches for (ten times its cost); also
        the poses a path is handed over as."""
        return self.poses_at(s1, s2, _SE2Model.fractions(self, s1, s2, spacing))

    def poses_at(self, s1, s2, ts) -> np.ndarray:
        """Poses (N x 3) at the fractions ``ts`` of the motion's length (OMPL's interpolation)."""
        out = self._scratch
        poses = np.empty((len(ts), 3))
        for i, t in enumerate(ts):
            self.space.interpolate(s1, s2, t, out)
            poses[i] = out.getX(), out.getY(), out.getYaw()
        return poses

    def drive(self, s1, s2, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sample``'s poses (by OMPL's interpolation), each with the signed curvature [1/m] and
        direction (+1 forwards, -1 reverse) of the motion just after it (just before it, at the
        end): probed a hundredth of a millimetre along the curve and set to the nearest of
        -1/r, 0, 1/r (r the turning radius), the only curvatures of these curves."""
        length = self.length(s1, s2)
        ts = self.fractions(s1, s2, spacing)
        poses, curvature, direction = np.empty((len(ts), 3)), np.zeros(len(ts)), np.ones(len(ts), int)
        step = min(PROBE / length, 0.5) if length > 1e-9 else 0.0
        out = self._scratch
        for i, t in enumerate(ts):
            self.space.interpolate(s1, s2, t, out)
            poses[i] = out.getX(), out.getY(), out.getYaw()
            if step == 0.0:
                continue
            a, b = (t, t + step) if t + step <= 1.0 else (t - step, t)
            self.space.interpolate(s1, s2, a, out)
            x, y, yaw = out.getX(), out.getY(), out.getYaw()
            self.space.interpolate(s1, s2, b, out)
            along = (out.getX() - x) * math.cos(yaw) + (out.getY() - y) * math.sin(yaw)
            direction[i] = -1 if along < 0 else 1
            curvature[i] = direction[i] * normalize_angle(out.getYaw() - yaw) / (step * length)
        # Each segment is a line or an arc of the turning radius: a probe that straddles a switch
        # (a pose within the probe of one) reads in between, and belongs to one or the other.
        levels = np.array([-1.0, 0.0, 1.0]) / self.turning_radius
        curvature = levels[np.abs(curvature[:, None] - levels[None, :]).argmin(axis=1)]
        return poses, curvature, direction


class DubinsModel(_SE2Model):
    name = "dubins"

    def __init__(self, turning_radius: float, bounds):
        super().__init__(ob.DubinsStateSpace(turning_radius), turning_radius, bounds)

    def sample(self, s1, s2, spacing: float) -> np.ndarray:
        # The closed form, one numpy evaluation for the whole motion (agrees with OMPL's).
        xs, ys, ths, _ = dubins.sample(s1.getX(), s1.getY(), s1.getYaw(), s2.getX(), s2.getY(),
                                       s2.getYaw(), self.turning_radius, spacing)
        return np.column_stack((xs, ys, ths))

    positions = sample

    def drive(self, s1, s2, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As for any curve (forwards only), from the closed form: each segment's own turn."""
        xs, ys, ths, turns = dubins.steering(s1.getX(), s1.getY(), s1.getYaw(), s2.getX(), s2.getY(), s2.getYaw(),
                                             self.turning_radius, spacing)
        return np.column_stack((xs, ys, ths)), turns / self.turning_radius, np.ones(len(xs), int)


CUSP_PROBES = 64
# Probe intervals per waypoint interval, on a long motion: with 8 (6 mm at 5 cm), the cusps of 3000
# random motions (3 cm to 6 m) came out the same as with 2 and 1, at twice the cost; a reverse
# hidden inside one interval is found by the chord test (_doubles_back) either way. A reply's
# waypoints on the 88 m warehouse path took about 100 ms with 8.
CUSP_PROBES_PER_WAYPOINT = 2
HIDDEN_CUSP_SLACK = 1e-7  # [m] well above rounding; a reverse shorter than half of it goes unseen
HIDDEN_CUSP_FINEST = 1e-8  # [m] a doubling-back interval is probed again, finer, down to this length


class ReedsSheppModel(_SE2Model):
    name = "reeds_shepp"

    def __init__(self, turning_radius: float, bounds):
        super().__init__(ob.ReedsSheppStateSpace(turning_radius), turning_radius, bounds)

    def sample(self, s1, s2, spacing: float) -> np.ndarray:
        """As for any curve, plus the cusps: the robot must stop exactly where it reverses.

        OMPL's bindings give no Reeds-Shepp segments, so cusps are found where the driving
        direction differs between consecutive probes (the ends and the middles of CUSP_PROBES
        intervals a motion at least, with no gap between them). Two cusps inside one interval
        cancel out (a fraction of a millimetre of reverse, as KPIECE's motions have); they show
        as a chord shorter than any forward curve of that length could leave (Schur's comparison:
        the arc of the turning radius leaves the shortest), and that interval is probed again,
        finer, until the interval is shorter than HIDDEN_CUSP_FINEST."""
        return super().sample(s1, s2, spacing)

    def fractions(self, s1, s2, spacing: float) -> list[float]:
        ts = super().fractions(s1, s2, spacing)
        intervals = max(CUSP_PROBES, CUSP_PROBES_PER_WAYPOINT * (len(ts) - 1))
        probes = [1e-9] + [(i + 0.5) / intervals for i in range(intervals)] + [1.0 - 1e-9]
        return sorted(ts + self._cusps(s1, s2, probes))

    def _cusps(self, s1, s2, probes: list[float]) -> list[float]:
        length = self.length(s1, s2)
        read = [self._probe(s1, s2, t) for t in probes]
        cusps = []
        for (lo, hi), (xa, ya, forward_a), (xb, yb, forward_b) in zip(zip(probes, probes[1:]), read, read[1:]):
            travelled = (hi - lo) * length
            if forward_a != forward_b:
                cusps.append(self._cusp(s1, s2, lo, hi))
            elif travelled > HIDDEN_CUSP_FINEST and self._doubles_back((xa, ya), (xb, yb), travelled):
                finer = [lo + (hi - lo) * k / CUSP_PROBES for k in range(CUSP_PROBES + 1)]
                cusps.extend(self._cusps(s1, s2, finer))
        return cusps

    def _direction(self, s1, s2, t: float) -> bool:
        """True when the motion drives forwards at fraction t."""
        return self._probe(s1, s2, t)[2]

    def _probe(self, s1, s2, t: float) -> tuple[float, float, bool]:
        """The position at fraction t, and whether the motion drives forwards there."""
        out = self._scratch
        self.space.interpolate(s1, s2, t, out)
        x, y, yaw = out.getX(), out.getY(), out.getYaw()
        self.space.interpolate(s1, s2, min(1.0, t + 1e-10), out)  # small: it sets how exactly cusps are found
        return x, y, (out.getX() - x) * math.cos(yaw) + (out.getY() - y) * math.sin(yaw) >= 0.0

    def _doubles_back(self, a: tuple[float, float], b: tuple[float, float], travelled: float) -> bool:
        """True when a and b, ``travelled`` apart along the motion in one direction, are closer
        than a forward curve of the turning radius could leave them."""
        r = self.turning_radius
        if travelled >= 2.0 * math.pi * r:  # a full circle comes back: no chord is too short
            return False
        shortest_chord = 2.0 * r * math.sin(travelled / (2.0 * r))
        return math.hypot(b[0] - a[0], b[1] - a[1]) < shortest_chord - HIDDEN_CUSP_SLACK

    def _cusp(self, s1, s2, lo: float, hi: float) -> float:
        forward_lo = self._direction(s1, s2, lo)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if self._direction(s1, s2, mid) == forward_lo:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


class HolonomicModel:
    name = "holonomic"
    has_heading = False
    turning_radius = 0.0

    def __init__(self, bounds):
        self.space = ob.RealVectorStateSpace(2)
        self.space.setBounds(_bounds(*bounds))

    def state(self, x: float, y: float, yaw: float = 0.0):
        s = self.space.allocState()
        s[0] = float(x)
        s[1] = float(y)
        return s

    @staticmethod
    def xy(s) -> tuple[float, float]:
        return s[0], s[1]

    @staticmethod
    def length(s1, s2) -> float:
        return math.hypot(s2[0] - s1[0], s2[1] - s1[1])

    @staticmethod
    def point_at(s1, s2, t: float) -> tuple[float, float]:
        x1, y1 = s1[0], s1[1]
        return x1 + t * (s2[0] - x1), y1 + t * (s2[1] - y1)

    def drive(self, s1, s2, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Straight segments, driven forwards: curvature 0 (a corner is a turn on the spot)."""
        poses = self.sample(s1, s2, spacing)
        return poses, np.zeros(len(poses)), np.ones(len(poses), int)

    def sample(self, s1, s2, spacing: float) -> np.ndarray:
        x1, y1, x2, y2 = s1[0], s1[1], s2[0], s2[1]
        n = max(1, math.ceil(math.hypot(x2 - x1, y2 - y1) / spacing - 1e-9))
        t = np.linspace(0.0, 1.0, n + 1)
        yaw = math.atan2(y2 - y1, x2 - x1)
        return np.column_stack((x1 + t * (x2 - x1), y1 + t * (y2 - y1), np.full(n + 1, yaw)))

    positions = sample
