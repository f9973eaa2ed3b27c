"""The sparse QP form: states and controls are both variables (the default).

    minimise   sum_k (x_k - mu_k)' Q_k (x_k - mu_k) + r ||u_k||^2
    s.t.       x_{k+1} - A x_k - B u_k = 0    k = 0 .. K-2   (dynamics, equality rows)
               x_0 = x0, C z (=, <=) b                        (constraint rows)

Every matrix is banded and built with Kronecker products — no Python loop per knot — and
the KKT system Clarabel factorises stays sparse: O(K) memory and time, where the
condensed form (:mod:`fondue_cli.lqt.condensed_qp`) is O(K^2) memory and O(K^3) time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fondue_cli.lqt.problem import LQTProblem, Rows
from fondue_cli.lqt.qp import QP


@dataclass(frozen=True)
class SparseForm:
    """The QP over scaled variables z~ = z / scale (see :func:`variable_scale`)."""

    qp: QP
    problem: LQTProblem
    scale: np.ndarray  # (n,)

    def z(self, solution: np.ndarray) -> np.ndarray:
        """The QP's solution z~ -> z."""
        return self.scale * solution


def variable_scale(problem: LQTProblem) -> np.ndarray:
    """Per-variable scale that makes the dynamics rows O(1): z = scale * z~.

    With h the step, positions stay in m, velocities are measured in m per step (v h) and
    controls in m per step^order (u h^order), so that A~ = [[I, I], [0, I]] and
    B~ = [[I/2], [I]] (double integrator) instead of coefficients of size h^2/2 next to 1,
    which make the KKT system ill-conditioned at small h (condition ~ 1/h^2).
    """
    L, sysm = problem.layout, problem.system
    h = sysm.h
    x_scale = np.ones(L.nx)
    if sysm.order == 2:
        x_scale[sysm.dim:] = 1.0 / h
    u_scale = np.full(L.nu, 1.0 / h ** sysm.order)
    one = np.concatenate([np.tile(x_scale, L.K), np.tile(u_scale, L.K - 1)])
    return np.tile(one, L.n_arms)


def dynamics_rows(problem: LQTProblem) -> Rows:
    """x_{k+1} - A x_k - B u_k = 0 for every arm and k, as one block-diagonal sparse matrix."""
    L, sysm = problem.layout, problem.system
    K = L.K
    shift = sp.eye(K - 1, K, k=1, format="csr")
    same = sp.eye(K - 1, K, format="csr")
    Dx = sp.kron(shift, sp.eye(L.nx)) - sp.kron(same, sp.csr_matrix(sysm.A))
    Du = -sp.kron(sp.eye(K - 1), sp.csr_matrix(sysm.B))
    one = sp.hstack([Dx, Du], format="csr")
    C = sp.block_diag([one] * L.n_arms, format="csr")
    return Rows(C, np.zeros(C.shape[0]))


def initial_rows(problem: LQTProblem) -> Rows:
    """x_0 = x0 for every arm (only when the problem gives x0)."""
    L = problem.layout
    if problem.x0 is None:
        return Rows.empty(L.n)
    arms, comps = np.meshgrid(np.arange(L.n_arms), np.arange(L.nx), indexing="ij")
    cols = L.x_col(arms, 0, comps).reshape(-1)
    C = sp.csr_matrix((np.ones(cols.size), (np.arange(cols.size), cols)), shape=(cols.size, L.n))
    return Rows(C, np.asarray(problem.x0, float).reshape(-1))


def build_sparse(problem: LQTProblem) -> SparseForm:
    """The sparse QP of ``problem`` (objective scaled by 1/2 as Clarabel expects)."""
    L = problem.layout
    nX = L.K * L.nx
    nU = (L.K - 1) * L.nu
    q = np.zeros(L.n)
    blocks = []
    for a in range(L.n_arms):
        if problem.Q is not None and problem.mu is not None:
            Qx = sp.block_diag(list(problem.Q[a]), format="csr")
            q_a = -2.0 * np.einsum("kij,kj->ki", problem.Q[a], problem.mu[a]).reshape(-1)
            q[a * L.per_arm : a * L.per_arm + nX] = q_a
        else:
            Qx = sp.csr_matrix((nX, nX))
        blocks.append(sp.block_diag([2.0 * Qx, 2.0 * problem.r * sp.eye(nU)], format="csr"))
    P = sp.block_diag(blocks, format="csc")
    eq = Rows.stack([dynamics_rows(problem), initial_rows(problem), problem.eq], L.n)
    scale = variable_scale(problem)
    Dg = sp.diags(scale)
    qp = QP(P=(Dg @ P @ Dg).tocsc(), q=scale * q, A_eq=(eq.C @ Dg).tocsc(), b_eq=eq.b,
            G=(problem.le.C @ Dg).tocsc(), h=problem.le.b)
    return SparseForm(qp=qp, problem=problem, scale=scale)
