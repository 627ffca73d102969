"""Recordings of a drive in MCAP with Foxglove's well-known schemas (and, optionally, live).

Channels: ``/map`` (foxglove.Grid, the occupancy map), ``/plan`` (foxglove.PosesInFrame, every
plan), ``/robot/pose`` (foxglove.PoseInFrame, every pose received), ``/cmd_vel`` (JSON
``{"v", "w"}``, every command sent). Frame ``map``. Open the file in Foxglove.
"""

from __future__ import annotations

import math
import time

import foxglove
import numpy as np
from foxglove import messages as fm
from foxglove.channels import GridChannel, PoseInFrameChannel, PosesInFrameChannel

CMD_SCHEMA = {"type": "object", "title": "cmd_vel",
              "properties": {"v": {"type": "number", "description": "m/s"},
                             "w": {"type": "number", "description": "rad/s"}}}


def _timestamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _pose(x: float, y: float, yaw: float) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=0.0),
                   orientation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


class Recorder:
    def __init__(self, mcap_path: str | None = None, live_port: int | None = None):
        self.context = foxglove.Context()
        self.writer = foxglove.open_mcap(mcap_path, allow_overwrite=True, context=self.context) if mcap_path else None
        self.server = foxglove.start_server(name="planner-controller", port=live_port, context=self.context) \
            if live_port is not None else None
        self.map = GridChannel("/map", context=self.context)
        self.plan = PosesInFrameChannel("/plan", context=self.context)
        self.pose = PoseInFrameChannel("/robot/pose", context=self.context)
        self.cmd = foxglove.Channel("/cmd_vel", schema=CMD_SCHEMA, context=self.context)

    def log_map(self, occupancy_map) -> None:
        ns = time.time_ns()
        # Grid data starts at the origin (the bottom-left cell) and runs along x first.
        data = np.flipud(np.asarray(occupancy_map.occupancy, np.int8)).tobytes()
        x0, y0, _ = occupancy_map.origin
        self.map.log(fm.Grid(timestamp=_timestamp(ns), frame_id="map", pose=_pose(x0, y0, 0.0),
                             column_count=occupancy_map.width,
                             cell_size=fm.Vector2(x=occupancy_map.resolution, y=occupancy_map.resolution),
                             row_stride=occupancy_map.width, cell_stride=1,
                             fields=[fm.PackedElementField(name="occupancy", offset=0,
                                                           type=fm.PackedElementFieldNumericType.Int8)],
                             data=data), log_time=ns)

    def log_plan(self, path: np.ndarray) -> None:
        ns = time.time_ns()
        self.plan.log(fm.PosesInFrame(timestamp=_timestamp(ns), frame_id="map",
                                      poses=[_pose(*p) for p in np.asarray(path, float)]), log_time=ns)

    def log_pose(self, x: float, y: float, yaw: float) -> None:
        ns = time.time_ns()
        self.pose.log(fm.PoseInFrame(timestamp=_timestamp(ns), frame_id="map", pose=_pose(x, y, yaw)), log_time=ns)

    def log_cmd(self, v: float, w: float) -> None:
        self.cmd.log({"v": v, "w": w}, log_time=time.time_ns())

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        if self.server is not None:
            self.server.stop()
