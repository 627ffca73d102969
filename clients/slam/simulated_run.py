"""Drive a route offline and record what the robot sensed: the SLAM bench's and tests' input.

The same parts as ``planner-sim --odom-noise --lidar --record-log`` (the unicycle integrated at
100 Hz, wheel odometry at 50 Hz, scans at 5 Hz from one of :data:`SCANNERS`, the TurtleBot3's
by default), driven by the path tracker along a route of waypoints on the true pose, faster than
real time and deterministic for a seed. The events are the sensor log's lines
(:mod:`clients.sensor_log`), so a run can be written out and replayed like a recorded one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clients.control import PathTracker, TrackerSettings
from clients.geometry import ObstacleGeometry
from clients.lidar import Lidar, LidarSettings
from clients.odometry import OdometryNoise, WheelOdometry
from clients.sim import SimRobot

from .se2 import compose

PHYSICS_RATE, POSE_RATE, CONTROL_RATE = 100, 50, 10


@dataclass(frozen=True)
class Route:
    name: str
    map: str
    waypoints: tuple[tuple[float, float], ...]
    odom_bias: float = 1.0  # the run's systematic odometry error, x the defaults

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(np.array(self.waypoints), axis=0).T).sum())


ROUTES = {
    # the explore demo's query, between the pillars; 5x the default systematic error, so that
    # odometry alone ends about 0.3 m off (the bench reports what it was)
    "explore": Route("explore", "turtlebot3_world",
                     ((-1.5, -1.5), (-0.55, -1.5), (-0.55, -0.55), (0.55, -0.55), (0.55, 0.55), (0.55, 1.5),
                      (1.5, 1.5)), odom_bias=5.0),
    # round the outer ring of pillars, a lap (11.6 m) and a side, 5x the systematic error
    "ring": Route("ring", "turtlebot3_world", ((-1.45, -1.45), (1.45, -1.45), (1.45, 1.45), (-1.45, 1.45),
                                               (-1.45, -1.45), (1.45, -1.45)), odom_bias=5.0),
    # a 43 m loop on the building floor: the corridor east, through the two north-east rooms,
    # the corridor west, through the two south-west rooms, back to the start; twice the default
    # systematic error, so that dead reckoning ends over a metre off
    "building_loop": Route("building_loop", "building", (
        (1.0, 7.5), (12.45, 7.5), (12.45, 12.0), (10.05, 12.0), (10.05, 7.5), (4.95, 7.5), (4.95, 2.0),
        (2.55, 2.0), (2.55, 7.5), (1.0, 7.5)), odom_bias=2.0),
    # a 43 m loop in the warehouse: up one aisle, along a cross aisle, down another aisle, back
    # through the loading area; the aisles look alike all along, the hard case for scan matching
    "warehouse_loop": Route("warehouse_loop", "warehouse", (
        (6.4, 9.0), (6.4, 19.5), (13.6, 19.5), (13.6, 6.5), (6.4, 6.5), (6.4, 12.0)), odom_bias=2.0),
}


@dataclass(frozen=True)
class Scanner:
    """A laser scanner to simulate: the lidar's beams over the full circle, of which the scanner
    reports the ``field_of_view`` degrees centred on the front."""

    lidar: LidarSettings
    field_of_view: float = 360.0  # [deg]
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # its pose on the robot (x forwards, y left, yaw)


SCANNERS = {
    # the TurtleBot3's LDS-01 (360 beams, 0.12-3.5 m; range noise about 1 cm at our ranges)
    "lds": Scanner(LidarSettings(noise=0.01)),
    # a Hokuyo UTM-30LX: 270 degrees at 0.25 degree steps, to 30 m, +-3 cm
    "hokuyo": Scanner(LidarSettings(beams=1440, range_min=0.1, range_max=30.0, noise=0.015), 270.0),
    # an RPLIDAR A1 as its ROS driver publishes it: 720 beams, to 12 m, noisier
    "rplidar": Scanner(LidarSettings(beams=720, range_min=0.15, range_max=12.0, noise=0.02)),
    # a scanner that sees only the front half (the rear blocked by the robot's own mast or a basket)
    "front180": Scanner(LidarSettings(noise=0.01), 180.0),
    # a cheap or heavily thinned scan: 90 beams, one every 4 degrees
    "sparse90": Scanner(LidarSettings(beams=90, noise=0.01)),
}


def field_of_view(scan: dict, degrees: float) -> dict:
    """A full-circle scan (beam 0 straight ahead) as a scanner of ``degrees`` facing forwards
    reports it: the beams from -degrees/2 to +degrees/2, angle_min negative."""
    n = len(scan["ranges"])
    keep = min(n, round(n * degrees / 360.0))
    if keep == n:
        return scan
    behind = keep // 2  # beams right of the front
    ranges = [scan["ranges"][(k - behind) % n] for k in range(keep)]
    angle_min = scan["angle_min"] - behind * scan["angle_increment"]
    return {**scan, "ranges": ranges, "angle_min": angle_min,
            "angle_max": angle_min + (keep - 1) * scan["angle_increment"]}


def densify(waypoints, spacing: float = 0.02, corner: float = 0.3) -> np.ndarray:
    """Poses along the route every ``spacing`` metres, each corner rounded by a quadratic Bezier
    curve from ``corner`` metres before it to ``corner`` metres after it (the tracker cannot turn
    on the spot at a sharp corner)."""
    w = np.array(waypoints, float)
    pieces = [w[:1]]
    for k in range(1, len(w) - 1):
        a, b, c = w[k - 1], w[k], w[k + 1]
        d_in = min(corner, np.hypot(*(b - a)) / 2)
        d_out = min(corner, np.hypot(*(c - b)) / 2)
        p1 = b - (b - a) / np.hypot(*(b - a)) * d_in
        p2 = b + (c - b) / np.hypot(*(c - b)) * d_out
        pieces.append(_line(pieces[-1][-1], p1, spacing))
        s = np.linspace(0, 1, max(2, int(math.ceil((d_in + d_out) / spacing))))[1:, None]
        pieces.append((1 - s) ** 2 * p1 + 2 * s * (1 - s) * b + s ** 2 * p2)
    pieces.append(_line(pieces[-1][-1], w[-1], spacing))
    xy = np.vstack(pieces)
    yaw = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    return np.column_stack((xy, yaw))


def _line(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    n = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
    return a + (b - a) * (np.arange(1, n + 1) / n)[:, None]


def simulate_run(route: Route, occupancy_map, seed: int = 0, odom_bias: float | None = None,
                 scanner: Scanner = SCANNERS["lds"], timeout: float = 600.0) -> list[dict]:
    """The sensor log of one drive along the route (raises if the robot collides or gets stuck)."""
    lidar = scanner.lidar
    path = densify(route.waypoints)
    start = (path[0, 0], path[0, 1], float(path[0, 2]))
    robot = SimRobot(ObstacleGeometry(occupancy_map), *start)
    odometry = WheelOdometry(*start, OdometryNoise(bias=route.odom_bias if odom_bias is None else odom_bias),
                             np.random.default_rng(seed + 1))
    laser = Lidar(occupancy_map.obstacles(), occupancy_map.resolution, occupancy_map.origin[:2], lidar, seed=seed)
    tracker = PathTracker(path, TrackerSettings())
    dt = 1.0 / PHYSICS_RATE
    scan_every = round(PHYSICS_RATE / lidar.rate)
    events: list[dict] = []
    odom = list(start)
    for tick in range(int(timeout * PHYSICS_RATE)):
        t = tick * dt
        if tick % (PHYSICS_RATE // CONTROL_RATE) == 0:
            command = tracker.command(robot.x, robot.y, robot.yaw)
            if command["done"]:
                return events
            robot.command(command["v"], command["w"], t)
        if tick % (PHYSICS_RATE // POSE_RATE) == 0:
            odom = list(odometry.update(robot.x, robot.y, robot.yaw))
            events.append({"t": t, "odom": dict(zip(("x", "y", "yaw"), odom))})
            events.append({"t": t, "truth": {"x": robot.x, "y": robot.y, "yaw": robot.yaw}})
        if tick % scan_every == 0:
            at = compose((robot.x, robot.y, robot.yaw), scanner.mount)
            scan = field_of_view(laser.scan(*at, t), scanner.field_of_view)
            scan["pose"] = odom
            events.append({"t": t, "scan": scan})
        robot.step(dt, t)
        if robot.collided:
            raise RuntimeError(f"route {route.name}: the robot collided at ({robot.x:.2f}, {robot.y:.2f})")
    raise RuntimeError(f"route {route.name}: not driven within {timeout:.0f} s")


def write_log(events: list[dict], path: str | Path) -> None:
    with open(path, "w") as f:
        for event in events:
            f.write(json.dumps(event) + "\n")
