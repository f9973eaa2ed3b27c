"""Limits and stops: saturate every command, stop the run when it cannot go on safely.

Every cycle :class:`Guard` checks the measured state and the tracker's command (thesis
4.2.4: the Panda stops itself when its limits are violated; fondue stops first, and says
why):

* NaN or infinity in the state or the command: stop at once;
* a joint within ``q_margin`` of its position limit, or 1 % faster than its velocity limit:
  stop at once (no command can be saturated into respecting a position limit in time);
* the command beyond the torque limit (torque control) or the velocity limit (velocity
  control): clipped to the limit; if a limit would need to be exceeded for longer than
  ``saturation_time`` without a break, stop;
* tracking error beyond the task's ``max_position_error`` / ``max_orientation_error``: stop.

The loop never formats a string: :meth:`Guard.check` returns a
:class:`~fondue_cli.backends.base.Stop` (:data:`OK`, or what it found) and keeps the numbers;
:meth:`Guard.reason` writes the sentence once the run has stopped. A stop the run finds
itself (the joint error of the approach) is noted with :meth:`Guard.note`, so that
:meth:`Guard.reason` describes it too. After a stop, :class:`Hold` brings the arm to rest
and holds it: a damped spring around the configuration where it was stopped, with gravity
compensation (torque control), or a joint velocity ramp down to zero within the
acceleration limits (velocity control).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import ddot as _dot
from scipy.linalg.blas import idamax as _idamax

from fondue_cli.backends.base import TORQUE, VELOCITY, Command, RobotState, Stop
from fondue_cli.robot.model import JointLimits, PandaModel

#: The stops a :class:`Guard` finds (members of :class:`~fondue_cli.backends.base.Stop`).
OK = Stop.OK
NAN = Stop.NAN
POSITION_LIMIT = Stop.POSITION_LIMIT
VELOCITY_LIMIT = Stop.VELOCITY_LIMIT
SATURATION = Stop.SATURATION
POSITION_ERROR = Stop.POSITION_ERROR
ORIENTATION_ERROR = Stop.ORIENTATION_ERROR


class Guard:
    """Per-arm limit checks and saturation for one control mode (see the module docstring).

    Args:
        limits: the Panda's joint limits.
        mode: :data:`~fondue_cli.backends.base.TORQUE` or :data:`~fondue_cli.backends.base.VELOCITY`.
        dt: control period (s).
        max_position_error, max_orientation_error: the task's bounds (m, rad); None = no check.
        saturation_time: how long (s) a limit may be needed beyond without a break.
        q_margin: distance (rad) to a position limit that stops the run.
    """

    def __init__(self, limits: JointLimits, mode: int, dt: float,
                 max_position_error: float | None = None, max_orientation_error: float | None = None,
                 saturation_time: float = 0.05, q_margin: float = 0.005) -> None:
        self.limits = limits
        self.mode = mode
        self.q_lo = limits.q_min + q_margin
        self.q_hi = limits.q_max - q_margin
        self.dq_max = np.asarray(limits.dq_max, float)
        self.dq_stop = 1.01 * self.dq_max  # measured velocity: 1 % over the limit stops
        self.tau_max = np.asarray(limits.tau_max, float)
        self.cmd_max = self.tau_max if mode == TORQUE else self.dq_max
        self.max_position_error = max_position_error
        self.max_orientation_error = max_orientation_error
        self.saturation_cycles = max(1, int(round(saturation_time / dt)))
        self.saturated_for = 0
        self.saturated_cycles_total = 0
        self.found: Stop = OK  # the last stop noted, with joint, value and bound
        self.joint = -1
        self.value = 0.0
        self.bound = 0.0
        self._clipped = np.zeros(7)
        # the cycle's checks as one vector of scaled values (one of them beyond ±1, or NaN, is
        # a finding): (q − q_mid) / q_half, q̇ / q̇_stop, u / u_max
        self._q_mid = 0.5 * (self.q_hi + self.q_lo)
        self._q_inv_half = 2.0 / (self.q_hi - self.q_lo)
        self._q_off = self._q_mid * self._q_inv_half
        self._dq_inv = 1.0 / self.dq_stop
        self._u_inv = 1.0 / self.cmd_max
        self._neg_cmd_max = -self.cmd_max
        self._z = np.zeros(21)
        self._zq, self._zdq, self._zu = self._z[0:7], self._z[7:14], self._z[14:21]
        self._pe_max = math.inf if max_position_error is None else float(max_position_error)
        self._oe_max = math.inf if max_orientation_error is None else float(max_orientation_error)

    def check(self, state: RobotState, command: Command, position_error: float = 0.0,
              orientation_error: float = 0.0) -> Stop:
        """Check the cycle, saturate ``command`` in place; returns :data:`OK` or the stop found.

        In order: NaN anywhere, a position limit, the measured velocity limit, the tracking
        error bounds, then the command's limit (saturation). The limit tests are one scaled
        maximum, ``max |x − c| / r ≤ 1`` over the 21 values (BLAS ``idamax``), and a NaN
        anywhere makes their sum of squares NaN, which fails the test too.
        """
        q, dq = state.q, state.dq
        u = command.tau if self.mode == TORQUE else command.dq
        z = self._z
        np.multiply(q, self._q_inv_half, out=self._zq)
        self._zq -= self._q_off
        np.multiply(dq, self._dq_inv, out=self._zdq)
        np.multiply(u, self._u_inv, out=self._zu)
        if not (abs(z[_idamax(z)]) <= 1.0 and _dot(z, z) <= 21.0 and position_error <= self._pe_max
                and orientation_error <= self._oe_max):
            return self._finding(q, dq, u, position_error, orientation_error,
                                 float(np.abs(self._zu).max()))
        self.saturated_for = 0
        return OK

    def _finding(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray, position_error: float,
                 orientation_error: float, u_max: float) -> Stop:
        """The slow path of :meth:`check`: which finding, and the saturation."""
        if not (math.isfinite(float(q.sum() + dq.sum())) and math.isfinite(float(u.sum()))
                and math.isfinite(position_error) and math.isfinite(orientation_error)):
            return self.note(NAN, -1, math.nan, 0.0)
        if (q < self.q_lo).any() or (q > self.q_hi).any():
            j = int(np.argmax(np.maximum(self.q_lo - q, q - self.q_hi)))
            return self.note(POSITION_LIMIT, j, float(q[j]),
                             float(self.q_lo[j] if q[j] < self.q_lo[j] else self.q_hi[j]))
        if (np.abs(dq) > self.dq_stop).any():
            j = int(np.argmax(np.abs(dq) / self.dq_max))
            return self.note(VELOCITY_LIMIT, j, float(dq[j]), float(self.dq_max[j]))
        if position_error > self._pe_max:
            return self.note(POSITION_ERROR, -1, position_error, self._pe_max)
        if orientation_error > self._oe_max:
            return self.note(ORIENTATION_ERROR, -1, orientation_error, self._oe_max)
        if u_max <= 1.0:
            self.saturated_for = 0
            return OK
        np.minimum(u, self.cmd_max, out=self._clipped)
        np.maximum(self._clipped, self._neg_cmd_max, out=self._clipped)
        self.saturated_for += 1
        self.saturated_cycles_total += 1
        if self.saturated_for >= self.saturation_cycles:
            j = int(np.argmax(np.abs(u) / self.cmd_max))
            value = float(u[j])
            u[:] = self._clipped
            return self.note(SATURATION, j, value, float(self.cmd_max[j]))
        u[:] = self._clipped
        return OK

    def note(self, stop: Stop, joint: int = -1, value: float = 0.0, bound: float = 0.0) -> Stop:
        """Keep a stop and its numbers (``joint`` index or -1, the ``value`` that went beyond
        ``bound``) for :meth:`reason`; returns ``stop``. :meth:`check` notes its own; the run
        notes those it finds itself (the approach's joint error)."""
        self.found, self.joint, self.value, self.bound = stop, joint, value, bound
        return stop

    def reason(self, arm: str, t: float) -> str:
        """The stop as a sentence a user can act on (call after a stop, not in the loop)."""
        j = f"joint {self.joint + 1}" if self.joint >= 0 else ""
        c = self.found
        if c is NAN:
            return f"arm '{arm}': the state or the command became NaN at t = {t:.3f} s"
        if c is POSITION_LIMIT:
            return (f"arm '{arm}': {j} reached its position limit ({self.value:.3f} rad, limit "
                    f"{self.bound:.3f} rad) at t = {t:.3f} s; move the goal or the constraints away "
                    "from the edge of the workspace, or set a tracking.posture farther from the limit")
        if c is VELOCITY_LIMIT:
            return (f"arm '{arm}': {j} moved at {self.value:.2f} rad/s, beyond its limit "
                    f"{self.bound:.2f} rad/s, at t = {t:.3f} s; make the task longer (duration)")
        if c is SATURATION:
            what = "torque" if self.mode == TORQUE else "velocity"
            unit = "N m" if self.mode == TORQUE else "rad/s"
            return (f"arm '{arm}': {j} needed a {what} of {self.value:.2f} {unit} beyond its limit "
                    f"{self.bound:.2f} {unit} for {self.saturation_cycles} cycles at t = {t:.3f} s; "
                    "make the task slower (a longer duration) or the motion smaller")
        if c is POSITION_ERROR:
            return (f"arm '{arm}': tracking error {self.value * 1000:.3g} mm exceeded "
                    f"tracking.max_position_error = {self.bound * 1000:.3g} mm at t = {t:.3f} s")
        if c is ORIENTATION_ERROR:
            return (f"arm '{arm}': orientation error {self.value:.4f} rad exceeded "
                    f"tracking.max_orientation_error = {self.bound:.4f} rad at t = {t:.3f} s")
        return f"arm '{arm}': stopped ({c.value}) at t = {t:.3f} s"


class Hold:
    """Brings one arm to rest and holds it where it stopped (see the module docstring).

    Torque: ``τ = g + M (ω² (q_hold − q) − 2 ω q̇)``, saturated; velocity: each joint's
    velocity command ramps down to zero at half its acceleration limit.
    """

    def __init__(self, model: PandaModel, mode: int, dt: float, bandwidth: float = 20.0) -> None:
        self.model = model
        self.mode = mode
        self.dt = dt
        self.k = float(bandwidth)
        self.q_hold = np.zeros(7)
        self.command = Command(mode=mode)
        self.tau_max = np.asarray(model.limits.tau_max, float)
        self.dv = 0.5 * np.asarray(model.limits.ddq_max, float) * dt
        self._a = np.zeros(7)

    def start(self, state: RobotState, last: Command | None = None) -> None:
        """Latch the configuration to hold; ``last`` is the last command sent (velocity ramp)."""
        self.q_hold[:] = state.q
        if self.mode == VELOCITY:
            self.command.dq[:] = last.dq if last is not None and last.mode == VELOCITY else state.dq

    def step(self, state: RobotState) -> Command:
        cmd = self.command
        if self.mode == TORQUE:
            m = self.model
            m.update(state.q, state.dq)
            np.subtract(self.q_hold, state.q, out=self._a)
            self._a *= self.k * self.k
            self._a -= (2.0 * self.k) * state.dq
            np.matmul(m.mass_matrix(), self._a, out=cmd.tau)
            cmd.tau += m.gravity()
            np.clip(cmd.tau, -self.tau_max, self.tau_max, out=cmd.tau)
        else:
            v = cmd.dq
            np.clip(v, -np.inf, np.inf, out=v)
            shrink = np.minimum(np.abs(v), self.dv)
            v -= np.sign(v) * shrink
        return cmd
