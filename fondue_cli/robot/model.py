"""Kinematics and dynamics of the Panda arm with Pinocchio, for planning and 1 kHz control.

Symbols follow the thesis (2.1.2 robot kinematics, 2.1.3 robot dynamics):

* ``q``, ``dq`` (q̇): the 7 arm joint positions and velocities;
* ``J`` (6×7): the tool-frame Jacobian, ``J q̇ = [ẋ; w]`` with the linear velocity ẋ of the
  tool point first and the angular velocity w second, both in world axes (Pinocchio's
  ``LOCAL_WORLD_ALIGNED``);
* ``J̇q̇`` (6): the acceleration drift, ``[ẍ; ẇ] = J q̈ + J̇ q̇`` (2.1.2, second order
  kinematics);
* ``M`` (7×7), ``C q̇``, ``g``, ``h = C q̇ + g``: joint-space dynamics
  ``τ + τ_ext = M q̈ + C q̇ + g`` (2.1.3);
* ``Λ``, ``μ``, ``p``: operational space dynamics ``F = Λ [ẍ; ẇ] + μ + p`` (2.1.3).

The model is the ``example-robot-data`` Panda URDF (Gaz et al. 2019 inertias, see
:mod:`fondue_cli.robot.panda`) with the two finger joints locked by
``pin.buildReducedModel`` at a fixed opening: a 7-DoF arm whose hand and fingers are
rigid bodies of the last link. An optional base placement puts ``panda_link0`` in the world;
every position, rotation, Jacobian and the gravity direction are then in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotri as _potri

from . import panda

#: Default finger joint position (m, each finger): fully open, as after the gripper's
#: ``homing()``; the gripper opening is then 2 × 0.04 = 0.08 m. The fingers (15 g each)
#: move symmetrically, so the opening leaves g unchanged and changes M by at most
#: 2 × 0.015 × 0.04² = 4.8e-5 kg m² between closed and open.
DEFAULT_FINGER_POSITION = panda.FINGER_MAX

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class JointLimits:
    """Published joint limits of a Franka arm (see :mod:`fondue_cli.robot.panda`), shape (7,)."""

    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray
    ddq_max: np.ndarray
    dddq_max: np.ndarray

    def margin(self, q: np.ndarray) -> np.ndarray:
        """Each joint's distance to its nearer position limit as a fraction of its range,
        ``min(q − q_min, q_max − q) / (q_max − q_min)`` (0 at a limit, 0.5 mid-range), for q
        of any leading shape (..., 7)."""
        return np.minimum(q - self.q_min, self.q_max - q) / (self.q_max - self.q_min)


PANDA_LIMITS = JointLimits(
    panda.Q_MIN, panda.Q_MAX, panda.DQ_MAX, panda.TAU_MAX, panda.DDQ_MAX, panda.DDDQ_MAX
)
FR3_LIMITS = JointLimits(
    panda.FR3_Q_MIN, panda.FR3_Q_MAX, panda.FR3_DQ_MAX, panda.FR3_TAU_MAX, panda.FR3_DDQ_MAX, panda.FR3_DDDQ_MAX
)
#: The limits of each robot model (``robot:`` of a task's arm): same kinematics, other limits.
LIMITS = {"panda": PANDA_LIMITS, "fr3": FR3_LIMITS}


def identify(q_min: ArrayLike, q_max: ArrayLike, dq_max: ArrayLike, tol: float = 1e-3) -> str | None:
    """Which robot model has these joint limits (rad, rad/s; (7,) each): the one of
    :data:`LIMITS` whose range and velocity limits all lie within ``tol`` of them, else None.
    The FCI does not name the robot; its URDF's ``<limit>`` tags tell a Panda from an FR3
    (their ranges differ by 0.15 rad on joint 1, their velocity limits by 0.445 rad/s)."""
    got = np.concatenate([np.asarray(q_min, float), np.asarray(q_max, float), np.asarray(dq_max, float)])
    for name, lim in LIMITS.items():
        want = np.concatenate([lim.q_min, lim.q_max, lim.dq_max])
        if got.shape == want.shape and float(np.abs(got - want).max()) <= tol:
            return name
    return None


def limits_of(robot: str) -> JointLimits:
    """The joint limits of ``robot`` (``panda`` or ``fr3``)."""
    try:
        return LIMITS[robot]
    except KeyError:
        raise ValueError(f"unknown robot {robot!r}: fondue knows {', '.join(LIMITS)}") from None


@dataclass(frozen=True)
class Damping:
    """Damping that rises near singularities (damped least squares, Nakamura & Hanafusa
    1986; this λ² rule as in Chiaverini 1997).

    With σ_min the smallest singular value of ``J W^{-1/2}`` (so σ_min² is the smallest
    eigenvalue of ``J W⁻¹ Jᵀ``)::

        λ² = 0                                  if σ_min ≥ ε
        λ² = λ_max² (1 − (σ_min / ε)²)          if σ_min < ε

    so the pseudo-inverse is exact away from singularities. ``threshold`` is ε,
    ``max_damping`` is λ_max. With the default λ_max = ε, every eigenvalue σ² + λ² of the
    damped ``J W⁻¹ Jᵀ + λ² I`` below ε² becomes exactly ε²: the gain σ/(σ² + λ²) of J⁺
    never exceeds 1/ε and Λ's eigenvalues never exceed 1/ε² (400 kg). With ``W = M``
    the singular values of ``J M^{-1/2}`` are 1/sqrt(kg) (translation) and 1/(sqrt(kg) m)
    (rotation): over uniformly random Panda configurations their minimum has median 0.23
    and 5th percentile 0.03; at READY_Q it is 0.29. With ``W = I`` σ_min(J) has median
    0.09 and is 0.22 at READY_Q.
    """

    threshold: float = 0.05
    max_damping: float = 0.05

    def lambda2(self, sigma_min: float) -> float:
        """λ² for a smallest singular value ``sigma_min``."""
        if sigma_min >= self.threshold:
            return 0.0
        return self.max_damping**2 * (1.0 - (sigma_min / self.threshold) ** 2)


DEFAULT_DAMPING = Damping()


_HALF_UPPER: dict[int, np.ndarray] = {}


def symmetrize_upper(U: np.ndarray, out: np.ndarray, scratch: np.ndarray | None = None) -> np.ndarray:
    """``out = triu(U) + triu(U, 1)ᵀ``: the symmetric matrix whose upper triangle is U's.

    Pinocchio's ``crba`` and ``computeMinverse`` and LAPACK's ``potri`` fill only the upper
    triangle. Done as ``H = U ∘ mask; out = H + Hᵀ`` with mask 1 above the diagonal, 1/2 on
    it and 0 below, which is exact and much faster than ``np.triu`` on small matrices.
    ``scratch`` (n×n, not ``out``) holds H; without it H is written into ``out`` and the
    sum, whose operands then overlap, is buffered by numpy (slower).
    """
    n = U.shape[0]
    mask = _HALF_UPPER.get(n)
    if mask is None:
        mask = _HALF_UPPER[n] = np.triu(np.ones((n, n)), 1) + 0.5 * np.eye(n)
    if scratch is None:
        np.multiply(U, mask, out=out)
        np.add(out, out.T, out=out)  # numpy buffers the overlapping operand
        return out
    np.multiply(U, mask, out=scratch)
    np.add(scratch, scratch.T, out=out)
    return out


def damped_inverse(
    A: np.ndarray, damping: Damping | float = DEFAULT_DAMPING
) -> tuple[np.ndarray, float]:
    """``(A + λ² I)⁻¹`` of a symmetric positive semi-definite ``A = J W⁻¹ Jᵀ``, and λ².

    ``damping`` is a :class:`Damping` rule (λ² from σ_min², the smallest eigenvalue of A)
    or a constant λ (float). Fast path: a Cholesky inverse ``A⁻¹``; since
    ``trace(A⁻¹) ≥ 1/σ_min²``, ``trace(A⁻¹) < 1/ε²`` proves σ_min > ε, hence λ² = 0. Otherwise
    one eigendecomposition ``A = V diag(e) Vᵀ`` gives σ_min and ``V diag(1/(e + λ²)) Vᵀ``.
    """
    n = A.shape[0]
    if isinstance(damping, Damping):
        lam2 = None
        if damping.threshold > 0:
            c, info = _potrf(A)
            if info == 0:
                inv, info = _potri(c)
                if info == 0 and inv.trace() * damping.threshold**2 < 1.0:
                    return symmetrize_upper(inv, inv), 0.0
    else:
        lam2 = float(damping) ** 2
        c, info = _potrf(A + lam2 * np.eye(n))
        if info == 0:
            inv, info = _potri(c)
            if info == 0:
                return symmetrize_upper(inv, inv), lam2
    e, V = np.linalg.eigh(A)
    if lam2 is None:
        assert isinstance(damping, Damping)  # a constant λ set lam2 above
        lam2 = damping.lambda2(float(np.sqrt(max(e[0], 0.0))))
    return (V / (e + lam2)) @ V.T, lam2


def weighted_pinv(
    J: np.ndarray,
    W: np.ndarray | None = None,
    damping: Damping | float = DEFAULT_DAMPING,
    *,
    W_inv: np.ndarray | None = None,
) -> np.ndarray:
    """Damped weighted pseudo-inverse (thesis 2.1.2, inverse kinematics).

    ``J⁺ = W⁻¹ Jᵀ (J W⁻¹ Jᵀ + λ² I)⁻¹``, with λ² from ``damping`` (see :class:`Damping`).
    ``W = M`` gives the dynamically consistent pseudo-inverse ``J⁺ = M⁻¹ Jᵀ Λ``; ``W = None``
    means ``W = I``. Pass ``W_inv`` instead of ``W`` when ``W⁻¹`` is already known.
    """
    if W_inv is None:
        W_inv_Jt = J.T if W is None else np.linalg.solve(W, J.T)
    else:
        W_inv_Jt = W_inv @ J.T
    A_inv, _ = damped_inverse(J @ W_inv_Jt, damping)
    return W_inv_Jt @ A_inv


def nullspace(J: np.ndarray, J_pinv: np.ndarray) -> np.ndarray:
    """Velocity nullspace projector ``N = I − J⁺ J`` (n×n).

    ``q̇ = J⁺ [ẋ; w] + N q̇₀`` moves the joints by ``q̇₀`` without moving the tool, e.g. the
    posture term ``N (q_stable − q_t)/dt`` of thesis 4.2.4.
    """
    N = -(J_pinv @ J)
    N[np.diag_indices_from(N)] += 1.0
    return N


def torque_nullspace(J: np.ndarray, J_pinv: np.ndarray) -> np.ndarray:
    """Torque nullspace projector ``Nᵀ = I − Jᵀ J⁺ᵀ`` (n×n).

    ``τ = Jᵀ F + Nᵀ τ₀``: with the M-weighted ``J⁺`` the torque ``Nᵀ τ₀`` produces no tool
    acceleration (dynamic consistency ``J M⁻¹ Nᵀ = 0``).
    """
    return nullspace(J, J_pinv).T


def se3(base: pin.SE3 | np.ndarray | tuple | None) -> pin.SE3:
    """An SE3 from ``None`` (identity), a ``pin.SE3``, a 4×4 homogeneous matrix, or a
    ``(position (3,), rotation (3,3))`` pair."""
    if base is None:
        return pin.SE3.Identity()
    if isinstance(base, pin.SE3):
        X = pin.SE3(base)
    elif isinstance(base, tuple):
        position, rotation = (np.asarray(a, float) for a in base)
        if position.shape != (3,) or rotation.shape != (3, 3):
            raise ValueError("base placement: expected (position (3,), rotation (3, 3))")
        X = pin.SE3(rotation, position)
    else:
        H = np.asarray(base, float)
        if H.shape != (4, 4):
            raise ValueError(f"base placement: expected a 4x4 matrix, got shape {H.shape}")
        X = pin.SE3(H)
    R = X.rotation
    orthonormal = np.abs(R.T @ R - np.eye(3)).max() < 1e-9 and np.linalg.det(R) > 0
    if not (np.all(np.isfinite(X.homogeneous)) and orthonormal):
        raise ValueError("base placement: the rotation is not a rotation matrix")
    return X


def _frozen_view(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (which stays writable)."""
    view = a.view()
    view.flags.writeable = False
    return view


def _readonly(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """A preallocated buffer and a read-only view of it (what accessors hand out)."""
    buf = np.zeros(shape)
    view = buf.view()
    view.flags.writeable = False
    return buf, view


class PandaModel:
    """The 7-DoF Panda arm (fingers locked), placed in the world.

    Two uses:

    * **stateless queries** ``tool_pose(q)``, ``tool_jacobian(q)`` (planning, IK) use their
      own Pinocchio data and never disturb the control-cycle state;
    * **one control cycle**: ``update(q, dq)`` computes FK, J, J̇q̇, M, h, g once; the
      accessors then return read-only views of preallocated arrays that stay valid until
      the next ``update`` (copy them to keep them). The operational-space terms Λ, μ, p
      and the M-weighted J⁺ are computed on first request after an update.

    Not thread-safe (each use owns one Pinocchio data): one PandaModel per thread.

    Args:
        base: placement of ``panda_link0`` in the world (see :func:`se3`); identity if None.
        finger_position: the locked finger joint position (m, each finger, 0..0.04).
        damping: rule for Λ and the M-weighted J⁺ near singularities (see :class:`Damping`).
        robot: ``panda`` or ``fr3``: the same kinematics and inertias, the robot's joint
            limits (``limits``; :mod:`fondue_cli.robot.panda`).
    """

    nq: int = panda.NQ

    def __init__(
        self,
        base: pin.SE3 | np.ndarray | tuple | None = None,
        finger_position: float = DEFAULT_FINGER_POSITION,
        damping: Damping | float = DEFAULT_DAMPING,
        robot: str = "panda",
    ) -> None:
        if not panda.FINGER_MIN <= finger_position <= panda.FINGER_MAX:
            raise ValueError(
                f"finger_position {finger_position} m is outside "
                f"[{panda.FINGER_MIN}, {panda.FINGER_MAX}] m"
            )
        self.finger_position = float(finger_position)
        self.damping = damping
        self.base = se3(base)
        self.model = build_arm_model(self.base, self.finger_position)
        self.data = self.model.createData()  # control cycle (update)
        self.query_data = self.model.createData()  # scratch for stateless queries (FK, IK)
        self.tool_frame_id = self.model.getFrameId(panda.TOOL_FRAME)
        self.robot = robot
        self.limits = limits_of(robot)

        n = self.nq
        self._q, self._q_ro = _readonly((n,))
        self._dq, self._dq_ro = _readonly((n,))
        self._J, self._J_ro = _readonly((6, n))
        self._drift, self._drift_ro = _readonly((6,))
        self._M, self._M_ro = _readonly((n, n))
        self._M_half = np.zeros((n, n))
        self._c, self._c_ro = _readonly((n,))
        self._c_ready = False
        # Read-only views of what Pinocchio computes in place in self.data (its arrays never
        # move): the tool placement, h and g need no copy per cycle.
        d = self.data
        tool = d.oMf[self.tool_frame_id]
        self._p = tool.translation
        self._R = tool.rotation
        self._h = d.nle
        self._g = d.g
        self._p_ro, self._R_ro, self._h_ro, self._g_ro, self._M_up_ro = (
            _frozen_view(a) for a in (self._p, self._R, self._h, self._g, d.M))
        self._M_ready = False
        self._M_inv, self._M_inv_ro = _readonly((n, n))
        self._Lambda, self._Lambda_ro = _readonly((6, 6))
        self._mu, self._mu_ro = _readonly((6,))
        self._p_task, self._p_task_ro = _readonly((6,))
        self._J_pinv, self._J_pinv_ro = _readonly((n, 6))
        self._lambda2 = 0.0
        self._updated = False
        self._os_ready = False

    # ------------------------------------------------------------------ stateless queries

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics ``H_ee = H_0^1 … H_{n-1}^n`` (thesis 2.1.2) of the tool frame.

        Returns ``(p (3,), R (3,3))``: the tool point and the tool axes in the world frame
        (fresh arrays).
        """
        d = self.query_data
        pin.forwardKinematics(self.model, d, np.asarray(q, float))
        oMf = pin.updateFramePlacement(self.model, d, self.tool_frame_id)
        return oMf.translation.copy(), oMf.rotation.copy()

    def tool_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The 6×7 tool Jacobian at ``q`` (world axes, linear rows first), a fresh array."""
        return pin.computeFrameJacobian(
            self.model, self.query_data, np.asarray(q, float), self.tool_frame_id, _LWA
        )

    def shoulder_position(self) -> np.ndarray:
        """World position of the shoulder: the joint-2 axis, 0.333 m above the base.

        Joint 2's origin lies on joint 1's axis, so this point does not depend on q.
        """
        d = self.query_data
        pin.forwardKinematics(self.model, d, np.asarray(panda.READY_Q))
        return d.oMi[self.model.getJointId("panda_joint2")].translation.copy()

    # ------------------------------------------------------------------ control cycle

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Compute the kinematics and dynamics at ``(q, q̇)`` once per control cycle.

        One ``pin.computeAllTerms`` pass (forward kinematics with velocities and zero
        joint acceleration, joint Jacobians, CRBA, RNEA non-linear effects, gravity).
        """
        model, d, fid = self.model, self.data, self.tool_frame_id
        np.copyto(self._q, q)
        np.copyto(self._dq, dq)
        pin.computeAllTerms(model, d, self._q, self._dq)
        pin.updateFramePlacement(model, d, fid)  # in place: self._p, self._R
        np.copyto(self._J, pin.getFrameJacobian(model, d, fid, _LWA))
        # computeAllTerms leaves data.a = the joint spatial accelerations for q̈ = 0; the
        # *classical* acceleration of the tool point (linear part + ω × v correction) is
        # d/dt (J q̇) = J̇ q̇. (The spatial acceleration's linear part is not.)
        np.copyto(self._drift, pin.getFrameClassicalAcceleration(model, d, fid, _LWA).vector)
        self._M_ready = False  # CRBA fills the upper triangle only: M symmetrised on request
        self._c_ready = False  # C q̇ = h − g on request
        self._updated = True
        self._os_ready = False

    def _need_update(self) -> None:
        if not self._updated:
            raise RuntimeError("PandaModel.update(q, dq) must be called first")

    def q(self) -> np.ndarray:
        """q of the last update."""
        self._need_update()
        return self._q_ro

    def dq(self) -> np.ndarray:
        """q̇ of the last update."""
        self._need_update()
        return self._dq_ro

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool ``(p (3,), R (3,3))`` in the world at the last update."""
        self._need_update()
        return self._p_ro, self._R_ro

    def jacobian(self) -> np.ndarray:
        """``J`` (6×7): ``J q̇ = [ẋ; w]`` at the tool point, world axes, linear first (2.1.2)."""
        self._need_update()
        return self._J_ro

    def jdot_qdot(self) -> np.ndarray:
        """``J̇ q̇`` (6): tool acceleration at q̈ = 0, ``[ẍ; ẇ] = J q̈ + J̇ q̇`` (2.1.2)."""
        self._need_update()
        return self._drift_ro

    def mass_matrix(self) -> np.ndarray:
        """``M(q)`` (7×7), symmetric positive definite (2.1.3)."""
        self._need_update()
        if not self._M_ready:
            symmetrize_upper(self.data.M, self._M, self._M_half)
            self._M_ready = True
        return self._M_ro

    def mass_matrix_upper(self) -> np.ndarray:
        """``M(q)`` with only its upper triangle valid (what CRBA computes, no copy): for
        LAPACK/BLAS routines that read one triangle (``dpotrf``, ``dsymv``), one
        symmetrisation less per cycle. Read-only."""
        self._need_update()
        return self._M_up_ro

    def nonlinear_effects(self) -> np.ndarray:
        """``h = C(q̇) q̇ + g(q)`` (7), so that ``τ = M q̈ + h`` (2.1.3)."""
        self._need_update()
        return self._h_ro

    def coriolis(self) -> np.ndarray:
        """``C(q̇) q̇ = h − g`` (7): Coriolis and centrifugal torques (2.1.3)."""
        self._need_update()
        if not self._c_ready:
            np.subtract(self._h, self._g, out=self._c)
            self._c_ready = True
        return self._c_ro

    def gravity(self) -> np.ndarray:
        """``g(q)`` (7): gravity torques, world gravity (0, 0, −9.81) m/s² (2.1.3)."""
        self._need_update()
        return self._g_ro

    # ------------------------------------------------------------------ operational space

    def _operational_space(self) -> None:
        """Λ, μ, p and J⁺ = M⁻¹JᵀΛ from one M⁻¹ (Pinocchio's O(n²) ABA-based inverse)."""
        self._need_update()
        if self._os_ready:
            return
        Minv = pin.computeMinverse(self.model, self.data, self._q)  # upper triangle
        symmetrize_upper(Minv, self._M_inv, self._M_half)
        Minv_Jt = self._M_inv @ self._J.T
        Lambda, self._lambda2 = damped_inverse(self._J @ Minv_Jt, self.damping)
        np.copyto(self._Lambda, Lambda)
        np.matmul(Minv_Jt, Lambda, out=self._J_pinv)
        # Λ J M⁻¹ = J⁺ᵀ (Λ and M⁻¹ are symmetric)
        JpT = self._J_pinv.T
        np.matmul(JpT, self.coriolis(), out=self._mu)
        self._mu -= Lambda @ self._drift
        np.matmul(JpT, self._g, out=self._p_task)
        self._os_ready = True

    def mass_matrix_inverse(self) -> np.ndarray:
        """``M⁻¹`` (7×7), symmetric."""
        self._operational_space()
        return self._M_inv_ro

    def task_inertia(self) -> np.ndarray:
        """``Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹`` (6×6), the inertia seen at the tool (2.1.3).

        λ² = 0 away from singularities (then exactly the thesis's ``(J M⁻¹ Jᵀ)⁻¹``), see
        :class:`Damping`; the λ² used is :meth:`damping_lambda2`.
        """
        self._operational_space()
        return self._Lambda_ro

    def task_coriolis(self) -> np.ndarray:
        """``μ = Λ (J M⁻¹ C q̇ − J̇ q̇)`` (6): Coriolis/centrifugal wrench at the tool (2.1.3)."""
        self._operational_space()
        return self._mu_ro

    def task_gravity(self) -> np.ndarray:
        """``p = Λ J M⁻¹ g`` (6): gravity wrench at the tool (2.1.3)."""
        self._operational_space()
        return self._p_task_ro

    def damping_lambda2(self) -> float:
        """The λ² used for Λ and the M-weighted J⁺ at the last update."""
        self._operational_space()
        return self._lambda2

    def weighted_pinv(
        self,
        J: np.ndarray | None = None,
        W: np.ndarray | None = None,
        damping: Damping | float | None = None,
    ) -> np.ndarray:
        """``J⁺ = W⁻¹ Jᵀ (J W⁻¹ Jᵀ + λ² I)⁻¹`` (thesis 2.1.2), by default with ``W = M``.

        Defaults: ``J`` the tool Jacobian, ``W`` the mass matrix (dynamically consistent
        J⁺ = M⁻¹ Jᵀ Λ, the thesis's choice), ``damping`` the model's rule. With all three
        defaulted this is the cached J⁺ (a read-only view); otherwise a fresh array.
        """
        if J is None and W is None and damping is None:
            self._operational_space()
            return self._J_pinv_ro
        J = self.jacobian() if J is None else J
        damping = self.damping if damping is None else damping
        if W is None:
            return weighted_pinv(J, damping=damping, W_inv=self.mass_matrix_inverse())
        return weighted_pinv(J, W, damping)

    def nullspace(self, J_pinv: np.ndarray | None = None) -> np.ndarray:
        """Velocity projector ``N = I − J⁺ J`` for the tool Jacobian (default J⁺: M-weighted)."""
        J_pinv = self.weighted_pinv() if J_pinv is None else J_pinv
        return nullspace(self.jacobian(), J_pinv)

    def torque_nullspace(self, J_pinv: np.ndarray | None = None) -> np.ndarray:
        """Torque projector ``Nᵀ = I − Jᵀ J⁺ᵀ`` (default J⁺: M-weighted, dynamically consistent)."""
        J_pinv = self.weighted_pinv() if J_pinv is None else J_pinv
        return torque_nullspace(self.jacobian(), J_pinv)


def build_arm_model(
    base: pin.SE3 | None = None, finger_position: float = DEFAULT_FINGER_POSITION
) -> pin.Model:
    """The 7-DoF Pinocchio model: the URDF with both fingers locked, base placed in the world.

    ``pin.buildReducedModel`` merges the fingers, at ``finger_position``, into the last
    link's inertia. The base placement is composed into the placements of everything
    attached to the universe (joint 1 and ``panda_link0``), so that Pinocchio's world frame
    is fondue's world frame and gravity stays (0, 0, −9.81) m/s² in it.
    """
    full = pin.buildModelFromUrdf(str(panda.urdf_path()))
    q_ref = pin.neutral(full)
    locked = []
    for name in panda.FINGER_JOINT_NAMES:
        jid = full.getJointId(name)
        locked.append(jid)
        q_ref[full.idx_qs[jid]] = finger_position
    model = pin.buildReducedModel(full, locked, q_ref)
    if tuple(model.names[1:]) != panda.JOINT_NAMES:
        raise RuntimeError(f"unexpected joints in the Panda model: {list(model.names)}")
    if base is not None and not base.isIdentity():
        for jid in range(1, model.njoints):
            if model.parents[jid] == 0:
                model.jointPlacements[jid] = base * model.jointPlacements[jid]
        for frame in model.frames:
            if frame.parentJoint == 0 and frame.name != "universe":
                frame.placement = base * frame.placement
    return model
