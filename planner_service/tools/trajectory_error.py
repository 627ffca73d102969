"""How far an estimated trajectory is from the truth (Sturm et al., "A benchmark for the evaluation of
RGB-D SLAM systems", IROS 2012, in the plane).

- ATE: the RMSE of the positions after the rigid SE(2) motion that best aligns the estimate with
  the truth (Horn / Umeyama, no scale): what is left is the trajectory's shape error, not where
  its frame happens to sit;
- RPE per metre: for every pair of poses about ``segment`` metres apart along the true path, the
  position error of the estimated relative motion, divided by the distance (drift per metre).
"""

from __future__ import annotations

import numpy as np


def align(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (2 x 2) and translation t minimising sum |R e + t - g|^2 over the positions."""
    mu_e, mu_g = estimate.mean(axis=0), truth.mean(axis=0)
    u, _, vt = np.linalg.svd((truth - mu_g).T @ (estimate - mu_e))
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ d @ vt
    return rotation, mu_g - rotation @ mu_e


def ate_rmse(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Positions (N, >=2); RMSE after alignment."""
    e, g = np.asarray(estimate, float)[:, :2], np.asarray(truth, float)[:, :2]
    rotation, t = align(e, g)
    return float(np.sqrt(np.mean(np.sum((e @ rotation.T + t - g) ** 2, axis=1))))


def end_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Distance between the last positions, without alignment (both start at the true start)."""
    return float(np.hypot(*(np.asarray(estimate)[-1, :2] - np.asarray(truth)[-1, :2])))


def rpe_per_metre(estimate: np.ndarray, truth: np.ndarray, segment: float = 1.0) -> float:
    """Poses (N, 3); the mean relative position error per metre over segments of ``segment`` metres."""
    e, g = np.asarray(estimate, float), np.asarray(truth, float)
    along = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(g[:, :2], axis=0).T))))
    ratios = []
    for i in range(len(g)):
        j = int(np.searchsorted(along, along[i] + segment))
        if j >= len(g):
            break
        error = _motion(e[i], e[j]) - _motion(g[i], g[j])
        ratios.append(np.hypot(*error) / (along[j] - along[i]))
    return float(np.mean(ratios)) if ratios else float("nan")


def _motion(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Where b's position is in a's frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def at_times(times: np.ndarray, stamped: np.ndarray) -> np.ndarray:
    """The rows of ``stamped`` (t, ...) last at or before each time (the first row before it)."""
    index = np.searchsorted(stamped[:, 0], times, side="right") - 1
    return stamped[np.clip(index, 0, len(stamped) - 1), 1:]
