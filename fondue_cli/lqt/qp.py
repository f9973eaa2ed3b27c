"""Quadratic programs, solved with Clarabel (thesis 2.2.3).

The standard form used everywhere in fondue::

    minimise    1/2 z' P z + q' z
    subject to  A_eq z  = b_eq
                G z    <= h

Clarabel's own form is A z + s = b with s in a cone: equalities go to the zero cone and
inequalities to the non-negative cone, in that order. Clarabel reads only the upper
triangle of P.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fondue_cli.quiet import quiet_c_output

# Clarabel status -> the word fondue reports (the plan file's "solver.status").
_STATUS = {
    "Solved": "solved",
    "AlmostSolved": "almost_solved",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "MaxIterations": "max_iterations",
    "MaxTime": "max_time",
    "NumericalError": "numerical_error",
    "InsufficientProgress": "insufficient_progress",
}


@dataclass(frozen=True)
class QP:
    """A QP in standard form. Matrices are scipy sparse (dense arrays are accepted)."""

    P: sp.spmatrix
    q: np.ndarray
    A_eq: sp.spmatrix
    b_eq: np.ndarray
    G: sp.spmatrix
    h: np.ndarray

    @property
    def n(self) -> int:
        return self.P.shape[0]


@dataclass(frozen=True)
class QPResult:
    """What the solver found. ``z`` is None unless ``status`` is solved/almost_solved."""

    status: str
    z: np.ndarray | None
    y_eq: np.ndarray | None
    y_ineq: np.ndarray | None
    iterations: int
    seconds: float  # wall time of Clarabel's solve
    setup_seconds: float  # wall time of building the solver (matrices, KKT structures)
    polished: bool = False
    polish_seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "almost_solved")


def settings(tolerance: float = 1e-10, max_iter: int = 200, defaults: bool = False) -> clarabel.DefaultSettings:
    """Clarabel settings tight enough that plans are reproducible to about 1e-9.

    ``defaults`` gives Clarabel's own settings (static regularisation on, tolerances 1e-8):
    less exact, but surer to certify an infeasible problem as such.
    """
    s = clarabel.DefaultSettings()
    if defaults:
        s.verbose = False
        return s
    s.verbose = False
    s.tol_gap_abs = tolerance
    s.tol_gap_rel = tolerance
    s.tol_feas = tolerance
    s.tol_ktratio = 1e-8
    s.max_iter = max_iter
    s.presolve_enable = True
    # The planner's Hessian is zero on the states (only controls are penalised). Clarabel's
    # static regularisation (default 1e-8 on that block) then biases the answer: at
    # K = 5001 knots the "solved" plan sat 0.5 m from the optimum. Without it, dynamic
    # regularisation alone handles the zero pivots and the answer is exact to 1e-15.
    s.static_regularization_enable = False
    return s


def solve(qp: QP, tolerance: float = 1e-10, polish: bool = True, defaults: bool = False) -> QPResult:
    """Solve ``qp`` with Clarabel, then polish; never raises on infeasibility (see ``status``)."""
    t0 = time.perf_counter()
    n = qp.n
    A_eq = sp.csc_matrix(qp.A_eq) if qp.A_eq is not None else sp.csc_matrix((0, n))
    G = sp.csc_matrix(qp.G) if qp.G is not None else sp.csc_matrix((0, n))
    m_eq, m_in = A_eq.shape[0], G.shape[0]
    A = sp.vstack([A_eq, G], format="csc")
    b = np.concatenate([np.asarray(qp.b_eq, float).reshape(m_eq), np.asarray(qp.h, float).reshape(m_in)])
    cones = []
    if m_eq:
        cones.append(clarabel.ZeroConeT(m_eq))
    if m_in:
        cones.append(clarabel.NonnegativeConeT(m_in))
    P = sp.triu(sp.csc_matrix(qp.P), format="csc")
    solver = clarabel.DefaultSolver(P, np.asarray(qp.q, float), A, b, cones, settings(tolerance, defaults=defaults))
    t1 = time.perf_counter()
    sol = solver.solve()
    t2 = time.perf_counter()
    status = _STATUS.get(str(sol.status).split(".")[-1], str(sol.status))
    ok = status in ("solved", "almost_solved")
    y = np.asarray(sol.z) if ok else None
    res = QPResult(
        status=status,
        z=np.asarray(sol.x) if ok else None,
        y_eq=y[:m_eq] if y is not None else None,
        y_ineq=y[m_eq:] if y is not None else None,
        iterations=int(sol.iterations),
        seconds=t2 - t1,
        setup_seconds=t1 - t0,
    )
    return polish_solution(qp, res) if (ok and polish) else res


def polish_solution(qp: QP, res: QPResult, tol: float = 1e-9, rounds: int = 12) -> QPResult:
    """Refine an interior-point answer to the exact optimum of its active set.

    An interior-point method stops at a tolerance; on minimum-effort problems the cost is
    flat near the optimum, so an answer feasible to 1e-16 can still sit 1e-6 m from the
    true minimiser. With a working set W of inequalities held as equalities, the optimum
    of that set solves the KKT system

        [ P  A' ] [ z ]   [ -q ]
        [ A  0  ] [ y ] = [  b ],   A = [A_eq; G_W],

    solved with a regularised factorisation [P + sI, A'; A, -sI] (which copes with dependent
    rows) and iterative refinement against the exact system. W starts from complementarity
    (y_i > s_i with s = h - G z) and is corrected like an active-set method: rows with a
    negative multiplier leave, violated rows join. The polished point is kept only when it
    is primal feasible with non-negative multipliers — the KKT conditions, so the optimum;
    otherwise the solver's answer stands.
    """
    t0 = time.perf_counter()
    A_eq = sp.csr_matrix(qp.A_eq)
    G = sp.csr_matrix(qp.G)
    b_eq = np.asarray(qp.b_eq, float)
    h = np.asarray(qp.h, float)
    P = sp.csc_matrix(qp.P)
    P = sp.triu(P) + sp.triu(P, 1).T  # the full symmetric matrix
    m_eq = A_eq.shape[0]
    scale = max(1.0, float(np.max(np.abs(np.concatenate([b_eq, h])), initial=1.0)))
    working = set(np.flatnonzero(res.y_ineq > h - G @ res.z).tolist()) if G.shape[0] else set()
    for _ in range(rounds):
        W = np.array(sorted(working), dtype=int)
        solved = kkt_solve(P, np.asarray(qp.q, float), sp.vstack([A_eq, G[W]], format="csc"),
                            np.concatenate([b_eq, h[W]]))
        if solved is None:
            return res
        zp, yp = solved
        y_w = yp[m_eq:]
        y_scale = max(1.0, float(np.max(np.abs(yp), initial=0.0)))
        negative = W[y_w < -tol * y_scale]
        if negative.size:
            working -= set(negative.tolist())
            continue
        viol = G @ zp - h if G.shape[0] else np.zeros(0)
        add = np.flatnonzero(viol > tol * scale)
        if add.size:
            working |= set(add.tolist())
            continue
        if np.max(np.abs(A_eq @ zp - b_eq), initial=0.0) > tol * scale or not np.all(np.isfinite(zp)):
            return res
        y_ineq = np.zeros(G.shape[0])
        y_ineq[W] = y_w
        return QPResult(
            status="solved", z=zp, y_eq=yp[:m_eq], y_ineq=y_ineq,
            iterations=res.iterations, seconds=res.seconds, setup_seconds=res.setup_seconds,
            polished=True, polish_seconds=time.perf_counter() - t0,
        )
    return res


def kkt_solve(P: sp.spmatrix, q: np.ndarray, A: sp.spmatrix, b: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """z, y of [P A'; A 0][z; y] = [-q; b], or None if it cannot be solved accurately.

    An LU with partial pivoting (SuperLU, COLAMD ordering) of the exact KKT matrix, then
    iterative refinement. Only if that matrix is singular (dependent active rows) is a
    tiny regularisation [P + sI, A'; A, -sI] tried; a solve whose refined residual stays
    large is refused rather than returned.
    """
    n, m = P.shape[0], A.shape[0]
    KKT = sp.bmat([[P, A.T], [A, None]], format="csc")
    rhs = np.concatenate([-q, b])
    bound = 1e-12 * max(1.0, float(np.max(np.abs(rhs))))
    for reg in (0.0, 1e-13, 1e-11):
        M = KKT if reg == 0.0 else (KKT + sp.diags(np.concatenate([np.full(n, reg), np.full(m, -reg)]))).tocsc()
        try:
            with quiet_c_output():  # SuperLU's BLAS prints "illegal value" on a singular matrix
                lu = spla.splu(M, permc_spec="COLAMD")
        except RuntimeError:  # exactly singular: dependent rows in the working set
            continue
        w = lu.solve(rhs)
        r = rhs - KKT @ w
        for _ in range(30):
            if not np.all(np.isfinite(r)) or np.max(np.abs(r)) <= bound:
                break
            w += lu.solve(r)
            r = rhs - KKT @ w
        if np.all(np.isfinite(w)) and np.max(np.abs(r)) <= bound:
            return w[:n], w[n:]
    return None
