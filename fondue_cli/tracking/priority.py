"""Merge position, orientation and posture into one joint command (thesis 3.2.3, 4.2.4).

The task is ``[ẍ; ẇ] = J q̈ + J̇ q̇ = a*`` (accelerations, torque control) or
``[ẋ; w] = J q̇ = v*`` (velocities), J the 6×7 tool Jacobian with the position rows J_T first
and the orientation rows J_R last, plus a posture term x₀ (q̈₀ or q̇₀) in what is left.
Torques are resolved with the mass matrix as the weight, as the thesis's pseudo-inverse
(W = M, 2.1.2: the dynamically consistent J⁺); velocities (``weighted=False``, the ``ik``
tracker) with W = I, the plain damped J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹, whose nullspace projector is
orthogonal: the posture then always descends ‖q_stable − q‖ (see :mod:`.ik` for why). Below, M stands for the weight W of the resolution.

Priority (3.2.3) ``position``: the orientation acts only in the nullspace of the position
task, the posture in the nullspace of both. With ``r = a* − J̇q̇`` (or v*), J₁ the primary
rows, J₂ the secondary ones, and ``X = M⁻¹ Jᵀ``, ``A = J M⁻¹ Jᵀ`` split into blocks::

    Λ₁ = A₁₁⁻¹,  x₁ = X₁ Λ₁ r₁                                      (primary, exact)
    X₂' = X₂ − X₁ Λ₁ A₁₂ = N₁ M⁻¹ J₂ᵀ,   Λ₂ = (A₂₂ − A₁₂ᵀ Λ₁ A₁₂)⁻¹  (J₂ N₁, its OS inertia)
    x₂ = x₁ + X₂' Λ₂ (r₂ − J₂ x₁)                                   (secondary, in N₁)
    x = x₂ + N₂ x₀,   N₂ y = y' − X₂' Λ₂ J₂ y',  y' = y − X₁ Λ₁ J₁ y   (posture, in N₂)

(The thesis's ``q̇_pos + N_t q̇_orn`` projects an orientation command computed for the whole
arm, which then no longer achieves w; using ``(J₂ N₁)⁺`` does.) Every inverse is damped near singularities (:func:`fondue_cli.robot.model.damped_inverse`).

The cycle. When the full 6-D task needs no damping (σ_min² of A = J M⁻¹ Jᵀ above the
model's threshold ε², proved cheaply by trace(A⁻¹) < 1/ε² as the model does), both tasks
are met exactly and the hierarchy *is* the stacked solution (A's smallest eigenvalue bounds
those of A₁₁ and of the Schur complement). Then, with the true Λ = A⁻¹, μ, p (2.1.3) and the
dynamically consistent J⁺ = M⁻¹JᵀΛ, N = I − J⁺J::

    τ = Jᵀ(Λ a* + μ + p) + Nᵀ(M q̈₀ + h)  =  Jᵀ y + M q̈₀ + h,   y = Λ (a* − J̇q̇ − J q̈₀)
    q̇ = J⁺ v* + N q̇₀                    =  q̇₀ + M⁻¹Jᵀ y,     y = Λ (v* − J q̇₀)

evaluated with one Cholesky factorisation each of M and of A (LAPACK, ~10 µs for both);
``Nᵀ h`` keeps gravity from moving the nullspace (the thesis's τ leaves it out). Otherwise
(near a singularity) the damped hierarchy above runs on the model's M⁻¹. Priority ``none``
always stacks the two tasks (one damped 6-D inverse, the model's Λ and J⁺).
"""

from __future__ import annotations

import numpy as np

from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs
from scipy.linalg.lapack import dtrtri as _trtri

from fondue_cli.robot.model import Damping, PandaModel, damped_inverse, weighted_pinv

PRIORITIES = ("position", "orientation", "none")

_EYE7 = np.eye(7)
_EYE7.flags.writeable = False
_T = slice(0, 3)
_R = slice(3, 6)


def hierarchical(J: np.ndarray, Minv: np.ndarray, r: np.ndarray, x0: np.ndarray,
                 first: str, damping: Damping | float) -> np.ndarray:
    """Two-level M-weighted resolution of ``J x = r`` (rows ``first`` before the others),
    then ``x0`` in the remaining nullspace. See the module docstring. Returns x (7,)."""
    i1, i2 = (_T, _R) if first == "position" else (_R, _T)
    X = Minv @ J.T
    A = J @ X
    J1, J2 = J[i1], J[i2]
    X1, X2 = X[:, i1], X[:, i2]
    L1, _ = damped_inverse(A[i1, i1], damping)
    A12 = A[i1, i2]
    L1A12 = L1 @ A12
    X2p = X2 - X1 @ L1A12
    L2, _ = damped_inverse(A[i2, i2] - A12.T @ L1A12, damping)
    x = X1 @ (L1 @ r[i1])
    x = x + X2p @ (L2 @ (r[i2] - J2 @ x))
    y = x0 - X1 @ (L1 @ (J1 @ x0))
    y = y - X2p @ (L2 @ (J2 @ y))
    return x + y


class Resolver:
    """Turns the cycle's task command into joint torques or velocities (preallocated).

    Args:
        priority: ``position`` | ``orientation`` | ``none`` (see the module docstring).
        weighted: W = M (True) or W = I (False) in the pseudo-inverses.
    """

    def __init__(self, priority: str = "position", weighted: bool = True) -> None:
        if priority not in PRIORITIES:
            raise ValueError(f"priority must be one of {PRIORITIES}, not {priority!r}")
        self.priority = priority
        self.weighted = bool(weighted)
        self.r = np.zeros(6)
        self.y = np.zeros(7)
        self._r6 = np.zeros(6)
        self._t7 = np.zeros(7)
        self.stacked = True  # whether the last cycle used the undamped stacked solution
        self.prepared = False
        self.ok = False
        self.X = np.zeros((7, 6))
        self.cA = None
        self._A = np.zeros((6, 6), order="F")

    def prepare(self, model: PandaModel) -> bool:
        """Factorise the cycle's M and A = J M⁻¹ Jᵀ (after ``model.update``; W = I: A = J Jᵀ);
        sets ``X = M⁻¹Jᵀ`` (7×6; W = I: Jᵀ) and returns whether the undamped stacked solution
        applies (see the module docstring). Called by :meth:`torque` / :meth:`velocity`
        unless already done."""
        self.prepared = True
        self.ok = False
        J = model.jacobian()
        if self.weighted:
            cM, info = _potrf(model.mass_matrix())
            if info != 0:
                self.X = model.mass_matrix_inverse() @ J.T
                return False
            self.X, info = _potrs(cM, J.T)
        else:
            self.X = J.T
        if self.priority == "none":
            return False
        np.matmul(J, self.X, out=self._A)
        cA, info = _potrf(self._A, overwrite_a=1)
        if info != 0:
            return False
        damping = model.damping
        if isinstance(damping, Damping):
            if damping.threshold > 0.0:
                inv, info = _trtri(cA)
                inv = inv.reshape(36)
                if info != 0 or float(inv @ inv) * damping.threshold ** 2 >= 1.0:
                    return False
        elif float(damping) > 0.0:
            return False  # a constant damping: always the damped path
        self.cA = cA
        self.ok = True
        return True

    def torque(self, model: PandaModel, a: np.ndarray, ddq0: np.ndarray, out: np.ndarray) -> None:
        """``out = τ`` realising the task acceleration ``a`` (6) with the posture q̈₀ (7)."""
        J = model.jacobian()
        r = self.r
        np.subtract(a, model.jdot_qdot(), out=r)
        np.matmul(J, ddq0, out=self._r6)
        r -= self._r6
        if not self.prepared:
            self.prepare(model)
        self.prepared = False
        if self.ok:
            self.stacked = True
            np.matmul(J.T, _potrs(self.cA, r, overwrite_b=1)[0], out=out)
        elif self.priority == "none":
            self.stacked = True
            np.matmul(J.T, model.task_inertia() @ r, out=out)
        else:
            self.stacked = False
            np.subtract(a, model.jdot_qdot(), out=r)
            ddq = hierarchical(J, model.mass_matrix_inverse(), r, ddq0, self.priority, model.damping)
            np.matmul(model.mass_matrix(), ddq, out=out)
            out += model.nonlinear_effects()
            return
        np.matmul(model.mass_matrix(), ddq0, out=self._t7)
        out += self._t7
        out += model.nonlinear_effects()

    def velocity(self, model: PandaModel, v: np.ndarray, dq0: np.ndarray, out: np.ndarray) -> None:
        """``out = q̇`` realising the task velocity ``v`` (6) with the posture q̇₀ (7)."""
        J = model.jacobian()
        r = self.r
        np.matmul(J, dq0, out=r)
        np.subtract(v, r, out=r)
        if not self.prepared:
            self.prepare(model)
        self.prepared = False
        if self.ok:
            self.stacked = True
            np.matmul(self.X, _potrs(self.cA, r, overwrite_b=1)[0], out=out)
        elif self.priority == "none":
            self.stacked = True
            Jp = model.weighted_pinv() if self.weighted else weighted_pinv(J, damping=model.damping)
            np.matmul(Jp, r, out=out)
        else:
            self.stacked = False
            W_inv = model.mass_matrix_inverse() if self.weighted else _EYE7
            out[:] = hierarchical(J, W_inv, v, dq0, self.priority, model.damping)
            return
        out += dq0
