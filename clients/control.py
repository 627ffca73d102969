"""Control laws for a differential-drive robot, free of any transport (tested on their own).

Both modes steer a point P at distance epsilon ahead of the axle, whose velocity the unicycle can
produce exactly (feedback linearization): for a wanted velocity (xp', yp') of P,

    u = xp' cos(theta) + yp' sin(theta),     w = (-xp' sin(theta) + yp' cos(theta)) / epsilon.

- :class:`PathTracker` (``path`` mode): find the nearest path point, aim P at the point one epsilon
  further along the path (feed-forward along the path's tangent at the commanded speed plus a
  proportional pull onto it), slow down for curvature and near the goal, stop at the end.
- :func:`field_velocity` (``field`` mode): attraction to the goal capped at the speed, plus
  repulsion from the nearest obstacle point in each of 16 directions within reach, rotated (pi/8
  by default) so that a robot heading straight at an obstacle slides round it instead of
  stalling. It is computed from positions relative to the robot, in the robot's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner_service.planning.waypoint_notes import cusp_indices


def feedback_linearization(xp_dot: float, yp_dot: float, theta: float, epsilon: float) -> tuple[float, float]:
    c, s = math.cos(theta), math.sin(theta)
    return xp_dot * c + yp_dot * s, (-xp_dot * s + yp_dot * c) / epsilon


def clip_command(u: float, w: float, max_speed: float, max_turn_rate: float) -> tuple[float, float]:
    """Scale (u, w) together into the limits, keeping the curvature of the commanded motion."""
    scale = 1.0
    if abs(u) > max_speed:
        scale = min(scale, max_speed / abs(u))
    if abs(w) > max_turn_rate:
        scale = min(scale, max_turn_rate / abs(w))
    return u * scale, w * scale


def unicycle_point(x: float, y: float, theta: float, epsilon: float) -> tuple[float, float]:
    return x + epsilon * math.cos(theta), y + epsilon * math.sin(theta)


@dataclass
class TrackerSettings:
    epsilon: float = 0.05  # metres from the axle to the controlled point
    max_speed: float = 0.22
    max_turn_rate: float = 2.84
    gain: float = 3.0  # 1/s, pull of the controlled point onto its target
    goal_slowdown: float = 1.2  # 1/s: speed <= this x distance left near the end
    min_speed: float = 0.02
    arrive: float = 0.01  # metres: the end is reached closer than this
    turn_fraction: float = 0.6  # of the turn rate left for following curvature


class PathTracker:
    """Follows a path (N x 3 poses) to its end with a feedback-linearized point."""

    def __init__(self, path: np.ndarray, settings: TrackerSettings):
        self.settings = settings
        path = np.asarray(path, float)
        # Extend the path by epsilon along its final heading, so that the axle (epsilon behind the
        # controlled point) reaches the real end.
        end = path[-1]
        d = path[-1, :2] - path[-2, :2] if len(path) > 1 else np.array([math.cos(end[2]), math.sin(end[2])])
        heading = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else end[2]
        ext = [end[0] + settings.epsilon * math.cos(heading), end[1] + settings.epsilon * math.sin(heading)]
        self.xy = np.vstack((path[:, :2], ext))
        seg = np.hypot(*np.diff(self.xy, axis=0).T)
        self.s = np.concatenate(([0.0], np.cumsum(seg)))
        self.end_s = self.s[-2]  # the real end, before the extension
        self.curvature = self._curvature()
        self.index = 0
        self.stop_at: float | None = None  # arc length to stop at, short of a blocked stretch

    def _curvature(self) -> np.ndarray:
        xy = self.xy
        if len(xy) < 3:
            return np.zeros(len(xy))
        a, b, c = xy[:-2], xy[1:-1], xy[2:]
        ab, bc, ca = (np.hypot(*(b - a).T), np.hypot(*(c - b).T), np.hypot(*(a - c).T))
        cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
        k = np.where(ab * bc * ca > 1e-12, 2 * cross / np.maximum(ab * bc * ca, 1e-12), 0.0)
        return np.concatenate(([k[0]], k, [k[-1]]))

    def nearest(self, x: float, y: float, window: float = 0.5) -> tuple[int, float, float]:
        """(segment index, arc length, distance) of the nearest path point, searching forwards."""
        i0 = self.index
        i1 = int(np.searchsorted(self.s, self.s[i0] + window)) + 1
        a = self.xy[i0:min(i1, len(self.xy) - 1)]
        b = self.xy[i0 + 1:min(i1, len(self.xy) - 1) + 1]
        ab = b - a
        length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
        t = np.clip(np.einsum("ij,ij->i", np.array([x, y]) - a, ab) / length2, 0.0, 1.0)
        p = a + t[:, None] * ab
        d = np.hypot(p[:, 0] - x, p[:, 1] - y)
        k = int(np.argmin(d))
        self.index = i0 + k
        return self.index, float(self.s[self.index] + t[k] * np.sqrt(length2[k])), float(d[k])

    def point_at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and unit tangent at arc length s (clamped to the extended path)."""
        s = min(max(s, 0.0), self.s[-1])
        i = min(int(np.searchsorted(self.s, s, side="right")) - 1, len(self.s) - 2)
        seg = self.xy[i + 1] - self.xy[i]
        length = max(float(np.hypot(*seg)), 1e-12)
        return self.xy[i] + seg * (s - self.s[i]) / length, seg / length

    def command(self, x: float, y: float, theta: float) -> dict:
        """The command for the robot at (x, y, theta), with what a progress line shows."""
        st = self.settings
        _, s_axle, cross_track = self.nearest(x, y)
        left = self.end_s - s_axle
        if left <= st.arrive:
            return {"v": 0.0, "w": 0.0, "done": True, "held": False, "cross_track": cross_track, "left": max(left, 0.0)}
        to_stop = left if self.stop_at is None else min(left, self.stop_at - s_axle)
        if to_stop <= st.arrive:  # held short of a blocked stretch, until it clears or a new plan comes
            return {"v": 0.0, "w": 0.0, "done": False, "held": True, "cross_track": cross_track, "left": left}
        ahead = (self.s >= s_axle) & (self.s <= s_axle + 0.3)
        kappa = float(self.curvature[ahead].max()) if ahead.any() else 0.0
        speed = st.max_speed
        if kappa > 1e-6:
            speed = min(speed, st.turn_fraction * st.max_turn_rate / kappa)
        speed = max(st.min_speed, min(speed, st.goal_slowdown * to_stop))
        target, tangent = self.point_at(s_axle + st.epsilon)
        px, py = unicycle_point(x, y, theta, st.epsilon)
        vx = speed * tangent[0] + st.gain * (target[0] - px)
        vy = speed * tangent[1] + st.gain * (target[1] - py)
        u, w = feedback_linearization(vx, vy, theta, st.epsilon)
        u, w = clip_command(u, w, st.max_speed, st.max_turn_rate)
        return {"v": u, "w": w, "done": False, "held": False, "cross_track": cross_track, "left": left}


class CuspTracker:
    """Follows a path that may reverse (a Reeds-Shepp plan): split at its cusps into stretches
    driven forwards or backwards, each followed by a :class:`PathTracker`, one after the other,
    the robot stopping at each cusp. Backwards, the controlled point is ahead of the axle in the
    direction of travel: the robot is tracked as a forward unicycle with heading theta + pi and the
    command's speed negated (the turn rate is the same)."""

    def __init__(self, path: np.ndarray, settings: TrackerSettings, direction=None):
        path = np.asarray(path, float)
        direction = np.asarray(direction if direction is not None else driving_direction(path), int)
        cuts = [0, *cusp_indices(direction), len(path) - 1]
        pieces = [(a, b) for a, b in zip(cuts, cuts[1:]) if b > a] or [(0, len(path) - 1)]
        self.stretches = [(PathTracker(path[a:b + 1], settings), int(direction[a])) for a, b in pieces]
        self.starts = [a for a, _ in pieces]
        self.path = path
        self.current = 0

    def rest_poses(self) -> np.ndarray:
        """The poses still ahead (x, y, yaw): what a replan sends as its previous path."""
        tracker = self.stretches[self.current][0]
        return self.path[self.starts[self.current] + tracker.index + 1:]

    @property
    def cusps(self) -> int:
        return len(self.stretches) - 1

    def rest(self) -> np.ndarray:
        """The positions still to drive (for checking the path against a new map)."""
        tracker = self.stretches[self.current][0]
        later = [t.xy[:-1] for t, _ in self.stretches[self.current + 1:]]
        return np.vstack([tracker.xy[tracker.index:-1], *later]) if later else tracker.xy[tracker.index:-1]

    def stop_short(self, blocked: int, margin: float) -> None:
        """Stop ``margin`` before the stretch that ends at ``blocked``, an index into :meth:`rest`
        (a validation's ``first_invalid``): the robot may drive up to there, not into it."""
        self.drive_on()
        k = max(blocked - 1, 0)  # the last waypoint whose stretch is clear
        ahead = [tracker for tracker, _ in self.stretches[self.current:]]
        for n, tracker in enumerate(ahead):
            first = tracker.index if n == 0 else 0
            count = len(tracker.xy) - 1 - first
            if k < count or n == len(ahead) - 1:
                stop = float(tracker.s[min(first + k, len(tracker.s) - 2)]) - margin
                while stop < 0 and n > 0:  # within the margin of a cusp: the rest of it before the cusp
                    n -= 1
                    tracker = ahead[n]
                    stop += tracker.end_s
                tracker.stop_at = stop
                return
            k -= count

    def drive_on(self) -> None:
        """Forget any stop short of a blocked stretch (the way is clear again)."""
        for tracker, _ in self.stretches:
            tracker.stop_at = None

    @property
    def stopped_short(self) -> bool:
        return any(tracker.stop_at is not None for tracker, _ in self.stretches)

    def command(self, x: float, y: float, theta: float) -> dict:
        tracker, way = self.stretches[self.current]
        command = tracker.command(x, y, theta if way > 0 else theta + math.pi)
        if way < 0:
            command["v"] = -command["v"]
        if command["done"] and self.current < len(self.stretches) - 1:
            self.current += 1  # at the cusp: stopped this tick, the next stretch from the next
            command["done"] = False
            command["left"] = self.stretches[self.current][0].end_s
        command["direction"] = way
        return command


def driving_direction(path: np.ndarray) -> np.ndarray:
    """+1 / -1 at each pose: whether the step to the next pose goes along its heading or against it."""
    if len(path) < 2:
        return np.ones(len(path), int)
    step = np.diff(path[:, :2], axis=0)
    along = step[:, 0] * np.cos(path[:-1, 2]) + step[:, 1] * np.sin(path[:-1, 2])
    direction = np.where(along < 0, -1, 1)
    return np.append(direction, direction[-1])


@dataclass
class FieldSettings:
    epsilon: float = 0.05
    max_speed: float = 0.22
    max_turn_rate: float = 2.84
    attraction: float = 0.8  # 1/s
    repulsion: float = 0.02  # strength of the repulsive potential
    reach: float = 0.45  # metres: obstacles farther than this from the robot's disc are ignored
    rotation: float = math.pi / 8  # radians the repulsion is turned by
    sectors: int = 16  # directions in which the nearest obstacle repels
    arrive: float = 0.02  # metres: the controlled point is at the goal


def field_velocity(goal_rel: tuple[float, float], obstacles_rel: list[tuple[float, float]], radius: float,
                   settings: FieldSettings) -> tuple[float, float]:
    """Wanted velocity of the controlled point, in the robot's frame.

    ``goal_rel`` is the goal relative to the controlled point, ``obstacles_rel`` the nearest
    obstacle points seen from the robot (one per direction, as a range sensor reports them), all in
    the robot's frame (x forwards, y to the left). Each obstacle pushes away, the push turned by
    ``settings.rotation``.
    """
    gx, gy = goal_rel
    vx, vy = settings.attraction * gx, settings.attraction * gy
    norm = math.hypot(vx, vy)
    if norm > settings.max_speed:
        vx, vy = vx * settings.max_speed / norm, vy * settings.max_speed / norm
    c, s = math.cos(settings.rotation), math.sin(settings.rotation)
    rx = ry = 0.0
    for ox, oy in obstacles_rel:
        d = math.hypot(ox, oy)
        gap = max(d - radius, 1e-3)  # distance from the disc's edge
        if gap < settings.reach:
            magnitude = settings.repulsion * (1.0 / gap - 1.0 / settings.reach) / gap
            rx -= ox / d * magnitude  # away from the obstacle
            ry -= oy / d * magnitude
    if obstacles_rel:  # the mean over directions: an obstacle seen in many directions counts once
        rx, ry = rx / len(obstacles_rel), ry / len(obstacles_rel)
    return vx + c * rx - s * ry, vy + s * rx + c * ry


def to_robot_frame(dx: float, dy: float, theta: float) -> tuple[float, float]:
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


class FieldController:
    """``field`` mode: drive the controlled point to ``goal`` through the potential field.

    ``geometry`` answers where the nearest obstacle is relative to the robot (as a range sensor
    would); nothing else about the obstacles is used.
    """

    def __init__(self, geometry, goal: tuple[float, float], settings: FieldSettings, radius: float):
        self.geometry, self.goal, self.settings, self.radius = geometry, goal, settings, radius

    def command(self, x: float, y: float, theta: float) -> dict:
        st = self.settings
        px, py = unicycle_point(x, y, theta, st.epsilon)
        left = math.hypot(self.goal[0] - x, self.goal[1] - y)
        # The controlled point goes to the goal; the axle stops epsilon short of it.
        if math.hypot(self.goal[0] - px, self.goal[1] - py) <= st.arrive:
            return {"v": 0.0, "w": 0.0, "done": True, "cross_track": 0.0, "left": left}
        goal_rel = to_robot_frame(self.goal[0] - px, self.goal[1] - py, theta)
        obstacles = [to_robot_frame(dx, dy, theta)
                     for dx, dy in self.geometry.nearby_obstacles(x, y, self.radius + st.reach, st.sectors)]
        vx, vy = field_velocity(goal_rel, obstacles, self.radius, st)
        # In the robot's own frame theta is 0.
        u, w = clip_command(*feedback_linearization(vx, vy, 0.0, st.epsilon), st.max_speed, st.max_turn_rate)
        return {"v": u, "w": w, "done": False, "cross_track": 0.0, "left": left}
