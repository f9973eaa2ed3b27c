"""The LQT problem shared by both QP forms: variables, cost, constraint rows (thesis 2.2.3).

Variables of the sparse form, per arm a (``Layout``)::

    z_a = [x_0; x_1; ...; x_{K-1}; u_0; ...; u_{K-2}],   z = [z_0; z_1; ...]

Cost: sum_a sum_k (x_ak - mu_ak)' Q_ak (x_ak - mu_ak) + r sum_a sum_k ||u_ak||^2.
Constraint rows are written once over z — ``C z = b`` (``eq``) and ``C z <= b`` (``le``),
the state-space rows A_S x (=, <=) b_S of the thesis extended to controls — and each QP
form turns them into its own variables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fondue_cli.lqt.systems import Integrator


@dataclass(frozen=True)
class Layout:
    """Where x_k and u_k of each arm sit in the variable vector z."""

    n_arms: int
    K: int
    nx: int
    nu: int

    @property
    def per_arm(self) -> int:
        return self.K * self.nx + (self.K - 1) * self.nu

    @property
    def n(self) -> int:
        return self.n_arms * self.per_arm

    def x_col(self, arm: int | np.ndarray, k: int | np.ndarray, i: int | np.ndarray) -> np.ndarray:
        """Column of component i of x_k of ``arm`` (broadcasts over arrays)."""
        return np.asarray(arm) * self.per_arm + np.asarray(k) * self.nx + np.asarray(i)

    def u_col(self, arm: int | np.ndarray, k: int | np.ndarray, i: int | np.ndarray) -> np.ndarray:
        """Column of component i of u_k of ``arm`` (broadcasts over arrays)."""
        return np.asarray(arm) * self.per_arm + self.K * self.nx + np.asarray(k) * self.nu + np.asarray(i)

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z -> states (n_arms, K, nx) and controls (n_arms, K-1, nu)."""
        za = z.reshape(self.n_arms, self.per_arm)
        x = za[:, : self.K * self.nx].reshape(self.n_arms, self.K, self.nx)
        u = za[:, self.K * self.nx :].reshape(self.n_arms, self.K - 1, self.nu)
        return x, u

    def join(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States (n_arms, K, nx) and controls (n_arms, K-1, nu) -> z."""
        return np.concatenate(
            [x.reshape(self.n_arms, -1), u.reshape(self.n_arms, -1)], axis=1
        ).reshape(-1)


@dataclass(frozen=True)
class Rows:
    """Linear rows over z: ``C z = b`` or ``C z <= b`` depending on where they are used."""

    C: sp.csr_matrix
    b: np.ndarray

    @property
    def m(self) -> int:
        return self.C.shape[0]

    @staticmethod
    def empty(n: int) -> Rows:
        return Rows(sp.csr_matrix((0, n)), np.zeros(0))

    @staticmethod
    def stack(blocks: list[Rows], n: int) -> Rows:
        blocks = [b for b in blocks if b.m]
        if not blocks:
            return Rows.empty(n)
        return Rows(sp.vstack([b.C for b in blocks], format="csr"), np.concatenate([b.b for b in blocks]))


@dataclass(frozen=True)
class LQTProblem:
    """Arms with one integrator, a quadratic cost and linear constraint rows.

    ``x0`` (n_arms, nx) is the initial state; when given, the sparse form adds x_0 = x0 as
    equality rows and the condensed form eliminates it (S^x x_0). ``mu``/``Q`` are the
    optional tracking terms (n_arms, K, nx) and (n_arms, K, nx, nx); the planner leaves them
    out and constrains instead. ``r`` is the scalar control weight R = r I.
    """

    system: Integrator
    layout: Layout
    r: float
    eq: Rows
    le: Rows
    x0: np.ndarray | None = None
    mu: np.ndarray | None = None
    Q: np.ndarray | None = None

    def cost(self, z: np.ndarray) -> float:
        """The LQT cost J of a solution z."""
        x, u = self.layout.split(z)
        J = self.r * float(np.sum(u * u))
        if self.Q is not None:
            e = x - self.mu
            J += float(np.einsum("aki,akij,akj->", e, self.Q, e))
        return J
