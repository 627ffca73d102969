"""Every scan's pose: a Kalman filter on the robot's pose in the map, predicted by odometry and
corrected by the scan's match to the recent keyframes.

Each match is against the same reference (the recent keyframes at their poses), so its error does
not add up scan after scan as odometry's does: the filter keeps the pose pinned to the reference,
and odometry carries it only where the match says nothing. That matters on a real base, whose
wheel odometry drifts steadily (FR079's heading drifts a degree or two a metre) where a good
match is a centimetre off. Three rules guard it:

- a direction along which the match's response stays near its peak over much of its window (a
  corridor, an aisle) is not measured at all (``release_loose_direction``): the best of
  look-alike places would pull the same wrong way scan after scan;
- a match whose innovation odometry rules out (beyond ``gate``, chi-square) is dropped, unless it
  is clear (response >= ``overrule_response``): then the wheels slipped, and the match is taken
  with the prediction's uncertainty widened (``SLIPPED``);
- a match below ``min_response`` is not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .matcher import Match
from .se2 import compose, wrap

FREE_VARIANCE = 1e4  # [m^2]: a measurement this loose constrains nothing
SLIPPED = 100.0  # x the prediction's covariance where a clear match says the wheels slipped


@dataclass(frozen=True)
class TrackingRules:
    min_response: float = 0.3
    gate: float = 16.3  # squared Mahalanobis innovation: chi-square, 3 dof, 99.9%
    overrule_response: float = 0.6
    loose_sd: float = 0.04  # [m]: a match looser than this along a direction says nothing along it


@dataclass
class Tracked:
    pose: np.ndarray  # x, y, yaw in the map frame
    covariance: np.ndarray  # 3 x 3, world frame
    used: str  # "match", "match over odometry" (a slip), or why not: "odometry", "loose", "ruled out", "weak"


def predict(pose: np.ndarray, covariance: np.ndarray, step: np.ndarray,
            step_covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose after an odometry step (given in the robot's frame), its uncertainty grown."""
    return compose(pose, step), covariance + world_covariance(pose, step_covariance)


def correct(predicted: np.ndarray, covariance: np.ndarray, match: Match | None, rules: TrackingRules) -> Tracked:
    """The prediction corrected by a match of the scan (None: no match made)."""
    if match is None:
        return Tracked(predicted, covariance, "odometry")
    if match.response < rules.min_response:
        return Tracked(predicted, covariance, "weak")
    measured = release_loose_direction(match.covariance, rules.loose_sd)
    if measured is None:
        return Tracked(predicted, covariance, "loose")
    innovation = difference(predicted, match.pose)
    used = "match"
    if float(innovation @ np.linalg.solve(covariance + measured, innovation)) > rules.gate:
        if match.response < rules.overrule_response:
            return Tracked(predicted, covariance, "ruled out")
        covariance, used = covariance * SLIPPED, "match over odometry"
    gain = covariance @ np.linalg.inv(covariance + measured)
    pose = predicted + gain @ innovation
    pose[2] = wrap(pose[2])
    return Tracked(pose, (np.eye(3) - gain) @ covariance, used)


def release_loose_direction(covariance: np.ndarray, max_sd: float) -> np.ndarray | None:
    """A match's covariance with its position left free along a direction looser than ``max_sd``
    (a corridor or an aisle that looks alike along it: the best of its look-alike places may be
    the wrong one, but the match still fixes the position across it and the heading), or None
    when the position is that loose both ways (no information to trust)."""
    values, vectors = np.linalg.eigh(covariance[:2, :2])
    if values[0] > max_sd ** 2:
        return None
    if values[1] <= max_sd ** 2:
        return covariance
    released = covariance.copy()
    along = vectors[:, 1]
    released[:2, :2] += FREE_VARIANCE * np.outer(along, along)
    return released


def difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b - a, the angle wrapped."""
    d = np.asarray(b, float) - a
    d[2] = wrap(d[2])
    return d


def world_covariance(frame: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """A covariance given in ``frame`` expressed in the world frame."""
    rotation = _rotation(frame[2])
    return rotation @ covariance @ rotation.T


def relative_covariance(frame: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """A world-frame covariance expressed in ``frame`` (rotated; the frame itself taken as exact)."""
    rotation = _rotation(frame[2]).T
    return rotation @ covariance @ rotation.T


def _rotation(yaw: float) -> np.ndarray:
    """The 3 x 3 rotation of (x, y, yaw) by ``yaw`` (the heading unchanged)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
