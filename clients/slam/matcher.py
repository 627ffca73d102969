"""Correlative scan matching (Olson, "Real-time correlative scan matching", ICRA 2009; Karto's form).

A scan's points are scored against a :class:`LikelihoodField` built from reference points (the
recent keyframes' scans at their estimated poses): each point scores ``exp(-d^2 / 2 sigma^2)`` for
its distance ``d`` to the nearest reference point, and a pose's response is the mean over the
points, 1 when every point lies on a reference surface.

The search is exhaustive over a window around a prior pose, coarse to fine: every heading step
and every ``coarse`` translation step on a max-pooled copy of the field (an upper bound of the
fine response over the step's square, so the best coarse cells contain the best pose), then every
fine step around the best few coarse candidates, then a few Gauss-Newton steps on the
interpolated field refine the position below the fine step. As in Karto, the response is multiplied by a
penalty for straying from the prior, ``max(floor, 1 - 0.2 d^2 / variance)`` for distance and for
heading (slam_toolbox's defaults: variances 0.5 m^2 and 1.0 rad^2, floors 0.5 and 0.9), so a
corridor that looks the same all along keeps the odometry's guess. The covariance comes from the
response around the best pose (Olson, section IV-B): the spread of the poses whose response is
within a tenth of the best, weighted by response, over the fine steps and over coarse steps across
the whole window (so that a corridor's matches are loose along it and tight across it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .se2 import transform, wrap

DISTANCE_VARIANCE, ANGLE_VARIANCE = 0.5, 1.0
DISTANCE_FLOOR, ANGLE_FLOOR = 0.5, 0.9
PENALTY_GAIN = 0.2
FLOOR_SCALE = 1 / 16  # the floor: a quarter of a cell (the refinement resolves less than a cell)


@dataclass(frozen=True)
class SearchWindow:
    xy: float  # half width of the translation window [m]
    yaw: float  # half width of the heading window [rad]
    coarse_xy: float = 0.1  # [m], a multiple of the field's resolution
    coarse_yaw: float = 0.02  # [rad]
    fine_yaw: float = 0.005  # [rad]; the fine translation step is the field's resolution
    candidates: int = 3  # coarse poses refined


@dataclass(frozen=True)
class Match:
    pose: np.ndarray  # (x, y, yaw) of the scan
    response: float  # without the prior's penalty, 0..1
    covariance: np.ndarray  # 3 x 3


class LikelihoodField:
    """exp(-d^2 / 2 sigma^2) on a grid around reference points (world frame)."""

    def __init__(self, points: np.ndarray, resolution: float = 0.02, sigma: float = 0.05, margin: float = 0.5):
        self.resolution = resolution
        margin = margin + 4 * sigma  # beyond it the field is ~0, so clipping to the border scores 0
        low = points.min(axis=0) - margin
        high = points.max(axis=0) + margin
        self.origin = low
        self.shape = tuple(np.ceil((high - low) / resolution).astype(int)[::-1] + 1)  # rows (y), cols (x)
        free = np.full(self.shape, 255, np.uint8)  # OpenCV measures the distance to the zero cells
        cells = np.floor((points - low) / resolution).astype(int)
        free[cells[:, 1], cells[:, 0]] = 0
        # OpenCV's exact (DIST_MASK_PRECISE) Euclidean transform: as scipy's, five times faster
        distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        distance *= resolution / sigma
        np.square(distance, out=distance)
        distance *= -0.5
        self.values = np.exp(distance, out=distance)
        self._pooled: dict[int, np.ndarray] = {}

    def pooled(self, cells: int) -> np.ndarray:
        """The field max-pooled over squares of ``cells`` x ``cells`` centred on each cell."""
        if cells <= 1:
            return self.values
        if cells not in self._pooled:  # a dilation is a max filter; outside the grid counts 0
            self._pooled[cells] = cv2.dilate(self.values, np.ones((cells, cells), np.uint8),
                                             borderType=cv2.BORDER_CONSTANT, borderValue=0)
        return self._pooled[cells]

    def interpolate(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The field and its x and y derivatives at world points, bilinear between cell centres."""
        h, w = self.shape
        u = np.clip((world[:, 0] - self.origin[0]) / self.resolution - 0.5, 0, w - 1.001)
        v = np.clip((world[:, 1] - self.origin[1]) / self.resolution - 0.5, 0, h - 1.001)
        c, r = u.astype(np.intp), v.astype(np.intp)
        fu, fv = u - c, v - r
        f00, f01 = self.values[r, c], self.values[r, c + 1]
        f10, f11 = self.values[r + 1, c], self.values[r + 1, c + 1]
        value = (f00 * (1 - fu) + f01 * fu) * (1 - fv) + (f10 * (1 - fu) + f11 * fu) * fv
        dx = ((f01 - f00) * (1 - fv) + (f11 - f10) * fv) / self.resolution
        dy = ((f10 - f00) * (1 - fu) + (f11 - f01) * fu) / self.resolution
        return value, dx, dy

    def cell_coordinates(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.floor((world - self.origin) / self.resolution).astype(np.intp)
        return c[:, 0], c[:, 1]

    def scores(self, values: np.ndarray, cols: np.ndarray, rows: np.ndarray,
               offsets: np.ndarray) -> np.ndarray:
        """Mean field value of the points (cols, rows) moved by each offset (K, 2) of whole cells;
        a point that any offset moves off the grid scores 0 at every offset (the field is ~0 within
        its margin of the border anyway, so one gather serves every offset, with no clipping)."""
        h, w = self.shape
        reach = np.abs(offsets).max(initial=0)
        inside = (cols >= reach) & (cols < w - reach) & (rows >= reach) & (rows < h - reach)
        flat = rows[inside] * w + cols[inside]
        shifts = offsets[:, 1] * w + offsets[:, 0]
        return values.ravel()[flat[None, :] + shifts[:, None]].sum(axis=1) / max(len(cols), 1)

def _penalty(dx: np.ndarray, dy: np.ndarray, dyaw: float) -> np.ndarray:
    distance = np.maximum(DISTANCE_FLOOR, 1 - PENALTY_GAIN * (dx * dx + dy * dy) / DISTANCE_VARIANCE)
    return distance * max(ANGLE_FLOOR, 1 - PENALTY_GAIN * dyaw * dyaw / ANGLE_VARIANCE)


def _offsets(half: int, step: int) -> np.ndarray:
    k = np.arange(-half, half + 1, step)
    ox, oy = np.meshgrid(k, k)
    return np.column_stack((ox.ravel(), oy.ravel()))


def match_scan(points: np.ndarray, prior, field: LikelihoodField, window: SearchWindow,
               use_penalty: bool = True) -> Match:
    """The pose near ``prior`` at which the scan's points (robot frame) best fit the field."""
    prior = np.asarray(prior, float)
    res = field.resolution
    coarse = max(1, round(window.coarse_xy / res))
    half = int(math.ceil(window.xy / res / coarse)) * coarse
    pooled = field.pooled(2 * (coarse // 2) + 1)
    coarse_offsets = _offsets(half, coarse)
    headings = prior[2] + np.arange(-window.yaw, window.yaw + 1e-9, window.coarse_yaw)
    found = []  # (penalised response, heading, offset)
    for yaw in headings:
        cols, rows = field.cell_coordinates(transform((prior[0], prior[1], yaw), points))
        response = field.scores(pooled, cols, rows, coarse_offsets)
        if use_penalty:
            response = response * _penalty(coarse_offsets[:, 0] * res, coarse_offsets[:, 1] * res, yaw - prior[2])
        best = np.argsort(response)[-window.candidates:]
        found.extend((float(response[i]), float(yaw), coarse_offsets[i]) for i in best)
    found.sort(key=lambda f: f[0], reverse=True)
    fine_offsets = _offsets(coarse // 2 + 1, 1)
    poses, raw, penalised = [], [], []
    for _, yaw0, offset0 in found[:window.candidates]:
        for yaw in yaw0 + np.arange(-window.coarse_yaw / 2, window.coarse_yaw / 2 + 1e-9, window.fine_yaw):
            cols, rows = field.cell_coordinates(transform((prior[0], prior[1], yaw), points))
            offsets = fine_offsets + offset0
            response = field.scores(field.values, cols, rows, offsets)
            dx, dy = offsets[:, 0] * res, offsets[:, 1] * res
            poses.append(np.column_stack((prior[0] + dx, prior[1] + dy, np.full(len(dx), yaw))))
            raw.append(response)
            penalised.append(response * _penalty(dx, dy, yaw - prior[2]) if use_penalty else response)
    poses, raw, penalised = np.vstack(poses), np.concatenate(raw), np.concatenate(penalised)
    best = int(np.argmax(penalised))
    pose = poses[best].copy()
    pose[2] = wrap(pose[2])
    covariance = _covariance(poses, penalised, best, res, window.fine_yaw)
    covariance[:2, :2] += _spread(points, pose, prior, field, window, coarse_offsets, use_penalty)
    return Match(refine(points, pose, field, max_step=res), float(raw[best]), covariance)


def refine(points: np.ndarray, pose: np.ndarray, field: LikelihoodField, max_step: float,
           iterations: int = 8) -> np.ndarray:
    """Gauss-Newton on the bilinearly interpolated field from the search's best pose, for the part
    of a translation step the search cannot see (as Hector SLAM and Cartographer refine theirs),
    moving the position by at most ``max_step`` (a fine step) so it stays in the search's basin.
    The heading is left as the search found it: refining it too made the maps worse on every
    bench route (measured), the field's cell-quantised distances bias its gradient in yaw."""
    start = pose[:2].copy()
    position = pose[:2].copy()
    rotated = transform((0.0, 0.0, pose[2]), points)
    for _ in range(iterations):
        value, dx, dy = field.interpolate(rotated + position)
        jac = np.column_stack((dx, dy))
        step = np.linalg.solve(jac.T @ jac + 1e-6 * np.eye(2), jac.T @ (1.0 - value))
        position = start + np.clip(position + step - start, -max_step, max_step)
        if np.abs(step).max() < 1e-5:
            break
    return np.array([position[0], position[1], pose[2]])


def _spread(points, pose, prior, field: LikelihoodField, window: SearchWindow, offsets: np.ndarray,
            use_penalty: bool) -> np.ndarray:
    """How far along the window the response stays near its peak, in coarse steps from the best
    pose: next to nothing where the scan pins the pose down, the length of a corridor along it."""
    cols, rows = field.cell_coordinates(transform(pose, points))
    response = field.scores(field.values, cols, rows, offsets)
    d = offsets * field.resolution
    if use_penalty:
        response = response * _penalty(d[:, 0] + pose[0] - prior[0], d[:, 1] + pose[1] - prior[1], pose[2] - prior[2])
    peak = response[np.all(offsets == 0, axis=1)][0]
    near = response >= 0.9 * peak
    weights = _normalised(response[near])
    return (d[near] * weights[:, None]).T @ d[near]


def _covariance(poses: np.ndarray, response: np.ndarray, best: int, res: float, yaw_step: float) -> np.ndarray:
    near = response >= response[best] - 0.1 * max(response[best], 1e-9)
    weights = _normalised(response[near])
    d = poses[near] - poses[best]
    d[:, 2] = np.remainder(d[:, 2] + np.pi, 2 * np.pi) - np.pi
    cov = (d * weights[:, None]).T @ d
    floor = np.diag([res ** 2, res ** 2, yaw_step ** 2]) * FLOOR_SCALE  # no better than the search's own steps
    return cov + floor


def _normalised(weights: np.ndarray) -> np.ndarray:
    """Weights summing to 1; all alike when none is positive (a scan that fits nowhere: its
    spread is the whole window)."""
    total = weights.sum()
    return weights / total if total > 0 else np.full(len(weights), 1.0 / len(weights))
