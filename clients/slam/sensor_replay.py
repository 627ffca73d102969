"""``planner-slam replay LOG --out DIR``: run the SLAM node offline over a recorded sensor log.

LOG may be a CARMEN log, a rosbag2 bag or JSON lines: :mod:`.logs` reads each as the events below.
Each line of a JSON-lines LOG is ``{"t": seconds, "odom": {"x", "y", "yaw"}}``, ``{"t": seconds, "scan": {...}}``
(LaserScan fields as ``planner-sim --lidar`` publishes them: any beam count, angle range and
``range_max``) or ``{"t": seconds, "truth": {"x", "y", "yaw"}}`` (ignored, except for scoring with
``--truth``); ``planner-sim --record-log`` writes such logs. A line that is not one of these is
skipped with a warning naming it (``LOG:LINE: why``), and the replay goes on.

Writes ``DIR/trajectory.jsonl`` (one ``{"t", "x", "y", "yaw"}`` per scan used: the optimised
estimate at that time), ``DIR/map.yaml`` + ``DIR/map.pgm`` (map_server format, built from the
keyframes at their optimised poses) and ``DIR/summary.json``, and prints the summary: keyframes,
loop closures, time per scan. With ``--truth``, the trajectory is scored against the truth lines
(ATE after SE(2) alignment, RPE per metre, dead reckoning's beside it); with ``--truth-map``,
the map against a true map (:mod:`planner_service.tools.map_agreement`).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner_service.tools.trajectory_error import ate_rmse, end_error, rpe_per_metre

from .graph_slam import GraphSlam, SlamSettings, pose_or_none

MAX_WARNINGS = 10


def read_log(path: str | Path, warn=lambda line: print(line, file=sys.stderr)) -> Iterator[dict]:
    """The log's events in file order; bad lines are skipped with a warning naming them."""
    bad = 0
    with open(path) as f:
        for number, text in enumerate(f, 1):
            if not text.strip():
                continue
            try:
                event = parse_event(text)
            except ValueError as e:
                bad += 1
                if bad <= MAX_WARNINGS:
                    warn(f"{path}:{number}: skipped: {e}")
                continue
            yield event
    if bad > MAX_WARNINGS:
        warn(f"{path}: {bad} bad lines skipped in all")


def parse_event(text: str) -> dict:
    try:
        event = json.loads(text)
    except ValueError as e:
        raise ValueError(f"not JSON ({e})") from None
    if not isinstance(event, dict):
        raise ValueError("not a JSON object")
    kinds = [k for k in ("odom", "scan", "truth") if k in event]
    if len(kinds) != 1:
        raise ValueError('needs exactly one of "odom", "scan", "truth"')
    t = event.get("t")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        raise ValueError(f'"t" must be a finite number of seconds (got {t!r})')
    if not isinstance(event[kinds[0]], dict):
        raise ValueError(f'"{kinds[0]}" must be a JSON object')
    return event


@dataclass
class Replay:
    slam: GraphSlam
    truth: list[np.ndarray | None] = field(default_factory=list)  # (x, y, yaw) at each scan used
    odometry: list[np.ndarray | None] = field(default_factory=list)  # (x, y, yaw) at each scan used


def replay(events: Iterable[dict], settings: SlamSettings | None = None, log=lambda line: None,
           progress=None) -> Replay:
    """Feed the events to a fresh GraphSlam in order; the truth and odometry at each scan it used."""
    result = Replay(GraphSlam(settings or SlamSettings(), log=log))
    truth = odom = None
    for event in events:
        t = float(event["t"])
        if "truth" in event:
            truth = pose_or_none(event["truth"])
        elif "odom" in event:
            if result.slam.add_odometry(t, event["odom"]):
                odom = pose_or_none(event["odom"])
        elif result.slam.add_scan(t, event["scan"]) is not None:
            result.truth.append(truth)
            result.odometry.append(pose_or_none(event["scan"]["pose"]) if "pose" in event["scan"] else odom)
            if progress is not None:
                progress(len(result.odometry))
    return result


def score(run: Replay) -> dict:
    """ATE, RPE and end error of the SLAM estimate and of odometry alone, against the truth."""
    if not run.truth or any(t is None for t in run.truth):
        raise ValueError("the log has no truth lines before its scans")
    truth = np.array(run.truth)
    estimate = np.array([p[1:] for p in run.slam.trajectory()])
    odometry = np.array(run.odometry)
    return {"slam": _errors(estimate, truth), "odometry": _errors(odometry, truth),
            "path_length_m": round(float(np.hypot(*np.diff(truth[:, :2], axis=0).T).sum()), 2)}


def _errors(estimate: np.ndarray, truth: np.ndarray) -> dict:
    return {"ate_rmse_m": round(ate_rmse(estimate, truth), 4), "rpe_per_m": round(rpe_per_metre(estimate, truth), 4),
            "end_error_m": round(end_error(estimate, truth), 4)}


def write_outputs(run: Replay, out: str | Path) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_trajectory(run.slam, out / "trajectory.jsonl")
    if run.slam.keyframes:
        run.slam.build_map(run.slam.map_spec()).save(out, "map")
    return run.slam.summary()


def write_trajectory(slam: GraphSlam, path: str | Path) -> None:
    """One ``{"t", "x", "y", "yaw"}`` line per scan, at the optimised keyframe poses."""
    with open(path, "w") as f:
        for t, x, y, yaw in slam.trajectory():
            f.write(json.dumps({"t": t, "x": round(x, 5), "y": round(y, 5), "yaw": round(yaw, 6)}) + "\n")
