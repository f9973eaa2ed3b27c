"""Batch LQT (thesis 2.2.1): the whole trajectory as one least-squares problem.

Stacking x = [x_0; ...; x_{K-1}] and u = [u_0; ...; u_{K-2}], the dynamics
x_{k+1} = A x_k + B u_k give (thesis eq. in 2.2.1)::

    x = S^x x_0 + S^u u,   S^x = [I; A; A^2; ...; A^{K-1}],
    S^u[i, j] = A^{i-1-j} B  for j < i, else 0   (block (nx x nu))

and the tracking cost J = ||mu - x||_Q^2 + ||u||_R^2 is minimised by::

    u* = (S^u' Q S^u + R)^{-1} S^u' Q (mu - S^x x_0).

S^u is dense and of size (K nx) x ((K-1) nu): this is the reference formulation, kept for
tests and benchmarks; the planner uses the sparse QP of :mod:`fondue_cli.lqt.sparse_qp`.
"""

from __future__ import annotations

import numpy as np


def transfer_matrices(A: np.ndarray, B: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """S^x (K nx, nx) and S^u (K nx, (K-1) nu) for K knots, built without a loop per block."""
    nx, nu = B.shape
    powers = np.empty((K, nx, nx))
    powers[0] = np.eye(nx)
    for k in range(1, K):  # K small matrix products; the big fill below is vectorised
        powers[k] = A @ powers[k - 1]
    Sx = powers.reshape(K * nx, nx)
    AkB = powers[: K - 1] @ B  # (K-1, nx, nu): A^d B for lag d
    Su = np.zeros((K, nx, K - 1, nu))
    i, j = np.tril_indices(K - 1)  # block row i+1, block column j <= i
    Su[i + 1, :, j, :] = AkB[i - j]
    return Sx, Su.reshape(K * nx, (K - 1) * nu)


def batch_solve(
    A: np.ndarray,
    B: np.ndarray,
    x0: np.ndarray,
    mu: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Unconstrained LQT by least squares (thesis 2.2.1).

    Args:
        A, B: system matrices (nx, nx), (nx, nu).
        x0: initial state S_1 (nx,).
        mu: reference states (K, nx).
        Q: precision, (K, nx, nx) block diagonal entries.
        R: control weights, (K-1, nu, nu) block diagonal entries.

    Returns:
        (u, x): controls (K-1, nu) and states (K, nx).
    """
    K, nx = mu.shape
    nu = B.shape[1]
    Sx, Su = transfer_matrices(A, B, K)
    Qd = _block_diag(Q)
    Rd = _block_diag(R)
    SuQ = Su.T @ Qd
    u = np.linalg.solve(SuQ @ Su + Rd, SuQ @ (mu.reshape(-1) - Sx @ x0))
    x = Sx @ x0 + Su @ u
    return u.reshape(K - 1, nu), x.reshape(K, nx)


def _block_diag(blocks: np.ndarray) -> np.ndarray:
    n, a, b = blocks.shape
    out = np.zeros((n, a, n, b))
    idx = np.arange(n)
    out[idx, :, idx, :] = blocks
    return out.reshape(n * a, n * b)
