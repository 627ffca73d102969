"""Reeds-Shepp paths (forward and reverse, bounded curvature) in closed form.

OMPL's ``ReedsSheppStateSpace`` measures and interpolates Reeds-Shepp paths but does not hand the
path itself to Python. Its segments say exactly where the path reverses (a cusp), and sampling
them is one numpy evaluation, where asking OMPL for each pose costs a Python call. This module is
OMPL's ``ReedsSheppStateSpace.cpp`` (Reeds & Shepp's formulas 8.1-8.11 with their time-flipped,
reflected and backwards variants) line for line, in the same order and with the same strict
comparisons, so that ties break alike and the path is the one OMPL's motion validator checked.
The tests check it against OMPL's own ``distance`` and ``interpolate``.
"""

from __future__ import annotations

import math
import sys

from planner_service.planning.curve_words import LEFT, RIGHT, STRAIGHT

PI = math.pi
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
ZERO = 10 * sys.float_info.epsilon

L, S, R = LEFT, STRAIGHT, RIGHT
# OMPL's reedsSheppPathType, by index.
TYPES = ((L, R, L), (R, L, R), (L, R, L, R), (R, L, R, L), (L, R, S, L), (R, L, S, R), (L, S, R, L),
         (R, S, L, R), (L, R, S, R), (R, L, S, L), (R, S, R, L), (L, S, L, R), (L, S, R), (R, S, L),
         (L, S, L), (R, S, R), (L, R, S, L, R), (R, L, S, R, L))


def _mod2pi(x: float) -> float:
    """OMPL's mod2pi for these formulas: x in [-pi, pi]."""
    v = math.fmod(x, TWO_PI)
    if v < -PI:
        v += TWO_PI
    elif v > PI:
        v -= TWO_PI
    return v


def _tau_omega(u, v, xi, eta, phi):
    delta = _mod2pi(u - v)
    a, b = math.sin(u) - math.sin(delta), math.cos(u) - math.cos(delta) - 1.0
    t1, t2 = math.atan2(eta * a - xi * b, xi * a + eta * b), 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3
    tau = _mod2pi(t1 + PI) if t2 < 0 else _mod2pi(t1)
    return tau, _mod2pi(tau - u + v - phi)


# Each formula: (t, u, v) in units of the turning radius, or None where it has no solution.

def _lp_sp_lp(x, y, phi):  # 8.1
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u, t = math.sqrt(xi * xi + eta * eta), math.atan2(eta, xi)
    if t >= -ZERO:
        v = _mod2pi(phi - t)
        if v >= -ZERO:
            return t, u, v
    return None


def _lp_sp_rp(x, y, phi):  # 8.2
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    u1, t1 = math.sqrt(xi * xi + eta * eta), math.atan2(eta, xi)
    u1 = u1 * u1  # as OMPL: the root squared
    if u1 >= 4.0:
        u = math.sqrt(u1 - 4.0)
        t = _mod2pi(t1 + math.atan2(2.0, u))
        v = _mod2pi(t - phi)
        if t >= -ZERO and v >= -ZERO:
            return t, u, v
    return None


def _lp_rm_l(x, y, phi):  # 8.3 / 8.4
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u1, theta = math.sqrt(xi * xi + eta * eta), math.atan2(eta, xi)
    if u1 <= 4.0:
        u = -2.0 * math.asin(0.25 * u1)
        t = _mod2pi(theta + 0.5 * u + PI)
        v = _mod2pi(phi - t + u)
        if t >= -ZERO and u <= ZERO:
            return t, u, v
    return None


def _lp_rup_lum_rm(x, y, phi):  # 8.7
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.sqrt(xi * xi + eta * eta))
    if rho <= 1.0:
        u = math.acos(rho)
        t, v = _tau_omega(u, -u, xi, eta, phi)
        if t >= -ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rum_lum_rp(x, y, phi):  # 8.8
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if 0 <= rho <= 1:
        u = -math.acos(rho)
        if u >= -0.5 * PI:
            t, v = _tau_omega(u, u, xi, eta, phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return None


def _lp_rm_sm_lm(x, y, phi):  # 8.9
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    rho, theta = math.sqrt(xi * xi + eta * eta), math.atan2(eta, xi)
    if rho >= 2.0:
        r = math.sqrt(rho * rho - 4.0)
        u = 2.0 - r
        t = _mod2pi(theta + math.atan2(r, -2.0))
        v = _mod2pi(phi - 0.5 * PI - t)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rm_sm_rm(x, y, phi):  # 8.10
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, theta = math.sqrt(-eta * -eta + xi * xi), math.atan2(xi, -eta)
    if rho >= 2.0:
        t, u = theta, 2.0 - rho
        v = _mod2pi(t + 0.5 * PI - phi)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rm_s_lm_rp(x, y, phi):  # 8.11
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = math.sqrt(xi * xi + eta * eta)
    if rho >= 2.0:
        u = 4.0 - math.sqrt(rho * rho - 4.0)
        if u <= ZERO:
            t = _mod2pi(math.atan2((4 - u) * xi - 2 * eta, -2 * xi + (u - 4) * eta))
            v = _mod2pi(t - phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return None


def shortest_word_and_lead(x1, y1, th1, x2, y2, th2, rho):
    """The shortest Reeds-Shepp path, as OMPL picks it: (turns, signed lengths) in units of
    ``rho``, a negative length driven in reverse; and how much shorter it is than the next shortest
    word (in units of ``rho``; about 0 where two tie, and OMPL's choice between them is its order
    of comparison)."""
    best = _shortest(x1, y1, th1, x2, y2, th2, rho)
    return (best.turns, best.lengths), best.runner_up - best.length


def _shortest(x1, y1, th1, x2, y2, th2, rho) -> _Best:
    dx, dy, c, s = x2 - x1, y2 - y1, math.cos(th1), math.sin(th1)
    x, y, phi = (c * dx + s * dy) / rho, (-s * dx + c * dy) / rho, th2 - th1
    best = _Best()
    for family in (_csc, _ccc, _cccc, _ccsc, _ccscc):
        family(best, x, y, phi)
    return best


class _Best:
    """OMPL's ``path``: the shortest word so far (at first none, of the largest length), and the
    length of the shortest of the others."""

    def __init__(self):
        self.turns, self.lengths, self.length = TYPES[0], (sys.float_info.max,), sys.float_info.max
        self.runner_up = sys.float_info.max

    def family(self, quarter_turns: float, measure, candidates) -> None:
        """One of OMPL's CSC, CCC, ... functions: ``if (formula(...) && Lmin > (L = measure))
        path = PathType(...)``, its Lmin starting at the best length less the word's fixed
        quarter turns (which ``measure`` leaves out)."""
        lmin = self.length - quarter_turns
        for found, index, order in candidates:
            if found is None:
                continue
            length = measure(*found)
            if lmin > length:
                self.runner_up = min(self.runner_up, self.length)
                self.turns, self.lengths = TYPES[index], order(*found)
                self.length = sum(abs(w) for w in self.lengths)
                lmin = length
            else:
                self.runner_up = min(self.runner_up, length + quarter_turns)


def _variants(formula, x, y, phi, index, reflected, plain, flipped):
    """A formula's four variants in OMPL's order: as is, time-flipped, reflected, both; with the
    word's type index and how its signed lengths come from (t, u, v)."""
    return ((formula(x, y, phi), index, plain), (formula(-x, y, -phi), index, flipped),
            (formula(x, -y, -phi), reflected, plain), (formula(-x, -y, phi), reflected, flipped))


def _backwards(x, y, phi):
    return x * math.cos(phi) + y * math.sin(phi), x * math.sin(phi) - y * math.cos(phi)


def _sum3(t, u, v):
    return abs(t) + abs(u) + abs(v)


def _csc(best, x, y, phi):
    tuv, flip = (lambda t, u, v: (t, u, v)), (lambda t, u, v: (-t, -u, -v))
    best.family(0.0, _sum3, _variants(_lp_sp_lp, x, y, phi, 14, 15, tuv, flip) +
                _variants(_lp_sp_rp, x, y, phi, 12, 13, tuv, flip))


def _ccc(best, x, y, phi):
    tuv, flip = (lambda t, u, v: (t, u, v)), (lambda t, u, v: (-t, -u, -v))
    vut, flip_vut = (lambda t, u, v: (v, u, t)), (lambda t, u, v: (-v, -u, -t))
    xb, yb = _backwards(x, y, phi)
    best.family(0.0, _sum3, _variants(_lp_rm_l, x, y, phi, 0, 1, tuv, flip) +
                _variants(_lp_rm_l, xb, yb, phi, 0, 1, vut, flip_vut))


def _cccc(best, x, y, phi):
    def measure(t, u, v):
        return abs(t) + 2.0 * abs(u) + abs(v)
    best.family(0.0, measure,
                _variants(_lp_rup_lum_rm, x, y, phi, 2, 3, lambda t, u, v: (t, u, -u, v),
                          lambda t, u, v: (-t, -u, u, -v)) +
                _variants(_lp_rum_lum_rp, x, y, phi, 2, 3, lambda t, u, v: (t, u, u, v),
                          lambda t, u, v: (-t, -u, -u, -v)))


def _ccsc(best, x, y, phi):
    forward = (lambda t, u, v: (t, -HALF_PI, u, v)), (lambda t, u, v: (-t, HALF_PI, -u, -v))
    backward = (lambda t, u, v: (v, u, -HALF_PI, t)), (lambda t, u, v: (-v, -u, HALF_PI, -t))
    xb, yb = _backwards(x, y, phi)
    best.family(HALF_PI, _sum3,
                _variants(_lp_rm_sm_lm, x, y, phi, 4, 5, *forward) +
                _variants(_lp_rm_sm_rm, x, y, phi, 8, 9, *forward) +
                _variants(_lp_rm_sm_lm, xb, yb, phi, 6, 7, *backward) +
                _variants(_lp_rm_sm_rm, xb, yb, phi, 10, 11, *backward))


def _ccscc(best, x, y, phi):
    best.family(PI, _sum3, _variants(_lp_rm_s_lm_rp, x, y, phi, 16, 17, lambda t, u, v: (t, -HALF_PI, u, -HALF_PI, v),
                                     lambda t, u, v: (-t, HALF_PI, -u, HALF_PI, -v)))
