"""One feasibility verdict for `fondue validate`, `fondue plan` and `fondue run`.

A task is planned when :func:`~fondue_cli.planning.plan.plan_task` returns a plan whose
every item — start, goal, constraint — holds within its tolerance (``residual`` ≤ 1e-6 in
its units, :attr:`~fondue_cli.planning.plan.Plan.satisfied`). Anything else is refused with
exit code 3: an infeasible task (plan_task raises, naming the minimal conflicting set), a
solver that stopped without an answer, or an answer that misses an item. The three commands
call :func:`feasible_plan` (or :func:`refuse_unsatisfied` after printing the summary), so
that a task `validate` passes is one `plan` writes and `run` tracks, and the other way
round — nothing is written and nothing moves for a plan that is refused.
"""

from __future__ import annotations

from typing import Any

from fondue_cli.errors import Diagnostic, FondueError, Mark
from fondue_cli.planning.plan import Plan, plan_task
from fondue_cli.task import model as m


def refusal(plan: Plan) -> FondueError | None:
    """Why ``plan`` is no plan (exit 3, each missed item at its line), or None if it holds."""
    bad = [r for r in plan.items if not r.satisfied]
    if not bad:
        return None
    task = plan.task
    out = [Diagnostic(
        f"the solver's answer misses {len(bad)} constraint(s) by more than 1e-6 "
        f"(worst {max(r.residual for r in bad):.2e}, solver status '{plan.solver.status}'): "
        + ", ".join(r.label for r in bad), None,
        "this is no plan and none is written; if the constraints can all be met, this is a "
        "numerical problem: try a larger planner.knot_dt", task.file)]
    for r in bad:
        out.append(Diagnostic(f"missed by {r.residual:.2e}: {r.label}", _mark(task, r.key), None,
                              task.file))
    return FondueError(out, exit_code=3)


def _mark(task: m.Task, key: tuple) -> Mark | None:
    """Where the item of a report ``key`` is written: a constraint, or an arm's start or goal."""
    kind, which = key
    if kind == "constraint":
        c = next((c for c in task.constraints if c.index == which), None)
        return c.mark if c is not None else None
    arm = task.arms.get(which)
    if arm is None:
        return None
    pose = arm.start if kind == "start" else arm.goal
    return getattr(pose, "mark", None) or arm.mark


def refuse_unsatisfied(plan: Plan) -> Plan:
    """``plan`` if every item holds; otherwise raise the :func:`refusal`."""
    err = refusal(plan)
    if err is not None:
        raise err
    return plan


def feasible_plan(task: m.Task, **options: Any) -> Plan:
    """Plan ``task`` (``options`` go to plan_task) and refuse anything but a plan that holds."""
    return refuse_unsatisfied(plan_task(task, **options))
