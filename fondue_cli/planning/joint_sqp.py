"""The SQP over the arms' self-motion: the knots moved along their null vectors.

Sequential QPs move each knot along its self-motion, ``q_k ← q_k + n_k α_k`` with n_k
the unit null vector of J(q_k) (J n_k = 0: the pose moves only at second order, and a Newton
step restores it), choosing the α_k (all arms at once) that::

    minimise    Σ_k ‖Δ²q_k‖² / h⁴  +  μ Σ_k α_k²  +  c Σ s           (joint accelerations)
    subject to  q_min + ρ − s ≤ q_k + n_k α_k ≤ q_max − ρ + s          (positions, margin ρ)
                |Δq_k| ≤ f h q̇_max + s                                (speeds)
                d_i + Σ_a ∇_a d_iᵀ δq_a(t_i) ≥ d_min − s               (clearances, linearised)
                |α_k| ≤ r,  s ≥ 0                                      (trust region, slacks)

with ``Δ²q_k = q_{k+1} − 2 q_k + q_{k−1}`` of the moved knots and δq_a(t_i) the motion of
arm a's configuration at the clearance row's instant t_i, through the interpolation weights
of the knots around it (:mod:`.joint_clearance`). The slacks s (an exact L1 penalty, c
large) keep every QP feasible; the plan is accepted only when they vanish at convergence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fondue_cli.exceptions import JointPlanError
from fondue_cli.lqt.qp import QP, solve
from fondue_cli.planning.joint_clearance import ClearanceModel, ClearanceRow, clearance_rows_at, close_samples
from fondue_cli.planning.joint_rollout import MAX_KNOT_JUMP
from fondue_cli.planning.joint_samples import Arm, newton

#: Position margin ρ kept inside every joint range (rad).
LIMIT_MARGIN = 0.05
#: Fraction f of the velocity limits a plan may use.
SPEED_FRACTION = 0.95
#: SQP: largest number of QPs, trust region (rad), penalty of the slacks.
MAX_ITERATIONS = 20
TRUST = 0.5
PENALTY = 1e6
#: The SQP stops when no knot moves more than this (rad) or the merit stops falling.
STEP_TOLERANCE = 1e-3
#: Slack (rad, rad/s, m) under which a row counts as met.
SLACK_TOLERANCE = 1e-7


@dataclass
class JointPlanStats:
    """How the stage went: QPs solved, time (s), the roll-out's and the final cost."""

    iterations: int = 0
    seconds: float = 0.0
    clearance_rows: int = 0
    history: list[float] = field(default_factory=list)  # largest |α| per iteration
    cost: float = 0.0  # the last QP's cost (rad²/s³)


def optimise(arms: list[Arm], fixed: set[str], clearance: ClearanceModel | None, d_min: float,
             posture: dict[str, np.ndarray] | None, posture_weight: float,
             stats: JointPlanStats) -> list[ClearanceRow]:
    """The SQP from the arms' current roll-outs (arm.q_k, moved in place); returns the last
    clearance rows.

    A trust-region method on the merit ``cost + PENALTY · violation`` (the QP's own
    objective, evaluated at the projected knots): a step is kept when the merit falls by at
    least a tenth of what the QP predicted, and the trust radius grows or shrinks with that
    ratio. Where it stops, samples between the knots that come too close are added to the
    watched ones (rows at every iteration) and it goes on.
    """
    for a in arms:
        a.null_vectors()
    post = {a.name: np.asarray((posture or {}).get(a.name, a.q_k[0]), float) for a in arms}
    watch: set[int] = set()  # samples between knots found too close: checked at every iteration
    trust = TRUST
    rows = clearance_rows_at(arms, clearance, d_min, watch)
    merit = _merit(arms, rows, d_min, post, posture_weight)
    for _ in range(MAX_ITERATIONS):
        alpha, predicted = _qp_step(arms, rows, d_min, trust, fixed, post, posture_weight, stats)
        step = float(np.abs(alpha).max()) if alpha.size else 0.0
        stats.history.append(step)
        saved = [a.q_k for a in arms]
        lost = False  # a step so long that Newton lost the poses or the branch: rejected like a bad one
        for i, a in enumerate(arms):
            a.q_k, err = newton(a.kin, a.q_k + a.n_k * alpha[i][:, None], a.p_k, a.R_k)
            lost = lost or not err < 1e-9 or (len(a.q_k) > 1 and
                                              float(np.abs(np.diff(a.q_k, axis=0)).max()) > MAX_KNOT_JUMP)
        if lost:
            new_rows, new_merit, ratio, gain = rows, np.inf, -1.0, 0.0
        else:
            for a in arms:
                a.null_vectors()
            new_rows = clearance_rows_at(arms, clearance, d_min, watch)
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
            found = close_samples(arms, clearance, d_min) - watch
            if not found:
                break
            watch |= found
            rows = clearance_rows_at(arms, clearance, d_min, watch)
            merit = _merit(arms, rows, d_min, post, posture_weight)
            trust = max(trust, 0.05)
    return rows


def _merit(arms: list[Arm], rows: list[ClearanceRow], d_min: float, post: dict[str, np.ndarray],
           posture_weight: float) -> float:
    """cost + PENALTY · violation at the current knots (the QP's objective at α = 0)."""
    K, h = arms[0].path.K, arms[0].path.knot_dt
    _, c = _smoothness(arms, K, h, post, posture_weight)
    return float(c @ c) + PENALTY * violation(arms, rows, d_min)


def violation(arms: list[Arm], rows: list[ClearanceRow], d_min: float) -> float:
    """How far the knots break the QP's rows (rad, rad, m summed): positions beyond the
    limits less ρ, steps beyond f h q̇_max, clearances below d_min (0: every row met)."""
    K, h = arms[0].path.K, arms[0].path.knot_dt
    bad = 0.0
    for a in arms:
        lim = a.model.limits  # the arm's robot's (panda or fr3)
        lo, hi = lim.q_min + LIMIT_MARGIN, lim.q_max - LIMIT_MARGIN
        v_lim = SPEED_FRACTION * h * lim.dq_max
        q = a.q_k
        bad += float(np.sum(np.maximum(q - hi, 0.0)) + np.sum(np.maximum(lo - q, 0.0)))
        if K > 1:
            bad += float(np.sum(np.maximum(np.abs(np.diff(q, axis=0)) - v_lim, 0.0)))
    return bad + sum(max(d_min - r.distance, 0.0) for r in rows)


def _smoothness(arms: list[Arm], K: int, h: float, posture: dict[str, np.ndarray],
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


def _qp_step(arms: list[Arm], clearance_rows: list[ClearanceRow], d_min: float, trust: float,
             fixed_start: set[str], posture: dict[str, np.ndarray], posture_weight: float,
             stats: JointPlanStats) -> tuple[np.ndarray, float]:
    """One QP of the SQP (module docstring): returns α (n_arms, K) and the merit the QP
    predicts for it (cost + PENALTY · slacks)."""
    K = arms[0].path.K
    h = arms[0].path.knot_dt
    D = arms[0].path.D
    n_alpha = len(arms) * K
    A, c = _smoothness(arms, K, h, posture, posture_weight)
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
        lim = a.model.limits  # the arm's robot's (panda or fr3)
        lo_lim, hi_lim = lim.q_min + LIMIT_MARGIN, lim.q_max - LIMIT_MARGIN
        v_lim = SPEED_FRACTION * h * lim.dq_max
        a_lim = SPEED_FRACTION * h * h * lim.ddq_max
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
