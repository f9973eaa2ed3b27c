"""The Plan: what `fondue plan` computes and `fondue run` tracks.

:func:`plan_task` takes a validated Task through the stages — constraint rows, one QP per
arm group, orientation, exact upsampling, constraint reports — and returns a
:class:`Plan` holding each arm's trajectory at the knots and at the control rate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.exceptions import PlanFailed, PlanInfeasible
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning import orientation as ori
from fondue_cli.planning.position import GroupPlan, arm_groups, plan_group, timeline
from fondue_cli.planning.report import (
    ItemReport,
    approach_details,
    evaluate_blocks,
    item_report,
    keep_out_details,
    separation_details,
)
from fondue_cli.planning.samples import Timeline
from fondue_cli.planning.upsample import knot_velocity, upsample
from fondue_cli.task import model as m


@dataclass(frozen=True)
class Trajectory:
    """Samples of one arm's end-effector, world frame.

    t: (n,) s. position (n, 3) m. velocity (n, 3) m/s. acceleration (n, 3) m/s^2 (the
    held control; 0 at the last sample). orientation (n, 4) [w, x, y, z].
    angular_velocity (n, 3) rad/s and angular_acceleration (n, 3) rad/s^2, world frame.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray


@dataclass(frozen=True)
class ArmPlan:
    """One arm's plan at the knots and at the control rate, plus the knot controls."""

    name: str
    knots: Trajectory
    samples: Trajectory
    controls: np.ndarray  # (K-1, 3): acceleration (double) or velocity (single) per interval


@dataclass(frozen=True)
class SolverReport:
    status: str
    iterations: int
    seconds: float  # QP solver time, all groups and keep-out steps
    build_seconds: float  # constraint rows and QP matrices
    form: str
    solves: int
    polished: int  # solves refined to the exact optimum of their active set
    variables: int
    equalities: int
    inequalities: int
    groups: list[list[str]]


@dataclass(frozen=True)
class Plan:
    task: m.Task
    timeline: Timeline
    arms: dict[str, ArmPlan]
    items: list[ItemReport]  # starts, goals, then constraints in the task's order
    solver: SolverReport
    cost: float  # control_weight * sum ||u_k||^2 over arms
    seconds: float  # wall time of plan_task
    orientation: dict[str, ori.ArmOrientation] | None = None  # per arm, with steps and seconds
    orientation_method: str = "sqp"
    orientation_cost: float = 0.0  # control_weight * sum ||a_k||^2 (or ||w_k||^2)

    @property
    def constraints(self) -> list[ItemReport]:
        return [r for r in self.items if r.key[0] == "constraint"]

    @property
    def satisfied(self) -> bool:
        return all(r.satisfied for r in self.items)


def plan_task(task: m.Task, form: str = "sparse", orientation: str = "sqp") -> Plan:
    """Plan every arm of ``task``; raise FondueError if it cannot be planned.

    ``form``: the position QP's form (sparse, or the thesis's condensed one);
    ``orientation``: ``sqp`` (whole-horizon, the default) or the thesis's ``mpc``.
    """
    t_start = time.perf_counter()
    orientations = {name: ori.plan_orientation(task, arm, orientation) for name, arm in task.arms.items()}
    rotations = _hand_rotations(task, orientations)
    groups: list[GroupPlan] = []
    for group in arm_groups(task):
        try:
            groups.append(plan_group(task, group, form, rotations))
        except PlanInfeasible as err:
            raise FondueError(infeasible_diagnostics(task, err), exit_code=3) from None
        except PlanFailed as err:
            raise FondueError(
                [Diagnostic(f"the QP solver (Clarabel) stopped with status '{err.status}' for "
                            f"arm{'s' if len(err.arms) > 1 else ''} {', '.join(err.arms)}", None,
                            "this is a numerical failure, not an infeasibility: try a larger "
                            "planner.knot_dt or report the task file", task.file)],
                exit_code=3) from None
    tl = groups[0].timeline
    t_knots = np.arange(tl.K) * tl.knot_dt
    t_samples = np.arange(tl.N) * tl.dt
    arms: dict[str, ArmPlan] = {}
    cost = 0.0
    for g in groups:
        for i, name in enumerate(g.arms):
            x, u = g.x[i], g.u[i]
            q_k, w_k, dw_k = orientations[name].knots
            q_s, w_s, dw_s = orientations[name].samples(tl)
            acc_k = np.zeros((tl.K, 3))
            if tl.order == 2:
                acc_k[:-1] = u
            knots = Trajectory(t_knots, x[:, :3].copy(), knot_velocity(tl, x, u), acc_k, q_k, w_k, dw_k)
            p, v, a = upsample(tl, x, u)
            samples = Trajectory(t_samples, p, v, a, q_s, w_s, dw_s)
            arms[name] = ArmPlan(name, knots, samples, u)
            cost += task.control_weight * float(np.sum(u * u))
    arms = {name: arms[name] for name in task.arms}  # the task's order
    items = _reports(task, groups, arms, orientations, rotations)
    stats = [g.stats for g in groups]
    status = next((s.status for s in stats if s.status != "solved"), "solved")
    solver = SolverReport(
        status=status,
        iterations=sum(s.iterations for s in stats),
        seconds=sum(s.seconds for s in stats),
        build_seconds=sum(s.build_seconds for s in stats),
        form=form,
        solves=sum(s.solves for s in stats),
        polished=sum(s.polished for s in stats),
        variables=sum(s.variables for s in stats),
        equalities=sum(s.equalities for s in stats),
        inequalities=sum(s.inequalities for s in stats),
        groups=[g.arms for g in groups],
    )
    o_cost = 0.0
    for o in orientations.values():
        ctrl = o.a if o.order == 2 else o.w
        o_cost += task.control_weight * float(np.sum(ctrl * ctrl))
    return Plan(task, tl, arms, items, solver, cost, time.perf_counter() - t_start,
                orientations, orientation, o_cost)


def _hand_rotations(task: m.Task, orientations: dict[str, ori.ArmOrientation]) -> dict[str, np.ndarray]:
    """R_s (N, 3, 3) at the control samples of the arms that a keep_out on a hand point
    needs (the orientation is planned first: it does not depend on the position)."""
    need = {c.arm for c in task.constraints if isinstance(c, m.KeepOut) and c.on_hand}
    if not need:
        return {}
    tl = timeline(task)
    return {name: quat.to_matrix(orientations[name].samples(tl)[0]) for name in need}


def _reports(task: m.Task, groups: list[GroupPlan], arms: dict[str, ArmPlan],
             orientations: dict[str, ori.ArmOrientation],
             rotations: dict[str, np.ndarray] | None = None) -> list[ItemReport]:
    by_key: dict[tuple, ItemReport] = {}
    for g in groups:
        for item, e in evaluate_blocks(g.blocks, g.z).items():
            c = item.constraint
            extra = None
            if isinstance(c, m.KeepOut):
                s = arms[c.arm].samples
                extra = keep_out_details(c, s.t, s.position, g.keep_out_steps, (rotations or {}).get(c.arm))
            elif isinstance(c, m.Separation):
                sa, sb = arms[c.arm_a].samples, arms[c.arm_b].samples
                extra = separation_details(c, sa.t, sa.position, sb.position, g.keep_out_steps)
            elif isinstance(c, m.Approach):
                s = arms[c.arm].samples
                extra = approach_details(c, task.arms[c.arm].goal.position, s.t, s.position)
            if item.key[0] in ("start", "goal"):
                extra = _boundary_orientation(task, item.key, orientations[item.key[1]])
            by_key[item.key] = item_report(item, e, task, extra)
    for c in task.constraints:
        if isinstance(c, m.OrientationVia):
            err = ori.via_error(orientations[c.arm].q, c.k, c.orientation)
            by_key[("constraint", c.index)] = ItemReport(
                key=("constraint", c.index), label=c.describe(), type=c.type, arms=(c.arm,), t=c.t,
                window=None, residual=err, satisfied=err <= ORIENTATION_TOLERANCE,
                line=c.mark.line if c.mark else None,
                details={"name": c.name} if c.name else {})
    order = [("start", a) for a in task.arms] + [("goal", a) for a in task.arms] + \
        [("constraint", c.index) for c in task.constraints]
    return [by_key[k] for k in order if k in by_key]


ORIENTATION_TOLERANCE = 1e-6  # rad: an orientation target holds within this


def _boundary_orientation(task: m.Task, key: tuple, o: ori.ArmOrientation) -> dict:
    """Orientation errors (rad) of a start or goal, folded into its residual."""
    kind, name = key
    arm = task.arms[name]
    if kind == "start":
        q_target, k = arm.planned_start.orientation, 0
    else:
        q_target = arm.goal.orientation if arm.goal.orientation is not None else arm.planned_start.orientation
        k = task.K - 1
    assert q_target is not None  # a start has an orientation (the given one, or home's)
    return {"orientation_error_rad": ori.via_error(o.q, k, q_target)}


def infeasible_diagnostics(task: m.Task, err: PlanInfeasible) -> list[Diagnostic]:
    """The solver's verdict and the minimal conflicting set, each item at its YAML line."""
    arms = ", ".join(f"'{a}'" for a in err.arms)
    n = len(err.conflict)
    out = [Diagnostic(
        f"no plan of arm{'s' if len(err.arms) > 1 else ''} {arms} satisfies every constraint "
        + ("(Clarabel: infeasible)" if err.status == "infeasible" else
           f"(Clarabel stopped with '{err.status}'; a feasibility check proves no plan exists)")
        + f"; these {n} conflict — drop or change any one of them "
        "and the rest can be met:", None,
        "the set is minimal: each one listed below is needed for the conflict"
        + (f"; the closest plan misses them by {err.miss:.3g} in total (m, m/s)"
           if np.isfinite(err.miss) else ""), task.file)]
    for item in err.conflict:
        out.append(Diagnostic(f"conflicts: {item.label}", item.mark, None, task.file))
    return out
