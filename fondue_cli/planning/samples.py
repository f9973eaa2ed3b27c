"""The state at any control sample, as a linear function of the knot variables.

Between knots the control is held (zero-order hold), so at t = t_k + tau, 0 <= tau < h,
the exact motion is (docs/task-format.md, "What the plan optimises"; thesis 2.2.5)::

    double integrator:  p(t) = p_k + tau v_k + tau^2/2 u_k,   v(t) = v_k + tau u_k
    single integrator:  p(t) = p_k + tau u_k,                 v(t) = u_k

Control sample s (t_s = s dt) lies in knot interval k = s // D at tau = (s mod D) dt, with
D = knot_dt / dt; the last sample is the last knot. Every row built here is a sparse
linear functional of z (the variables of :class:`fondue_cli.lqt.problem.Layout`), so an
inequality written at every sample holds at every sample of the executed trajectory —
not only at the knots, where a parabola between them could cut a corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fondue_cli.lqt.problem import Layout


@dataclass(frozen=True)
class Timeline:
    """Knots k = 0..K-1 every ``knot_dt``; control samples s = 0..N-1 every ``dt``."""

    K: int
    D: int
    dt: float
    order: int

    @property
    def knot_dt(self) -> float:
        return self.D * self.dt

    @property
    def N(self) -> int:
        return (self.K - 1) * self.D + 1

    def samples_between(self, k0: int, k1: int) -> np.ndarray:
        """Every control sample from knot k0 to knot k1, both included."""
        return np.arange(k0 * self.D, k1 * self.D + 1)

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Samples -> (knot interval k, offset tau in s); the last sample is (K-1, 0)."""
        s = np.asarray(s)
        k = s // self.D
        tau = (s - k * self.D) * self.dt
        return k, tau


def sample_rows(L: Layout, tl: Timeline, arm: int, s: np.ndarray, quantity: str) -> sp.csr_matrix:
    """Rows (3 len(s), L.n): row 3 i + c is component c of ``quantity`` at sample s[i].

    ``quantity`` is ``"position"`` or ``"velocity"``. Built without a loop over samples.
    """
    s = np.asarray(s, dtype=np.int64).reshape(-1)
    k, tau = tl.locate(s)
    ku = np.minimum(k, L.K - 2)  # the control held on [t_k, t_k+1); unused at the last knot
    c = np.arange(3)
    n_s = s.size
    kk, cc = k[:, None], c[None, :]
    kuu = ku[:, None]
    t1 = np.broadcast_to(tau[:, None], (n_s, 3))
    last = np.broadcast_to((k == L.K - 1)[:, None], (n_s, 3))
    one = np.ones((n_s, 3))
    zero = np.zeros((n_s, 3))
    if tl.order == 2:
        if quantity == "position":
            cols = [L.x_col(arm, kk, cc), L.x_col(arm, kk, 3 + cc), L.u_col(arm, kuu, cc)]
            vals = [one, t1, 0.5 * t1 * t1]
        else:
            cols = [L.x_col(arm, kk, 3 + cc), L.u_col(arm, kuu, cc)]
            vals = [one, t1]
    else:
        if quantity == "position":
            cols = [L.x_col(arm, kk, cc), L.u_col(arm, kuu, cc)]
            vals = [one, t1]
        else:  # the held velocity; the arm has stopped at the last knot
            cols = [L.u_col(arm, kuu, cc)]
            vals = [np.where(last, zero, one)]
    rows = np.broadcast_to((3 * np.arange(n_s)[:, None] + c[None, :]), (n_s, 3))
    R = np.concatenate([rows.reshape(-1)] * len(cols))
    C = np.concatenate([np.broadcast_to(col, (n_s, 3)).reshape(-1) for col in cols])
    V = np.concatenate([np.broadcast_to(v, (n_s, 3)).reshape(-1) for v in vals])
    keep = V != 0.0
    M = sp.csr_matrix((V[keep], (R[keep], C[keep])), shape=(3 * n_s, L.n))
    return M


def weighted_rows(S: sp.csr_matrix, W: np.ndarray) -> sp.csr_matrix:
    """Apply one (m, 3) weight matrix to every sample of S (3 n_s rows) -> (m n_s) rows.

    Row m_i * i + j is sum_c W[j, c] * (component c at sample i).
    """
    n_s = S.shape[0] // 3
    return (sp.kron(sp.eye(n_s, format="csr"), sp.csr_matrix(W), format="csr") @ S).tocsr()


def per_sample_rows(S: sp.csr_matrix, w: np.ndarray) -> sp.csr_matrix:
    """One row per sample, each with its own weight vector w[i] (n_s, 3): w_i . q(s_i)."""
    n_s = S.shape[0] // 3
    rows = np.repeat(np.arange(n_s), 3)
    cols = np.arange(3 * n_s)
    Wb = sp.csr_matrix((np.asarray(w, float).reshape(-1), (rows, cols)), shape=(n_s, 3 * n_s))
    return (Wb @ S).tocsr()
