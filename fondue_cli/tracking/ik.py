"""``ik``: joint velocities by inverse kinematics of the DP LQT's task velocity (3.2.1, 3.2.2).

Single integrator per axis (:mod:`.lqr`, R = 1/ω²): the converged DP policy with the plan's
own step as feedforward commands the task velocity

    ẋ* = (pₖ₊₁ − pₖ)/dt + k (pₖ − p) + k_i s_T − (dt/2) J̇_T q̇

The feedforward is the exact velocity of the plan over the step; the last term is the
second-order kinematics (2.1.2) of the step, ``p(q + dt q̇) = p + dt J q̇ + dt²/2 J̇ q̇``, so
that the arm lands on pₖ₊₁ to O(dt³). Orientation: the single-integrator LQT/MPC on S³
(:mod:`.orientation`) with the step's mean angular velocity as feedforward,
``w* = ũ + k φ + k_i s_R + f_k − (dt/2) J̇_R q̇`` (s the integral state of :mod:`.base`,
absent when ``integral`` = 0). Then ``q̇ = J⁺ [ẋ*; w*] + N sat(N_λ q̇₀)`` with the posture
``q̇₀ = k e(q)`` (4.2.4; e: towards q_stable and away from the joint limits, :mod:`.posture`)
in the nullspace, its speed bounded after the projection (:mod:`.priority`).

J⁺ is the damped pseudo-inverse with W = I, ``J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹`` (2.1.2 with the
identity weight; the thesis picks W = M), and N = I − J⁺J the orthogonal projector, so the
posture term is Liégeois' projected gradient: ``q̇₀ᵀ N q̇₀ ≥ 0``, the self-motion always
reduces ‖q_stable − q‖. With the M-weighted J⁺ the projector ``N_M = I − M⁻¹JᵀΛJ`` is
oblique and ``N_M q̇₀`` need not descend: M couples the self-motion with joints whose
posture error it cannot reduce. On tasks/vase.yaml, as joint 2 nears 0 and joints 1 and 3
line up, it drove them *away* from the posture, then, past the crossing, back at their
velocity limit (655 µm of error); with W = I the same path peaks at 55 % of the limit.
``osc`` and ``mpc`` resolve their tasks with W = M but project their posture orthogonally too
(:mod:`.priority`: the same oblique-projection effect stopped them on the FondueBot's first
motion).
"""

from __future__ import annotations

import numpy as np

from fondue_cli.backends.base import VELOCITY, RobotState

from .base import TaskTracker
from .lqr import axis_system, stationary_gain
from .orientation import OrientationPreview


class IKTracker(TaskTracker):
    """Velocity control: DP LQT (single integrator) → inverse kinematics."""

    name = "ik"
    mode = VELOCITY
    order = 1
    weighted = False

    def __init__(self, model, reference, **kw) -> None:
        super().__init__(model, reference, **kw)
        self.system = axis_system(1, self.dt, self.bandwidth, integral=self.integral)
        K, _ = stationary_gain(self.system)
        self.k_gain = float(K[0, 0])
        self._set_integral(self.system, K, self.k_gain)
        self._ui = np.zeros(6)
        self._v_R = self.task[3:]
        self._on_reference()

    def _on_reference(self) -> None:
        ref = self.ref
        self.preview = OrientationPreview(ref, self.system, self.horizon)
        mean_w = ref.w + 0.5 * ref.dt * ref.dw  # the step's mean angular velocity
        self.ff = np.ascontiguousarray(np.concatenate([ref.v_step, mean_w + self.preview.f], axis=1))
        self.ang = np.ascontiguousarray(mean_w[:, :, None])

    def _command(self, state: RobotState, k: int) -> None:
        m = self.model
        v = self.task
        np.multiply(self.e, self.k_gain, out=v)
        if self.ki:
            np.multiply(self.s, self.ki, out=self._ui)
            v += self._ui
        v += self.ff[k]
        np.multiply(m.jdot_qdot(), 0.5 * self.dt, out=self._ui)
        v -= self._ui
        self._v_R -= self.half_phi_cross(self.ang[k])[:, 0]
        dq0 = self.posture.velocity(state.q)
        self.resolver.velocity(m, v, dq0, self.command.dq, self.posture.max_speed)
