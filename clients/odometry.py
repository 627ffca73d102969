"""Wheel odometry like a real base: what ``planner-sim --odom-noise`` publishes instead of the truth.

Each odometry update (at the pose rate) turns the robot's true motion since the last update into
the odometry motion model's three pieces, a rotation, a translation and a rotation (Thrun,
Burgard and Fox, *Probabilistic Robotics*, 2005, section 5.4), and perturbs them:

- random error, zero-mean Gaussian with variances ``alpha1 rot^2 + alpha2 trans^2`` for the
  rotations and ``alpha3 trans^2 + alpha4 (rot1^2 + rot2^2)`` for the translation: no motion, no
  error, so odometry does not drift while the robot stands still;
- systematic error, the kind that dominates on a real base (Borenstein and Feng, "Measurement and
  correction of systematic odometry errors in mobile robots", IEEE T-RA 12(6), 1996: an average
  wheel diameter off by a fraction of a percent, an effective wheelbase off by about a percent):
  the distance travelled is scaled by ``1 + wheel_radius_error`` and rotations by
  ``1 / (1 + wheelbase_error)``; ``bias`` scales both (``--odom-bias``).

The defaults are for a TurtleBot3 Burger on a hard floor (33 mm wheels, 160 mm wheelbase, ROBOTIS
e-Manual): random terms well below Nav2 AMCL's deliberately pessimistic 0.2, systematic terms at
the size Borenstein and Feng measured before calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STILL = 1e-9  # below this a motion piece counts as none


@dataclass(frozen=True)
class OdometryNoise:
    alpha1: float = 0.02  # rotation variance per rotation^2
    alpha2: float = 0.002  # rotation variance (rad^2) per metre^2 of translation
    alpha3: float = 0.005  # translation variance per translation^2
    alpha4: float = 0.001  # translation variance (m^2) per rad^2 of rotation
    wheel_radius_error: float = 0.005  # the wheels are this much bigger than the odometry assumes
    wheelbase_error: float = 0.015  # the effective wheelbase is this much longer than assumed
    bias: float = 1.0  # scales the systematic errors


class WheelOdometry:
    """The odometry pose, advanced from the true pose at each update (starting where the robot is)."""

    def __init__(self, x: float, y: float, yaw: float, noise: OdometryNoise, rng: np.random.Generator):
        self.noise, self.rng = noise, rng
        self.true = (x, y, yaw)
        self.x, self.y, self.yaw = x, y, yaw

    def update(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Advance by the true motion from the last update to (x, y, yaw); the new odometry pose."""
        px, py, pyaw = self.true
        self.true = (x, y, yaw)
        trans = math.hypot(x - px, y - py)
        rot1 = math.remainder(math.atan2(y - py, x - px) - pyaw, 2 * math.pi) if trans > STILL else 0.0
        if abs(rot1) > math.pi / 2:  # driving backwards: the heading did not turn by ~pi
            rot1 = math.remainder(rot1 + math.pi, 2 * math.pi)
            trans = -trans
        rot2 = math.remainder(yaw - pyaw - rot1, 2 * math.pi)
        rot1, trans, rot2 = self._perturb(rot1, trans, rot2)
        self.x += trans * math.cos(self.yaw + rot1)
        self.y += trans * math.sin(self.yaw + rot1)
        self.yaw = math.remainder(self.yaw + rot1 + rot2, 2 * math.pi)
        return self.x, self.y, self.yaw

    def _perturb(self, rot1: float, trans: float, rot2: float) -> tuple[float, float, float]:
        n = self.noise
        a1, a2, a3, a4 = n.alpha1, n.alpha2, n.alpha3, n.alpha4
        rot1 += self._gauss(a1 * rot1 ** 2 + a2 * trans ** 2)
        trans += self._gauss(a3 * trans ** 2 + a4 * (rot1 ** 2 + rot2 ** 2))
        rot2 += self._gauss(a1 * rot2 ** 2 + a2 * trans ** 2)
        scale = 1.0 + n.bias * n.wheel_radius_error
        turn = 1.0 / (1.0 + n.bias * n.wheelbase_error)
        return rot1 * turn, trans * scale, rot2 * turn

    def _gauss(self, variance: float) -> float:
        return float(self.rng.normal(0.0, math.sqrt(variance))) if variance > 0 else 0.0
