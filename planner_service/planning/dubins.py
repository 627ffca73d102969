"""Dubins paths (forward only, bounded curvature) in closed form, sampled with numpy.

OMPL's ``DubinsStateSpace`` measures and interpolates Dubins paths but does not hand the path
itself to Python, and the motion validator needs the actual arcs and lines of a motion to check
them all in one numpy call. This module computes the same shortest word (LSL, RSR, RSL, LSR, RLR,
LRL; Shkel & Lumelsky's formulas, in OMPL's order so that ties break alike) and samples it.
The tests check it against OMPL's own ``distance`` and ``interpolate``.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
EPS = 1e-6
ZERO = -1e-7  # OMPL's DUBINS_ZERO: what rounding may leave below zero
LEFT, STRAIGHT, RIGHT = 1.0, 0.0, -1.0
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
    """The shortest Dubins path: (word, (t, p, q)) with segment lengths in units of ``rho``."""
    dx, dy = x2 - x1, y2 - y1
    d = math.hypot(dx, dy) / rho
    th = math.atan2(dy, dx)
    a, b = mod2pi(th1 - th), mod2pi(th2 - th)
    if d < EPS and abs(a - b) < EPS:
        return WORDS[0], (0.0, d, 0.0)
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    cab = ca * cb + sa * sb
    best, best_len = None, math.inf

    tmp = 2.0 + d * d - 2.0 * (cab - d * (sa - sb))  # LSL
    if tmp >= ZERO:
        theta = math.atan2(cb - ca, d + sa - sb)
        seg = (mod2pi(theta - a), math.sqrt(max(tmp, 0.0)), mod2pi(b - theta))
        best, best_len = (0, seg), sum(seg)
    tmp = 2.0 + d * d - 2.0 * (cab - d * (sb - sa))  # RSR
    if tmp >= ZERO:
        theta = math.atan2(ca - cb, d - sa + sb)
        seg = (mod2pi(a - theta), math.sqrt(max(tmp, 0.0)), mod2pi(theta - b))
        if sum(seg) < best_len:
            best, best_len = (1, seg), sum(seg)
    tmp = d * d - 2.0 + 2.0 * (cab - d * (sa + sb))  # RSL
    if tmp >= ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        seg = (mod2pi(a - theta), p, mod2pi(b - theta))
        if sum(seg) < best_len:
            best, best_len = (2, seg), sum(seg)
    tmp = -2.0 + d * d + 2.0 * (cab + d * (sa + sb))  # LSR
    if tmp >= ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        seg = (mod2pi(theta - a), p, mod2pi(theta - b))
        if sum(seg) < best_len:
            best, best_len = (3, seg), sum(seg)
    tmp = 0.125 * (6.0 - d * d + 2.0 * (cab + d * (sa - sb)))  # RLR
    if abs(tmp) < 1.0:
        p = TWO_PI - math.acos(tmp)
        theta = math.atan2(ca - cb, d - sa + sb)
        t = mod2pi(a - theta + 0.5 * p)
        seg = (t, p, mod2pi(a - b - t + p))
        if sum(seg) < best_len:
            best, best_len = (4, seg), sum(seg)
    tmp = 0.125 * (6.0 - d * d + 2.0 * (cab - d * (sa - sb)))  # LRL
    if abs(tmp) < 1.0:
        p = TWO_PI - math.acos(tmp)
        theta = math.atan2(cb - ca, d + sa - sb)
        t = mod2pi(theta - a + 0.5 * p)
        seg = (t, p, mod2pi(b - a - t + p))
        if sum(seg) < best_len:
            best = (4 + 1, seg)
    return WORDS[best[0]], best[1]


def sample(x1, y1, th1, x2, y2, th2, rho, spacing, include_start=True):
    """Poses along the shortest Dubins path, at most ``spacing`` apart, both ends included.

    Returns (xs, ys, yaws, length) with ``length`` in metres.
    """
    word, seg = shortest_word(x1, y1, th1, x2, y2, th2, rho)
    return sample_word(x1, y1, th1, word, seg, rho, spacing, include_start)


def steering(x1, y1, th1, x2, y2, th2, rho, spacing):
    """``sample``'s poses, each with the turn of the segment just after it (just before it, at
    the end): +1 left, 0 straight, -1 right (the curvature in units of 1 / ``rho``)."""
    word, seg = shortest_word(x1, y1, th1, x2, y2, th2, rho)
    xs, ys, ths, length = sample_word(x1, y1, th1, word, seg, rho, spacing)
    s = np.linspace(0.0, 1.0, len(xs)) * (length / rho)
    s[-1] = np.nextafter(s[-1], -math.inf) if length > 0.0 else 0.0  # the end's segment is the one before it
    turns = np.array(word)[np.searchsorted([seg[0], seg[0] + seg[1]], s, side="right")]
    return xs, ys, ths, turns if length > 1e-9 else np.zeros(len(xs))


def sample_word(x1, y1, th1, word, seg, rho, spacing, include_start=True):
    length = (seg[0] + seg[1] + seg[2]) * rho
    n = max(1, math.ceil(length / spacing - 1e-9))
    s = np.linspace(0.0 if include_start else 1.0 / n, 1.0, n + (1 if include_start else 0)) * (length / rho)
    # Pose at the start of each of the three segments.
    starts = [(0.0, 0.0, th1)]
    for k in range(2):
        starts.append(_advance(*starts[-1], word[k], seg[k]))
    bounds = np.array([seg[0], seg[0] + seg[1]])
    idx = np.searchsorted(bounds, s, side="right")
    sx = np.array([p[0] for p in starts])[idx]
    sy = np.array([p[1] for p in starts])[idx]
    sth = np.array([p[2] for p in starts])[idx]
    k = np.array(word)[idx]
    u = s - np.concatenate(([0.0], bounds))[idx]
    turning = k != 0.0
    ksafe = np.where(turning, k, 1.0)
    th = sth + k * u
    xs = np.where(turning, (np.sin(th) - np.sin(sth)) / ksafe, u * np.cos(sth))
    ys = np.where(turning, (np.cos(sth) - np.cos(th)) / ksafe, u * np.sin(sth))
    return x1 + rho * (sx + xs), y1 + rho * (sy + ys), th, length


def _advance(x, y, th, k, u):
    if k == 0.0:
        return x + u * math.cos(th), y + u * math.sin(th), th
    nth = th + k * u
    return x + (math.sin(nth) - math.sin(th)) / k, y + (math.cos(th) - math.cos(nth)) / k, nth
