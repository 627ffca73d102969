"""``planner-sim``: a simulated differential-drive robot on a map, over zenoh (PROTOCOL.md).

A unicycle integrated exactly (along circular arcs) at ``--rate`` Hz, 100 by default. It takes
``{"v", "w"}`` on ``robot/<id>/cmd_vel``, clipped to its limits (a TurtleBot3 Burger's by default:
0.22 m/s, 2.84 rad/s), and publishes ``{"x", "y", "yaw", "v", "w", "t", "collided"}`` on
``robot/<id>/pose`` at ``--pose-rate`` Hz (50 by default); with ``--lidar``, laser scans on
``robot/<id>/scan`` (see :mod:`clients.lidar`). A command older than 0.5 s stops it, so a
dead controller never leaves it driving. When its disc would touch an obstacle cell (or leave the
map) it stays where it was, stops for good and reports ``collided``.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
from dataclasses import dataclass

import numpy as np

from planner_service.ros2.flags import add_ros2_flags, wire_from_args
from planner_service.service.zenoh_flags import add_session_flags, session_settings
from planner_service.tools.program import run_program

from . import clock
from .geometry import ObstacleGeometry

BURGER_SPEED, BURGER_TURN_RATE = 0.22, 2.84
BURGER_RADIUS = 0.105 / 2
STALE_COMMAND = 0.5


def integrate(x: float, y: float, yaw: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion for constant (v, w) over dt: along an arc, or a line when w = 0."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    new_yaw = yaw + w * dt
    r = v / w
    return x + r * (math.sin(new_yaw) - math.sin(yaw)), y - r * (math.cos(new_yaw) - math.cos(yaw)), \
        math.remainder(new_yaw, 2 * math.pi)


@dataclass
class Limits:
    max_speed: float = BURGER_SPEED
    max_turn_rate: float = BURGER_TURN_RATE


class SimRobot:
    """The robot's state and physics, without any transport (so it is tested on its own)."""

    def __init__(self, geometry: ObstacleGeometry, x: float, y: float, yaw: float, radius: float = BURGER_RADIUS,
                 limits: Limits | None = None, noise: float = 0.0, seed: int | None = None):
        self.geometry = geometry
        self.x, self.y, self.yaw = x, y, math.remainder(yaw, 2 * math.pi)
        self.radius = radius
        self.limits = limits or Limits()
        self.v = self.w = 0.0
        self.command_time = -math.inf
        self.collided = self.touches(x, y)
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.lock = threading.Lock()

    def touches(self, x: float, y: float) -> bool:
        return self.geometry.clearance(x, y, up_to=self.radius + 0.01) <= self.radius

    def command(self, v: float, w: float, now: float) -> None:
        if not (math.isfinite(v) and math.isfinite(w)):
            return
        with self.lock:
            self.v = max(-self.limits.max_speed, min(self.limits.max_speed, v))
            self.w = max(-self.limits.max_turn_rate, min(self.limits.max_turn_rate, w))
            self.command_time = now

    def step(self, dt: float, now: float) -> None:
        with self.lock:
            if self.collided or now - self.command_time > STALE_COMMAND:
                self.v = self.w = 0.0
            if self.v == 0.0 and self.w == 0.0:
                return
            x, y, yaw = integrate(self.x, self.y, self.yaw, self.v, self.w, dt)
            if self.touches(x, y):
                self.collided = True
                self.v = self.w = 0.0
                return
            self.x, self.y, self.yaw = x, y, yaw

    def pose(self, now: float) -> dict:
        with self.lock:
            x, y, yaw = self.x, self.y, self.yaw
            if self.noise > 0:
                x += float(self.rng.normal(0, self.noise))
                y += float(self.rng.normal(0, self.noise))
                yaw += float(self.rng.normal(0, self.noise))
            return {"x": x, "y": y, "yaw": math.remainder(yaw, 2 * math.pi), "v": self.v, "w": self.w, "t": now,
                    "collided": self.collided}


class SimNode:
    """The robot on zenoh: commands in, poses out, physics at a fixed rate in real time."""

    def __init__(self, session, robot: SimRobot, robot_id: str, rate: float = 100.0, pose_rate: float = 50.0,
                 lidar=None, odometry=None):
        """``odometry``: a WheelOdometry; its pose goes out on ``robot/<id>/odom`` and with each
        scan (the true pose stays on ``robot/<id>/pose``, for scoring)."""
        self.odometry = odometry
        self.odom = session.declare_publisher(f"robot/{robot_id}/odom") if odometry else None
        self.odom_pose: list[float] | None = None
        self.robot = robot
        self.rate = rate
        self.pose_every = max(1, round(rate / pose_rate))
        self.lidar = lidar
        self.scan_every = max(1, round(rate / lidar.settings.rate)) if lidar else 0
        self.scans = session.declare_publisher(f"robot/{robot_id}/scan") if lidar else None
        self.t0 = clock.monotonic()
        self.stop_event = threading.Event()
        self.publisher = session.declare_publisher(f"robot/{robot_id}/pose")
        self.subscriber = session.declare_subscriber(f"robot/{robot_id}/cmd_vel", self._on_cmd)
        self.faces: list = []  # more outputs of each pose and scan (the ROS 2 face, the log)
        self.thread: threading.Thread | None = None

    def now(self) -> float:
        return clock.monotonic() - self.t0

    def _on_cmd(self, sample) -> None:
        try:
            cmd = json.loads(sample.payload.to_bytes())
            self.robot.command(float(cmd["v"]), float(cmd["w"]), self.now())
        except (ValueError, KeyError, TypeError):
            pass  # a malformed command is ignored; the robot stops when commands go stale

    def run(self) -> None:
        dt = 1.0 / self.rate
        tick = 0
        next_time = clock.monotonic()
        last = self.now()
        while not self.stop_event.is_set():
            now = self.now()
            self.robot.step(now - last, now)  # the actual elapsed time: exact for constant commands
            last = now
            if tick % self.pose_every == 0:
                pose = self.robot.pose(now)
                self.publisher.put(json.dumps(pose))
                odom = self._odometry(pose) if self.odometry else pose
                for face in self.faces:
                    face.on_pose(odom)
            if self.lidar and tick % self.scan_every == 0:
                with self.robot.lock:
                    x, y, yaw = self.robot.x, self.robot.y, self.robot.yaw
                scan = self.lidar.scan(x, y, yaw, now)
                if self.odom_pose is not None:  # the scan carries what the robot believes, not the truth
                    scan["pose"] = self.odom_pose
                self.scans.put(json.dumps(scan))
                for face in self.faces:
                    face.on_scan(scan)
            tick += 1
            next_time += dt
            clock.wait(self.stop_event, next_time - clock.monotonic())

    def _odometry(self, pose: dict) -> dict:
        with self.robot.lock:  # from the true pose, not the noisy one --noise publishes
            x, y, yaw = self.odometry.update(self.robot.x, self.robot.y, self.robot.yaw)
        self.odom_pose = [x, y, yaw]
        odom = {"x": x, "y": y, "yaw": yaw, "v": pose["v"], "w": pose["w"], "t": pose["t"]}
        self.odom.put(json.dumps(odom))
        return odom

    def start(self) -> None:
        self.thread = threading.Thread(target=self.run, name="sim", daemon=True)
        self.thread.start()

    def close(self) -> None:
        """Stop the physics thread, then leave zenoh (never while the thread still publishes)."""
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(2.0)
        self.subscriber.undeclare()
        if self.odom is not None:
            self.odom.undeclare()
        self.publisher.undeclare()
        if self.scans is not None:
            self.scans.undeclare()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-sim", description=__doc__.split("\n")[0])
    p.add_argument("--map", required=True, help="map name (in --maps) or path of a map YAML file")
    p.add_argument("--maps", help="folder of map YAML files (default: the bundled maps)")
    p.add_argument("--robot", default="robot1", help="robot id (keys robot/<id>/...)")
    p.add_argument("--pose", nargs=3, type=float, required=True, metavar=("X", "Y", "YAW"))
    p.add_argument("--radius", type=float, default=BURGER_RADIUS)
    p.add_argument("--max-speed", type=float, default=BURGER_SPEED)
    p.add_argument("--max-turn-rate", type=float, default=BURGER_TURN_RATE)
    p.add_argument("--rate", type=float, default=100.0, help="physics rate [Hz] (>= 100)")
    p.add_argument("--pose-rate", type=float, default=50.0, help="pose publication rate [Hz] (>= 20)")
    p.add_argument("--noise", type=float, default=0.0, help="std-dev of Gaussian pose noise [m, rad]")
    p.add_argument("--seed", type=int)
    p.add_argument("--lidar", action="store_true", help="publish laser scans on robot/<id>/scan")
    p.add_argument("--odom-noise", action="store_true",
                   help="publish wheel odometry with a real base's errors on robot/<id>/odom, and give each scan "
                        "the odometry pose instead of the truth (see clients/odometry.py for the model)")
    p.add_argument("--odom-bias", type=float, default=1.0,
                   help="with --odom-noise: scale the systematic errors (wheel radius, wheelbase)")
    p.add_argument("--record-log", metavar="FILE.jsonl",
                   help="write odometry, scans and the true pose as JSON lines (the SLAM replay's input)")
    p.add_argument("--lidar-beams", type=int, default=360)
    p.add_argument("--lidar-range", nargs=2, type=float, default=(0.12, 3.5), metavar=("MIN", "MAX"))
    p.add_argument("--lidar-rate", type=float, default=5.0, help="scans per second")
    p.add_argument("--lidar-noise", type=float, default=0.0, help="std-dev of range noise [m]")
    add_ros2_flags(p)
    p.add_argument("--stamped-cmd-vel", action="store_true", help="with --ros2: /cmd_vel is TwistStamped")
    add_session_flags(p, "client", modes=("peer", "client"))
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    run_program("planner-sim", lambda: run(args))


def run(args: argparse.Namespace) -> int:
    """Start the robot, publish until SIGINT / SIGTERM, stop."""
    from planner_service.planning.catalog import resolve_map
    from planner_service.service.daemon import StopSignals

    clock.speed()  # a bad PLANNER_SIM_SPEED is reported before anything starts
    signals = StopSignals()
    if args.rate < 100 or args.pose_rate < 20:
        raise ValueError("--rate must be >= 100 Hz and --pose-rate >= 20 Hz")
    occupancy_map = resolve_map(args.map, args.maps)
    robot = SimRobot(ObstacleGeometry(occupancy_map), *args.pose, radius=args.radius,
                     limits=Limits(args.max_speed, args.max_turn_rate), noise=args.noise, seed=args.seed)
    if robot.collided:
        raise ValueError(f"the start pose {tuple(args.pose)} touches an obstacle of {occupancy_map.name}")
    lidar = None
    if args.lidar:
        from .lidar import Lidar, LidarSettings

        lidar = Lidar(occupancy_map.obstacles(), occupancy_map.resolution, occupancy_map.origin[:2],
                      LidarSettings(args.lidar_beams, args.lidar_range[0], args.lidar_range[1], args.lidar_rate,
                                    args.lidar_noise), seed=args.seed)
    wire = wire_from_args(args)
    session = session_settings(args).open()
    odometry = None
    if args.odom_noise:
        from .odometry import OdometryNoise, WheelOdometry

        odometry = WheelOdometry(*args.pose, OdometryNoise(bias=args.odom_bias),
                                 np.random.default_rng(None if args.seed is None else args.seed + 1))
    node = SimNode(session, robot, args.robot, args.rate, args.pose_rate, lidar, odometry)
    if args.record_log:
        from .sensor_log import SensorLog

        node.faces.append(SensorLog(args.record_log, robot))
    if wire is not None:
        from .ros2_sim import SimRosFace

        node.faces.append(SimRosFace(session, wire, robot, node.now, args.stamped_cmd_vel, lidar is not None))
    node.start()
    print(f"planner-sim ready: robot {args.robot!r} on {occupancy_map.name} at {tuple(args.pose)}", flush=True)
    try:
        signals.wait()
    finally:
        node.close()
        for face in node.faces:
            face.close()
        session.close()
    return 0


if __name__ == "__main__":
    main()
