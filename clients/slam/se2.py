"""Planar poses (x, y, yaw) as the SE(2) group: compose, invert, relative pose, transform points."""

from __future__ import annotations

import math

import numpy as np


def wrap(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def compose(a, b) -> np.ndarray:
    """a then b, b given in a's frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2])])


def inverse(a) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap(-a[2])])


def between(a, b) -> np.ndarray:
    """b in a's frame: a^-1 b."""
    return compose(inverse(a), b)


def transform(pose, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) in the pose's frame, in the outer frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + np.asarray(pose[:2], float)
