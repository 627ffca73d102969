"""The OMPL objects of one planning problem, made in the order OMPL wants them: the motion model's
state space, the validity checker and motion validator, start, goal and objective, in one
``SimpleSetup``.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from planner_service.planning.goals import PoseGoal
from planner_service.planning.maps import OccupancyMap
from planner_service.planning.motion import make_motion_model, normalize_angle
from planner_service.planning.planners import PlannerConfig, planner_config
from planner_service.planning.validity import ArcMotionValidator, ValidityChecker
from planner_service.protocol.requests import PlanRequest


class Problem:
    """One request's problem, for a request that has passed ``checks.check_request``."""

    def __init__(self, request: PlanRequest, occupancy_map: OccupancyMap, margin: float = 0.0):
        self.request = request
        self.map = occupancy_map
        self.config: PlannerConfig = planner_config(request.planner, request.motion)
        self.field = occupancy_map.clearance(request.unknown_is_free)
        self.model = make_motion_model(request.motion, request.turning_radius, self.field.free_bounds)
        self.margin = margin  # [m] kept from obstacles beyond the robot's radius (clearance_margin.py)
        self.disc_radius = request.robot_radius + margin  # the disc the path is planned for
        self.checker = ValidityChecker(self.field, self.disc_radius, self.model, occupancy_map.resolution)
        self.ss = None
        self.si = None
        self.goal = None
        self.validator: ArcMotionValidator | None = None

    def set_up(self) -> Problem:
        """Make the OMPL objects (once OMPL's random numbers may be used in this process), once."""
        if self.ss is not None:
            return self
        req = self.request
        self.ss = og.SimpleSetup(self.model.space)
        self.si = self.ss.getSpaceInformation()
        self.ss.setStateValidityChecker(self.checker)
        self.validator = ArcMotionValidator(self.si, self.checker)
        self.check_motions()
        self.ss.setStartState(self.model.state(*req.start))
        self.goal = self._goal()
        self.ss.setGoal(self.goal)
        objective = ob.PathLengthOptimizationObjective(self.si)
        objective.setCostThreshold(ob.Cost(req.target_length if req.target_length else 0.0))
        self.ss.setOptimizationObjective(objective)
        return self

    def check_motions(self) -> None:
        """How motions are checked: whole, along their curve, by our validator."""
        self.si.setMotionValidator(self.validator)

    def _goal(self):
        req = self.request
        gx, gy = req.goal[0], req.goal[1]
        if not self.model.has_heading and not self.config.guided:
            goal = ob.GoalState(self.si)
            goal.setState(self.model.state(gx, gy))
            goal.setThreshold(req.goal_tolerance)
            return goal
        return PoseGoal(self.si, self.model, gx, gy, req.goal_yaw, req.goal_tolerance, req.goal_yaw_tolerance)

    # ---------------------------------------------------------------- paths

    def states(self, path) -> list:
        return [path.getState(i) for i in range(path.getStateCount())]

    def length(self, path) -> float:
        """A path's length under the motion model (its curves, not its chords)."""
        states = self.states(path)
        return float(sum(self.model.length(a, b) for a, b in zip(states, states[1:])))

    def simplified(self, path, seconds: float, simplifier=None):
        """A copy of ``path`` shortened by OMPL's simplifier for up to ``seconds``; ``path`` itself
        when the copy has a motion the validator refuses. For car-like motion the simplifier's
        shortcuts start and end on points of the path's curves and take the curve to such a point
        as valid, being a piece of a valid one; but where two curves are equally short (Reeds-Shepp
        curves with cusps) the curve solver may give the other, and the simplifier's last repair
        only warns (a replanned maze path once reversed through a wall, 1 in about 170 plans). For
        a robot that turns in place too: in the forest with the clearance margin, the simplifier
        made a valid path of 24 states one of 9 that the validator refuses, about 1 plan in 100,
        and such a path was once the reply, through a tree (why, in OMPL, is not found yet)."""
        copy = og.PathGeometric(path)
        (simplifier or og.PathSimplifier(self.si, self.goal)).simplify(copy, seconds)
        return copy if self.path_valid(copy) else path

    def valid_prefix(self, states: list):
        """The states as an OMPL path, up to the first that is invalid or whose motion from the
        one before the exact validator refuses."""
        path = og.PathGeometric(self.si)
        path.append(states[0])
        for a, b in zip(states, states[1:]):
            if not (self.si.isValid(b) and self.validator.checkMotion(a, b)):
                break
            path.append(b)
        return path

    def path_valid(self, path) -> bool:
        """Every motion of ``path`` passes the validator."""
        states = self.states(path)
        return all(self.validator.motion_valid(a, b) for a, b in zip(states, states[1:]))

    def goal_distance(self, path) -> float:
        return self.goal.distanceGoal(path.getState(path.getStateCount() - 1))

    def waypoints(self, path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path at most ``waypoint_spacing`` apart, yaw along it, start pose first; with the
        steering at each: signed curvature and direction (see waypoint_notes.py)."""
        req = self.request
        states = self.states(path)
        poses, curvature, direction = [], [], []
        for a, b in zip(states, states[1:]):
            piece, bend, way = self.model.drive(a, b, req.waypoint_spacing)
            if poses:  # its first pose ends the last piece; the steering from there on is this piece's
                curvature[-1][-1], direction[-1][-1] = bend[0], way[0]
                piece, bend, way = piece[1:], bend[1:], way[1:]
            poses.append(piece)
            curvature.append(bend)
            direction.append(way)
        if not poses:
            start = np.array([[req.start[0], req.start[1], req.start[2]]])
            return start, np.zeros(1), np.ones(1, int)
        poses, curvature, direction = np.concatenate(poses), np.concatenate(curvature), np.concatenate(direction)
        poses[0] = req.start
        if not self.model.has_heading and req.goal_yaw is not None and len(poses) > 1:
            poses[-1, 2] = req.goal_yaw
        poses[:, 2] = [normalize_angle(a) for a in poses[:, 2]]
        return poses, curvature, direction
