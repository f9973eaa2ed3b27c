"""Dynamic-programming LQT (thesis 2.2.2): backward Riccati recursion, forward rollout.

With the tracking error e_t = x_t - mu_t the dynamics are affine,
e_{t+1} = A e_t + B u_t + c_t with c_t = A mu_t - mu_{t+1}, and the cost-to-go is
V_t(e) = e' P_t e + 2 e' d_t + const. The thesis's recursion (2.2.2), terminal
P_{T} = Q_{T}, d_{T} = 0, reads with G_t = (B' P_{t+1} B + R_t)^{-1}::

    P_t = Q_t - A' (P_{t+1} B G_t B' P_{t+1} - P_{t+1}) A
    d_t = (A' - A' P_{t+1} B G_t B') (P_{t+1} c_t + d_{t+1})
    K_t = G_t B' P_{t+1} A
    f_t = -G_t B' (P_{t+1} c_t + d_{t+1})
    u_t = K_t (mu_t - x_t) + f_t

(the thesis writes P_t, d_t and "A S_t - S_t" inside K_t and f_t; the derivation above
needs P_{t+1}, d_{t+1} and c_t = A mu_t - mu_{t+1}, which is what is implemented.)
The feedback u_t = K_t (mu_t - x_t) + f_t corrects tracking errors, which the batch and
QP solutions cannot (thesis 4.1.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gains:
    """Time-varying LQT policy: u_t = K[t] (mu[t] - x_t) + f[t] for t = 0 .. T-2."""

    K: np.ndarray  # (T-1, nu, nx)
    f: np.ndarray  # (T-1, nu)
    mu: np.ndarray  # (T, nx) the reference the gains were computed for
    P: np.ndarray  # (T, nx, nx) cost-to-go Hessians
    d: np.ndarray  # (T, nx) cost-to-go linear terms

    def control(self, t: int, x: np.ndarray) -> np.ndarray:
        """The control at step t for the measured state x."""
        return self.K[t] @ (self.mu[t] - x) + self.f[t]


def riccati_gains(
    A: np.ndarray, B: np.ndarray, mu: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> Gains:
    """Backward recursion of thesis 2.2.2 for references mu (T, nx), Q (T, nx, nx), R (T-1, nu, nu)."""
    T, nx = mu.shape
    nu = B.shape[1]
    P = np.empty((T, nx, nx))
    d = np.empty((T, nx))
    K = np.empty((T - 1, nu, nx))
    f = np.empty((T - 1, nu))
    P[T - 1] = Q[T - 1]
    d[T - 1] = 0.0
    At = A.T
    for t in range(T - 2, -1, -1):
        Pn = P[t + 1]
        c = A @ mu[t] - mu[t + 1]
        BtP = B.T @ Pn
        G = np.linalg.inv(BtP @ B + R[t])
        w = Pn @ c + d[t + 1]
        K[t] = G @ (BtP @ A)
        f[t] = -G @ (B.T @ w)
        P[t] = Q[t] - At @ (BtP.T @ G @ BtP - Pn) @ A
        P[t] = 0.5 * (P[t] + P[t].T)
        d[t] = (At - At @ BtP.T @ G @ B.T) @ w
    return Gains(K=K, f=f, mu=mu, P=P, d=d)


def rollout(
    A: np.ndarray, B: np.ndarray, gains: Gains, x0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Apply the DP policy from x0 on the exact model: controls (T-1, nu), states (T, nx)."""
    T, nx = gains.mu.shape
    nu = B.shape[1]
    x = np.empty((T, nx))
    u = np.empty((T - 1, nu))
    x[0] = x0
    for t in range(T - 1):
        u[t] = gains.control(t, x[t])
        x[t + 1] = A @ x[t] + B @ u[t]
    return u, x
