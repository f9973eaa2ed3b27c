"""One arm's joints at the knots and at every control sample of its hand path.

**At the knots** (t_k = k h, h = knot_dt): configurations q_k with FK(q_k) = (p_k, R_k),
the planned tool poses, and n_k the unit null vector of J(q_k) (:func:`null_vectors`), the
direction of the elbow's self-motion.

**At the samples** (every dt): cubic Hermite interpolation of the knots, with the knot
velocities ``q̇_k = J⁺ν_k + n_k n_kᵀ q̇_k^fd`` (the hand's velocity ν = [v; ω] exactly,
the self-motion's rate from central differences of the knots), then Newton projections of
all samples at once onto their planned poses (:mod:`fondue_cli.robot.batch`), so that
FK(q_s) = (p_s, R_s) to ~1e-12 m and rad. The sample velocities are
``q̇_s = J⁺ν_s + N_s ḣ_s`` with ḣ the Hermite derivative: J q̇_s = ν_s exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fondue_cli.robot.batch import BatchKinematics, pose_error
from fondue_cli.robot.model import PandaModel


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


def newton(kin: BatchKinematics, q: np.ndarray, p: np.ndarray, R: np.ndarray, iterations: int = 30,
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


def hermite(q0, q1, v0, v1, tau, h):
    """Cubic Hermite q(τ), q̇(τ) between (q0, v0) at 0 and (q1, v1) at h; τ (M, 1)."""
    s = tau / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = (6 * s2 - 6 * s) / h, 3 * s2 - 4 * s + 1, (-6 * s2 + 6 * s) / h, 3 * s2 - 2 * s
    q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
    dq = d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1
    return q, dq


class Arm:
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
        task = pinv_apply(J, nu)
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
            q, dq_h = hermite(self.q_k[k], self.q_k[k + 1], v[k], v[k + 1], tau, h)
        else:
            q, dq_h = np.repeat(self.q_k, N, 0), np.zeros((N, 7))
        q, err = newton(self.kin, q, path.position, path.rotation, iterations=6)
        J = self.kin.jacobian(q)
        task = pinv_apply(J, self.nu)
        # N ḣ = ḣ − J⁺ J ḣ
        Jh = (J @ dq_h[..., None])[..., 0]
        dq = task + dq_h - pinv_apply(J, Jh)
        return q, dq, err


def pinv_apply(J: np.ndarray, x: np.ndarray) -> np.ndarray:
    """J⁺ x = Jᵀ (J Jᵀ)⁻¹ x for stacks J (M, 6, 7), x (M, 6)."""
    JJt = J @ np.swapaxes(J, 1, 2)
    y = np.linalg.solve(JJt, x[..., None])
    return (np.swapaxes(J, 1, 2) @ y)[..., 0]


def sample_configurations(arms: list[Arm], which: np.ndarray) -> dict[str, np.ndarray]:
    """q at the given samples (exact poses): the knots' own, or interpolated and projected."""
    out = {}
    for a in arms:
        path, D = a.path, a.path.D
        K = len(a.q_k)
        k = np.minimum(which // D, max(K - 2, 0))
        tau = ((which - k * D) * path.dt)[:, None]
        if K > 1:
            v = a.knot_velocities()
            q, _ = hermite(a.q_k[k], a.q_k[k + 1], v[k], v[k + 1], tau, path.knot_dt)
        else:
            q = a.q_k[np.zeros(len(which), int)]
        q, _ = newton(a.kin, q, path.position[which], path.rotation[which], iterations=6)
        out[a.name] = q
    return out
