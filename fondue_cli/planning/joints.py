"""Each arm's joint trajectory for the whole motion: the hand's path, the redundancy resolved.

The Panda has seven joints for a six-dimensional tool pose: at every instant the poses
leave a one-dimensional self-motion, the elbow's. This stage chooses it for the whole
motion at once, at the knots of the plan, then fills in every control sample exactly.

**At the knots** (t_k = k h, h = knot_dt): configurations q_k with FK(q_k) = (p_k, R_k),
the planned tool poses. A roll-out gives the first guess — Newton from knot to knot,
``q ← q + J⁺ e``, ``e = [p_k − p(q); log(R_k R(q)ᵀ)]``, from the start configuration.
Sequential QPs then move each knot along its self-motion, ``q_k ← q_k + n_k α_k`` with n_k
the unit null vector of J(q_k) (J n_k = 0: the pose moves only at second order, and a Newton
step restores it), choosing the α_k (all arms at once) that::

    minimise    Σ_k ‖Δ²q_k‖² / h⁴  +  μ Σ_k α_k²  +  c Σ s           (joint accelerations)
    subject to  q_min + ρ − s ≤ q_k + n_k α_k ≤ q_max − ρ + s          (positions, margin ρ)
                |Δq_k| ≤ f h q̇_max + s                                (speeds)
                d_i + Σ_a ∇_a d_iᵀ δq_a(t_i) ≥ d_min − s               (clearances, linearised)
                |α_k| ≤ r,  s ≥ 0                                      (trust region, slacks)

with ``Δ²q_k = q_{k+1} − 2 q_k + q_{k−1}`` of the moved knots and δq_a(t_i) the motion of
arm a's configuration at the clearance row's instant t_i, through the interpolation weights
of the knots around it. The slacks s (an exact L1 penalty, c large) keep every QP
feasible; the plan is accepted only when they vanish at convergence.

**At the samples** (every dt): cubic Hermite interpolation of the knots, with the knot
velocities ``q̇_k = J⁺ν_k + n_k n_kᵀ q̇_k^fd`` (the hand's velocity ν = [v; ω] exactly,
the self-motion's rate from central differences of the knots), then Newton projections of
all samples at once onto their planned poses (:mod:`fondue_cli.robot.batch`), so that
FK(q_s) = (p_s, R_s) to ~1e-12 m and rad. The sample velocities are
``q̇_s = J⁺ν_s + N_s ḣ_s`` with ḣ the Hermite derivative: J q̇_s = ν_s exactly.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from fondue_cli.exceptions import JointPlanError
from fondue_cli.lqt.qp import QP, solve
from fondue_cli.robot.batch import BatchKinematics, pose_error
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.panda import DDDQ_MAX, DDQ_MAX, DQ_MAX, Q_MAX, Q_MIN

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Position margin ρ kept inside every joint range (rad).
LIMIT_MARGIN = 0.05
#: Fraction f of the velocity limits a plan may use.
SPEED_FRACTION = 0.95
#: Pose accuracy of the joint trajectory at every sample (m, rad).
POSE_TOLERANCE = 1e-9
#: Smallest singular value of J (m or rad per rad) under which a configuration counts as
#: near a singularity (reported; below SINGULAR a plan is refused).
SINGULAR = 1e-3
#: ω² (s⁻²) of the posture term ω⁴ ∫‖q − q_post‖² dt against ∫‖q̈‖² dt: a pull as soft as a
#: critically damped spring of 1 rad/s.
POSTURE_WEIGHT = 1.0
#: SQP: largest number of QPs, trust region (rad), penalty of the slacks.
MAX_ITERATIONS = 20
TRUST = 0.5
PENALTY = 1e6
#: The SQP stops when no knot moves more than this (rad) or the merit stops falling.
STEP_TOLERANCE = 1e-3
#: Slack (rad, rad/s, m) under which a row counts as met.
SLACK_TOLERANCE = 1e-7


@dataclass(frozen=True)
class HandPath:
    """One arm's planned tool path: knots every ``knot_dt``, samples every ``dt``.

    position (N, 3) m, rotation (N, 3, 3), velocity (N, 3) m/s, angular_velocity (N, 3)
    rad/s at the samples (world frame); the knots are samples 0, D, 2D, ... A single
    integrator's path (``order`` 1) has velocity steps at its knots: its joints' accelerations
    and jerks are not bounded (and not checked).
    """

    dt: float
    D: int
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    order: int = 2  # 1: a single integrator's path, whose velocity steps at the knots

    @property
    def N(self) -> int:
        return len(self.position)

    @property
    def K(self) -> int:
        return (self.N - 1) // self.D + 1

    @property
    def knot_dt(self) -> float:
        return self.D * self.dt


@dataclass(frozen=True)
class ClearanceRow:
    """A linearised distance at sample ``s``: ``d + Σ_arm grad[arm] · δq_arm ≥ d_min``."""

    s: int
    distance: float
    gradients: dict[str, np.ndarray]  # arm -> (7,) ∂d/∂q
    pair: tuple[str, str]


class ClearanceModel(Protocol):
    """What the joint planner needs of the collision model."""

    def sample_distances(self, q: dict[str, np.ndarray]) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """Per configuration (rows of the (N, 7) arrays) the smallest distance (N,) (m) and
        its pair of body names."""
        ...

    def linearise(self, q: dict[str, np.ndarray], threshold: float) -> list[tuple[tuple[str, str], float,
                                                                                    dict[str, np.ndarray]]]:
        """At one configuration per arm ((7,) each): every pair closer than ``threshold``:
        (pair, distance, {arm: ∂d/∂q (7,)})."""
        ...


@dataclass(frozen=True)
class JointTrajectory:
    """One arm's planned joints, at the control samples and at the knots.

    ``q``, ``dq`` (N, 7) rad, rad/s at t = s dt; ``q_knots``, ``dq_knots`` (K, 7). The
    figures: ``pose_error`` (m) and ``rotation_error`` (rad), the largest FK error against
    the planned tool pose over the samples; ``peak_speed`` (fraction of q̇_max, its joint
    and time), ``peak_acceleration`` and ``peak_jerk`` (fractions of the datasheet's q̈_max,
    q⃛_max, from the samples' differences), ``limit_margin`` (the smallest distance to a
    position limit over samples and joints, as a fraction of the joint's range, with its
    joint and time), ``min_singular_value`` (the smallest singular value of J over the
    samples, and its time).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_knots: np.ndarray
    dq_knots: np.ndarray
    pose_error: float
    rotation_error: float
    peak_speed: tuple[float, int, float]
    peak_acceleration: tuple[float, int, float]
    peak_jerk: tuple[float, int, float]
    limit_margin: tuple[float, int, float]
    min_singular_value: tuple[float, float]
    self_motion: np.ndarray | None = None  # (N, 7): n nᵀ q̇, the elbow's part of q̇ (rad/s)


@dataclass
class JointPlanStats:
    """How the stage went: QPs solved, time (s), the roll-out's and the final cost."""

    iterations: int = 0
    seconds: float = 0.0
    clearance_rows: int = 0
    history: list[float] = field(default_factory=list)  # largest |α| per iteration
    cost: float = 0.0  # the last QP's cost (rad²/s³)


# ----------------------------------------------------------------------------- kinematics


def null_vectors(J: np.ndarray) -> np.ndarray:
    """Unit null vectors (M, 7) of Jacobians J (M, 6, 7), their signs continued from one to
    the next (n_k · n_{k−1} > 0).

    For a full-rank 6×7 J the null space is spanned by the generalised cross product of its
    rows, ``n_i = (−1)^i det(J without column i)`` (Laplace expansion of det [J; x] = n · x,
    which vanishes for x in the row space): seven 6×6 determinants, batched.
    """
    M = J.shape[0]
    n = np.empty((M, 7))
    cols = np.arange(7)
    for i in range(7):
        n[:, i] = (-1.0) ** i * np.linalg.det(J[:, :, cols != i])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    if M > 1:
        flips = np.sign(np.sum(n[1:] * n[:-1], axis=1))
        flips[flips == 0] = 1.0
        n[1:] *= np.cumprod(flips)[:, None]
    return n


def _newton(kin: BatchKinematics, q: np.ndarray, p: np.ndarray, R: np.ndarray, iterations: int = 30,
            tol: float = 1e-12) -> tuple[np.ndarray, float]:
    """Project configurations q (M, 7) onto the poses (p (M, 3), R (M, 3, 3)) by Newton
    steps ``q ← q + Jᵀ(J Jᵀ)⁻¹ e`` (the least joint motion); returns (q, largest |e|)."""
    q = np.array(q, float)
    err = np.inf
    for _ in range(iterations):
        X = kin.placements(q)
        pq, Rq = kin.frame_pose(q, placements=X)
        e = pose_error(p, R, pq, Rq)
        err = float(np.abs(e).max()) if len(e) else 0.0
        if err < tol:
            break
        J = kin.jacobian(q, points=pq, joint=kin.tool[0], placements=X)
        JJt = J @ np.swapaxes(J, 1, 2)
        step = np.linalg.solve(JJt, e[..., None])[..., 0]
        q += (np.swapaxes(J, 1, 2) @ step[..., None])[..., 0]
    return q, err


def _hermite(q0, q1, v0, v1, tau, h):
    """Cubic Hermite q(τ), q̇(τ) between (q0, v0) at 0 and (q1, v1) at h; τ (M, 1)."""
    s = tau / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = (6 * s2 - 6 * s) / h, 3 * s2 - 4 * s + 1, (-6 * s2 + 6 * s) / h, 3 * s2 - 2 * s
    q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
    dq = d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1
    return q, dq


class _Arm:
    """One arm's data through the iterations."""

    def __init__(self, name: str, model: PandaModel, path: HandPath) -> None:
        self.name = name
        self.model = model
        self.kin = BatchKinematics(model)
        self.path = path
        D = path.D
        self.knot_samples = np.arange(path.K) * D
        self.p_k = path.position[::D]
        self.R_k = path.rotation[::D]
        self.nu = np.concatenate([path.velocity, path.angular_velocity], axis=1)  # (N, 6)
        self.q_k = np.zeros((path.K, 7))
        self.n_k = np.zeros((path.K, 7))

    def null_vectors(self) -> None:
        """n_k for every knot at once (:func:`null_vectors`), signs continued along the path."""
        self.n_k = null_vectors(self.kin.jacobian(self.q_k))

    def knot_velocities(self) -> np.ndarray:
        """q̇_k = J⁺ν_k + n_k n_kᵀ q̇_k^fd (module docstring)."""
        q, h = self.q_k, self.path.knot_dt
        fd = np.zeros_like(q)
        if len(q) > 2:
            fd[1:-1] = (q[2:] - q[:-2]) / (2 * h)
        J = self.kin.jacobian(q)
        nu = self.nu[self.knot_samples]
        task = _pinv_apply(J, nu)
        n = self.n_k
        return task + n * np.sum(n * fd, axis=1, keepdims=True)

    def samples(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Every sample's q, q̇ (N, 7) from the knots (module docstring); the largest pose
        error left."""
        path, D, h = self.path, self.path.D, self.path.knot_dt
        N = path.N
        s = np.arange(N)
        k = np.minimum(s // D, len(self.q_k) - 2) if len(self.q_k) > 1 else np.zeros(N, int)
        tau = ((s - k * D) * path.dt)[:, None]
        v = self.knot_velocities()
        if len(self.q_k) > 1:
            q, dq_h = _hermite(self.q_k[k], self.q_k[k + 1], v[k], v[k + 1], tau, h)
        else:
            q, dq_h = np.repeat(self.q_k, N, 0), np.zeros((N, 7))
        q, err = _newton(self.kin, q, path.position, path.rotation, iterations=6)
        J = self.kin.jacobian(q)
        task = _pinv_apply(J, self.nu)
        # N ḣ = ḣ − J⁺ J ḣ
        Jh = (J @ dq_h[..., None])[..., 0]
        dq = task + dq_h - _pinv_apply(J, Jh)
        return q, dq, err


def _pinv_apply(J: np.ndarray, x: np.ndarray) -> np.ndarray:
    """J⁺ x = Jᵀ (J Jᵀ)⁻¹ x for stacks J (M, 6, 7), x (M, 6)."""
    JJt = J @ np.swapaxes(J, 1, 2)
    y = np.linalg.solve(JJt, x[..., None])
    return (np.swapaxes(J, 1, 2) @ y)[..., 0]


# ----------------------------------------------------------------------------- roll-out


def _limit_push(q: np.ndarray, band: float = 0.25, gain: float = 0.5) -> np.ndarray:
    """A self-motion step away from the joint limits: ``γ (clip(q, l, u) − q)`` with l, u
    ``band`` inside the limits (the posture task's repulsion, without its attraction)."""
    return gain * (np.clip(q, Q_MIN + band, Q_MAX - band) - q)


def _project_one(arm: _Arm, q: np.ndarray, k: int, push: bool) -> tuple[np.ndarray, float]:
    """Newton from q to knot k's pose, ``q ← q + J⁺ e`` (steps at most 0.5 rad), with one
    self-motion step away from the joint limits first (``push``); returns (q, pose error)."""
    model = arm.model
    m, d, fid = model.model, model.query_data, model.tool_frame_id
    p_t, R_t = arm.p_k[k], arm.R_k[k]
    e = np.zeros(6)
    err = np.inf
    for it in range(40):
        pin.forwardKinematics(m, d, q)
        oMf = pin.updateFramePlacement(m, d, fid)
        e[:3] = p_t - oMf.translation
        e[3:] = pin.log3(R_t @ oMf.rotation.T)
        err = float(np.abs(e).max())
        if err < 1e-12 and not (push and it == 0):
            break
        pin.computeJointJacobians(m, d, q)
        J = pin.getFrameJacobian(m, d, fid, _LWA)
        JJt = J @ J.T
        JJt[np.diag_indices(6)] += 1e-12
        Jp = J.T @ np.linalg.inv(JJt)
        step = Jp @ e
        big = float(np.abs(step).max())
        q = q + (step if big < 0.5 else step * (0.5 / big))
        if push and it == 0:
            z = _limit_push(q)
            q = q + z - Jp @ (J @ z)
    return q, err


#: Time between the roll-out's sequential steps (s); the knots between them are filled by
#: batched Newton projections of the interpolation.
ROLLOUT_STEP = 0.04


#: Largest joint change (rad) between two knots the roll-out accepts as one continuous
#: motion; a larger one is a jump between inverse-kinematics branches, and the interval is
#: rolled out again knot by knot.
MAX_KNOT_JUMP = 0.2


def _rollout(arm: _Arm, q0: np.ndarray) -> None:
    """arm.q_k from q0 (on the start pose): sequential Newton steps every ROLLOUT_STEP —
    a continuation along the path, which keeps one inverse-kinematics branch — then every
    knot projected from the linear interpolation of those, all at once; wherever two
    consecutive knots are further apart than MAX_KNOT_JUMP, that stretch again knot by knot."""
    K, h = arm.path.K, arm.path.knot_dt
    stride = max(1, int(round(ROLLOUT_STEP / h)))
    coarse = list(range(0, K, stride))
    if coarse[-1] != K - 1:
        coarse.append(K - 1)
    qc = np.zeros((len(coarse), 7))
    qc[0] = q = q0
    for i, k in enumerate(coarse[1:], 1):
        q = _step_to(arm, q, k)
        qc[i] = q
    ks = np.arange(K)
    guess = np.stack([np.interp(ks, coarse, qc[:, j]) for j in range(7)], axis=1)
    arm.q_k, err = _newton(arm.kin, guess, arm.p_k, arm.R_k)
    arm.q_k[coarse] = qc
    jumps = np.abs(np.diff(arm.q_k, axis=0)).max(1) if K > 1 else np.zeros(0)
    if not err < 1e-9 or np.any(jumps > MAX_KNOT_JUMP):  # knot by knot, from the start
        q = q0
        for k in range(1, K):
            q = _step_to(arm, q, k)
            arm.q_k[k] = q
        jumps = np.abs(np.diff(arm.q_k, axis=0)).max(1) if K > 1 else np.zeros(0)
        if np.any(jumps > MAX_KNOT_JUMP):
            k = int(np.argmax(jumps)) + 1
            raise JointPlanError("singular", arm.name, k * h,
                                 f"arm '{arm.name}': at t = {k * h:.3f} s the planned path asks the joints to "
                                 f"jump by {jumps[k - 1]:.2f} rad in {h * 1000:.0f} ms (through or near a "
                                 "singular configuration, or a turn the joints cannot follow)")


def _step_to(arm: _Arm, q: np.ndarray, k: int) -> np.ndarray:
    """Newton from q to knot k's pose; JointPlanError if that pose cannot be reached."""
    q, err = _project_one(arm, q, k, push=True)
    if err > 1e-9:
        t = k * arm.path.knot_dt
        raise JointPlanError("unreachable", arm.name, t,
                             f"arm '{arm.name}': the planned tool pose at t = {t:.3f} s is out of the "
                             f"arm's reach along the path (closest {err * 1000:.2f} mm / rad)")
    return q


@dataclass
class _Rows:
    """Inequality rows G x ≤ h over x = [α; s], built row by row (COO)."""

    n_alpha: int
    r: list[int] = field(default_factory=list)
    c: list[int] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    h: list[float] = field(default_factory=list)
    slacks: int = 0

    def add(self, cols: list[int], vals: list[float], rhs: float, soft: bool = True) -> None:
        """Σ vals·α[cols] ≤ rhs (+ a new slack when soft)."""
        i = len(self.h)
        self.r += [i] * len(cols)
        self.c += cols
        self.v += vals
        if soft:
            self.r.append(i)
            self.c.append(self.n_alpha + self.slacks)
            self.v.append(-1.0)
            self.slacks += 1
        self.h.append(rhs)

    def matrix(self) -> tuple[sp.csc_matrix, np.ndarray]:
        n = self.n_alpha + self.slacks
        G = sp.csc_matrix((self.v, (self.r, self.c)), shape=(len(self.h), n))
        return G, np.asarray(self.h, float)


def _smoothness(arms: list[_Arm], K: int, h: float, posture: dict[str, np.ndarray],
                posture_weight: float) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rows A α + c whose squared norm is the cost (module docstring), in one array pass:

    * ``Δ²q_k / h² · √h`` per knot, so that Σ‖·‖² ≈ ∫‖q̈‖² dt, with ghost knots at both ends
      continuing the hand's velocity (q_{−1} = q_0 − h q̇_0 moves with α_0, likewise at the
      end): the self-motion starts and ends with the hand;
    * ``ω² √h (q_k − q_post)``: the posture term ω⁴ ∫‖q − q_post‖² dt, ω² = posture_weight,
      the self-motion's pull towards q_post (the trackers' posture at run time).
    """
    blocks_A, blocks_c = [], []
    w = math.sqrt(h) / (h * h)
    nA = len(arms) * K
    for i, a in enumerate(arms):
        q, n = a.q_k, a.n_k
        if K >= 2:
            v = a.knot_velocities()
            ghost_lo = q[0] - h * v[0]
            ghost_hi = q[-1] + h * v[-1]
            qq = np.vstack([ghost_lo, q, ghost_hi])  # (K+2, 7)
            c = qq[2:] - 2.0 * qq[1:-1] + qq[:-2]  # (K, 7): Δ² at knots 0..K-1
            # ∂Δ²_k/∂α_m: n_{k+1} (m = k+1), −2 n_k (m = k), n_{k−1} (m = k−1); at the ends the
            # ghost moves with α_0 (α_{K−1}), so the diagonal there is −n_k
            diag = -2.0 * n
            diag[0] += n[0]
            diag[-1] += n[-1]
            rows = np.arange(K * 7).reshape(K, 7)
            r_list = [rows, rows[:-1], rows[1:]]
            c_list = [np.repeat(np.arange(K)[:, None], 7, 1), np.repeat(np.arange(1, K)[:, None], 7, 1),
                      np.repeat(np.arange(K - 1)[:, None], 7, 1)]
            v_list = [diag, n[1:], n[:-1]]
            R = np.concatenate([x.ravel() for x in r_list])
            C = np.concatenate([x.ravel() for x in c_list]) + i * K
            V = np.concatenate([x.ravel() for x in v_list]) * w
            blocks_A.append(sp.csr_matrix((V, (R, C)), shape=(K * 7, nA)))
            blocks_c.append(w * c.ravel())
        if posture_weight > 0.0:
            wp = posture_weight * math.sqrt(h)
            R = np.arange(K * 7)
            C = np.repeat(np.arange(K), 7) + i * K
            blocks_A.append(sp.csr_matrix((wp * n.ravel(), (R, C)), shape=(K * 7, nA)))
            blocks_c.append(wp * (q - posture[a.name]).ravel())
    A = sp.vstack(blocks_A, format="csr")
    return A, np.concatenate(blocks_c)


def _interpolation(s: int, D: int, K: int) -> list[tuple[int, float]]:
    """The knots around sample s and their linear weights."""
    k = min(s // D, K - 2) if K > 1 else 0
    w1 = (s - k * D) / D if K > 1 else 0.0
    out = [(k, 1.0 - w1)]
    if K > 1 and w1 > 0.0:
        out.append((k + 1, w1))
    return out


def _qp_step(arms: list[_Arm], clearance_rows: list[ClearanceRow], d_min: float, trust: float,
             fixed_start: set[str], posture: dict[str, np.ndarray], posture_weight: float,
             stats: JointPlanStats) -> tuple[np.ndarray, float]:
    """One QP of the SQP (module docstring): returns α (n_arms, K) and the merit the QP
    predicts for it (cost + PENALTY · slacks)."""
    K = arms[0].path.K
    h = arms[0].path.knot_dt
    D = arms[0].path.D
    n_alpha = len(arms) * K
    A, c = _smoothness(arms, K, h, posture, posture_weight)
    lo_lim, hi_lim = Q_MIN + LIMIT_MARGIN, Q_MAX - LIMIT_MARGIN
    v_lim = SPEED_FRACTION * h * DQ_MAX
    a_lim = SPEED_FRACTION * h * h * DDQ_MAX
    # soft rows  g·α ≤ b + s  as (row cols, row vals, b); every row gets its own slack
    r_idx, c_idx, vals, rhs = [], [], [], []
    n_rows = 0

    def add(rows_cols: np.ndarray, rows_vals: np.ndarray, b: np.ndarray) -> None:
        nonlocal n_rows
        m, width = rows_cols.shape
        r = np.repeat(np.arange(n_rows, n_rows + m), width)
        r_idx.append(r)
        c_idx.append(rows_cols.ravel())
        vals.append(rows_vals.ravel())
        rhs.append(b)
        n_rows += m

    index = {a.name: i for i, a in enumerate(arms)}
    for i, a in enumerate(arms):
        q, n = a.q_k, a.n_k
        cols = np.repeat(np.arange(K)[:, None] + i * K, 7, 1)
        up = (hi_lim - q < trust + 0.05) & (np.abs(n) > 1e-12)
        dn = (q - lo_lim < trust + 0.05) & (np.abs(n) > 1e-12)
        if up.any():
            add(cols[up][:, None], n[up][:, None], (hi_lim - q)[up])
        if dn.any():
            add(cols[dn][:, None], -n[dn][:, None], (q - lo_lim)[dn])
        if K > 2:  # accelerations: |Δ²q_k| ≤ f h² q̈_max, where they come near it
            d2 = q[2:] - 2.0 * q[1:-1] + q[:-2]
            hard = np.abs(d2) > 0.3 * a_lim
            if hard.any():
                kk, jj = np.nonzero(hard)
                cc: np.ndarray = np.stack([kk + 2 + i * K, kk + 1 + i * K, kk + i * K], axis=1)
                vv: np.ndarray = np.stack([n[kk + 2, jj], -2.0 * n[kk + 1, jj], n[kk, jj]], axis=1)
                add(cc, vv, a_lim[jj] - d2[kk, jj])
                add(cc, -vv, a_lim[jj] + d2[kk, jj])
        if K > 1:
            dq = np.diff(q, axis=0)
            fast = np.abs(dq) > 0.3 * v_lim
            if fast.any():
                kk, jj = np.nonzero(fast)
                cc = np.stack([kk + 1 + i * K, kk + i * K], axis=1)
                vv = np.stack([n[kk + 1, jj], -n[kk, jj]], axis=1)
                add(cc, vv, v_lim[jj] - dq[kk, jj])
                add(cc, -vv, v_lim[jj] + dq[kk, jj])
    for row in clearance_rows:
        row_cols: list[int] = []
        row_vals: list[float] = []
        for name, g in row.gradients.items():
            i = index[name]
            a = arms[i]
            for k, w in _interpolation(row.s, D, K):
                row_cols.append(i * K + k)
                row_vals.append(-w * float(g @ a.n_k[k]))
        if row_cols:
            add(np.array([row_cols]), np.array([row_vals]), np.array([row.distance - d_min]))
    n_s = n_rows
    n = n_alpha + n_s
    if n_rows:
        R = np.concatenate(r_idx)
        C = np.concatenate(c_idx)
        V = np.concatenate(vals)
        G_soft = sp.csc_matrix((np.concatenate([V, -np.ones(n_s)]),
                                (np.concatenate([R, np.arange(n_s)]), np.concatenate([C, n_alpha + np.arange(n_s)]))),
                               shape=(n_s, n))
        h_soft = np.concatenate(rhs)
    else:
        G_soft, h_soft = sp.csc_matrix((0, n)), np.zeros(0)
    # the trust region |α| ≤ r (0 at a fixed start) and s ≥ 0
    limit = np.full(n_alpha, trust)
    for i, a in enumerate(arms):
        if a.name in fixed_start:
            limit[i * K] = 0.0
    I_a = sp.eye(n_alpha, n, format="csc")
    S = sp.csc_matrix((-np.ones(n_s), (np.arange(n_s), n_alpha + np.arange(n_s))), shape=(n_s, n))
    G = sp.vstack([G_soft, I_a, -I_a, S], format="csc")
    hv = np.concatenate([h_soft, limit, limit, np.zeros(n_s)])
    AtA = (A.T @ A).tocsc()
    P = sp.block_diag([2.0 * AtA + 2e-9 * sp.eye(n_alpha), sp.csc_matrix((n_s, n_s))], format="csc")
    qv = np.concatenate([2.0 * (A.T @ c), np.full(n_s, PENALTY)])
    res = solve(QP(P=P, q=qv, A_eq=sp.csc_matrix((0, n)), b_eq=np.zeros(0), G=G, h=hv), tolerance=1e-9,
                polish=False)
    stats.iterations += 1
    if res.z is None:
        raise JointPlanError("solver", arms[0].name, 0.0,
                             f"the joint-space QP stopped with status '{res.status}'")
    alpha = res.z[:n_alpha].reshape(len(arms), K)
    slack = float(np.sum(np.maximum(res.z[n_alpha:], 0.0)))
    stats.cost = float(np.sum((A @ res.z[:n_alpha] + c) ** 2))
    return alpha, stats.cost + PENALTY * slack


# ----------------------------------------------------------------------------- the stage


#: IK seeds tried for the start configurations of a free start, and how many of those
#: configurations are planned before the stage gives up.
START_SEEDS = 16
MAX_STARTS = 6


def _start_candidates(a: _Arm, seed: np.ndarray):
    """Distinct configurations on the start pose, lazily: Newton from the seed first, then
    damped least squares from READY_Q and the reach check's seeds
    (:func:`fondue_cli.robot.reach.ik_seeds`); each inside the limits."""
    from fondue_cli.robot.panda import READY_Q
    from fondue_cli.robot.reach import ik_seeds, solve_ik

    seen: list[np.ndarray] = []

    def fresh(q: np.ndarray, err: float) -> bool:
        if err > 1e-9 or np.any(q < Q_MIN) or np.any(q > Q_MAX):
            return False
        if any(float(np.abs(q - x).max()) < 0.05 for x in seen):
            return False
        seen.append(q)
        return True

    q, err = _project_one(a, np.clip(seed, Q_MIN, Q_MAX), 0, push=False)
    if fresh(q, err):
        yield q
    for s0 in [np.array(READY_Q)] + ik_seeds(a.model, a.p_k[0], START_SEEDS)[2:]:
        q, _, _, ok = solve_ik(a.model, a.p_k[0], a.R_k[0], seed=np.clip(s0, Q_MIN, Q_MAX))
        if not ok:
            continue
        q, err = _project_one(a, q, 0, push=False)
        if fresh(q, err):
            yield q


def _starts(a: _Arm, seed: np.ndarray, fixed: bool):
    """Roll-outs (arm.q_k set) from the start configurations to try, in order: ``seed``
    itself when fixed (the arm is there), else :func:`_start_candidates`."""
    if fixed:
        q0, err = _project_one(a, seed, 0, push=False)
        if err > 1e-9:
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': its configuration does not put the tool on the start pose "
                                 f"({err * 1000:.3f} mm / rad off)")
        _rollout(a, q0)
        yield
        return
    tried = 0
    failure: JointPlanError | None = None
    for q0 in _start_candidates(a, seed):
        try:
            _rollout(a, q0)
        except JointPlanError as err:
            failure = failure or err
            continue
        tried += 1
        yield
        if tried >= MAX_STARTS:
            return
    if not tried and failure is not None:
        raise failure  # every start's roll-out failed: where the first one did


#: Pairs closer than d_min + this get linearised rows (m).
ACTIVATION = 0.005


def plan_joints(paths: dict[str, tuple[PandaModel, HandPath]], starts: dict[str, np.ndarray], *,
                fixed_start: set[str] | frozenset[str] = frozenset(), clearance: ClearanceModel | None = None,
                d_min: float = 0.02, posture: dict[str, np.ndarray] | None = None,
                posture_weight: float = POSTURE_WEIGHT) -> tuple[dict[str, JointTrajectory], JointPlanStats]:
    """The joint trajectories of arms following their planned hand paths (module docstring).

    Args:
        paths: per arm its model (base placement) and its :class:`HandPath`; all arms share
            the timeline.
        starts: per arm a start configuration (7,) on or near the path's first pose (an
            arm in ``fixed_start`` keeps it: it is where the arm is; the others may move
            along the start pose's self-motion).
        clearance: the collision model of the arms and the scene (None: limits only).
        d_min: the clearance every checked pair keeps at every sample (m).
        posture: per arm q_post (7,) of the posture term (default: its start configuration).
        posture_weight: ω² (s⁻²) of the posture term.

    The SQP is a trust-region method on the merit ``cost + PENALTY · violation`` (the QP's
    own objective, evaluated at the projected knots): a step is kept when the merit falls
    by at least a tenth of what the QP predicted, and the trust radius grows or shrinks
    with that ratio.

    Raises:
        JointPlanError: a pose out of reach along the path, or limits, speeds or clearances
            that no self-motion meets (the figures in its message and ``detail``).
    """
    t0 = time.perf_counter()
    stats = JointPlanStats()
    fixed = set(fixed_start)
    still = {name: np.asarray(starts[name], float) for name, (_, path) in paths.items()
             if name in fixed and _stationary(path)}
    if still:  # arms that hold still where they are: not planned, only in the way of the others
        out_still = {name: _still(paths[name][0], paths[name][1], q) for name, q in still.items()}
        for name, jt in out_still.items():
            if jt.pose_error > POSE_TOLERANCE or jt.rotation_error > POSE_TOLERANCE:
                raise JointPlanError("unreachable", name, 0.0,
                                     f"arm '{name}': its configuration does not put the tool on its pose")
        moving = {n: v for n, v in paths.items() if n not in still}
        if clearance is not None:
            clearance = _WithStill(clearance, still)
        if not moving:
            if clearance is not None:
                _still_check(clearance, out_still, paths, d_min)
            stats.seconds = time.perf_counter() - t0
            return out_still, stats
        try:
            out, stats = plan_joints(moving, starts, fixed_start=fixed, clearance=clearance, d_min=d_min,
                                     posture=posture, posture_weight=posture_weight)
        except JointPlanError as err:  # what it says of the moving arms, with the still ones in place
            if "q" in err.detail:
                n = next(iter(err.detail["q"].values())).shape[0]
                err.detail["q"] = {**err.detail["q"], **{a: np.repeat(q[None], n, 0) for a, q in still.items()}}
            raise
        stats.seconds = time.perf_counter() - t0
        return {name: (out[name] if name in out else out_still[name]) for name in paths}, stats
    arms = [_Arm(name, model, path) for name, (model, path) in paths.items()]
    options = {a.name: _starts(a, np.asarray(starts[a.name], float), a.name in fixed) for a in arms}
    for a in arms:
        if next(options[a.name], "none") == "none":
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': no configuration within the joint limits reaches the start "
                                 "pose and follows the path from it")
    first: JointPlanError | None = None
    while True:
        try:
            out = _solve(arms, fixed, clearance, d_min, posture, posture_weight, stats)
            break
        except JointPlanError as err:
            first = first or err
            arm = next((a for a in arms if a.name == err.arm), None)
            if err.kind in ("clearance", "solver") or arm is None or arm.name in fixed \
                    or next(options[arm.name], "none") == "none":
                raise first from None
    stats.seconds = time.perf_counter() - t0
    return out, stats


def roll_out(paths: dict[str, tuple[PandaModel, HandPath]], starts: dict[str, np.ndarray], *,
             fixed_start: set[str] | frozenset[str] = frozenset()) -> dict[str, np.ndarray]:
    """Joints (N, 7) per arm that follow the hand paths exactly, by the roll-out alone (no
    SQP): enough to measure what the elbow cannot change — the distances between bodies
    that the hands carry, which depend on the hands' poses only."""
    out = {}
    for name, (model, path) in paths.items():
        a = _Arm(name, model, path)
        if next(_starts(a, np.asarray(starts[name], float), name in fixed_start), "none") == "none":
            raise JointPlanError("unreachable", name, 0.0,
                                 f"arm '{name}': no configuration within the joint limits reaches the start "
                                 "pose and follows the path from it")
        a.null_vectors()
        out[name] = a.samples()[0]
    return out


def _stationary(path: HandPath) -> bool:
    """Whether the hand path stays at its first pose (within round-off)."""
    return bool(np.abs(path.position - path.position[0]).max() < 1e-12
                and np.abs(path.rotation - path.rotation[0]).max() < 1e-12)


def _still(model: PandaModel, path: HandPath, q: np.ndarray) -> JointTrajectory:
    """The joint trajectory of an arm holding still at q."""
    a = _Arm("still", model, path)
    a.q_k = np.repeat(q[None], path.K, axis=0)
    a.null_vectors()
    return _figures(a, np.repeat(q[None], path.N, axis=0), np.zeros((path.N, 7)))


class _WithStill:
    """A clearance model seen with some arms held still at fixed configurations (they are
    no variables: their gradients are dropped)."""

    def __init__(self, inner, still: dict[str, np.ndarray]) -> None:
        self.inner = inner
        self.still = still

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def _full(self, q: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        n = next(iter(q.values())).shape[0] if q and next(iter(q.values())).ndim == 2 else None
        out = dict(q)
        for name, qs in self.still.items():
            out[name] = np.broadcast_to(qs, (n, 7)) if n is not None else qs
        return out

    def sample_distances(self, q):
        return self.inner.sample_distances(self._full(q))

    def linearise(self, q, threshold):
        out = []
        for pair, margin, grads in self.inner.linearise(self._full(q), threshold):
            grads = {a: g for a, g in grads.items() if a not in self.still}
            if grads:
                out.append((pair, margin, grads))
        return out


def _still_check(clearance, out: dict[str, JointTrajectory], paths, d_min: float) -> None:
    """Arms that all hold still: their pairs at the start (they stay so)."""
    q = {name: jt.q[:1] for name, jt in out.items()}
    d, pairs = clearance.sample_distances(q)
    if d[0] < d_min - 1e-6:
        a, b = pairs[0]
        raise JointPlanError("clearance", next(iter(out)), 0.0,
                             f"{a} and {b} stand {-d[0] * 100:.1f} cm closer than their clearance where they are")


def _solve(arms: list[_Arm], fixed: set[str], clearance: ClearanceModel | None, d_min: float,
           posture: dict[str, np.ndarray] | None, posture_weight: float,
           stats: JointPlanStats) -> dict[str, JointTrajectory]:
    """The SQP from the arms' current roll-outs, then the checks (see :func:`plan_joints`)."""
    for a in arms:
        a.null_vectors()
    post = {a.name: np.asarray((posture or {}).get(a.name, a.q_k[0]), float) for a in arms}
    watch: set[int] = set()  # samples between knots found too close: checked at every iteration
    trust = TRUST
    rows = _rows_at(arms, clearance, d_min, watch)
    merit = _merit(arms, rows, d_min, post, posture_weight)
    for _ in range(MAX_ITERATIONS):
        alpha, predicted = _qp_step(arms, rows, d_min, trust, fixed, post, posture_weight, stats)
        step = float(np.abs(alpha).max()) if alpha.size else 0.0
        stats.history.append(step)
        saved = [a.q_k for a in arms]
        lost = False  # a step so long that Newton lost the poses or the branch: rejected like a bad one
        for i, a in enumerate(arms):
            a.q_k, err = _newton(a.kin, a.q_k + a.n_k * alpha[i][:, None], a.p_k, a.R_k)
            lost = lost or not err < 1e-9 or (len(a.q_k) > 1 and
                                              float(np.abs(np.diff(a.q_k, axis=0)).max()) > MAX_KNOT_JUMP)
        if lost:
            new_rows, new_merit, ratio, gain = rows, np.inf, -1.0, 0.0
        else:
            for a in arms:
                a.null_vectors()
            new_rows = _rows_at(arms, clearance, d_min, watch)
            new_merit = _merit(arms, new_rows, d_min, post, posture_weight)
            gain = merit - predicted
            ratio = (merit - new_merit) / gain if gain > 0 else (1.0 if new_merit <= merit else -1.0)
        if ratio < 0.1:  # reject: back to the saved knots, a smaller region
            for a, q in zip(arms, saved):
                a.q_k = q
                a.null_vectors()
            trust *= 0.25
            if trust < 1e-6:
                break
            continue
        rows, merit = new_rows, new_merit
        if ratio > 0.75 and step > 0.9 * trust:
            trust = min(2.0 * trust, 1.0)
        if step < STEP_TOLERANCE or gain < 1e-6 * max(1.0, merit):
            if clearance is None:
                break
            found = _close_samples(arms, clearance, d_min) - watch
            if not found:
                break
            watch |= found
            rows = _rows_at(arms, clearance, d_min, watch)
            merit = _merit(arms, rows, d_min, post, posture_weight)
            trust = max(trust, 0.05)
    samples = {a.name: a.samples()[:2] for a in arms}
    stats.clearance_rows = len(rows)
    out = {a.name: _figures(a, *samples[a.name]) for a in arms}
    _check(arms, out, samples, clearance, d_min)
    return out


def _merit(arms: list[_Arm], rows: list[ClearanceRow], d_min: float, post: dict[str, np.ndarray],
           posture_weight: float) -> float:
    """cost + PENALTY · violation at the current knots (the QP's objective at α = 0)."""
    K, h = arms[0].path.K, arms[0].path.knot_dt
    _, c = _smoothness(arms, K, h, post, posture_weight)
    lo, hi = Q_MIN + LIMIT_MARGIN, Q_MAX - LIMIT_MARGIN
    v_lim = SPEED_FRACTION * h * DQ_MAX
    bad = 0.0
    for a in arms:
        q = a.q_k
        bad += float(np.sum(np.maximum(q - hi, 0.0)) + np.sum(np.maximum(lo - q, 0.0)))
        if K > 1:
            bad += float(np.sum(np.maximum(np.abs(np.diff(q, axis=0)) - v_lim, 0.0)))
    bad += sum(max(d_min - r.distance, 0.0) for r in rows)
    return float(c @ c) + PENALTY * bad


def _sample_configurations(arms: list[_Arm], which: np.ndarray) -> dict[str, np.ndarray]:
    """q at the given samples (exact poses): the knots' own, or interpolated and projected."""
    out = {}
    for a in arms:
        path, D = a.path, a.path.D
        K = len(a.q_k)
        k = np.minimum(which // D, max(K - 2, 0))
        tau = ((which - k * D) * path.dt)[:, None]
        if K > 1:
            v = a.knot_velocities()
            q, _ = _hermite(a.q_k[k], a.q_k[k + 1], v[k], v[k + 1], tau, path.knot_dt)
        else:
            q = a.q_k[np.zeros(len(which), int)]
        q, _ = _newton(a.kin, q, path.position[which], path.rotation[which], iterations=6)
        out[a.name] = q
    return out


def _rows_at(arms: list[_Arm], model: ClearanceModel | None, d_min: float, watch: set[int]) -> list[ClearanceRow]:
    """Linearised clearance rows at the knots and the watched samples, for every pair closer
    than d_min + ACTIVATION."""
    if model is None:
        return []
    D, K = arms[0].path.D, arms[0].path.K
    which = np.union1d(np.arange(K) * D, np.fromiter(watch, int, len(watch))).astype(int)
    q = _sample_configurations(arms, which)
    d, _ = model.sample_distances(q)
    out = []
    for i in _thin(np.flatnonzero(d < d_min + ACTIVATION), d):
        qi = {name: v[i] for name, v in q.items()}
        for pair, dist, grads in model.linearise(qi, d_min + ACTIVATION):
            out.append(ClearanceRow(int(which[i]), float(dist), grads, pair))
    return out


#: Within a run of consecutive checked instants with a pair near its clearance, rows are
#: written at every ROW_STRIDE-th one and at the run's closest (the smoothness carries them
#: to the others; violations between are found by the final check at every sample).
ROW_STRIDE = 8


def _thin(near: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Every ROW_STRIDE-th index of each run of consecutive indices in ``near``, its ends
    and its minimum of d."""
    if len(near) <= 2:
        return near
    runs = np.split(near, np.flatnonzero(np.diff(near) > 1) + 1)
    keep: set[int] = set()
    for r in runs:
        keep.update(r[::ROW_STRIDE].tolist())
        keep.add(int(r[-1]))
        keep.add(int(r[np.argmin(d[r])]))
    return np.array(sorted(keep), int)


def _close_samples(arms: list[_Arm], model: ClearanceModel, d_min: float) -> set[int]:
    """Samples between knots where a pair is under d_min: the closest sample of each run."""
    q = {a.name: a.samples()[0] for a in arms}
    d, _ = model.sample_distances(q)
    bad = np.flatnonzero(d < d_min - 1e-6)
    if not len(bad):
        return set()
    runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
    return {int(r[np.argmin(d[r])]) for r in runs}


def _figures(a: _Arm, q: np.ndarray, dq: np.ndarray) -> JointTrajectory:
    path = a.path
    dt = path.dt
    t = np.arange(path.N) * dt
    pq, Rq = a.kin.frame_pose(q)
    e = pose_error(path.position, path.rotation, pq, Rq)
    pos_err = float(np.linalg.norm(e[:, :3], axis=1).max())
    rot_err = float(np.linalg.norm(e[:, 3:], axis=1).max())
    ddq = np.gradient(dq, dt, axis=0) if len(dq) > 2 else np.zeros_like(dq)
    dddq = np.gradient(ddq, dt, axis=0) if len(dq) > 2 else np.zeros_like(dq)

    def peak(x: np.ndarray, limit: np.ndarray) -> tuple[float, int, float]:
        f = np.abs(x) / limit
        s, j = np.unravel_index(int(np.argmax(f)), f.shape)
        return float(f[s, j]), int(j), float(t[s])

    span = Q_MAX - Q_MIN
    margin = np.minimum(q - Q_MIN, Q_MAX - q) / span
    s, j = np.unravel_index(int(np.argmin(margin)), margin.shape)
    J = a.kin.jacobian(q)
    JJt = J @ np.swapaxes(J, 1, 2)
    sv = np.sqrt(np.maximum(np.linalg.eigvalsh(JJt)[:, 0], 0.0))  # σ_min(J)
    k = int(np.argmin(sv))
    n = null_vectors(J)
    self_motion = n * np.sum(n * dq, axis=1, keepdims=True)
    v_k = a.knot_velocities()
    return JointTrajectory(t, q, dq, a.q_k.copy(), v_k, pos_err, rot_err, peak(dq, DQ_MAX), peak(ddq, DDQ_MAX),
                           peak(dddq, DDDQ_MAX), (float(margin[s, j]), int(j), float(t[s])),
                           (float(sv[k]), float(t[k])), self_motion)


def _check(arms: list[_Arm], out: dict[str, JointTrajectory], samples, clearance, d_min: float) -> None:
    """Refuse what the SQP could not make right (JointPlanError with the figures): the
    poses first, then the clearances (which the hands' path may still fix), then the
    joints' limits."""
    for a in arms:
        jt = out[a.name]
        if jt.pose_error > POSE_TOLERANCE or jt.rotation_error > POSE_TOLERANCE:
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': the joints miss the planned tool pose by "
                                 f"{jt.pose_error:.2e} m / {jt.rotation_error:.2e} rad")
    if clearance is not None:
        q = {name: s[0] for name, s in samples.items()}
        d, pairs = clearance.sample_distances(q)
        bad = np.flatnonzero(d < d_min - 1e-6)
        if len(bad):
            runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
            worst = [int(r[np.argmin(d[r])]) for r in runs]
            i = min(worst, key=lambda s: d[s])
            t = i * arms[0].path.dt
            a_name, b_name = pairs[i]
            c = clearance.clearance_of(pairs[i]) if hasattr(clearance, "clearance_of") else d_min
            dist = d[i] + (c if hasattr(clearance, "clearance_of") else 0.0)
            arm = next((a.name for a in arms if f"'{a.name}'" in a_name or f"'{a.name}'" in b_name), arms[0].name)
            raise JointPlanError("clearance", arm, t,
                                 f"{a_name} and {b_name} would come within {dist * 100:.1f} cm at t = {t:.3f} s "
                                 f"(clearance {c * 100:.1f} cm) whatever the elbow does",
                                 {"pair": pairs[i], "distance": float(dist), "clearance": float(c),
                                  "violations": [(s, pairs[s]) for s in worst], "q": q})

    for a in arms:
        jt = out[a.name]
        if jt.pose_error > POSE_TOLERANCE or jt.rotation_error > POSE_TOLERANCE:
            raise JointPlanError("unreachable", a.name, 0.0,
                                 f"arm '{a.name}': the joints miss the planned tool pose by "
                                 f"{jt.pose_error:.2e} m / {jt.rotation_error:.2e} rad")
        frac, j, t = jt.limit_margin
        if frac < 0.0:
            raise JointPlanError("limits", a.name, t,
                                 f"arm '{a.name}': joint {j + 1} would pass its position limit at "
                                 f"t = {t:.3f} s whatever the elbow does", {"joint": j + 1})
        frac, j, t = jt.peak_speed
        if frac > 1.0:
            raise JointPlanError("speed", a.name, t,
                                 f"arm '{a.name}': joint {j + 1} would move at {frac * 100:.0f} % of its "
                                 f"speed limit at t = {t:.3f} s", {"joint": j + 1})
        for what, (frac, j, t) in (("accelerate", jt.peak_acceleration), ("jerk", jt.peak_jerk)):
            if frac > 1.0 and a.path.order == 2:
                kind = "acceleration" if what == "accelerate" else "jerk"
                raise JointPlanError(kind, a.name, t,
                                     f"arm '{a.name}': joint {j + 1} would {what} at {frac * 100:.0f} % of the "
                                     f"Panda's {kind} limit at t = {t:.3f} s",
                                     {"joint": j + 1})
        sv, t = jt.min_singular_value
        if sv < SINGULAR:
            raise JointPlanError("singular", a.name, t,
                                 f"arm '{a.name}': the path passes through a singular configuration at "
                                 f"t = {t:.3f} s (smallest singular value of J {sv:.1e})")
