"""Dubins paths (forward only, bounded curvature) in closed form.

OMPL's ``DubinsStateSpace`` measures and interpolates Dubins paths but does not hand the path
itself to Python; sampling its arcs and lines (curve_words.py) is one numpy evaluation, where
asking OMPL for each pose costs a Python call. This module computes the same shortest word (LSL,
RSR, RSL, LSR, RLR, LRL; Shkel & Lumelsky's formulas, in OMPL's order so that ties break alike).
The tests check it against OMPL's own ``distance`` and ``interpolate``.
"""

from __future__ import annotations

import math

from planner_service.planning.curve_words import LEFT, RIGHT, STRAIGHT

TWO_PI = 2.0 * math.pi
EPS = 1e-6
ZERO = -1e-7  # OMPL's DUBINS_ZERO: what rounding may leave below zero
WORDS = ((LEFT, STRAIGHT, LEFT), (RIGHT, STRAIGHT, RIGHT), (RIGHT, STRAIGHT, LEFT),
         (LEFT, STRAIGHT, RIGHT), (RIGHT, LEFT, RIGHT), (LEFT, RIGHT, LEFT))


def mod2pi(x: float) -> float:
    """x in [0, 2 pi), with OMPL's guards: an angle a rounding error below 0 or below 2 pi is 0
    (else a path that should end straight would end with a full circle)."""
    if ZERO < x < 0.0:
        return 0.0
    xm = x - TWO_PI * math.floor(x / TWO_PI)
    return 0.0 if TWO_PI - xm < 0.5 * EPS else xm


def shortest_word(x1, y1, th1, x2, y2, th2, rho):
    """The shortest Dubins path, the first of the shortest in OMPL's exhaustive order:
    (word, (t, p, q)) with segment lengths in units of ``rho``."""
    found = candidates(x1, y1, th1, x2, y2, th2, rho)
    return min(found, key=lambda word_seg: sum(word_seg[1]))


def candidates(x1, y1, th1, x2, y2, th2, rho) -> list[tuple[tuple, tuple]]:
    """Every Dubins word that joins the two poses: [(word, (t, p, q))], in OMPL's order.

    OMPL 2 picks among them by Shkel & Lumelsky's classification on long paths (partly in single
    precision) and by length on short ones; two words can tie (a goal behind the start with the
    same heading: LSL and RSR both loop once), and then the classification may pick either.
    ``DubinsModel.word`` settles ties by OMPL's own curve."""
    dx, dy = x2 - x1, y2 - y1
    d = math.hypot(dx, dy) / rho
    th = math.atan2(dy, dx)
    a, b = mod2pi(th1 - th), mod2pi(th2 - th)
    if d < EPS and abs(a - b) < EPS:
        return [(WORDS[0], (0.0, d, 0.0))]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    cab = ca * cb + sa * sb
    found = []

    tmp = 2.0 + d * d - 2.0 * (cab - d * (sa - sb))  # LSL
    if tmp >= ZERO:
        theta = math.atan2(cb - ca, d + sa - sb)
        found.append((WORDS[0], (mod2pi(theta - a), math.sqrt(max(tmp, 0.0)), mod2pi(b - theta))))
    tmp = 2.0 + d * d - 2.0 * (cab - d * (sb - sa))  # RSR
    if tmp >= ZERO:
        theta = math.atan2(ca - cb, d - sa + sb)
        found.append((WORDS[1], (mod2pi(a - theta), math.sqrt(max(tmp, 0.0)), mod2pi(theta - b))))
    tmp = d * d - 2.0 + 2.0 * (cab - d * (sa + sb))  # RSL
    if tmp >= ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        found.append((WORDS[2], (mod2pi(a - theta), p, mod2pi(b - theta))))
    tmp = -2.0 + d * d + 2.0 * (cab + d * (sa + sb))  # LSR
    if tmp >= ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        found.append((WORDS[3], (mod2pi(theta - a), p, mod2pi(theta - b))))
    tmp = 0.125 * (6.0 - d * d + 2.0 * (cab + d * (sa - sb)))  # RLR
    if abs(tmp) < 1.0:
        p = TWO_PI - math.acos(tmp)
        theta = math.atan2(ca - cb, d - sa + sb)
        t = mod2pi(a - theta + 0.5 * p)
        found.append((WORDS[4], (t, p, mod2pi(a - b - t + p))))
    tmp = 0.125 * (6.0 - d * d + 2.0 * (cab - d * (sa - sb)))  # LRL
    if abs(tmp) < 1.0:
        p = TWO_PI - math.acos(tmp)
        theta = math.atan2(cb - ca, d + sa - sb)
        t = mod2pi(theta - a + 0.5 * p)
        found.append((WORDS[5], (t, p, mod2pi(b - a - t + p))))
    return found
