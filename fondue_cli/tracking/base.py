"""What every task-space tracker shares: the reference, the model update, the errors.

A tracker follows one arm's :class:`~.reference.Reference` from the time given to
:meth:`TaskTracker.start`; :meth:`TaskTracker.step` reads a
:class:`~fondue_cli.backends.base.RobotState` and returns the tracker's own preallocated
:class:`~fondue_cli.backends.base.Command`. ``step`` does no I/O, formats nothing and
allocates (almost) nothing: the same object runs on the simulator and on the real robot.
After each step, ``k`` (sample of the reference), ``position_error`` (m) and
``orientation_error`` (rad, the angle of R_plan Rᵀ) describe the cycle, and
``model.pose()`` is the tool pose used.

Per cycle, with ``e = [p_plan − p; φ]``, ``φ = log(R_plan Rᵀ)`` (world axes: the rotation
vector of ε_plan ⊗ ε*, i.e. the orientation error in the chart of the current orientation,
see :mod:`.orientation`) and the measured task velocity ``ν = J q̇ − lag J̇ q̇``
(:class:`~fondue_cli.backends.base.Discretization`), a subclass turns (e, ν) into the task
command ``self.task`` and the joint command.

Integral action (``integral`` = ω_I > 0, :mod:`.lqr`): the LQT's augmented state ``s``
(6, [position; orientation], world axes) is the leaky integral of e, updated after the
command, ``s ← clip(ρ s + dt e, ±s_max)``; the command uses ``k_i s``. The clamp ``s_max``
lets the integral push at most as hard as the proportional term does at the task's error
bound (``k_i s_max = k_p e_max``, e_max = tracking.max_position_error and
max_orientation_error). The orientation's integral sums φ in world axes: the charts of
nearby orientations agree to first order in φ.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.linalg.blas import daxpy as _axpy
from scipy.linalg.blas import dgemv as _gemv
from scipy.linalg.blas import dscal as _scal

from fondue_cli.backends.base import Command, RobotState
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.panda import READY_Q

from .orientation import OrientationPreview
from .posture import Posture
from .priority import Resolver
from .reference import Reference

_log3 = pin.log3


class TaskTracker:
    """Base class: see the module docstring. Subclasses implement :meth:`_command`."""

    name = "tracker"
    mode = 0
    order = 2
    weighted = True  # M-weighted resolution (torque control); False: J⁺ with W = I

    def __init__(self, model: PandaModel, reference: Reference, *, priority: str = "position",
                 bandwidth: float = 50.0, horizon: int = 20, posture: np.ndarray | None = None,
                 posture_bandwidth: float = 5.0, integral: float = 0.0,
                 max_position_error: float | None = 0.01, max_orientation_error: float | None = 0.1
                 ) -> None:
        self.model = model
        self.ref = reference
        self.disc = reference.disc
        self.dt = reference.dt
        self.bandwidth = float(bandwidth)
        self.horizon = int(horizon)
        self.integral = float(integral)
        self.resolver = Resolver(priority, weighted=self.weighted)
        self.posture = Posture(posture if posture is not None else np.array(READY_Q), posture_bandwidth,
                               model.limits)
        self.command = Command(mode=self.mode)
        self.t0 = 0.0
        self.k = 0
        self.position_error = 0.0
        self.orientation_error = 0.0
        # the LQT's error state [e; ev; s] in one buffer (ev: the velocity error of the
        # double integrator, s: the integral), so that a policy is one matrix product
        self.xi = np.zeros(18)
        self.e = self.xi[0:6]  # [p_plan − p; φ]
        self._e_pos = self.e[:3]
        self.phi = self.e[3:]
        self.nu = np.zeros(6)  # measured task velocity (lag-corrected)
        self._cross = np.zeros((3, 2))
        self.task = np.zeros(6)  # the task command: acceleration or velocity [linear; angular]
        self._RRt = np.zeros((3, 3))
        self._skew = np.zeros((3, 3))
        self.preview: OrientationPreview | None = None
        # the integral state (see the module docstring); gains set by the subclass
        self.s = self.xi[12:18]
        self.s_max = np.full(6, np.inf)
        self._s_min = np.full(6, -np.inf)
        self.rho = 1.0
        self._dt_rho = self.dt
        self.ki = 0.0
        self._lag = self.disc.lag if self.order == 2 and self.disc.semi_implicit else 0.0
        self.e_max = np.array([max_position_error or 0.01] * 3 + [max_orientation_error or 0.1] * 3)

    def _on_reference(self) -> None:
        """Hook: precompute what depends on the reference."""

    def _set_integral(self, system, K: np.ndarray, kp: float) -> None:
        """Take k_i, ρ and the clamp from the augmented axis system and its gain K (1, n)."""
        if not system.integral:
            return
        self.ki = float(K[0, -1])
        self.rho = float(system.A[-1, -1])
        self._dt_rho = self.dt / self.rho
        self.s_max[:] = kp * self.e_max / self.ki
        self._s_min[:] = -self.s_max

    def start(self, t0: float, integral: np.ndarray | None = None) -> None:
        """Sample 0 of the reference is at backend time ``t0`` (s). ``integral``: the
        integral state to start from (the settling tracker's ``s``), else zero."""
        self.t0 = float(t0)
        if integral is None:
            self.s[:] = 0.0
        else:
            self.s[:] = integral

    def sample(self, t: float) -> int:
        """Reference sample for backend time t (clipped to the held end)."""
        return self.ref.index(int(math.floor((t - self.t0) / self.dt + 0.5)))

    def step(self, state: RobotState) -> Command:
        """One control cycle: update the model at (q, q̇), compute errors, command."""
        m = self.model
        m.update(state.q, state.dq)
        k = self.k = self.sample(state.t)
        self.posture.at(k)  # a followed joint plan's sample (no-op without one)
        ref = self.ref
        p, R = m.pose()
        e = self.e
        np.subtract(ref.p[k], p, out=self._e_pos)
        np.matmul(ref.R[k], R.T, out=self._RRt)
        self.phi[:] = _log3(self._RRt)
        ex, ey, ez, wx, wy, wz = e.tolist()
        self.position_error = math.sqrt(ex * ex + ey * ey + ez * ez)
        self.orientation_error = math.sqrt(wx * wx + wy * wy + wz * wz)
        if self._lag:  # ν = J q̇ − lag J̇q̇ (BLAS: y ← α A x + β y)
            np.copyto(self.nu, m.jdot_qdot())
            _gemv(1.0, m.jacobian().T, state.dq, -self._lag, self.nu, trans=1, overwrite_y=1)
        else:
            np.matmul(m.jacobian(), state.dq, out=self.nu)
        self._command(state, k)
        if self.ki:  # s ← clip(ρ s + dt e, ±s_max) = clip(ρ (s + (dt/ρ) e))
            s = self.s
            _axpy(e, s, a=self._dt_rho)
            _scal(self.rho, s)
            np.minimum(s, self.s_max, out=s)
            np.maximum(s, self._s_min, out=s)
        return self.command

    def _command(self, state: RobotState, k: int) -> None:
        raise NotImplementedError

    def half_phi_cross(self, W: np.ndarray) -> np.ndarray:
        """``½ φ × W`` for the columns of W (3, n): the first-order parallel transport of
        reference angular vectors from the planned to the current orientation's tangent
        space on S³ is ``w − ½ φ × w`` (see :mod:`.orientation`). W has one or two columns;
        the result is a preallocated array, overwritten at the next call."""
        S = self._skew
        x, y, z = (0.5 * self.phi).tolist()
        S[0, 1], S[0, 2], S[1, 2] = -z, y, -x
        S[1, 0], S[2, 0], S[2, 1] = z, -y, x
        out = self._cross if W.shape[1] == 2 else self._cross[:, :1]
        np.matmul(S, W, out=out)
        return out
