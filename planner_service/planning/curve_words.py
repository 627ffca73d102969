"""Curves of bounded curvature as words: a few segments, each a full-lock left turn, a straight
or a full-lock right turn, driven a signed length (negative: in reverse). Dubins and Reeds-Shepp
paths are such words; this module gives the poses, turns and directions along one, with numpy.

Lengths are in units of the turning radius ``rho`` (an arc of length u turns the heading by u).
"""

from __future__ import annotations

import math

import numpy as np

LEFT, STRAIGHT, RIGHT = 1.0, 0.0, -1.0
SLIVER = 1e-8  # [m] a segment shorter than this is rounding's, not a manoeuvre


def segment_starts(th1: float, turns, lengths) -> np.ndarray:
    """The pose (x, y, heading) where each segment starts, relative to the curve's start."""
    starts = [(0.0, 0.0, th1)]
    for k, u in zip(turns[:-1], lengths[:-1]):
        starts.append(_advance(*starts[-1], k, u))
    return np.array(starts)


def poses_along(x1: float, y1: float, th1: float, turns, lengths, rho: float, s) -> np.ndarray:
    """Poses (N x 3) at arc lengths ``s`` (in units of rho, counted unsigned from the start)."""
    turns, lengths = np.asarray(turns, float), np.asarray(lengths, float)
    s = np.asarray(s, float)
    ends = np.cumsum(np.abs(lengths))
    idx = np.minimum(np.searchsorted(ends[:-1], s, side="right"), len(lengths) - 1)
    starts = segment_starts(th1, turns, lengths)
    sx, sy, sth = starts[idx, 0], starts[idx, 1], starts[idx, 2]
    k = turns[idx]
    u = np.copysign(s - (ends[idx] - np.abs(lengths[idx])), lengths[idx])
    turning = k != 0.0
    ksafe = np.where(turning, k, 1.0)
    th = sth + k * u
    xs = np.where(turning, (np.sin(th) - np.sin(sth)) / ksafe, u * np.cos(sth))
    ys = np.where(turning, (np.cos(sth) - np.cos(th)) / ksafe, u * np.sin(sth))
    return np.column_stack((x1 + rho * (sx + xs), y1 + rho * (sy + ys), th))


def steering_along(turns, lengths, s, shortest: float) -> tuple[np.ndarray, np.ndarray]:
    """The turn (+1 left, 0, -1 right) and direction (+1, -1) of the segment just after each arc
    length ``s`` (just before it, at the end). Segments shorter than ``shortest`` (in units of
    rho) are left out: rounding leaves such slivers, and no robot drives them."""
    turns, lengths = np.asarray(turns, float), np.asarray(lengths, float)
    kept = np.abs(lengths) >= shortest
    if not kept.any():
        return np.zeros(len(s)), np.ones(len(s), int)
    ends = np.cumsum(np.abs(lengths))[kept]
    turns, lengths = turns[kept], lengths[kept]
    idx = np.minimum(np.searchsorted(ends, s, side="right"), len(lengths) - 1)
    return turns[idx], np.where(lengths[idx] < 0.0, -1, 1)


def cusps(lengths, shortest: float) -> list[float]:
    """Arc lengths (units of rho) where the direction of travel flips, slivers shorter than
    ``shortest`` left out."""
    out, travelled, direction = [], 0.0, 0.0
    for u in lengths:
        if abs(u) >= shortest:
            if direction and math.copysign(1.0, u) != direction:
                out.append(travelled)
            direction = math.copysign(1.0, u)
        travelled += abs(u)
    return out


def _advance(x, y, th, k, u):
    if k == 0.0:
        return x + u * math.cos(th), y + u * math.sin(th), th
    nth = th + k * u
    return x + (math.sin(nth) - math.sin(th)) / k, y + (math.cos(th) - math.cos(nth)) / k, nth
