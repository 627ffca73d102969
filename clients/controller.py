"""``planner-controller``: drive a robot to a goal over zenoh, with a plan from the service.

It reads ``robot/<id>/pose`` (or ``slam_pose``, see ``--pose-topic``), asks ``planner/plan`` for a
path from where the robot is (``--control path``, the default) and sends ``robot/<id>/cmd_vel`` at
10 Hz until the robot is within the goal tolerance. ``--control field`` needs no plan: a potential
field on the map's obstacles. It replans when the robot strays from the path or the map is
replaced (a new upload). It rides through outages: on a stale pose it holds the robot still and
waits up to ``--outage-grace``, then checks its path and drives on; a plan it needs while no
planning instance answers is retried with backoff within the grace. Exit 0 at the goal, 1 when the
drive fails (collision, timeout, no plan, the pose or the service gone for longer than the grace,
no robot) with a one-line reason, 2 for a bad setting.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from planner_service.planning.catalog import resolve_map
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import (
    DEFAULT_GOAL_TOLERANCE,
    DEFAULT_MOTION,
    DEFAULT_PLANNER,
    DEFAULT_TIME_LIMIT,
    DEFAULT_TURNING_RADIUS,
    MOTIONS,
    PREVIOUS_PATH_DECIMALS,
)
from planner_service.ros2.flags import add_ros2_flags, wire_from_args
from planner_service.ros2.wire import Wire
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import SessionSettings
from planner_service.service.zenoh_flags import add_session_flags, renamed_flags, session_settings
from planner_service.tools.program import EXIT_FAILED, EXIT_OK, run_program
from planner_service.tools.request_flags import add_clearance_flag, add_planner_flag, clearance_fields

from . import clock
from .back_out import BACK_OUT, BACK_OUT_SPEED, MAX_BACK_OUTS, Trail
from .control import CuspTracker, FieldController, FieldSettings, TrackerSettings
from .geometry import ObstacleGeometry
from .latest_pose import LatestPose
from .sim import BURGER_RADIUS, BURGER_SPEED, BURGER_TURN_RATE

CONTROL_RATE = 10.0
POSE_STALE = 1.0
# A plan that fails because no planning instance answers (or all are busy) is tried again after
# these waits, doubling, while the outage grace lasts.
RETRY_FIRST, RETRY_MAX = 0.25, 2.0
# How far short of a blocked stretch the robot stops when no new plan gets round it [m]: the
# validation already counts the robot's disc; this is for localisation error and braking.
STOP_SHORT = 0.10
# A robot held there has time: each replan that fails doubles the next one's time limit, up to this
# [s] (a planner that found nothing in its time may in more; the service's diagnosis says so).
HELD_TIME_LIMIT = 4.0
NO_ROOM_AFTER = 3  # failed replans in a row (no_solution) before a held robot backs out for room
RETRIED = {ErrorCode.UNAVAILABLE, ErrorCode.TIMEOUT, ErrorCode.BUSY}
CONTROLS = ("path", "field")
POSE_TOPICS = ("pose", "slam_pose")


class PoseFeed(LatestPose):
    """The robot's newest pose, as the simulator (or a real robot) publishes it."""

    def __init__(self, session, robot_id: str, on_pose=None, topic: str = "pose"):
        super().__init__(on_pose)
        self.sub = session.declare_subscriber(f"robot/{robot_id}/{topic}", self._on_pose)

    def _on_pose(self, sample) -> None:
        try:
            pose = json.loads(sample.payload.to_bytes())
            float(pose["x"]), float(pose["y"]), float(pose["yaw"])
        except (ValueError, KeyError, TypeError):
            return
        self.store(pose)

    def close(self) -> None:
        self.sub.undeclare()


@dataclass
class DriveResult:
    reached: bool
    reason: str
    plans: list[np.ndarray] = field(default_factory=list)
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, x, y, speed
    plan_time: float = 0.0
    path_length: float = 0.0
    drive_time: float = 0.0
    max_cross_track: float = 0.0
    min_clearance: float = math.inf
    replans: int = 0
    collision: tuple[float, float] | None = None
    outages: int = 0  # times the pose went quiet and came back
    outage_time: float = 0.0  # seconds the robot was held still, waiting for the pose or the service
    held_commands: int = 0  # commands the stale-pose guard turned to zero (the pose aged while a tick worked)
    planning_error: PlanningError | None = None  # why the first plan failed, when it did

    def summary(self) -> dict:
        return {"reached": self.reached, "reason": self.reason, "plan_time": round(self.plan_time, 4),
                "path_length": round(self.path_length, 4), "drive_time": round(self.drive_time, 3),
                "max_cross_track": round(self.max_cross_track, 4),
                "min_clearance": round(self.min_clearance, 4) if math.isfinite(self.min_clearance) else None,
                "replans": self.replans, "outages": self.outages, "outage_time": round(self.outage_time, 3),
                "held_commands": self.held_commands}

    def write_json(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump({"summary": self.summary(), "plans": [plan.tolist() for plan in self.plans],
                       "trajectory": [list(p) for p in self.trajectory]}, f)


@dataclass(frozen=True)
class ControllerSettings:
    """What ``planner-controller`` drives with, built from its flags in ``main``."""

    map: str  # the map's name on the service
    goal: tuple[float, ...] | None = None  # (x, y) or (x, y, yaw); None: goals come from /goal_pose
    robot: str = "robot1"
    prefix: str = "planner"
    control: str = "path"  # "path": follow a plan from the service; "field": a potential field, no plan
    local_map: str | None = None  # the robot's own copy of the map (a name or a YAML path); None: --map's
    maps_dir: str | None = None
    # what each plan request asks for
    planner: str = DEFAULT_PLANNER
    motion: str = DEFAULT_MOTION
    turning_radius: float = DEFAULT_TURNING_RADIUS
    time_limit: float = DEFAULT_TIME_LIMIT
    seed: int | None = None  # a replan adds its count
    unknown_is_free: bool = False
    map_timeout: float = 30.0  # how long to wait for the map to appear on the service
    # the robot and how it is driven
    radius: float = BURGER_RADIUS
    safety_margin: float = 0.03  # added to the radius when planning
    clearance: float | None = None  # each plan's clearance.preferred [m] (None: the service's default)
    clearance_weight: float | None = None  # and its clearance.weight [1/m] (0: the shortest path)
    goal_tolerance: float = DEFAULT_GOAL_TOLERANCE
    replan_distance: float = 0.15  # replan when this far off the path
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    timeout: float = 120.0
    pose_timeout: float = 10.0  # for the first pose
    outage_grace: float = 15.0  # how long the pose, or a needed service, may be gone before the drive fails
    pose_topic: str = "pose"  # robot/<id>/pose, or slam_pose (planner-slam's estimate)
    # outputs
    plot: str | None = None
    log: str | None = None
    record: str | None = None
    foxglove: int | None = None
    # ROS 2
    wire: Wire | None = None
    stamped_cmd_vel: bool = False
    goals: int | None = None  # with ROS 2: stop after this many goals
    navigate: bool = False  # with ROS 2: goals from Nav2's actions (ros2_navigator.py)
    ros_planner: bool = False  # with ROS 2: plans from /compute_path_to_pose (ros2_planner.py)

    def __post_init__(self):
        if self.control not in CONTROLS:
            raise ValueError(f"control must be one of {', '.join(CONTROLS)} (got {self.control!r})")
        if self.goal is None and self.wire is None:
            raise ValueError("a goal is needed (or ROS 2, to take goals from /goal_pose)")
        if self.ros_planner and (self.wire is None or self.control != "path"):
            raise ValueError("--ros-planner plans through Nav2's /compute_path_to_pose: it needs --ros2 and path "
                             "control")
        if self.navigate and (self.wire is None or self.goal is not None):
            raise ValueError("--navigate takes its goals from Nav2's actions: it needs --ros2 and no --goal")
        if self.goal is not None and len(self.goal) not in (2, 3):
            raise ValueError("the goal takes X Y or X Y YAW")
        if self.pose_topic not in POSE_TOPICS:
            raise ValueError(f"pose_topic must be one of {', '.join(POSE_TOPICS)}")

    def plan_request(self) -> dict:
        """The fields of each plan request (PROTOCOL.md) but map, start and goal."""
        return {"planner": self.planner, "motion": self.motion, "turning_radius": self.turning_radius,
                "robot_radius": self.radius + self.safety_margin, "time_limit": self.time_limit,
                "goal_tolerance": self.goal_tolerance * 0.5, "waypoint_spacing": 0.02,
                "unknown_is_free": self.unknown_is_free,
                **clearance_fields(self.clearance, self.clearance_weight)}


class Controller:
    def __init__(self, session, settings: ControllerSettings, occupancy_map, client: PlannerClient | None):
        self.settings = settings
        # The robot's own copy of the world, if it has one (not when exploring a map being built).
        self.geometry = ObstacleGeometry(occupancy_map) if occupancy_map is not None else None
        self.client = client
        self.recorder = None
        if settings.record or settings.foxglove is not None:
            from .recording import Recorder

            self.recorder = Recorder(settings.record, settings.foxglove)
            if occupancy_map is not None:
                self.recorder.log_map(occupancy_map)
        on_pose = self._record_pose if self.recorder else None
        self.ros = None
        if settings.wire is not None:
            from .ros2_controller import RosRobot

            self.ros = self.poses = RosRobot(session, settings.wire, settings.stamped_cmd_vel, on_pose)
        else:
            self.poses = PoseFeed(session, settings.robot, on_pose=on_pose, topic=settings.pose_topic)
        self.cmd = session.declare_publisher(f"robot/{settings.robot}/cmd_vel")
        self.map_changed = threading.Event()
        self.events = session.declare_subscriber(f"{settings.prefix}/events/maps/{settings.map}",
                                                 lambda _sample: self.map_changed.set())
        self.log = open(settings.log, "w") if settings.log else None  # noqa: SIM115 - closed in close()
        self.goal = tuple(settings.goal) if settings.goal else None
        self._replan_after = 0.0  # a failed replan is not tried again before this
        self._start_afresh()
        self.held_commands = 0
        self.given_path: np.ndarray | None = None  # a path to follow as it is (FollowPath): no plan, no replan
        self.on_tick: Callable[[dict, dict, float, DriveResult], None] | None = None  # (pose, command, t, result)

    def _record_pose(self, pose: dict) -> None:
        self.recorder.log_pose(pose["x"], pose["y"], pose["yaw"])

    def close(self) -> None:
        self.send(0.0, 0.0)
        self.poses.close()  # before the recorder: no pose is logged into a closed file
        self.events.undeclare()
        self.cmd.undeclare()
        if self.recorder:
            self.recorder.close()
        if self.log:
            self.log.close()

    def send(self, v: float, w: float) -> tuple[float, float, float]:
        """Command the robot; what was sent and the pose's age when it was. While the pose is stale
        only zero goes out, whatever is asked: a tick that began on a fresh pose may end on a stale
        one (a query held up by the outage), and ``held_commands`` counts those."""
        age = self.poses.get()[1]
        if (v or w) and age > POSE_STALE:
            self.held_commands += 1
            v = w = 0.0
        if self.ros is not None and self.ros.stop_reason and self.ros.hold_still:
            v = w = 0.0  # canceled: a tick that began before the cancel must not move the robot after it
        if self.ros is not None:
            self.ros.send(v, w)
        else:
            self.cmd.put(json.dumps({"v": v, "w": w}))
        if self.recorder:
            self.recorder.log_cmd(v, w)
        return v, w, age

    # ---------------------------------------------------------------- planning

    def plan_from(self, pose: dict, result: DriveResult, hold: bool = False,
                  previous: np.ndarray | None = None, changes: dict | None = None) -> CuspTracker:
        """A plan from ``pose`` to the goal. A map not on the service yet (a mapper builds it) is
        waited for up to ``map_timeout``; with ``hold``, no planning instance (or a busy one) is
        retried with backoff for up to ``outage_grace``, the robot held still meanwhile. ``changes``:
        fields asked differently from the settings' request (a held robot's, ``_held_request``)."""
        st = self.settings
        request = {**st.plan_request(), **(changes or {})}
        if st.seed is not None:
            request["seed"] = st.seed + result.replans
        if previous is not None and len(previous):  # where still valid, the service starts from it
            request["previous_path"] = np.round(previous, PREVIOUS_PATH_DECIMALS).tolist()
        start = (pose["x"], pose["y"], pose["yaw"])
        now = clock.monotonic()
        map_end, service_end, backoff = now + st.map_timeout, now + st.outage_grace, RETRY_FIRST
        while True:
            try:
                reply = self.client.plan(st.map, start, self.goal, **request)
                break
            except PlannerError as e:
                now = clock.monotonic()
                if e.code == ErrorCode.UNKNOWN_MAP and clock.wait(self.map_changed, map_end - now):
                    self.map_changed.clear()
                    continue
                if not hold or e.code not in RETRIED or now + backoff > service_end:
                    raise
                print(f"  waiting for the planning service ({e.code.value}): retrying in {backoff:.2f} s, "
                      f"{service_end - now:.0f} s of the outage grace left", file=sys.stderr, flush=True)
                t0 = clock.monotonic()
                self.hold_still(backoff)
                result.outage_time += clock.monotonic() - t0
                backoff = min(2 * backoff, RETRY_MAX)
        result.plans.append(reply.path)
        result.plan_time += reply.planning_time
        if len(result.plans) == 1:
            result.path_length = reply.length
        if self.recorder:
            self.recorder.log_plan(reply.path)
        if self.ros is not None:
            self.ros.publish_plan(reply.path)
        direction = reply.waypoints.direction if reply.waypoints is not None else None
        return CuspTracker(reply.path, st.tracker, direction)

    # ---------------------------------------------------------------- driving

    def drive(self) -> DriveResult:
        st = self.settings
        result = DriveResult(False, "")
        pose = self.poses.wait_first(st.pose_timeout)
        if pose is None:
            result.reason = f"no pose from robot {st.robot!r} within {st.pose_timeout:g} s"
            return result
        tracker = None
        self._start_afresh()  # a navigator's next drive
        obstacles = self.ros if self.ros is not None else self.geometry  # with ROS 2, what /scan shows
        field = FieldController(obstacles, self.goal[:2], FieldSettings(
            epsilon=st.tracker.epsilon, max_speed=st.tracker.max_speed, max_turn_rate=st.tracker.max_turn_rate),
            st.radius) if obstacles is not None else None
        if self.given_path is not None:
            tracker = CuspTracker(self.given_path, st.tracker, None)
        elif st.control == "path":
            try:
                tracker = self.plan_from(pose, result, hold=True)
            except PlannerError as e:
                result.reason = f"no plan: {e.code.value}: {e.message}"
                result.planning_error = e
                return result
        t0 = clock.monotonic()
        next_tick, last_progress = t0, t0
        quiet_since = None  # while the pose is stale: when it went quiet
        service_seen = bool(self.client and self.client.instances())
        while True:
            interrupted = self.ros.interrupted() if self.ros is not None else None
            if interrupted:  # first, so that no wait below (a stale pose, a check) delays it
                if self.ros.hold_still:
                    self.send(0.0, 0.0)
                result.reason = interrupted
                break
            pose, age = self.poses.get()
            now = clock.monotonic()
            elapsed = now - t0
            if age > POSE_STALE:  # never move on a stale pose: hold still, wait out the grace
                self.send(0.0, 0.0)
                quiet_since = quiet_since or now - age
                if age > st.outage_grace:
                    result.reason = (f"no pose from robot {st.robot!r} for {age:.1f} s, longer than the "
                                     f"{st.outage_grace:g} s outage grace: stopped")
                    result.outage_time += now - quiet_since
                    break
                if now - last_progress >= 1.0:
                    last_progress = now
                    print(f"  {elapsed:5.1f} s  waiting for the pose of {st.robot!r}: none for {age:.1f} s, "
                          f"giving up after {st.outage_grace:g} s", file=sys.stderr, flush=True)
                next_tick = self._tick(next_tick)
                continue
            if quiet_since is not None:  # the pose is back: check the path before driving on
                gap = now - quiet_since
                result.outages += 1
                result.outage_time += gap
                quiet_since = None
                print(f"  the pose is back after {gap:.1f} s: checking the path", file=sys.stderr, flush=True)
                if tracker is not None:
                    self.map_changed.set()  # against the service's newest map, when it answers
                    if not self._clear_on_own_map(tracker):
                        why = "the path is no longer clear on the robot's map"
                        tracker = self._replan(pose, result, why, tracker) or tracker
            if self.client is not None:  # the service back after being gone: it may have a newer map
                seen = bool(self.client.instances())
                if seen and not service_seen:
                    self.map_changed.set()
                service_seen = seen
            x, y, theta = pose["x"], pose["y"], pose["yaw"]
            if self.geometry is not None:
                clearance = self.geometry.clearance(x, y, up_to=st.radius + 1.0) - st.radius
                result.min_clearance = min(result.min_clearance, clearance)
            result.trajectory.append((elapsed, x, y, abs(pose.get("v", 0.0))))
            if pose.get("collided"):
                result.collision = (x, y)
                result.reason = f"the robot collided at ({x:.2f}, {y:.2f})"
                break
            if elapsed > st.timeout:
                held = ", held short of a blocked stretch" if tracker is not None and (
                    tracker.stopped_short or tracker is self._backing_out) else ""
                result.reason = (f"timed out after {st.timeout:g} s{held}, {math.dist((x, y), self.goal[:2]):.2f} m "
                                 "from the goal")
                break
            if self._on_a_plan(tracker) and self.map_changed.is_set() and self._service_answers():
                self.map_changed.clear()
                tracker = self._check_the_rest(pose, result, tracker)
            command = self._command(tracker, field, x, y, theta)
            if command.get("held") and now >= self._replan_after:  # stopped short: is there a way round now?
                tracker = self._replan(pose, result, "the path ahead is blocked", tracker,
                                       changes=self._held_request()) or self._back_out(tracker)
                command = self._command(tracker, field, x, y, theta)
            result.max_cross_track = max(result.max_cross_track, command["cross_track"])
            if tracker is not None and command["cross_track"] > st.replan_distance and now >= self._replan_after:
                tracker = self._replan(pose, result, f"{command['cross_track']:.2f} m off the path", tracker) or tracker
                command = self._command(tracker, field, x, y, theta)
            if command["done"]:
                self.send(0.0, 0.0)
                result.drive_time = elapsed
                error = math.dist((x, y), self.goal[:2])
                result.reached = error <= st.goal_tolerance
                result.reason = (f"reached the goal ({error:.3f} m from it) in {elapsed:.1f} s" if result.reached
                                 else f"stopped {error:.2f} m from the goal, outside its tolerance")
                break
            if self._on_a_plan(tracker) and not command.get("held"):
                # where it drove on a plan: the way a back-out may retrace (at the pose's own time: a
                # pose can reach a loaded controller late, and the next one early)
                self.trail.add(x, y, theta, pose.get("t", now))
            sent = self.send(command["v"], command["w"])
            self._log_step(elapsed, x, y, theta, command, sent)
            if self.on_tick is not None:
                self.on_tick(pose, command, elapsed, result)
            if now - last_progress >= 1.0:
                last_progress = now
                print(f"  {elapsed:5.1f} s  left {command['left']:5.2f} m  v {command['v']:5.2f} m/s  "
                      f"cross-track {command['cross_track']:.3f} m", file=sys.stderr, flush=True)
            next_tick = self._tick(next_tick)
        result.drive_time = result.drive_time or (clock.monotonic() - t0)
        result.held_commands = self.held_commands
        return result

    def _start_afresh(self) -> None:
        """What a drive knows of its failed replans and back-outs: nothing yet."""
        self._replan_error: ErrorCode | None = None  # why the last replan failed
        self._failed_replans = 0  # in a row
        self.trail = Trail(self.settings.tracker.max_speed)  # where it drove on a plan: what it backs out along
        self._backing_out: CuspTracker | None = None  # the back-out being driven, or ended, with no plan since
        self._back_outs = 0  # in a row, with no plan since

    def _on_a_plan(self, tracker: CuspTracker | None) -> bool:
        """Whether the robot drives a plan (not the field, not a back-out)."""
        return tracker is not None and tracker is not self._backing_out

    def _command(self, tracker: CuspTracker | None, field, x: float, y: float, theta: float) -> dict:
        """The tracker's command (the field's, without one); at the end of a back-out, held: the
        robot waits there for a plan, it has not arrived anywhere."""
        if tracker is None:
            return field.command(x, y, theta)
        command = tracker.command(x, y, theta)
        if command["done"] and tracker is self._backing_out:
            command.update(done=False, held=True)
        return command

    @staticmethod
    def _tick(next_tick: float) -> float:
        """Sleep to the next control period (a period, not synchronisation); its start."""
        next_tick += 1.0 / CONTROL_RATE
        clock.sleep(next_tick - clock.monotonic())
        return next_tick

    def hold_still(self, seconds: float, stop: Callable[[], object] | None = None) -> bool:
        """Zero velocity at the control rate for ``seconds`` (waiting for the service, or a
        navigator's recovery); False as soon as ``stop()`` is true."""
        end, next_tick = clock.monotonic() + seconds, clock.monotonic()
        while clock.monotonic() < end:
            if stop is not None and stop():
                return False
            self.send(0.0, 0.0)
            next_tick = self._tick(next_tick)
        return stop is None or not stop()

    def _service_answers(self) -> bool:
        return self.client is not None and bool(self.client.instances())

    def _clear_on_own_map(self, tracker: CuspTracker) -> bool:
        """Is the rest of the path clear on the robot's own copy of the map (if it has one)?"""
        if self.geometry is None:
            return True
        rest = tracker.rest()
        radius = self.settings.radius
        return all(self.geometry.clearance(x, y, up_to=radius + 0.01) > radius for x, y in rest[:, :2])

    def _check_the_rest(self, pose: dict, result: DriveResult, tracker: CuspTracker) -> CuspTracker:
        """The rest of the path against the service's newest map: kept while clear (driven on in
        full if it had been stopped short); replanned where blocked; and when no new plan comes,
        driven only up to STOP_SHORT before the first blocked stretch (a replan is tried again
        there), never into it; backed out instead when the map puts the robot on an obstacle."""
        st = self.settings
        rest = tracker.rest()
        try:
            check = self.client.validate(st.map, rest, st.radius, st.unknown_is_free)
        except PlannerError as e:
            if e.code in RETRIED:
                self.map_changed.set()  # not answered: asked again at a later tick
                return tracker
            print(f"  the path could not be checked ({e.code.value}): holding here", file=sys.stderr, flush=True)
            tracker.stop_short(0, 0.0)
            return tracker
        if check.valid:
            if tracker.stopped_short:
                print("  the path is clear again: driving on", file=sys.stderr, flush=True)
                tracker.drive_on()
            return tracker
        blocked = check.first_invalid or 0  # none said: from where the robot is
        ahead = float(np.hypot(*np.diff(rest[:max(blocked, 1)], axis=0).T).sum())  # to the last clear waypoint
        if ahead - STOP_SHORT < st.tracker.max_speed * (st.time_limit + POSE_STALE):
            self.send(0.0, 0.0)  # the replan takes up to its time limit: not meanwhile into the blocked stretch
        replanned = self._replan(pose, result, "the new map blocks the path", tracker)
        if replanned is not None:
            return replanned
        tracker.stop_short(blocked, STOP_SHORT)
        backing_out = self._back_out(tracker)
        if backing_out is tracker:
            print(f"  stopping {STOP_SHORT:g} m short of the blocked stretch", file=sys.stderr, flush=True)
        return backing_out

    def _replan(self, pose: dict, result: DriveResult, why: str, tracker: CuspTracker,
                changes: dict | None = None) -> CuspTracker | None:
        """A new plan from where the robot is, sending the rest of the current path as its
        previous path, or None (the caller decides what the robot does then): a failed replan is
        tried again after RETRY_MAX, not at every tick. A given path (FollowPath) is never replanned."""
        if self.given_path is not None:
            return None
        result.replans += 1
        asked = ", ".join(f"time limit {v:g} s" if k == "time_limit" else f"{k} {v}"
                          for k, v in (changes or {}).items())
        print(f"  replanning: {why}{f' ({asked})' if asked else ''}", file=sys.stderr, flush=True)
        previous = tracker.rest_poses() if tracker is not self._backing_out else None  # not the way back
        try:
            replanned = self.plan_from(pose, result, previous=previous, changes=changes)
        except PlannerError as e:
            self._replan_after = clock.monotonic() + RETRY_MAX
            self._replan_error = e.code
            self._failed_replans += 1
            print(f"  replanning failed ({e.code.value}: {e.message})", file=sys.stderr, flush=True)
            return None
        self._replan_error, self._backing_out, self._back_outs, self._failed_replans = None, None, 0, 0
        return replanned

    def _held_request(self) -> dict:
        """What a held robot's replan asks differently after failed ones: more time (twice the
        last, up to HELD_TIME_LIMIT)."""
        st = self.settings
        if not self._failed_replans:
            return {}
        return {"time_limit": min(st.time_limit * 2.0 ** self._failed_replans, max(st.time_limit, HELD_TIME_LIMIT))}

    def _back_out(self, tracker: CuspTracker) -> CuspTracker:
        """A path back along the robot's own trail (back_out.py), at most MAX_BACK_OUTS in a row,
        when the map puts the robot's disc on an obstacle (the replan failed ``start_invalid``) or
        when NO_ROOM_AFTER replans in a row found no way from where it stands (a car-like robot
        stopped close to an obstacle may have no room to turn); otherwise ``tracker``, held."""
        on_an_obstacle = self._replan_error == ErrorCode.START_INVALID
        no_room = self._replan_error == ErrorCode.NO_SOLUTION and self._failed_replans >= NO_ROOM_AFTER
        if not (on_an_obstacle or no_room) or self._back_outs >= MAX_BACK_OUTS:
            return tracker
        path = self.trail.take_back(BACK_OUT)
        if path is None:
            return tracker
        self._back_outs += 1
        why = "the map puts it on an obstacle" if on_an_obstacle else \
            f"no plan from here in {self._failed_replans} tries"
        print(f"  backing out {BACK_OUT:g} m along the way the robot came ({why})", file=sys.stderr, flush=True)
        slow = replace(self.settings.tracker, max_speed=min(BACK_OUT_SPEED, self.settings.tracker.max_speed))
        self._backing_out = CuspTracker(path, slow)
        return self._backing_out

    def _log_step(self, t, x, y, theta, command, sent: tuple[float, float, float]) -> None:
        """One line per tick; ``pose_age`` is the pose's age when the command went out."""
        if self.log:
            self.log.write(json.dumps({"t": round(t, 3), "x": x, "y": y, "yaw": theta, "v": sent[0],
                                       "w": sent[1], "cross_track": command["cross_track"],
                                       "left": command["left"], "mode": self.settings.control,
                                       "pose_age": round(sent[2], 3)}) + "\n")


def plot_drive(path_png: str, occupancy_map, result: DriveResult, start, goal, radius: float, title: str) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from planner_service.tools.plot import draw_pose, new_axes

    points = [(p[1], p[2]) for p in result.trajectory] + [tuple(goal[:2]), tuple(start[:2])]
    points += [tuple(p) for plan in result.plans for p in plan[:, :2]]
    xs, ys = zip(*points)
    margin = 0.4
    view = (min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin)
    fig, ax = new_axes(occupancy_map, view)
    aspect = (view[3] - view[1]) / (view[2] - view[0])
    fig.set_size_inches(8.0, min(9.0, max(3.6, 7.0 * aspect + 1.6)))  # the picture's shape follows the drive's
    for i, plan in enumerate(result.plans):
        ax.plot(plan[:, 0], plan[:, 1], "--", color="tab:orange", lw=1.2, alpha=0.95, zorder=5,
                label="plan" if i == 0 else None)
    if len(result.trajectory) > 1:
        traj = np.array([(p[1], p[2]) for p in result.trajectory])
        speed = np.array([p[3] for p in result.trajectory])
        lines = LineCollection(np.stack([traj[:-1], traj[1:]], axis=1), cmap="viridis", linewidths=2.5)
        lines.set_array(speed[1:])
        ax.add_collection(lines)
        fig.colorbar(lines, ax=ax, fraction=0.035, pad=0.02, label="speed [m/s]")
    draw_pose(ax, start[0], start[1], start[2], "tab:green", "start", radius)
    draw_pose(ax, goal[0], goal[1], goal[2] if len(goal) > 2 else None, "tab:red", "goal", radius)
    if result.collision:
        ax.plot(*result.collision, "x", color="red", ms=14, mew=3, label="collision")
    s = result.summary()
    figures = [f"min clearance {s['min_clearance']:.3f} m" if s["min_clearance"] is not None else ""]
    if result.plans:
        figures.insert(0, f"max cross-track {s['max_cross_track']:.3f} m")
    ax.set_title(f"{title}\n{result.reason}\n{', '.join(f for f in figures if f)}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="planner-controller", description=__doc__.split("\n")[0])
    p.add_argument("--robot", default="robot1")
    p.add_argument("--map", required=True, help="the map's name on the service")
    p.add_argument("--local-map", help="the robot's own copy of the map, a name in --maps or a YAML path "
                                       "(default: --map; field control and clearance figures need it)")
    p.add_argument("--maps", help="folder of map YAML files to read the map from (default: bundled)")
    p.add_argument("--unknown-is-free", action="store_true", help="plan through unknown cells (exploring)")
    p.add_argument("--map-timeout", type=float, default=30.0,
                   help="how long to wait for the map to appear on the service (when a mapper builds it)")
    p.add_argument("--goal", nargs="+", type=float, metavar="X Y [YAW]",
                   help="the goal (required without --ros2; with it, goals also come from /goal_pose)")
    add_planner_flag(p)
    p.add_argument("--motion", default=DEFAULT_MOTION, choices=MOTIONS)
    p.add_argument("--turning-radius", type=float, default=DEFAULT_TURNING_RADIUS)
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT, help="planning time [s]")
    p.add_argument("--seed", type=int)
    p.add_argument("--control", default="path", choices=CONTROLS,
                   help="path: follow a plan from the service (the default); field: a potential field on the "
                        "map's obstacles (or what /scan shows, with --ros2), no plan")
    p.add_argument("--epsilon", type=float, default=0.05, help="distance of the controlled point [m]")
    p.add_argument("--max-speed", type=float, default=BURGER_SPEED)
    p.add_argument("--max-turn-rate", type=float, default=BURGER_TURN_RATE)
    p.add_argument("--radius", type=float, default=BURGER_RADIUS, help="robot radius [m]")
    p.add_argument("--safety-margin", type=float, default=0.03, help="added to the radius when planning [m]")
    add_clearance_flag(p)
    p.add_argument("--goal-tolerance", type=float, default=DEFAULT_GOAL_TOLERANCE)
    p.add_argument("--replan-distance", type=float, default=0.15, help="replan when this far off the path [m]")
    p.add_argument("--timeout", type=float, default=120.0)
    p.add_argument("--pose-timeout", type=float, default=10.0, help="how long to wait for the first pose [s]")
    p.add_argument("--outage-grace", type=float, default=15.0,
                   help="how long the pose (or, when a plan is needed, the planning service) may be gone before "
                        "the drive fails [s]; meanwhile the robot is held still (default: %(default)g)")
    p.add_argument("--pose-topic", default="pose", choices=POSE_TOPICS,
                   help="drive on robot/<id>/pose (the simulator's truth, or a robot's localisation) or on "
                        "robot/<id>/slam_pose (planner-slam's estimate)")
    p.add_argument("--plot", metavar="FILE.png")
    p.add_argument("--log", metavar="FILE.jsonl")
    p.add_argument("--result", metavar="FILE.json",
                   help="write the summary, the plans and the driven trajectory as JSON when done")
    p.add_argument("--record", metavar="FILE.mcap")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="also serve the recording live on ws://127.0.0.1:PORT")
    add_ros2_flags(p)
    p.add_argument("--stamped-cmd-vel", action="store_true", help="with --ros2: send TwistStamped on /cmd_vel")
    p.add_argument("--goals", type=int, help="with --ros2: stop after driving this many goals (default: serve "
                                            "goals until stopped)")
    p.add_argument("--ros-planner", action="store_true",
                   help="with --ros2: plan through Nav2's /compute_path_to_pose and check paths with /is_path_valid "
                        "(our service's ROS face or Nav2's planner server), not through the JSON keys")
    p.add_argument("--navigate", action="store_true",
                   help="with --ros2: serve Nav2's actions /navigate_to_pose and /follow_path (goals come from "
                        "them, not from /goal_pose)")
    p.add_argument("--prefix", default="planner")
    add_session_flags(p, "client", modes=("peer", "client"), listen=False)
    return p


def settings_from_args(args: argparse.Namespace) -> ControllerSettings:
    tracker = TrackerSettings(epsilon=args.epsilon, max_speed=args.max_speed, max_turn_rate=args.max_turn_rate)
    return ControllerSettings(
        map=args.map, goal=tuple(args.goal) if args.goal else None, robot=args.robot, prefix=args.prefix,
        control=args.control, local_map=args.local_map, maps_dir=args.maps, planner=args.planner, motion=args.motion,
        turning_radius=args.turning_radius, time_limit=args.time_limit, seed=args.seed,
        unknown_is_free=args.unknown_is_free, map_timeout=args.map_timeout, radius=args.radius,
        safety_margin=args.safety_margin, clearance=args.clearance,
        clearance_weight=args.clearance_weight, goal_tolerance=args.goal_tolerance,
        replan_distance=args.replan_distance,
        tracker=tracker, timeout=args.timeout, pose_timeout=args.pose_timeout, outage_grace=args.outage_grace,
        pose_topic=args.pose_topic,
        plot=args.plot, log=args.log, record=args.record, foxglove=args.foxglove, wire=wire_from_args(args),
        stamped_cmd_vel=args.stamped_cmd_vel, goals=args.goals, navigate=args.navigate,
        ros_planner=args.ros_planner)


def run(settings: ControllerSettings, session_settings: SessionSettings) -> DriveResult:
    try:
        occupancy_map = resolve_map(settings.local_map or settings.map, settings.maps_dir)
    except PlanningError:
        if settings.control == "field" or settings.local_map:
            raise
        occupancy_map = None  # the map exists only on the service (being built by a mapper)
    session = session_settings.open(timestamping=settings.navigate)  # an action's status is transient local
    client = PlannerClient(session=session, prefix=settings.prefix, timeout=settings.time_limit + 15.0) \
        if settings.control == "path" and not settings.ros_planner else None
    controller = Controller(session, settings, occupancy_map, client)
    if settings.ros_planner:
        from .ros2_planner import RosPlanner

        client = controller.client = RosPlanner(controller.ros.node, settings.time_limit + 15.0)
    try:
        if client is not None:
            try:  # learn the instances (plans are shared among them); none yet is waited out when planning
                client.wait_for_service(timeout=min(settings.pose_timeout, 2.0))
            except PlannerError:
                pass
        start = controller.poses.wait_first(settings.pose_timeout)
        if settings.navigate:
            return serve_navigation(controller)
        if controller.ros is not None and controller.goal is None:
            return drive_ros_goals(controller)
        result = controller.drive()
        if settings.plot and start is not None and occupancy_map is not None:
            plot_drive(settings.plot, occupancy_map, result, (start["x"], start["y"], start["yaw"]), settings.goal,
                       settings.radius, f"{settings.control} control, {settings.robot} on {occupancy_map.name}")
        return result
    finally:
        controller.close()
        if client is not None:
            client.close()
        session.close()


def drive_ros_goals(controller: Controller) -> DriveResult:
    """Drive to each goal from /goal_pose (a new one replaces the running one), until --goals are done."""
    wanted = controller.settings.goals
    result = DriveResult(False, "no goal arrived on /goal_pose")
    driven = 0
    print("planner-controller: waiting for a goal on /goal_pose", file=sys.stderr, flush=True)
    while wanted is None or driven < wanted:
        goal = controller.ros.wait_goal(timeout=1.0)
        if goal is None:
            continue
        while goal is not None:  # a goal that arrives mid-drive is driven next
            controller.goal = goal
            controller.ros.new_goal.clear()
            print(f"planner-controller: driving to {goal}", file=sys.stderr, flush=True)
            result = controller.drive()
            goal = controller.ros.goal if controller.ros.new_goal.is_set() else None
        driven += 1
        print(f"planner-controller: {result.reason}", file=sys.stderr, flush=True)
    return result


def serve_navigation(controller: Controller) -> DriveResult:
    """Serve Nav2's /navigate_to_pose and /follow_path until --goals have ended (ros2_navigator.py)."""
    from .ros2_navigator import Navigator

    navigator = Navigator(controller)
    print("planner-controller: serving /navigate_to_pose and /follow_path", file=sys.stderr, flush=True)
    try:
        navigator.serve(controller.settings.goals)
    finally:
        navigator.close()
    last = navigator.last_result
    if last is None:
        return DriveResult(False, "no goal came")
    return last


def old_spellings(argv: list[str]) -> list[str]:
    """This release still takes ``--mode path|field`` (now ``--control``) and ``--zenoh-mode``
    (now ``--mode``), with a warning."""
    out = []
    for i, arg in enumerate(argv):
        if arg in CONTROLS and i > 0 and argv[i - 1] == "--mode":
            out[-1] = "--control"
            print("planner-controller: --mode path|field is deprecated and will go in the next release: use "
                  "--control path|field (--mode is now the zenoh mode, as in every program)", file=sys.stderr)
        elif arg in (f"--mode={c}" for c in CONTROLS):
            arg = arg.replace("--mode", "--control")
        out.append(arg)
    return renamed_flags(out, "planner-controller")


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(old_spellings(sys.argv[1:] if argv is None else argv))
    run_program("planner-controller", lambda: drive_from_flags(args))


def drive_from_flags(args: argparse.Namespace) -> int:
    clock.speed()  # a bad PLANNER_SIM_SPEED is reported before anything starts
    settings = settings_from_args(args)
    result = run(settings, session_settings(args))
    if args.result:
        result.write_json(args.result)
    print(("planner-controller: " if not result.reached else "") + result.reason)
    print(json.dumps(result.summary()))
    return EXIT_OK if result.reached else EXIT_FAILED


if __name__ == "__main__":
    main()
