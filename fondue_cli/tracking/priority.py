"""Merge position, orientation and posture into one joint command (thesis 3.2.3, 4.2.4).

The task is ``[ẍ; ẇ] = J q̈ + J̇ q̇ = a*`` (accelerations, torque control) or
``[ẋ; w] = J q̇ = v*`` (velocities), J the 6×7 tool Jacobian with the position rows J_T first
and the orientation rows J_R last, plus a posture term x₀ (q̈₀ or q̇₀) in what is left.
Torques are resolved with the mass matrix as the weight, as the thesis's pseudo-inverse
(W = M, 2.1.2: the dynamically consistent J⁺); velocities (``weighted=False``, the ``ik``
tracker) with W = I, the plain damped J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹. Below, M stands for the
weight W of the resolution.

Priority (3.2.3) ``position``: the orientation acts only in the nullspace of the position
task, the posture in the nullspace of both. With ``r = a* − J̇q̇`` (or v*), J₁ the primary
rows, J₂ the secondary ones, and ``X = M⁻¹ Jᵀ``, ``A = J M⁻¹ Jᵀ`` split into blocks::

    Λ₁ = A₁₁⁻¹,  x₁ = X₁ Λ₁ r₁                                      (primary, exact)
    X₂' = X₂ − X₁ Λ₁ A₁₂ = N₁ M⁻¹ J₂ᵀ,   Λ₂ = (A₂₂ − A₁₂ᵀ Λ₁ A₁₂)⁻¹  (J₂ N₁, its OS inertia)
    x₂ = x₁ + X₂' Λ₂ (r₂ − J₂ x₁)                                   (secondary, in N₁)
    x = x₂ + N₂ x₀,   N₂ y = y' − X₂' Λ₂ J₂ y',  y' = y − X₁ Λ₁ J₁ y   (posture, in N₂)

(The thesis's ``q̇_pos + N_t q̇_orn`` projects an orientation command computed for the whole
arm, which then no longer achieves w; using ``(J₂ N₁)⁺`` does.) Every inverse is damped near
singularities (:func:`fondue_cli.robot.model.damped_inverse`).

The cycle. When the full 6-D task needs no damping (σ_min² of A = J M⁻¹ Jᵀ above the
model's threshold ε², proved cheaply by trace(A⁻¹) < 1/ε² as the model does), both tasks
are met exactly and the hierarchy *is* the stacked solution (A's smallest eigenvalue bounds
those of A₁₁ and of the Schur complement). Then, with the true Λ = A⁻¹, μ, p (2.1.3) and the
dynamically consistent J⁺ = M⁻¹JᵀΛ, N = I − J⁺J::

    τ = Jᵀ(Λ a* + μ + p) + Nᵀ(M q̈₀ + h)  =  Jᵀ y + M q̈₀ + h,   y = Λ (a* − J̇q̇ − J q̈₀)
    q̇ = J⁺ v* + N q̇₀                    =  q̇₀ + M⁻¹Jᵀ y,     y = Λ (v* − J q̇₀)

evaluated with one Cholesky factorisation each of M and of A (LAPACK and BLAS called
directly: numpy's dispatch costs more than 6×7 arithmetic);
``Nᵀ h`` keeps gravity from moving the nullspace (the thesis's τ leaves it out). Otherwise
(near a singularity) the damped hierarchy above runs on the model's M⁻¹. Priority ``none``
always stacks the two tasks (one damped 6-D inverse, the model's Λ and J⁺). Both branches
meet where the threshold is crossed: there λ² = 0 in both, and λ² (:class:`~fondue_cli.robot.
model.Damping`) grows continuously from 0 below it, so the command is continuous across the
switch (``tests/test_tracking_chains.py`` checks it).

The posture's nullspace (:mod:`.posture`). Whatever weight resolves the tasks, the posture's
own motion is chosen in the *orthogonal* nullspace of J, with the continuously damped
projector (no switch: λ₀ constant)::

    N_λ = I − Jᵀ(J Jᵀ + λ₀² I)⁻¹ J = Σ_null vᵢvᵢᵀ + Σ_range λ₀²/(σᵢ² + λ₀²) vᵢvᵢᵀ

(vᵢ, σᵢ: J's right singular vectors and values; λ₀ = ``posture_damping`` = 0.02, so that the
range leaks by 4 % at σ = 0.1 and the projector stays smooth through singularities), and
its speed is bounded after the projection, ``sat(v) = v min(1, v_max/‖v‖)``:

* velocity:  ``q̇ = J⁺ v* + N x₀``,  ``x₀ = sat(N_λ q̇₀)``;  with W = I and the exact
  solution ``N N_λ = N``, so that unsaturated this is exactly ``J⁺ v* + N q̇₀``;
* torque:    ``x₀ = k_d (sat(N_λ ν₀) − N_λ q̇)`` (:meth:`Resolver.nullspace_acceleration`),
  then ``τ`` above with ``q̈₀ = x₀``; ``J x₀`` (of the order of λ₀²/σ²) is kept in y, so the
  task is still met exactly.

Why not the dynamically consistent ``N_M = I − M⁻¹JᵀΛJ`` for the posture. With a 6-D task
the nullspace is one direction n (‖n‖ = 1) and ``N_M q̈₀ = n (nᵀM q̈₀)/(nᵀM n)``: the
self-motion follows the sign of ``nᵀM (q_s − q)``, not of ``nᵀ(q_s − q)``, the slope of
‖q_s − q‖² along the self-motion. M q̈₀ is no gradient (M varies with q), and with a large
posture error it can push the wrong way and feed itself: on the FondueBot's first motion
(tasks/fondue.yaml, "reach the bottle", ``osc``) ``nᵀ(q_s − q)`` stayed positive for 2.2 s
while ``nᵀM(q_s − q)/nᵀMn`` was negative, the arm drifted away from q_s, both signs flipped
at ‖q_s − q‖ = 1.4 rad, and the self-motion ran away (|nᵀq̇| 0.04 → 0.28 → 0.66 → 1.25 →
2.18 rad/s in 0.4 s, joints 1 and 3 counter-rotating) until joint 3 passed its velocity
limit. With N_λ the self-motion's sign is that of the descent of ‖q_s − q‖², as in ``ik``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import ddot as _dot
from scipy.linalg.blas import dgemm as _gemm
from scipy.linalg.blas import dgemv as _gemv
from scipy.linalg.blas import dsymv as _symv
from scipy.linalg.blas import dsyrk as _syrk
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs
from scipy.linalg.lapack import dtrtri as _trtri

from fondue_cli.robot.model import Damping, PandaModel, damped_inverse, weighted_pinv

PRIORITIES = ("position", "orientation", "none")

#: λ₀ of the posture's damped orthogonal projector N_λ (see the module docstring).
POSTURE_DAMPING = 0.02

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
        weighted: W = M (True) or W = I (False) in the pseudo-inverses of the tasks.
        posture_damping: λ₀ of the posture's projector N_λ (see the module docstring).
    """

    def __init__(self, priority: str = "position", weighted: bool = True,
                 posture_damping: float = POSTURE_DAMPING) -> None:
        if priority not in PRIORITIES:
            raise ValueError(f"priority must be one of {PRIORITIES}, not {priority!r}")
        self.priority = priority
        self.weighted = bool(weighted)
        self.posture_damping = float(posture_damping)
        self.r = np.zeros(6)
        self.stacked = True  # whether the last cycle used the undamped stacked solution
        self.prepared = False
        self.ok = False
        self.X = np.zeros((7, 6))
        self.cA = None
        # the posture's projection N_λ W of the columns W = [ν₀, q̇] (torque) or [q̇₀] (velocity)
        self._L0 = np.eye(6) * self.posture_damping**2
        self._B = np.zeros((6, 6), order="F")
        self.W = np.zeros((7, 2), order="F")
        self._coef = np.zeros(2)
        self.nu0 = self.W[:, 0]  # contiguous columns (Fortran order)
        self._w1 = self.W[:, 1]
        self._w01 = self.W[:, :1]
        self.x0 = np.zeros(7)
        # ‖N_λ ν₀‖ (rad/s) of the last cycle when beyond the bound, else -1 (not computed)
        self.posture_speed = -1.0

    def prepare(self, model: PandaModel) -> bool:
        """Factorise the cycle's M and A = J M⁻¹ Jᵀ (after ``model.update``; W = I: A = J Jᵀ);
        sets ``X = M⁻¹Jᵀ`` (7×6; W = I: Jᵀ) and returns whether the undamped stacked solution
        applies (see the module docstring). Called by :meth:`torque` / :meth:`velocity`
        unless already done."""
        self.prepared = True
        self.ok = False
        JT = model.jacobian().T  # Fortran-ordered: BLAS and LAPACK take it without a copy
        if self.weighted:
            cM, info = _potrf(model.mass_matrix_upper())  # reads the upper triangle only
            if info != 0:
                self.X = model.mass_matrix_inverse() @ JT
                return False
            self.X, info = _potrs(cM, JT)
        else:
            self.X = JT
        if self.priority == "none":
            return False
        cA, info = _potrf(_gemm(1.0, JT, self.X, trans_a=1), overwrite_a=1)  # A = J X
        if info != 0:
            return False
        damping = model.damping
        if isinstance(damping, Damping):
            if damping.threshold > 0.0:
                inv, info = _trtri(cA)  # ‖L⁻¹‖²_F = trace(A⁻¹) ≥ 1/σ_min²
                inv = inv.reshape(-1, order="F")
                if info != 0 or _dot(inv, inv) * damping.threshold ** 2 >= 1.0:
                    return False
        elif float(damping) > 0.0:
            return False  # a constant damping: always the damped path
        self.cA = cA
        self.ok = True
        return True

    def _project(self, JT: np.ndarray, W: np.ndarray) -> None:
        """``W ← N_λ W`` in place (W: 7×m, Fortran-ordered; see the module docstring)."""
        B = self._B
        np.copyto(B, self._L0)
        _syrk(1.0, JT, beta=1.0, c=B, trans=1, overwrite_c=1)  # J Jᵀ + λ₀² I (upper)
        cB, info = _potrf(B, overwrite_a=1)
        if info != 0:  # only with NaN in J: no posture (the guard stops on the NaN)
            W[:] = 0.0
            return
        Y, info = _potrs(cB, _gemm(1.0, JT, W, trans_a=1), overwrite_b=1)
        _gemm(-1.0, JT, Y, beta=1.0, c=W, overwrite_c=1)

    def nullspace_acceleration(self, model: PandaModel, nu0: np.ndarray, dq: np.ndarray,
                               kd: float, max_speed: float = math.inf) -> np.ndarray:
        """The posture's joint acceleration ``x₀ = k_d (sat(N_λ ν₀) − N_λ q̇)`` (7, a
        preallocated array): a damper of gain k_d towards the nullspace velocity N_λ ν₀,
        bounded to ``max_speed`` (rad/s, 2-norm); pass it to :meth:`torque` as q̈₀. With
        ν₀ = k e/2 and k_d = 2k it is ``N_λ (k² e − 2k q̇)`` unbounded (:mod:`.posture`).
        ``nu0`` may be :attr:`nu0` (this resolver's buffer, written in place by
        :meth:`~.posture.Posture.spring`: no copy)."""
        if nu0 is not self.nu0:
            self.nu0[:] = nu0
        self._w1[:] = dq
        W = self.W
        self._project(model.jacobian().T, W)
        p = self.nu0
        s = _dot(p, p)
        c = self._coef
        if s <= max_speed * max_speed:
            self.posture_speed = -1.0  # not computed: within the bound
            c[0] = kd
        else:
            self.posture_speed = math.sqrt(s)
            c[0] = kd * max_speed / self.posture_speed
        c[1] = -kd
        np.matmul(W, c, out=self.x0)
        return self.x0

    def torque(self, model: PandaModel, a: np.ndarray, ddq0: np.ndarray, out: np.ndarray) -> None:
        """``out = τ`` realising the task acceleration ``a`` (6) with the posture q̈₀ (7) in
        the nullspace: ``τ = Jᵀ(Λa + μ + p) + Nᵀ(M q̈₀ + h)`` (see the module docstring; the
        trackers pass the bounded orthogonal :meth:`nullspace_acceleration` as q̈₀)."""
        JT = model.jacobian().T
        r = self.r
        np.subtract(a, model.jdot_qdot(), out=r)
        if not self.prepared:
            self.prepare(model)
        self.prepared = False
        if self.ok:
            self.stacked = True
            _gemv(-1.0, JT, ddq0, 1.0, r, trans=1, overwrite_y=1)  # r −= J q̈₀
            y, _ = _potrs(self.cA, r, overwrite_b=1)
            np.copyto(out, model.nonlinear_effects())
            _symv(1.0, model.mass_matrix_upper(), ddq0, 1.0, out, overwrite_y=1)  # += M q̈₀
            _gemv(1.0, JT, y, 1.0, out, overwrite_y=1)  # += Jᵀ y
        elif self.priority == "none":
            self.stacked = True
            _gemv(-1.0, JT, ddq0, 1.0, r, trans=1, overwrite_y=1)
            np.matmul(JT, model.task_inertia() @ r, out=out)
            out += model.mass_matrix() @ ddq0
            out += model.nonlinear_effects()
        else:
            self.stacked = False
            ddq = hierarchical(JT.T, model.mass_matrix_inverse(), r, ddq0, self.priority, model.damping)
            np.matmul(model.mass_matrix(), ddq, out=out)
            out += model.nonlinear_effects()

    def velocity(self, model: PandaModel, v: np.ndarray, dq0: np.ndarray, out: np.ndarray,
                 max_speed: float = math.inf) -> None:
        """``out = q̇`` realising the task velocity ``v`` (6) with the posture q̇₀ (7) in the
        nullspace: ``q̇ = J⁺ v + N x₀``, ``x₀ = sat(N_λ q̇₀)`` bounded to ``max_speed`` (rad/s,
        2-norm; see the module docstring). W = M (``weighted``) projects q̇₀ obliquely,
        with N_M instead of N_λ (a comparison for the tests, no tracker's choice)."""
        J = model.jacobian()
        JT = J.T
        if not self.prepared:
            self.prepare(model)
        self.prepared = False
        x0 = self.x0
        if self.weighted:
            x0[:] = dq0 - model.weighted_pinv() @ (J @ dq0)
        else:
            w = self._w01
            w[:, 0] = dq0
            self._project(JT, w)
            x0[:] = w[:, 0]
        s = _dot(x0, x0)
        if s > max_speed * max_speed:
            self.posture_speed = math.sqrt(s)
            x0 *= max_speed / self.posture_speed
        else:
            self.posture_speed = -1.0
        r = self.r
        np.copyto(r, v)
        _gemv(-1.0, JT, x0, 1.0, r, trans=1, overwrite_y=1)  # r = v − J x₀
        if self.ok:
            self.stacked = True
            y, _ = _potrs(self.cA, r, overwrite_b=1)
            np.copyto(out, x0)
            _gemv(1.0, self.X, y, 1.0, out, overwrite_y=1)  # += X y
        elif self.priority == "none":
            self.stacked = True
            Jp = model.weighted_pinv() if self.weighted else weighted_pinv(J, damping=model.damping)
            np.matmul(Jp, r, out=out)
            out += x0
        else:
            self.stacked = False
            W_inv = model.mass_matrix_inverse() if self.weighted else _EYE7
            out[:] = hierarchical(J, W_inv, v, x0, self.priority, model.damping)
