"""A SLAM trajectory scored as the field does: the relations metric of Kuemmerle et al. 2009, "On
measuring the accuracy of SLAM algorithms" (Autonomous Robots 27(4)).

A relations file has lines ``t1 t2 x y z roll pitch yaw``: the true motion from the scan at ``t1``
to the scan at ``t2``, in the frame at ``t1`` (z, roll and pitch are 0 for a planar robot and not
used). For each relation, the estimated motion is the relative pose between the trajectory's
poses at ``t1`` and ``t2`` (the trajectory's times matched exactly, or to the nearest pose within
``tolerance``); its error is the estimate minus the truth, component-wise, the yaw wrapped to
(-pi, pi]. Reported as in the papers: the absolute and squared translational errors (the norm of
the (x, y) error: m and m^2) and rotational errors (deg and deg^2), each as mean +- standard
deviation (of the population: numpy's ``std``), and how many relations could be scored.

The estimate is taken between the trajectory's own poses (a replay's: the robot's, base_footprint
or CARMEN's odometry point); with ``scanner_mount`` it is taken between the scanner's poses
instead (the trajectory composed with the mount). On FR079, whose laser sits 4 cm behind the
odometry point, the robot's poses fit the relations better than the laser's: on the relations
with the largest turns, where the two differ most (0.08 m at half a turn), odometry alone is off
by 0.086 m at the odometry point and 0.124 m at the laser.
The translational error's norm is the same whether the difference is taken component-wise or in
the true motion's frame; the yaw error is the same either way.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .se2 import between, compose, wrap

TOLERANCE = 0.005  # [s]: a relation's time matches the nearest trajectory pose this close


@dataclass(frozen=True)
class Relation:
    t1: float
    t2: float
    x: float
    y: float
    yaw: float


@dataclass
class RelationScore:
    """The errors of the relations that could be scored (rows dx, dy, dyaw) and how many there were."""

    errors: np.ndarray  # (n, 3): estimate minus truth, yaw wrapped
    relations: int  # in the file
    unmatched: list[Relation]  # with no trajectory pose within the tolerance at t1 or t2
    tolerance: float
    frame: str  # "trajectory" (its own poses) or "scanner at X Y YAW"

    @property
    def scored(self) -> int:
        return len(self.errors)

    def as_dict(self) -> dict:
        d = {"relations": self.relations, "scored": self.scored, "timestamp_tolerance_s": self.tolerance,
             "frame": self.frame}
        if self.scored:
            translation = np.hypot(self.errors[:, 0], self.errors[:, 1])
            rotation = np.degrees(np.abs(self.errors[:, 2]))
            for key, values, digits in (("translation_m", translation, 4), ("translation_sq_m2", translation ** 2, 5),
                                        ("rotation_deg", rotation, 3), ("rotation_sq_deg2", rotation ** 2, 3)):
                d[key] = {"mean": round(float(values.mean()), digits), "sd": round(float(values.std()), digits),
                          "max": round(float(values.max()), digits)}
        if self.unmatched:
            d["unmatched_first"] = [[r.t1, r.t2] for r in self.unmatched[:5]]
        return d


def read_relations(path: str | Path) -> list[Relation]:
    """The relations of a file of ``t1 t2 x y z roll pitch yaw`` lines ('#' comments and blank lines
    skipped); ValueError naming the first bad line."""
    relations = []
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the relations ({getattr(e, 'strerror', None) or e})") from None
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        try:
            values = [float(w) for w in words]
        except ValueError:
            values = []
        if len(values) != 8 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path}:{number}: a relation is 8 numbers, t1 t2 x y z roll pitch yaw "
                             f"(got {line.strip()[:80]!r})")
        relations.append(Relation(values[0], values[1], values[2], values[3], values[7]))
    if not relations:
        raise ValueError(f"{path}: no relations in it")
    return relations


def read_trajectory(path: str | Path) -> list[tuple[float, float, float, float]]:
    """(t, x, y, yaw) of each line ``{"t", "x", "y", "yaw"}`` of a replay's trajectory.jsonl."""
    poses = []
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the trajectory ({getattr(e, 'strerror', None) or e})") from None
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            p = json.loads(line)
            pose = (float(p["t"]), float(p["x"]), float(p["y"]), float(p["yaw"]))
        except (ValueError, TypeError, KeyError):
            raise ValueError(f'{path}:{number}: a trajectory line is {{"t", "x", "y", "yaw"}} '
                             f"(got {line.strip()[:80]!r})") from None
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f"{path}:{number}: a pose that is not finite")
        poses.append(pose)
    if not poses:
        raise ValueError(f"{path}: no poses in it")
    return poses


def evaluate(trajectory, relations: list[Relation], tolerance: float = TOLERANCE,
             scanner_mount=None) -> RelationScore:
    """The relations' errors for a trajectory of (t, x, y, yaw) (the robot's poses; composed with
    ``scanner_mount`` first when given)."""
    poses = np.array(sorted(trajectory), float).reshape(-1, 4)
    if scanner_mount is not None:
        poses[:, 1:] = [compose(p, scanner_mount) for p in poses[:, 1:]]
    times = poses[:, 0]

    def at(t: float) -> np.ndarray | None:
        i = int(np.searchsorted(times, t))
        near = [j for j in (i - 1, i) if 0 <= j < len(times)]
        if not near:
            return None
        j = min(near, key=lambda j: abs(times[j] - t))
        return poses[j, 1:] if abs(times[j] - t) <= tolerance else None

    errors, unmatched = [], []
    for r in relations:
        a, b = at(r.t1), at(r.t2)
        if a is None or b is None:
            unmatched.append(r)
            continue
        estimate = between(a, b)
        errors.append((estimate[0] - r.x, estimate[1] - r.y, wrap(estimate[2] - r.yaw)))
    frame = "trajectory" if scanner_mount is None else "scanner at " + " ".join(f"{v:g}" for v in scanner_mount)
    return RelationScore(np.array(errors, float).reshape(-1, 3), len(relations), unmatched, tolerance, frame)


def score_lines(score: dict) -> list[str]:
    """The figures in the papers' form, one line each."""
    frame = "the trajectory's poses" if score["frame"] == "trajectory" else f"the {score['frame']}"
    lines = [f"relations        {score['scored']} of {score['relations']} scored ({frame}, times matched within "
             f"{score['timestamp_tolerance_s'] * 1e3:g} ms)"]
    if score["scored"]:
        t, t2, r, r2 = (score[k] for k in ("translation_m", "translation_sq_m2", "rotation_deg", "rotation_sq_deg2"))
        lines += [f"  translational  {t['mean']:.3f} +- {t['sd']:.3f} m (squared {t2['mean']:.4f} +- {t2['sd']:.4f} "
                  f"m^2; max {t['max']:.3f} m)",
                  f"  rotational     {r['mean']:.2f} +- {r['sd']:.2f} deg (squared {r2['mean']:.2f} +- {r2['sd']:.2f} "
                  f"deg^2; max {r['max']:.2f} deg)"]
    return lines
