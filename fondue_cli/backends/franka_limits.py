"""The robot's limits on a command, enforced before it leaves for the robot (every cycle).

:class:`CommandLimits` holds one arm's limits and the little it remembers between cycles (the
torque and velocity last sent, the acceleration last commanded):

* torque: τ_d = clip(clip(τ, ±τ_max) − g(q), τ_d⁻ ± Δτ_max · dt) — the robot adds its
  gravity g(q) itself, and refuses a torque that changes faster than Δτ_max = 1000 N m/s;
* velocity: q̇_c = clip(q̇, −v_lo, v_hi) with v_hi = min(v_max, √(2 a_max (q_hi − q))) and
  v_lo = min(v_max, √(2 a_max (q − q_lo))) (slow enough near a position limit to stop before
  it), then its acceleration a = (q̇_c − q̇_c⁻)/dt kept within a_max and within j_max · dt of
  the previous one; v_max, a_max, j_max are :data:`VELOCITY_MARGIN` of the robot's limits
  (the Panda's or the FR3's: the arm model's ``limits``), q_lo, q_hi its position limits
  0.01 rad inside.

Real-time discipline: the per-cycle methods work in preallocated arrays (``out=``), nothing
is allocated.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.robot import panda
from fondue_cli.robot.model import PANDA_LIMITS, JointLimits

#: Fraction of the velocity, acceleration and jerk limits a velocity command may use.
VELOCITY_MARGIN = 0.95
#: How far inside its position limits (rad) a joint's velocity command brings it to rest.
POSITION_MARGIN = 0.01


class CommandLimits:
    """One arm's command limits at control period ``dt`` (see the module docstring), for a
    robot with joint limits ``limits`` (the Panda's by default)."""

    def __init__(self, dt: float, limits: JointLimits = PANDA_LIMITS) -> None:
        self.dt = dt
        self.tau_max = np.asarray(limits.tau_max, float)
        self.dtau = np.asarray(panda.DTAU_MAX, float) * dt  # 1000 N m/s: Panda and FR3
        self.v_max = VELOCITY_MARGIN * np.asarray(limits.dq_max, float)
        self.a_max = VELOCITY_MARGIN * np.asarray(limits.ddq_max, float)
        self.j_step = VELOCITY_MARGIN * np.asarray(limits.dddq_max, float) * dt
        self.q_lo = np.asarray(limits.q_min, float) + POSITION_MARGIN
        self.q_hi = np.asarray(limits.q_max, float) - POSITION_MARGIN
        self.tau_d = np.zeros(7)  # the torque command sent last (without gravity)
        self.v = np.zeros(7)
        self.v_prev = np.zeros(7)  # the velocity command sent last
        self.a_prev = np.zeros(7)  # its acceleration
        self.tau_total = np.zeros(7)
        self.scratch = np.zeros(7)
        self.lo = np.zeros(7)
        self.hi = np.zeros(7)

    def reset(self) -> None:
        """At the start of a motion: the robot's command before it is zero."""
        self.tau_d[:] = 0.0
        self.v_prev[:] = 0.0
        self.a_prev[:] = 0.0

    def torque(self, tau: np.ndarray, g: np.ndarray) -> np.ndarray:
        """τ_d = clip(τ, ±τ_max) − g(q), changed by at most 1000 N m/s · dt (a view of the
        limits' own array)."""
        np.clip(tau, -self.tau_max, self.tau_max, out=self.tau_total)
        np.subtract(self.tau_total, g, out=self.scratch)
        np.subtract(self.tau_d, self.dtau, out=self.lo)
        np.add(self.tau_d, self.dtau, out=self.hi)
        np.clip(self.scratch, self.lo, self.hi, out=self.tau_d)
        return self.tau_d

    def velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q̇_c within 95 % of the velocity, acceleration and jerk limits, and slow enough near a
        position limit to stop before it (v ≤ √(2 a_max d)); the limits' own array."""
        dt = self.dt
        np.subtract(self.q_hi, q, out=self.hi)
        np.maximum(self.hi, 0.0, out=self.hi)
        self.hi *= 2.0 * self.a_max
        np.sqrt(self.hi, out=self.hi)
        np.minimum(self.hi, self.v_max, out=self.hi)
        np.subtract(q, self.q_lo, out=self.lo)
        np.maximum(self.lo, 0.0, out=self.lo)
        self.lo *= 2.0 * self.a_max
        np.sqrt(self.lo, out=self.lo)
        np.minimum(self.lo, self.v_max, out=self.lo)
        np.negative(self.lo, out=self.lo)
        np.clip(dq, self.lo, self.hi, out=self.v)
        # acceleration, within the jerk limit of the previous one
        np.subtract(self.v, self.v_prev, out=self.scratch)
        self.scratch /= dt
        np.clip(self.scratch, self.a_prev - self.j_step, self.a_prev + self.j_step, out=self.scratch)
        np.clip(self.scratch, -self.a_max, self.a_max, out=self.scratch)
        np.multiply(self.scratch, dt, out=self.v)
        self.v += self.v_prev
        self.a_prev[:] = self.scratch
        self.v_prev[:] = self.v
        return self.v
