"""Position planning: the constrained LQT of thesis 3.1.1, solved as one QP per arm group.

Per arm, with x_k = [p_k; v_k] (double integrator) or p_k (single), the plan is

    minimise   control_weight * sum_k ||u_k||^2
    subject to x_{k+1} = A x_k + B u_k,  start and goal states,  every constraint's rows

(docs/task-format.md, "What the plan optimises"). The minimiser does not depend on the
positive scalar control_weight, so the QP is solved with weight 1 (better scaled) and the
cost reported with the task's weight. Arms that no constraint couples are independent problems and are
solved separately; coupled arms share one block-diagonal QP (thesis 2.2.5, 4.1.3).

``keep_out`` is not convex: it is solved by sequential convex steps — each step replaces
the sphere by the tangent half-spaces at the current plan's samples (all of them outside
the sphere, so every step's plan keeps out) — until the plan moves less than
``KEEP_OUT_TOLERANCE`` between steps.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fondue_cli.exceptions import PlanFailed, PlanInfeasible
from fondue_cli.lqt.condensed_qp import build_condensed
from fondue_cli.lqt.problem import Layout, LQTProblem, Rows
from fondue_cli.lqt.qp import QP, QPResult, solve
from fondue_cli.lqt.sparse_qp import build_sparse, dynamics_rows, variable_scale
from fondue_cli.lqt.systems import integrator
from fondue_cli.planning.constraints import Block, Compiler, HandRow, Item, separation_rows
from fondue_cli.planning.samples import Timeline
from fondue_cli.planning.upsample import upsample
from fondue_cli.task import model as m

KEEP_OUT_TOLERANCE = 1e-7  # m: largest knot displacement between two steps at convergence
KEEP_OUT_MAX_STEPS = 60
FORMS = ("sparse", "condensed")


@dataclass
class SolverStats:
    status: str = "solved"
    iterations: int = 0
    seconds: float = 0.0  # solver time
    build_seconds: float = 0.0  # rows and QP matrices
    solves: int = 0
    polished: int = 0  # solves whose answer was refined to the exact optimum
    variables: int = 0
    equalities: int = 0
    inequalities: int = 0

    def add(self, res: QPResult, build_seconds: float, variables: int, eq: int, le: int) -> None:
        self.iterations += res.iterations
        self.seconds += res.seconds + res.setup_seconds
        self.build_seconds += build_seconds
        self.solves += 1
        self.polished += int(res.polished)
        self.seconds += res.polish_seconds
        self.variables, self.equalities, self.inequalities = variables, eq, le
        if res.status != "solved":
            self.status = res.status


@dataclass
class GroupPlan:
    """The solved plan of one arm group, at knot resolution."""

    arms: list[str]
    timeline: Timeline
    layout: Layout
    x: np.ndarray  # (n_arms, K, nx)
    u: np.ndarray  # (n_arms, K-1, 3) in the task's units (m/s^2 or m/s)
    z: np.ndarray
    blocks: list[Block]  # the final rows, keep_out linearised at the final plan
    stats: SolverStats
    keep_out_steps: int = 0
    keep_out_history: list[float] = field(default_factory=list)  # max change per step (m)


def timeline(task: m.Task) -> Timeline:
    return Timeline(K=task.K, D=task.D, dt=task.dt, order=task.order)


def arm_groups(task: m.Task, couplings: Sequence[tuple[str, ...]] = ()) -> list[list[str]]:
    """Arms coupled by a constraint (meet, linear over several arms) or by ``couplings``
    (the arms of a hand-path row between two arms) plan together."""
    parent = {a: a for a in task.arms}

    def root(a: str) -> str:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for arms in [c.arms for c in task.constraints] + [tuple(x) for x in couplings]:
        for other in arms[1:]:
            parent[root(other)] = root(arms[0])
    groups: dict[str, list[str]] = {}
    for a in task.arms:  # keep the task's order
        groups.setdefault(root(a), []).append(a)
    return list(groups.values())


def plan_group(task: m.Task, arms: list[str], form: str = "sparse",
               rotations: dict[str, np.ndarray] | None = None,
               hand_rows: list[HandRow] | None = None) -> GroupPlan:
    """Solve the position QP of one arm group (with keep_out by sequential convex steps).

    ``rotations``: per arm the planned orientation R_s (N, 3, 3) at the control samples,
    needed by a ``keep_out`` on a point of the hand (x_s = p_s + R_s o: affine in p_s once
    the orientation is planned, so the same tangent planes apply). ``hand_rows``: linear
    rows on the hands' positions (the clearances the joints could not keep, linearised);
    those of this group's arms are added.
    """
    if form not in FORMS:
        raise ValueError(f"unknown QP form {form!r}")
    tl = timeline(task)
    sysm = integrator(task.order, task.knot_dt)
    L = Layout(len(arms), tl.K, sysm.nx, sysm.nu)
    comp = Compiler(task, arms, tl, L)
    t0 = time.perf_counter()
    fixed: list[Block] = []
    for name in arms:
        fixed += comp.start(task.arms[name]) + comp.goal(task.arms[name])
    keep_outs: list[m.KeepOut | m.Separation] = []
    for c in task.constraints:
        if not set(c.arms) <= set(arms):
            continue
        if isinstance(c, (m.KeepOut, m.Separation)):
            keep_outs.append(c)
        elif isinstance(c, m.OrientationVia):
            continue  # orientation is planned separately
        else:
            fixed += comp.constraint(c)
    mine = [r for r in (hand_rows or []) if set(r.arms) <= set(arms)]
    if mine:
        fixed += comp.hand_rows(mine)
    build = time.perf_counter() - t0
    stats = SolverStats()
    x0 = np.array([_start_state(task.arms[a], task.order) for a in arms])
    z, res = _solve(sysm, L, fixed, x0, form, stats, build)
    if res is not None:
        raise _failure(task, sysm, L, fixed, res, arms)
    assert z is not None  # _solve gives z or the failed result

    blocks = list(fixed)
    steps, history = 0, []
    if keep_outs:
        while True:
            t0 = time.perf_counter()
            x, u = L.split(z)
            ko = _linearised(comp, tl, keep_outs, x, u, arms, rotations)
            build = time.perf_counter() - t0
            if steps >= KEEP_OUT_MAX_STEPS:
                break
            z_new, res = _solve(sysm, L, fixed + ko, x0, form, stats, build)
            if res is not None:
                raise _failure(task, sysm, L, fixed + ko, res, arms)
            assert z_new is not None
            steps += 1
            xn, _ = L.split(z_new)
            change = float(np.max(np.abs(xn[..., :3] - x[..., :3])))
            history.append(change)
            z = z_new
            if change < KEEP_OUT_TOLERANCE:
                break
        x, u = L.split(z)
        blocks = fixed + _linearised(comp, tl, keep_outs, x, u, arms, rotations)
    x, u = L.split(z)
    return GroupPlan(arms, tl, L, x.copy(), u.copy(), z, blocks, stats, steps, history)


def _linearised(comp: Compiler, tl: Timeline, cs: list, x: np.ndarray, u: np.ndarray,
                arms: list[str], rotations: dict[str, np.ndarray] | None = None) -> list[Block]:
    """The non-convex constraints' tangent half-spaces at the current plan (x, u)."""
    positions = {}

    def p(name: str) -> np.ndarray:
        if name not in positions:
            i = arms.index(name)
            positions[name] = upsample(tl, x[i], u[i])[0]
        return positions[name]

    out = []
    for c in cs:
        if isinstance(c, m.KeepOut):
            offsets = None
            if c.on_hand:
                if rotations is None or c.arm not in rotations:
                    raise ValueError(f"{c.describe()} is on a hand point: plan_group needs the rotations")
                offsets = rotations[c.arm] @ c.point
            out.append(comp.keep_out(c, p(c.arm), offsets))
        else:
            out.append(separation_rows(comp, c, p(c.arm_a), p(c.arm_b)))
    return out


def _start_state(arm: m.Arm, order: int) -> np.ndarray:
    pose = arm.planned_start
    return np.concatenate([pose.position, pose.velocity]) if order == 2 else pose.position.copy()


def _problem(sysm, L: Layout, blocks: list[Block], x0: np.ndarray | None, r: float) -> LQTProblem:
    eq = Rows.stack([b.rows for b in blocks if b.sense == "eq"], L.n)
    le = Rows.stack([b.rows for b in blocks if b.sense == "le"], L.n)
    return LQTProblem(sysm, L, r, eq, le, x0=x0)


SPARSE_HESSIAN = 1e4  # Hessian diagonal on the scaled controls (see _sparse_weight)


def _sparse_weight(sysm) -> float:
    """The control weight of the sparse QP: any positive weight has the same minimiser.

    The sparse form measures controls in m per step^order (u h^order, see
    :func:`fondue_cli.lqt.sparse_qp.variable_scale`), so a weight c h^(2 order) puts c on
    the Hessian diagonal of those variables. c sets how the interior-point method weighs
    cost against feasibility: c = 1 lets it stop early on the tiny cost (a 1 ms plan then
    stayed 8 mm off an active halfspace), c >= 1e6 slows or stalls it (a hole insertion hit
    200 iterations). A sweep over the example tasks and the bimanual benchmark at knot_dt =
    50, 20, 10 and 1 ms found every plan solved and polished at c = 1e4 (c = 1e3 and
    c = 1e5 each left one unpolished).
    """
    return SPARSE_HESSIAN * sysm.h ** (2 * sysm.order)


def _solve(sysm, L: Layout, blocks: list[Block], x0: np.ndarray, form: str, stats: SolverStats,
           build: float) -> tuple[np.ndarray | None, QPResult | None]:
    """Solve once; returns (z, None) on success, (None, result) on failure."""
    t0 = time.perf_counter()
    if form == "sparse":
        # the start is a row block like the others, so that a conflict can name it
        problem = _problem(sysm, L, blocks, None, _sparse_weight(sysm))
        f = build_sparse(problem)
    else:
        problem = _problem(sysm, L, [b for b in blocks if b.item.key[0] != "start"], x0, 1.0)
        f = build_condensed(problem)
    build += time.perf_counter() - t0
    res = solve(f.qp)
    stats.add(res, build, f.qp.n, f.qp.A_eq.shape[0], f.qp.G.shape[0])
    if not res.ok or res.z is None:  # z is None unless solved
        return None, res
    z = f.z(res.z)
    worst = residual(blocks, z)
    if worst > RESIDUAL_TOLERANCE:  # an answer that misses its rows is no plan, whatever the status
        return None, dataclasses.replace(res, status="inaccurate" if res.status == "solved" else res.status)
    return z, None


#: Largest row residual (m, m/s) a solver's answer may have to count as a plan.
RESIDUAL_TOLERANCE = 1e-6


def residual(blocks: list[Block], z: np.ndarray) -> float:
    """The largest violation of the blocks' rows at z: |C z − b| (equalities), (C z − b)₊."""
    worst = 0.0
    for b in blocks:
        r = b.rows.C @ z - b.rows.b
        if r.size:
            worst = max(worst, float(np.max(np.abs(r))) if b.sense == "eq" else float(np.max(r)))
    return worst


def violation(sysm, L: Layout, blocks: list[Block]) -> float:
    """The least total violation of these rows by any trajectory of the dynamics (phase 1).

    The linear program  min sum(s) over z, s >= 0  s.t. the dynamics hold exactly and
    |C_eq z - b_eq| <= s_eq, C_le z - b_le <= s_le. It is always feasible and bounded, so
    the solver always reaches a verdict — unlike a direct solve of an infeasible QP, on
    which Clarabel can stop with "insufficient progress" or even "almost solved". The rows
    are feasible exactly when the optimum is 0. Units: those of the rows (m, m/s).
    """
    problem = _problem(sysm, L, blocks, None, _sparse_weight(sysm))
    dyn = dynamics_rows(problem)
    scale = variable_scale(problem)
    Dg = sp.diags(scale)
    eq, le = problem.eq, problem.le
    m_e, m_l, n = eq.m, le.m, L.n
    I_e, I_l = sp.eye(m_e, format="csr"), sp.eye(m_l, format="csr")
    # variables [z~ (n); s_plus (m_e); s_minus (m_e); s_le (m_l)]
    A_eq = sp.vstack([
        sp.hstack([dyn.C @ Dg, sp.csr_matrix((dyn.m, 2 * m_e + m_l))]),
        sp.hstack([eq.C @ Dg, -I_e, I_e, sp.csr_matrix((m_e, m_l))]),
    ], format="csc")
    b_eq = np.concatenate([dyn.b, eq.b])
    G = sp.vstack([
        sp.hstack([le.C @ Dg, sp.csr_matrix((m_l, 2 * m_e)), -I_l]),
        sp.hstack([sp.csr_matrix((2 * m_e + m_l, n)), -sp.eye(2 * m_e + m_l)]),
    ], format="csc")
    h = np.concatenate([le.b, np.zeros(2 * m_e + m_l)])
    nv = n + 2 * m_e + m_l
    q = np.concatenate([np.zeros(n), np.ones(2 * m_e + m_l)])
    lp = QP(P=sp.csc_matrix((nv, nv)), q=q, A_eq=A_eq, b_eq=b_eq, G=G, h=h)
    res = solve(lp, polish=False)
    if not res.ok:  # Clarabel's own settings (static regularisation on) are surer on LPs
        res = solve(lp, polish=False, defaults=True)
    if not res.ok:
        return float("inf")
    return float(max(0.0, q @ res.z))


def feasible(sysm, L: Layout, blocks: list[Block], tol: float = 1e-7) -> bool:
    """Whether these rows (with the dynamics) admit a plan: least total violation <= tol."""
    return violation(sysm, L, blocks) <= tol


def _failure(task, sysm, L: Layout, blocks: list[Block], res: QPResult, arms: list[str]) -> Exception:
    """Why a solve failed: an infeasibility (with its minimal conflict) or a numerical stop."""
    if res.status != "infeasible" and feasible(sysm, L, blocks):
        return PlanFailed(res.status, arms)
    conflict = minimal_conflict(sysm, L, blocks)
    miss = violation(sysm, L, [b for b in blocks if b.item in conflict])
    return PlanInfeasible(res.status, conflict, arms, miss)


def minimal_conflict(sysm, L: Layout, blocks: list[Block]) -> list[Item]:
    """A minimal set of items whose rows conflict, by the deletion filter.

    Drop the items one at a time; an item whose removal leaves the rest infeasible is not
    needed for the conflict and stays dropped. What remains is infeasible, and removing any
    one of its items makes it feasible (an irreducible infeasible subset).
    """
    items: list[Item] = []
    for b in blocks:
        if b.item not in items:
            items.append(b.item)
    keep = list(items)
    for item in items:
        trial = [i for i in keep if i != item]
        if not feasible(sysm, L, [b for b in blocks if b.item in trial]):
            keep = trial
    return keep
