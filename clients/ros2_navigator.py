"""The controller as Nav2's navigator and controller server (``planner-controller --ros2 ...
--navigate``): the actions ``/navigate_to_pose`` (RViz's "Nav2 Goal": plan to the pose and drive
there) and ``/follow_path`` (drive a path planned elsewhere, as Nav2's controller server does).

One drive at a time, on this module's drive thread. A new goal of either action preempts the
running one (which is aborted, as Nav2's simple action server does); a cancel stops the robot:
zero goes out on ``/cmd_vel`` at once and the drive loop ends at its next control period.
Feedback goes out at most ``FEEDBACK_RATE`` times a second.

Error codes follow Nav2's behaviour tree: a navigation that fails to plan carries the planner's
code (ComputePathToPose's 2xx), one that fails while driving the controller's (FollowPath's 1xx).
A plan that fails for a reason the world or the map can change (no path yet, a start or goal
not clear yet, the map not loaded yet, no service) is tried again, as Nav2's default tree retries
its navigation after a recovery: up to ``RECOVERIES`` times, the robot held still for
``RECOVERY_WAIT`` before each, and each counted in the feedback's ``number_of_recoveries``.
"""

from __future__ import annotations

import logging
import math
import queue
import threading

import numpy as np

from planner_service.protocol.errors import ErrorCode
from planner_service.ros2.actions import ActionServer, Goal
from planner_service.ros2.messages import T, planar_pose, pose_stamped, yaw_of
from planner_service.ros2.nav2_codes import FOLLOW_PATH, TO_POSE_CODES, nav2_code

from . import clock

log = logging.getLogger("clients.navigator")

NAVIGATE, FOLLOW = "nav2_msgs/action/NavigateToPose", "nav2_msgs/action/FollowPath"
FEEDBACK_RATE = 5.0  # [Hz]
GOAL_FRAMES = ("map", "")
NAVIGATE_TF_ERROR = 9002  # NavigateToPose's TF_ERROR (bt_navigator)
PREEMPTED = "preempted by a newer goal"
RECOVERIES = 6  # Nav2's navigate_to_pose_w_replanning_and_recovery.xml: RecoveryNode number_of_retries="6"
RECOVERY_WAIT = 1.0  # [s] held still before planning again (Nav2's tree clears its costmaps, spins, waits)
RECOVERABLE = {ErrorCode.NO_SOLUTION, ErrorCode.START_INVALID, ErrorCode.GOAL_INVALID, ErrorCode.UNKNOWN_MAP,
               ErrorCode.BUSY, ErrorCode.TIMEOUT, ErrorCode.UNAVAILABLE, ErrorCode.INTERNAL}


def duration(seconds: float):
    whole = math.floor(max(0.0, seconds))
    return T["builtin_interfaces/msg/Duration"](sec=whole, nanosec=int((max(0.0, seconds) - whole) * 1e9))


class Navigator:
    def __init__(self, controller):
        self.controller, self.ros = controller, controller.ros
        node = self.ros.node
        self._goals: queue.Queue[tuple[str, Goal] | None] = queue.Queue()
        self._running: Goal | None = None
        self._running_action: str | None = None
        self._lock = threading.Lock()
        self.finished = 0  # goals ended, for --goals
        self.navigate = ActionServer(node, "/navigate_to_pose", NAVIGATE, lambda g: self._take(NAVIGATE, g))
        self.follow = ActionServer(node, "/follow_path", FOLLOW, lambda g: self._take(FOLLOW, g))
        controller.on_tick = self._on_tick
        self.ros.goal_pose_interrupts = False
        self._goal: Goal | None = None  # the goal whose feedback the ticks send
        self._started = self._last_feedback = 0.0
        self._recoveries = 0  # of the running NavigateToPose goal
        self.last_result = None

    # ---------------------------------------------------------------- goals in

    def _take(self, action: str, goal: Goal) -> None:
        """A new goal: it preempts the running one, which is aborted when its drive stops. Queued
        and read under the lock with ``serve``'s start of a drive, so one of the two sees the other."""
        goal.on_cancel = lambda: self._stop(goal, "canceled")
        with self._lock:
            self._goals.put((action, goal))
            running, running_action = self._running, self._running_action
        if running is not None and running.active:
            # FollowPath after FollowPath (Nav2 sends one per replan): the new path is taken up
            # without stopping the robot; anything else stops it first.
            self._stop(running, PREEMPTED, stop_robot=not (action == running_action == FOLLOW))

    def _stop(self, goal: Goal, reason: str, stop_robot: bool = True) -> None:
        with self._lock:
            if goal is self._running:
                self.ros.stop_reason, self.ros.hold_still = reason, stop_robot
                if stop_robot:
                    self.ros.send(0.0, 0.0)  # at once; the drive loop ends at its next period

    # ---------------------------------------------------------------- the drive thread

    def serve(self, goals: int | None = None) -> None:
        """Drive goals as they come until ``goals`` of them have ended (None: until closed)."""
        try:
            while goals is None or self.finished < goals:
                try:
                    item = self._goals.get(timeout=1.0)
                except queue.Empty:
                    continue
                if item is None:
                    return
                action, goal = self._newest(item)
                with self._lock:
                    if goal.cancel_requested or not self._goals.empty():
                        waiting = False  # canceled while it waited, or a newer goal came meanwhile
                    else:
                        waiting = True
                        self._running, self._running_action = goal, action
                        self.ros.stop_reason, self.ros.hold_still = None, True
                if not waiting:
                    self._end_unstarted(action, goal)
                    continue
                try:
                    self._drive(action, goal)
                except Exception as e:  # noqa: BLE001 - a bug must end the goal, not the navigator
                    log.exception("driving goal %s failed", goal.goal_id.hex()[:8])
                    self._abort(action, goal, f"internal: {type(e).__name__}: {e}")
                finally:
                    with self._lock:
                        self._running = self._running_action = None
                    self.finished += 1
        finally:
            self._end_all("the navigator stopped")

    def _end_unstarted(self, action: str, goal: Goal) -> None:
        if goal.cancel_requested:
            goal.canceled(self._empty_result(action))
        else:
            goal.abort(self._empty_result(action, "preempted by a newer goal before it started"))

    def _abort(self, action: str, goal: Goal, message: str) -> None:
        goal.abort(self._result(action, 0 if action == NAVIGATE else FOLLOW_PATH["unknown"], message))

    def _end_all(self, why: str) -> None:
        """Every goal not ended yet is aborted (on the way out: nobody would drive it)."""
        for server, action in ((self.navigate, NAVIGATE), (self.follow, FOLLOW)):
            for goal in server.goals():
                if goal.active:
                    self._abort(action, goal, why)

    def _newest(self, item: tuple[str, Goal]) -> tuple[str, Goal]:
        """The newest waiting goal; the older ones are aborted as preempted, unstarted."""
        while True:
            try:
                newer = self._goals.get_nowait()
            except queue.Empty:
                return item
            if newer is None:
                self._goals.put(None)
                return item
            self._end_unstarted(*item)
            item = newer

    def _empty_result(self, action: str, message: str = ""):
        return self._result(action, 0, message)

    def close(self) -> None:
        self._goals.put(None)

    def _drive(self, action: str, goal: Goal) -> None:
        c = self.controller
        if action == NAVIGATE:
            target = self._goal_pose(goal.request.pose)
            if isinstance(target, str):
                return goal.abort(self._result(NAVIGATE, NAVIGATE_TF_ERROR, target))
            c.goal, c.given_path = target, None
        else:
            path = self._path(goal.request.path)
            if isinstance(path, str):
                return goal.abort(self._result(FOLLOW, FOLLOW_PATH["invalid_path"], path))
            c.goal, c.given_path = tuple(path[-1]), path
        self._started, self._goal, self._recoveries = clock.monotonic(), goal, 0
        print(f"planner-controller: {action.rsplit('/', 1)[-1]} to {tuple(round(v, 3) for v in c.goal)}",
              flush=True)
        result = c.drive()
        while action == NAVIGATE and self._recoverable(result) and self._recoveries < RECOVERIES:
            self._recoveries += 1
            print(f"planner-controller: {result.reason}; recovery {self._recoveries} of {RECOVERIES}: "
                  f"holding still {RECOVERY_WAIT:g} s, then planning again", flush=True)
            if not self._recover(goal):
                break  # canceled or preempted meanwhile: ended below as such
            result = c.drive()
        self.last_result = result
        print(f"planner-controller: {result.reason}", flush=True)
        self._end(action, goal, result)

    def _recoverable(self, result) -> bool:
        error = result.planning_error
        return error is not None and error.code in RECOVERABLE and not self.ros.stop_reason

    def _recover(self, goal: Goal) -> bool:
        """One recovery: the count in the feedback, then the robot held still; False when the goal
        was canceled or preempted meanwhile."""
        self._navigate_feedback(goal, None, 0.0)
        return self.controller.hold_still(RECOVERY_WAIT, stop=self.ros.interrupted)

    def _end(self, action: str, goal: Goal, result) -> None:
        stopped = self.ros.stop_reason
        if stopped == "canceled" or goal.cancel_requested:
            end = goal.canceled
            code, message = 0, "canceled"
        elif result.reached:
            end, code, message = goal.succeed, 0, ""
        else:
            end, message = goal.abort, result.reason
            if result.planning_error is not None:  # the planner server's own code when it sent one
                code = getattr(result.planning_error, "nav2_code", None) or \
                    nav2_code(result.planning_error, TO_POSE_CODES, True, True)
            elif result.collision is not None:
                code = FOLLOW_PATH["no_valid_control"]
            elif stopped:
                code = 0  # preempted: the newer goal goes on
            else:
                code = FOLLOW_PATH["failed_to_make_progress"]
        end(self._result(action, code, message))

    def _result(self, action: str, code: int, message: str):
        """The action's result (Humble's results have no error_code and no error_msg: those are left
        out there; FollowPath's empty ``result`` is filled in)."""
        return self.ros.node.types.message(f"{action}_Result", error_code=code, error_msg=message)

    @staticmethod
    def _goal_pose(stamped) -> tuple | str:
        """(x, y[, yaw]) of a NavigateToPose goal, or why it cannot be driven to."""
        if stamped.header.frame_id not in GOAL_FRAMES:
            return f"the goal is in frame {stamped.header.frame_id!r}; this navigator takes goals in frame 'map'"
        p = stamped.pose
        if not (math.isfinite(p.position.x) and math.isfinite(p.position.y)):
            return "the goal is not a finite pose"
        yaw = yaw_of(p.orientation)
        return (float(p.position.x), float(p.position.y)) + ((yaw,) if yaw is not None and math.isfinite(yaw) else ())

    @staticmethod
    def _path(message) -> np.ndarray | str:
        """A FollowPath path as [x, y, yaw] rows, or why it cannot be followed."""
        if message.header.frame_id not in GOAL_FRAMES:
            return f"the path is in frame {message.header.frame_id!r}; this controller follows paths in frame 'map'"
        rows = [planar_pose(p.pose.position, p.pose.orientation) for p in message.poses]
        if len(rows) < 2 or any(r is None for r in rows):
            return "the path needs two or more finite poses with a rotation about z"
        return np.array(rows, float)

    # ---------------------------------------------------------------- feedback

    def _on_tick(self, pose: dict, command: dict, elapsed: float, result) -> None:
        now = clock.monotonic()
        goal = self._goal
        if goal is None or not goal.active or now - self._last_feedback < 1.0 / FEEDBACK_RATE:
            return
        self._last_feedback = now
        left, speed = float(command["left"]), abs(float(pose.get("v", 0.0)))
        if goal.server is self.navigate:
            self._navigate_feedback(goal, left, speed, pose, result.replans)
        else:
            goal.publish_feedback(T[f"{FOLLOW}_Feedback"](distance_to_goal=left, speed=speed))

    def _navigate_feedback(self, goal: Goal, left: float | None, speed: float, pose: dict | None = None,
                           replans: int = 0) -> None:
        """NavigateToPose's feedback; ``number_of_recoveries``: this goal's recoveries and the
        running drive's replans. Without a pose, the newest one the controller has; without a
        path (``left`` None), the distance left is the straight one to the goal."""
        pose = pose or self.controller.poses.get()[0]
        if pose is None:
            return
        if left is None:
            left = math.dist((pose["x"], pose["y"]), self.controller.goal[:2])
        goal.publish_feedback(T[f"{NAVIGATE}_Feedback"](
            current_pose=pose_stamped(pose["x"], pose["y"], pose["yaw"]),
            navigation_time=duration(clock.monotonic() - self._started),
            estimated_time_remaining=duration(left / max(speed, self.controller.settings.tracker.max_speed / 2)),
            number_of_recoveries=self._recoveries + replans, distance_remaining=left))
