"""``planner-sim --record-log FILE``: what the robot sensed, as JSON lines a replay can read.

One line per event, in time order (``t`` in seconds of the simulator's clock):
``{"t", "odom": {"x", "y", "yaw"}}`` at each pose update (the odometry pose: the truth when
``--odom-noise`` is off), ``{"t", "truth": {"x", "y", "yaw"}}`` beside it (for scoring only), and
``{"t", "scan": {...}}`` with the scan exactly as ``robot/<id>/scan`` carries it.
"""

from __future__ import annotations

import json
import threading


class SensorLog:
    def __init__(self, path: str, robot):
        self.robot = robot
        self.file = open(path, "w")
        self.lock = threading.Lock()

    def _write(self, line: dict) -> None:
        with self.lock:
            if not self.file.closed:
                self.file.write(json.dumps(line) + "\n")

    def on_pose(self, odom: dict) -> None:
        with self.robot.lock:
            truth = {"x": self.robot.x, "y": self.robot.y, "yaw": self.robot.yaw}
        t = odom["t"]
        self._write({"t": t, "odom": {"x": odom["x"], "y": odom["y"], "yaw": odom["yaw"]}})
        self._write({"t": t, "truth": truth})

    def on_scan(self, scan: dict) -> None:
        self._write({"t": scan["time"], "scan": scan})

    def close(self) -> None:
        with self.lock:
            self.file.close()
