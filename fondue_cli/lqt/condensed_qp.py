"""The condensed QP form of the thesis (2.2.3, appendix B): controls are the only variables.

Substituting x = S^x x_0 + S^u u (:mod:`fondue_cli.lqt.batch`) per arm::

    minimise   u' (S^u' Q S^u + R) u + 2 (x_0' S^x' Q S^u - mu' Q S^u) u
    s.t.       A_S S^u u (=, <=) b_S - A_S S^x x_0

S^u is dense, so every constraint row becomes dense: O(K^2) memory, O(K^3) solve. Kept as
the reference the sparse form is checked and benchmarked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fondue_cli.lqt.batch import transfer_matrices
from fondue_cli.lqt.problem import LQTProblem, Rows
from fondue_cli.lqt.qp import QP


@dataclass(frozen=True)
class CondensedForm:
    qp: QP
    problem: LQTProblem
    Sx: np.ndarray
    Su: np.ndarray

    def z(self, u_all: np.ndarray) -> np.ndarray:
        """Controls of all arms -> z = [S^x x_0 + S^u u; u] per arm."""
        L, p = self.problem.layout, self.problem
        assert p.x0 is not None  # build_condensed checked it
        u = u_all.reshape(L.n_arms, (L.K - 1) * L.nu)
        x = (self.Sx @ p.x0.T).T + u @ self.Su.T
        return L.join(x.reshape(L.n_arms, L.K, L.nx), u.reshape(L.n_arms, L.K - 1, L.nu))


def _condense(rows: Rows, problem: LQTProblem, Sx: np.ndarray, Su: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows C z (.) b over z -> dense rows M u (.) b - C z0 over the controls."""
    L = problem.layout
    nX = L.K * L.nx
    nU = (L.K - 1) * L.nu
    C = rows.C.tocsc()
    M = np.zeros((rows.m, L.n_arms * nU))
    rhs = rows.b.astype(float).copy()
    assert problem.x0 is not None  # build_condensed checked it
    for a in range(L.n_arms):
        base = a * L.per_arm
        Cx = C[:, base : base + nX]
        Cu = C[:, base + nX : base + nX + nU]
        M[:, a * nU : (a + 1) * nU] = Cx @ Su + Cu.toarray()
        rhs -= Cx @ (Sx @ problem.x0[a])
    return M, rhs


def build_condensed(problem: LQTProblem) -> CondensedForm:
    """The condensed QP of ``problem``; needs ``problem.x0``."""
    if problem.x0 is None:
        raise ValueError("the condensed form eliminates x_0 and needs the initial state")
    L, sysm = problem.layout, problem.system
    Sx, Su = transfer_matrices(sysm.A, sysm.B, L.K)
    nU = (L.K - 1) * L.nu
    P = np.zeros((L.n_arms * nU, L.n_arms * nU))
    q = np.zeros(L.n_arms * nU)
    for a in range(L.n_arms):
        sl = slice(a * nU, (a + 1) * nU)
        H = problem.r * np.eye(nU)
        if problem.Q is not None and problem.mu is not None:
            Qd = sp.block_diag(list(problem.Q[a]), format="csr")
            QSu = Qd @ Su
            H = H + Su.T @ QSu
            q[sl] = 2.0 * QSu.T @ (Sx @ problem.x0[a] - problem.mu[a].reshape(-1))
        P[sl, sl] = 2.0 * H
    A_eq, b_eq = _condense(problem.eq, problem, Sx, Su)
    G, h = _condense(problem.le, problem, Sx, Su)
    qp = QP(P=sp.csc_matrix(P), q=q, A_eq=sp.csc_matrix(A_eq), b_eq=b_eq, G=sp.csc_matrix(G), h=h)
    return CondensedForm(qp=qp, problem=problem, Sx=Sx, Su=Su)
