"""``osc``: operational space control of the DP LQT's task acceleration (thesis 3.2.1, 3.2.2).

Position: the double-integrator DP LQT of 2.2.2 per axis (:mod:`.lqr`), whose converged
policy with the plan's own control as feedforward is::

    ẍ* = ūₖ + k_p (pₖ − p) + k_v (wₖ − ν_T) + k_i s_T

(ū, w, ν per :class:`~fondue_cli.backends.base.Discretization`; s the integral state of
:mod:`.base`, absent when ``integral`` = 0). Orientation: the LQT/MPC on S³ of :mod:`.orientation`,
``ẇ* = ũₖ + k_p φ + k_v (w̃ₖ − ν_R) + k_i s_R + f_k``, φ = log(R_plan Rᵀ), with
the reference's angular velocity and acceleration transported to the current orientation
and f_k the horizon's defect term. The torque is ``τ = Jᵀ(Λ [ẍ*; ẇ*] + μ + p) + Nᵀ(M q̈₀ + h)``
with the true Λ (2.1.3): the thesis's "identity Λ" hotfix (4.1.3) is not needed — Λ's small
rotational rows are the wrist's small inertia, and the exact model accelerates it as asked.

The posture (:mod:`.posture`) is a damper towards a bounded nullspace velocity,
``q̈₀ = 2k (sat(N_λ k e/2) − N_λ q̇)`` (= ``N_λ (k² e − 2k q̇)`` unbounded), with N_λ the
*orthogonal* projector (:meth:`~.priority.Resolver.nullspace_acceleration`): Nᵀ M q̈₀ then
accelerates the self-motion down ‖q_stable − q‖², where the thesis's ``Nᵀ M (k² e − 2k q̇)``
(the dynamically consistent, M-weighted projection) follows ``nᵀM e`` and ran away on the
FondueBot's first motion (see :mod:`.priority`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.blas import dgemv as _gemv

from fondue_cli.backends.base import TORQUE, RobotState

from .base import TaskTracker
from .lqr import axis_system, stationary_gain
from .orientation import OrientationPreview


class OSCTracker(TaskTracker):
    """Torque control: DP LQT position + manifold LQT/MPC orientation → OS dynamics."""

    name = "osc"
    mode = TORQUE
    order = 2

    def __init__(self, model, reference, **kw) -> None:
        super().__init__(model, reference, **kw)
        self.system = axis_system(2, self.dt, self.bandwidth, self.disc.semi_implicit, self.integral)
        K, _ = stationary_gain(self.system)
        self.kp, self.kv = float(K[0, 0]), float(K[0, 1])
        self._set_integral(self.system, K, self.kp)
        self._ev = self.xi[6:12]
        # the policy's gains on [e; ev; s]: G = [k_p I, k_v I, k_i I] (6×18)
        self.G = np.hstack([self.kp * np.eye(6), self.kv * np.eye(6), self.ki * np.eye(6)])
        self._GT = self.G.T  # Fortran-ordered, for BLAS
        self._ev_R = self._ev[3:]
        self._a_R = self.task[3:]
        self._nu0 = self.resolver.nu0  # the posture writes ν₀ into the resolver's buffer
        self._on_reference()

    def _on_reference(self) -> None:
        ref = self.ref
        self.preview = OrientationPreview(ref, self.system, self.horizon)
        # per sample: [v_ref; w_ref], [ū; ũ + f], and the angular pair for the transport
        self.vel = np.ascontiguousarray(np.concatenate([ref.v_ref, ref.w_ref], axis=1))
        self.ff = np.ascontiguousarray(np.concatenate([ref.a_ff, ref.dw_ff + self.preview.f], axis=1))
        self.ang = np.ascontiguousarray(np.stack([ref.w_ref, ref.dw_ff], axis=2))  # (n, 3, 2)

    def _gains(self, k: int, e: np.ndarray, ev: np.ndarray, out: np.ndarray) -> None:
        """``out = ff + k_p e + k_v ev + k_i s`` (6): the LQT's policy (mpc changes the
        position rows)."""
        np.copyto(out, self.ff[k])
        _gemv(1.0, self._GT, self.xi, 1.0, out, trans=1, overwrite_y=1)  # e, ev: views of xi

    def _command(self, state: RobotState, k: int) -> None:
        ev = self._ev
        np.subtract(self.vel[k], self.nu, out=ev)
        T = self.half_phi_cross(self.ang[k])  # ½ φ × [w_ref, ũ]
        self._ev_R -= T[:, 0]
        a = self.task
        self._gains(k, self.e, ev, a)
        self._a_R -= T[:, 1]
        P = self.posture
        nu0 = P.spring(state.q, self._nu0)  # written into the resolver's buffer
        ddq0 = self.resolver.nullspace_acceleration(self.model, nu0, state.dq, 2.0 * P.k, P.max_speed)
        self.resolver.torque(self.model, a, ddq0, self.command.tau)
