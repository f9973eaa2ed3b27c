r"""The orientation problem on S^3 and the QP of one linearisation around a trajectory.

Shared by the two orientation planners: the default whole-horizon SQP
(:mod:`fondue_cli.planning.orientation`) and the thesis's knot-by-knot LQT/MPC
(:mod:`fondue_cli.planning.orientation_mpc`), so that the benchmark compares the two
algorithms, not two solvers.

:class:`OrientationProblem` is one arm's task at the knots (start, goal, vias),
:class:`ArmOrientation` a plan of it. :class:`LinearisedSystem` is the QP of one step:
around a trajectory qbar (K, 4) every knot gets a correction q_k = Exp(d_k) (x) qbar_k in
its own tangent space; with r_k = Log(qbar_{k+1} (x) qbar_k^{-1}) the dynamics
q_{k+1} = Exp(h w_k + h^2/2 a_k) (x) q_k linearise to (:mod:`fondue_cli.geometry.so3`)

    J_l(r_k)^{-1} d_{k+1} - J_r(r_k)^{-1} d_k - h w_k - h^2/2 a_k = -r_k,

an equality-constrained QP over (d, w, a) that minimises sum_k ||a_k||^2 (double
integrator) or sum_k ||w_k||^2 (single), solved exactly (KKT, SuperLU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

from fondue_cli.exceptions import OrientationFailed
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import so3
from fondue_cli.planning.samples import Timeline


@dataclass(frozen=True)
class OrientationProblem:
    """One arm's orientation task at the knots.

    start: q (4,), w (3,); goal: q (4,), w (3,) or None (free); vias: (knot, q) pairs.
    """

    order: int
    h: float
    K: int
    q_start: np.ndarray
    w_start: np.ndarray
    q_goal: np.ndarray
    w_goal: np.ndarray | None
    vias: tuple[tuple[int, np.ndarray], ...] = ()


@dataclass(frozen=True)
class ArmOrientation:
    """Orientation at the knots: q (K, 4), angular velocity w (K, 3), acceleration a (K, 3).

    ``a`` is the held control (0 at the last knot); for a single integrator ``w`` is the held
    control (0 at the last knot) and ``a`` is 0. ``steps`` is the number of QP solves.
    """

    order: int
    h: float
    q: np.ndarray
    w: np.ndarray
    a: np.ndarray
    steps: int = 0
    seconds: float = 0.0

    @property
    def knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q, self.w, self.a

    def samples(self, tl: Timeline) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact motion at the control rate (upsampling in the tangent space, fig. 3.2).

        At t = t_k + tau: q = Exp(tau w_k + tau^2/2 a_k) (x) q_k, w = w_k + tau a_k, a = a_k
        (double); q = Exp(tau w_k) (x) q_k, w = w_k (single). Samples at tau = 0 are the knots
        themselves; every sample is a unit quaternion (renormalised).
        """
        s = np.arange(tl.N)
        k, tau = tl.locate(s)
        ku = np.minimum(k, tl.K - 2)
        t = tau[:, None]
        if self.order == 2:
            phi = t * self.w[k] + 0.5 * t * t * self.a[ku] * (k < tl.K - 1)[:, None]
            w = self.w[k] + t * self.a[ku] * (k < tl.K - 1)[:, None]
            a = self.a[k].copy()
        else:
            phi = t * self.w[k]
            w = self.w[k].copy()
            a = np.zeros((tl.N, 3))
        q = quat.multiply(quat.from_rotvec(phi), self.q[k])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        at_knot = tau == 0.0
        q[at_knot] = self.q[k[at_knot]]
        w[at_knot] = self.w[k[at_knot]]
        return q, w, a


def knot_rates(p: OrientationProblem, w: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angular velocity and acceleration at the knots (K, 3) from the QP variables."""
    a_k = np.zeros((p.K, 3))
    if p.order == 2:
        a_k[:-1] = a
        return w.copy(), a_k
    w_k = np.zeros((p.K, 3))
    w_k[:-1] = w
    return w_k, a_k


@dataclass(frozen=True)
class _Layout:
    """z = [d (K x 3); w (K x 3 double, (K-1) x 3 single); a ((K-1) x 3, double only)]."""

    order: int
    K: int

    @property
    def nw(self) -> int:
        return self.K if self.order == 2 else self.K - 1

    @property
    def n(self) -> int:
        return 3 * (self.K + self.nw + (self.K - 1 if self.order == 2 else 0))

    def split(self, z: np.ndarray):
        K = self.K
        d = z[: 3 * K].reshape(K, 3)
        w = z[3 * K : 3 * (K + self.nw)].reshape(self.nw, 3)
        a = z[3 * (K + self.nw) :].reshape(-1, 3) if self.order == 2 else np.zeros((K - 1, 3))
        return d, w, a

    def d(self, k):
        return 3 * np.asarray(k)

    def w(self, k):
        return 3 * (self.K + np.asarray(k))

    def a(self, k):
        return 3 * (self.K + self.nw + np.asarray(k))


def _blocks(rows0: np.ndarray, cols0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of 3x3 blocks placed at (rows0[i], cols0[i]), row-major."""
    i, j = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    return ((rows0[:, None, None] + i).reshape(-1), (cols0[:, None, None] + j).reshape(-1))


class LinearisedSystem:
    """The KKT system of one SQP step, with its sparsity fixed once for all steps.

    Rows (A z = b) of the QP over z = [d, w, a] (:class:`_Layout`):

        J_l(r_k)^{-1} d_{k+1} - J_r(r_k)^{-1} d_k - h w_k - h^2/2 a_k = -r_k   (orientation)
        w_{k+1} - w_k - h a_k = 0                                             (double only)
        d_k = Log(target_k (x) qbar_k^{-1})        start, vias, goal
        w_0 = w_start, w_{K-1} = w_goal            (double; the goal's if not free)

    and the cost sum ||a_k||^2 (or ||w_k||^2): KKT = [2 I_ctrl, A'; A, 0]. Only the values
    of the J blocks and the right-hand side change between steps, so the index arrays and
    a reverse Cuthill-McKee ordering (which makes the matrix banded: a SuperLU
    factorisation then costs about half of a COLAMD-ordered one) are computed once.
    """

    def __init__(self, p: OrientationProblem):
        self.p = p
        L = self.L = _Layout(p.order, p.K)
        K, h = p.K, p.h
        ks = np.arange(K - 1)
        eye = np.broadcast_to(np.eye(3), (K - 1, 3, 3))
        R, C, V = [], [], []
        row = 0
        rows = row + 3 * ks
        self._jl = _blocks(rows, L.d(ks + 1))  # value slots refilled every step
        self._jr = _blocks(rows, L.d(ks))
        fixed = [(L.w(ks), -h * eye)]
        if p.order == 2:
            fixed.append((L.a(ks), -0.5 * h * h * eye))
        for cols, mats in fixed:
            rr, cc = _blocks(rows, cols)
            R.append(rr)
            C.append(cc)
            V.append(mats.reshape(-1))
        row += 3 * (K - 1)
        if p.order == 2:
            rows = row + 3 * ks
            for cols, mats in ((L.w(ks + 1), eye), (L.w(ks), -eye), (L.a(ks), -h * eye)):
                rr, cc = _blocks(rows, cols)
                R.append(rr)
                C.append(cc)
                V.append(mats.reshape(-1))
            row += 3 * (K - 1)
        self.targets = [(0, p.q_start)] + list(p.vias) + [(K - 1, p.q_goal)]
        self._target_rows = row
        for k, _ in self.targets:
            rr, cc = _blocks(np.array([row]), L.d(np.array([k])))
            R.append(rr)
            C.append(cc)
            V.append(np.eye(3).reshape(-1))
            row += 3
        self.rates = []
        if p.order == 2:
            self.rates = [(0, p.w_start)] + ([(K - 1, p.w_goal)] if p.w_goal is not None else [])
            for k, _ in self.rates:
                rr, cc = _blocks(np.array([row]), L.w(np.array([k])))
                R.append(rr)
                C.append(cc)
                V.append(np.eye(3).reshape(-1))
                row += 3
        self.m = row
        n = L.n
        ctrl = np.arange(L.a(0), n) if p.order == 2 else np.arange(L.w(0), L.w(0) + 3 * L.nw)
        # KKT triplets: [P, A'; A, 0], A's entries at (n + r, c) and (c, n + r)
        fixed_r = np.concatenate(R)
        fixed_c = np.concatenate(C)
        self._fixed_v = np.concatenate(V)
        jl_r, jl_c = self._jl
        jr_r, jr_c = self._jr
        a_r = np.concatenate([fixed_r, jl_r, jr_r])
        a_c = np.concatenate([fixed_c, jl_c, jr_c])
        self._kkt_r = np.concatenate([ctrl, n + a_r, a_c])
        self._kkt_c = np.concatenate([ctrl, a_c, n + a_r])
        self._n_ctrl = ctrl.size
        N = n + self.m
        pattern = sp.csc_matrix((np.ones(self._kkt_r.size), (self._kkt_r, self._kkt_c)), shape=(N, N))
        self.perm = reverse_cuthill_mckee(pattern, symmetric_mode=True)
        self.inv = np.empty_like(self.perm)
        self.inv[self.perm] = np.arange(N)
        self.N = N

    def solve(self, q: np.ndarray):
        """The step (d, w, a) of the QP linearised around the trajectory q (K, 4)."""
        L, K = self.L, self.p.K
        r = quat.to_rotvec(quat.multiply(q[1:], quat.conjugate(q[:-1])))  # (K-1, 3)
        a_v = np.concatenate([self._fixed_v, so3.left_jacobian_inv(r).reshape(-1),
                              -so3.right_jacobian_inv(r).reshape(-1)])
        v = np.concatenate([np.full(self._n_ctrl, 2.0), a_v, a_v])
        KKT = sp.csc_matrix((v, (self.inv[self._kkt_r], self.inv[self._kkt_c])), shape=(self.N, self.N))
        b = np.zeros(self.m)
        b[: 3 * (K - 1)] = -r.reshape(-1)
        row = self._target_rows
        for k, target in self.targets:
            b[row : row + 3] = quat.to_rotvec(quat.multiply(target, quat.conjugate(q[k])))
            row += 3
        for _k, w in self.rates:
            b[row : row + 3] = w
            row += 3
        rhs = np.concatenate([np.zeros(L.n), b])[self.perm]
        x = _lu_solve(KKT, rhs)
        if x is None:
            raise OrientationFailed("the linearised problem has no exact solution (conflicting targets?)")
        z = np.empty(self.N)
        z[self.perm] = x
        return L.split(z[: L.n])


def _lu_solve(M: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray | None:
    """M x = rhs by SuperLU in the given (banded) order, with iterative refinement."""
    try:
        lu = spla.splu(M, permc_spec="NATURAL", options={"SymmetricMode": True})
    except RuntimeError:
        return None
    x = lu.solve(rhs)
    bound = 1e-12 * max(1.0, float(np.max(np.abs(rhs))))
    for _ in range(5):
        res = rhs - M @ x
        if np.max(np.abs(res)) <= bound:
            return x
        x += lu.solve(res)
    return x if np.max(np.abs(rhs - M @ x)) <= 1e3 * bound else None
