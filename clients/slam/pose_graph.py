"""An SE(2) pose graph: keyframe poses joined by relative-pose measurements, optimised by least squares.

Each edge ``(i, j, z, information)`` says "pose j seen from pose i is z"; its error is
``log(z^-1 (x_i^-1 x_j))`` whitened by the square root of its information matrix. The first pose
is held fixed (the map frame is where the robot started). ``optimize`` is Levenberg-Marquardt on
the sparse analytic Jacobian, each step solved by scipy's sparse LU, with a Huber kernel on each
edge's Mahalanobis norm applied by reweighting (as GTSAM's robust noise models do), so a wrong
loop closure that slipped through pulls linearly, not quadratically. ``optimize_gtsam`` solves the
same graph with GTSAM's Levenberg-Marquardt (``BetweenFactorPose2`` with the same Huber kernel)
when gtsam is installed: ``planner-service bench --slam --solvers`` measures both on the bench's
graphs (the README has the numbers; scipy's is the default, and gtsam is not a dependency).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

HUBER = 2.0  # whitened residual (in sigmas) where the loss turns linear
ANCHOR = 1e3  # weight that holds the first pose


@dataclass
class Edge:
    i: int
    j: int
    z: np.ndarray  # j in i's frame
    sqrt_information: np.ndarray  # 3 x 3 upper triangular, sqrt_information.T @ sqrt_information = information
    kind: str  # "odometry", "match" or "loop"


def sqrt_information(covariance: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(np.linalg.inv(covariance)).T


class PoseGraph:
    def __init__(self):
        self.poses: list[np.ndarray] = []
        self.edges: list[Edge] = []

    def add_pose(self, pose) -> int:
        self.poses.append(np.asarray(pose, float).copy())
        return len(self.poses) - 1

    def add_edge(self, i: int, j: int, z, covariance: np.ndarray, kind: str) -> None:
        self.edges.append(Edge(i, j, np.asarray(z, float), sqrt_information(covariance), kind))

    def chi2(self, kind: str | None = None) -> np.ndarray:
        """Each edge's squared Mahalanobis residual at the current poses (of one ``kind``, or all):
        what a consistency test compares with a chi-square bound."""
        if not self.edges:
            return np.zeros(0)
        i, j, z, s = self._arrays()
        whitened = self._residuals(np.concatenate(self.poses), i, j, z, s)[:-3].reshape(-1, 3)
        chi2 = (whitened ** 2).sum(axis=1)
        return chi2 if kind is None else chi2[[e.kind == kind for e in self.edges]]

    def snapshot(self) -> tuple[int, list[np.ndarray]]:
        return len(self.edges), [p.copy() for p in self.poses]

    def restore(self, snapshot: tuple[int, list[np.ndarray]]) -> None:
        """Back to a snapshot: the edges added since dropped, the poses as they were."""
        edges, poses = snapshot
        del self.edges[edges:]
        self.poses[:len(poses)] = [p.copy() for p in poses]

    @property
    def loop_count(self) -> int:
        return sum(e.kind == "loop" for e in self.edges)

    def _arrays(self):
        i = np.array([e.i for e in self.edges])
        j = np.array([e.j for e in self.edges])
        z = np.array([e.z for e in self.edges])
        s = np.array([e.sqrt_information for e in self.edges])
        return i, j, z, s

    def _residuals(self, flat: np.ndarray, i, j, z, s) -> np.ndarray:
        x = flat.reshape(-1, 3)
        xi, xj = x[i], x[j]
        ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
        cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
        dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
        lx, ly = ci * dx + si * dy - z[:, 0], -si * dx + ci * dy - z[:, 1]  # Ri^T (tj - ti) - tz
        e = np.column_stack((cz * lx + sz * ly, -sz * lx + cz * ly,
                             np.remainder(xj[:, 2] - xi[:, 2] - z[:, 2] + np.pi, 2 * np.pi) - np.pi))
        return np.concatenate((np.einsum("kab,kb->ka", s, e).ravel(), ANCHOR * (x[0] - self.poses[0])))

    def _jacobian(self, flat: np.ndarray, i, j, z, s) -> sparse.csr_matrix:
        x = flat.reshape(-1, 3)
        xi, xj = x[i], x[j]
        n = len(i)
        dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
        # rotation part Rz^T Ri^T = R(-(yaw_i + yaw_z)); its derivative in yaw_i applied to (tj - ti)
        c, s_ = np.cos(xi[:, 2] + z[:, 2]), np.sin(xi[:, 2] + z[:, 2])
        jj = np.zeros((n, 3, 3))
        jj[:, 0, 0], jj[:, 0, 1], jj[:, 1, 0], jj[:, 1, 1], jj[:, 2, 2] = c, s_, -s_, c, 1.0
        ji = -jj.copy()
        ji[:, 0, 2] = -s_ * dx + c * dy
        ji[:, 1, 2] = -c * dx - s_ * dy
        blocks = (np.einsum("kab,kbc->kac", s, ji), np.einsum("kab,kbc->kac", s, jj))
        rows = (3 * np.arange(n))[:, None, None] + np.arange(3)[None, :, None] + np.zeros((1, 1, 3), int)
        data, r_all, c_all = [], [], []
        for block, node in zip(blocks, (i, j)):
            cols = (3 * node)[:, None, None] + np.zeros((1, 3, 1), int) + np.arange(3)[None, None, :]
            data.append(block.ravel()), r_all.append(rows.ravel()), c_all.append(cols.ravel())
        data.append(np.full(3, ANCHOR)), r_all.append(3 * n + np.arange(3)), c_all.append(np.arange(3))
        return sparse.csr_matrix((np.concatenate(data), (np.concatenate(r_all), np.concatenate(c_all))),
                                 shape=(3 * n + 3, 3 * len(self.poses)))

    def optimize(self, max_iterations: int = 30) -> int:
        """Optimise the poses in place (Levenberg-Marquardt on scipy's sparse LU); the iterations taken."""
        if not self.edges:
            return 0
        i, j, z, s = self._arrays()
        x = np.concatenate(self.poses)
        damping = 1e-6
        cost = None
        for iteration in range(1, max_iterations + 1):  # noqa: B007 - the count is returned
            r = self._residuals(x, i, j, z, s)
            weights = _huber_weights(r[:-3].reshape(-1, 3))
            cost = _robust_cost(r) if cost is None else cost
            jac = self._jacobian(x, i, j, z, s)
            w = sparse.diags(np.concatenate((np.repeat(weights, 3), np.ones(3))))
            h = (jac.T @ w @ jac).tocsc()
            g = jac.T @ (w @ r)
            while True:
                step = spsolve(h + damping * sparse.diags(h.diagonal()), -g)
                trial = x + step
                trial_cost = _robust_cost(self._residuals(trial, i, j, z, s))
                if trial_cost <= cost or damping > 1e6:
                    break
                damping *= 10
            x, damping = trial, max(damping / 10, 1e-9)
            done = cost - trial_cost < 1e-9 * max(cost, 1e-12) or np.abs(step).max() < 1e-7
            cost = trial_cost
            if done:
                break
        self._store(x.reshape(-1, 3))
        return iteration

    def optimize_gtsam(self, max_iterations: int = 50) -> int:
        """The same optimisation with GTSAM (``pip install gtsam``); the number of iterations."""
        import gtsam

        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        for k, pose in enumerate(self.poses):
            values.insert(k, gtsam.Pose2(*pose))
        graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(*self.poses[0]), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)))
        huber = gtsam.noiseModel.mEstimator.Huber.Create(HUBER)
        for edge in self.edges:
            # gtsam's Pose2 tangent is (x, y, theta) like ours; its R is our sqrt_information
            noise = gtsam.noiseModel.Gaussian.SqrtInformation(edge.sqrt_information)
            noise = gtsam.noiseModel.Robust.Create(huber, noise)
            graph.add(gtsam.BetweenFactorPose2(edge.i, edge.j, gtsam.Pose2(*edge.z), noise))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(max_iterations)
        optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        result = optimizer.optimize()
        self._store(np.array([[result.atPose2(k).x(), result.atPose2(k).y(), result.atPose2(k).theta()]
                              for k in range(len(self.poses))]))
        return int(optimizer.iterations())

    def _store(self, x: np.ndarray) -> None:
        for k in range(len(self.poses)):
            self.poses[k] = np.array([x[k, 0], x[k, 1], math.remainder(x[k, 2], 2 * math.pi)])


def _huber_weights(whitened: np.ndarray) -> np.ndarray:
    """Iteratively reweighted least squares weights of a Huber kernel on each edge's Mahalanobis norm."""
    norm = np.sqrt((whitened ** 2).sum(axis=1))
    return np.where(norm <= HUBER, 1.0, HUBER / np.maximum(norm, 1e-12))


def _robust_cost(residuals: np.ndarray) -> float:
    """The Huber cost of the edges' whitened residuals, plus the anchor's squared one."""
    e = residuals[:-3].reshape(-1, 3)
    norm = np.sqrt((e ** 2).sum(axis=1))
    huber = np.where(norm <= HUBER, 0.5 * norm ** 2, HUBER * (norm - 0.5 * HUBER))
    return float(huber.sum() + 0.5 * (residuals[-3:] ** 2).sum())
