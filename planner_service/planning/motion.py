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

from planner_service.planning import curve_words, dubins, reeds_shepp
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


class _SE2Model:
    """Shared by Dubins and Reeds-Shepp: SE(2) states; OMPL's space measures a motion and its
    validator checks it, and the poses along it come from the closed form of the same curve (a
    word of arcs and lines, see curve_words.py): one numpy evaluation for a whole motion, where
    asking OMPL for each pose costs a Python call."""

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
        """Position at fraction t of the motion's length (OMPL's own interpolation: one pose
        costs less than the closed form's word)."""
        out = self._scratch
        self.space.interpolate(s1, s2, t, out)
        return out.getX(), out.getY()

    def word(self, s1, s2) -> tuple[tuple, tuple]:
        """The motion as (turns, signed lengths in units of the turning radius): the closed form's
        (``_word``), checked against OMPL's curve, which the validator walks: its length against
        OMPL's distance, and where another word is about as short, its middle against OMPL's. The
        closed forms follow OMPL's formulas and its choice among equally short words (tests compare
        them on thousands of motions); an OMPL that computed otherwise fails here, loudly, rather
        than hand a robot waypoints off the curve that was checked."""
        word, tied = self._word(s1, s2)
        self.check_word(s1, s2, word, tied)
        return word

    def check_word(self, s1, s2, word, tied: bool) -> None:
        """Raise unless ``word`` is OMPL's curve from s1 to s2: as long as OMPL's distance, and
        where ``tied`` (another word is about as short), through OMPL's midpoint."""
        length = self.space.distance(s1, s2)
        off = abs(_total(word) * self.turning_radius - length)
        if off <= OFF_CURVE * max(1.0, length) and tied:
            ours = self._poses(s1, s2, word, [0.5 * _total(word)])[0, :2]
            off = math.dist(self.point_at(s1, s2, 0.5), ours)
        if off > OFF_CURVE * max(1.0, length):
            raise RuntimeError(f"the {self.name} closed form leaves OMPL's curve by {off:.3g} m from {self.xy(s1)} "
                               f"to {self.xy(s2)}: the installed OMPL computes these curves otherwise "
                               "(planning/dubins.py and reeds_shepp.py follow OMPL 2.0)")

    def _word(self, s1, s2) -> tuple[tuple[tuple, tuple], bool]:
        """The closed form's word, and whether another is about as short (OMPL's choice unchecked)."""
        raise NotImplementedError

    def sample(self, s1, s2, spacing: float) -> np.ndarray:
        """Poses (N x 3) along the motion, at most ``spacing`` apart, both ends included, and one
        at each cusp (where the robot must stop to reverse)."""
        return self.drive(s1, s2, spacing)[0]

    def positions(self, s1, s2, spacing: float, word=None) -> np.ndarray:
        """Evenly spaced poses, without the cusps: for a clearance check, and the poses a path is
        handed over as. ``word``: the motion's, if known already."""
        word = word or self.word(s1, s2)
        return self._poses(s1, s2, word, _even(word, self.turning_radius, spacing))

    def poses_at(self, s1, s2, ts) -> np.ndarray:
        """Poses (N x 3) at the fractions ``ts`` of the motion's length."""
        word = self.word(s1, s2)
        return self._poses(s1, s2, word, np.asarray(ts, float) * _total(word))

    def drive(self, s1, s2, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sample``'s poses, each with the signed curvature [1/m] and direction (+1 forwards, -1
        reverse) of the segment just after it (just before it, at the end; at a cusp, the way it
        goes on)."""
        word, rho = self.word(s1, s2), self.turning_radius
        s = self._arc_lengths(word, spacing)
        turns, direction = curve_words.steering_along(*word, s, curve_words.SLIVER / rho)
        return self._poses(s1, s2, word, s), turns / rho, direction

    def _arc_lengths(self, word, spacing: float) -> np.ndarray:
        """The even samples and the cusps; an even sample within a sliver of a cusp gives way to it
        (the two would be a waypoint step of a rounding's length)."""
        sliver = curve_words.SLIVER / self.turning_radius
        even = _even(word, self.turning_radius, spacing)
        cusps = np.array(curve_words.cusps(word[1], sliver))
        if not cusps.size:
            return even
        apart = np.abs(even[:, None] - cusps[None, :]).min(axis=1) >= sliver
        return np.sort(np.concatenate((even[apart], cusps)))

    def _poses(self, s1, s2, word, s) -> np.ndarray:
        poses = curve_words.poses_along(s1.getX(), s1.getY(), s1.getYaw(), *word, self.turning_radius, s)
        if len(s) and s[-1] >= _total(word):  # the end exactly, as OMPL's interpolation gives it
            poses[-1] = s2.getX(), s2.getY(), s2.getYaw()
        return poses


def _total(word) -> float:
    return float(sum(abs(u) for u in word[1]))


def _even(word, rho: float, spacing: float) -> np.ndarray:
    """Arc lengths (units of rho) at most ``spacing`` metres apart along the word, both ends included."""
    total = _total(word)
    n = max(1, math.ceil(total * rho / spacing - 1e-9))
    return np.linspace(0.0, total, n + 1)


TIE = 1e-9  # relative: words this close to OMPL's length are its candidates
NEAR_TIE = 1e-6  # relative: a Reeds-Shepp word this close to the next shortest is checked at its middle too
# [m] per metre of motion (at least 1 m): a closed form this far from OMPL's curve (its length, or its
# middle) is another curve
OFF_CURVE = 1e-6


class DubinsModel(_SE2Model):
    name = "dubins"

    def __init__(self, turning_radius: float, bounds):
        super().__init__(ob.DubinsStateSpace(turning_radius), turning_radius, bounds)

    def _word(self, s1, s2):
        """The word OMPL's curve follows: of the words as long as OMPL's distance (two can tie,
        see dubins.candidates), the one through OMPL's own midpoint."""
        rho = self.turning_radius
        found = dubins.candidates(s1.getX(), s1.getY(), s1.getYaw(), s2.getX(), s2.getY(), s2.getYaw(), rho)
        if len(found) > 1:
            length = self.space.distance(s1, s2) / rho
            found = [w for w in found if abs(sum(w[1]) - length) <= TIE * max(1.0, length)] or found
        if len(found) > 1:
            mid = self.point_at(s1, s2, 0.5)
            found.sort(key=lambda w: math.dist(mid, self._poses(s1, s2, w, [0.5 * _total(w)])[0, :2]))
        return found[0], len(found) > 1


class ReedsSheppModel(_SE2Model):
    name = "reeds_shepp"

    def __init__(self, turning_radius: float, bounds):
        super().__init__(ob.ReedsSheppStateSpace(turning_radius), turning_radius, bounds)

    def _word(self, s1, s2):
        word, lead = reeds_shepp.shortest_word_and_lead(s1.getX(), s1.getY(), s1.getYaw(), s2.getX(), s2.getY(),
                                                       s2.getYaw(), self.turning_radius)
        return word, lead <= NEAR_TIE * max(1.0, _total(word))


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
