"""The plan summary `fondue plan` prints for people."""

from __future__ import annotations

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.joint_figures import JointTrajectory
from fondue_cli.planning.plan import Plan
from fondue_cli.planning.report import ItemReport


def _time(r: ItemReport) -> str:
    if r.window is not None:
        w = f"{r.window[0]:.3f}-{r.window[1]:.3f} s"
        return w
    return f"{r.t:.3f} s" if r.t is not None else "-"


def _detail(r: ItemReport) -> str:
    parts = [f"'{r.details['name']}'"] if "name" in r.details else []
    if r.window is not None and r.t is not None:
        parts.append(f"worst at {r.t:.3f} s")
    if r.margin is not None:
        parts.append(f"margin {r.margin:.3g}")
    d = r.details
    if "min_distance" in d:
        parts.append(f"min distance {d['min_distance']:.4f} m after {d['steps']} convex steps")
    if "max_off_line_m" in d:
        parts.append(f"off the axis line <= {d['max_off_line_m']:.1e} m")
    return ", ".join(parts)


def joint_line(jt: JointTrajectory) -> str:
    """The joints' figures: peak speed and acceleration (fractions of the limits), the
    nearest position limit (fraction of the joint's range), the singularity margin."""
    sp, acc, jerk, lim = jt.peak_speed, jt.peak_acceleration, jt.peak_jerk, jt.limit_margin
    return (f"joints: peak speed {sp[0] * 100:.0f} % of the limit (joint {sp[1] + 1} at {sp[2]:.2f} s), "
            f"acceleration {acc[0] * 100:.0f} %, jerk {jerk[0] * 100:.0f} %, nearest position limit "
            f"{lim[0] * 100:.0f} % of the range away (joint {lim[1] + 1} at {lim[2]:.2f} s), "
            f"smallest singular value {jt.min_singular_value[0]:.3f}")


def _pair(pair: tuple[str, str]) -> str:
    return f"{pair[0]} – {pair[1]}"


def clearance_line(c, arm: str) -> str:
    """An arm's closest pair with the scene or the other arms, and with its own links."""
    parts = []
    if arm in c.per_arm:
        d, pair, t = c.per_arm[arm]
        parts.append(f"closest {_pair(pair)}: {d * 100:.1f} cm at {t:.2f} s")
    if arm in c.self_collision:
        d, pair, t = c.self_collision[arm]
        parts.append(f"own links {pair[0].split()[-1]} – {pair[1].split()[-1]} {d * 1000:.1f} mm")
    return "clearance: " + ("; ".join(parts) if parts else "nothing near")


def plan_summary(plan: Plan) -> str:
    task, tl = plan.task, plan.timeline
    lines = [
        f"plan '{task.name}': {len(plan.arms)} arm{'s' if len(plan.arms) > 1 else ''}, "
        f"{task.duration:g} s, {task.system}, {tl.K} knots every {task.knot_dt * 1e3:g} ms, "
        f"{tl.N} samples every {task.dt * 1e3:g} ms"
    ]
    for name, ap in plan.arms.items():
        s = ap.samples
        path = float(np.sum(np.linalg.norm(np.diff(s.position, axis=0), axis=1)))
        speed = float(np.max(np.linalg.norm(s.velocity, axis=1)))
        acc = float(np.max(np.linalg.norm(s.acceleration, axis=1)))
        goal = next(r for r in plan.items if r.key == ("goal", name))
        lines.append(
            f"  arm {name:<8} path {path:.3f} m, peak speed {speed:.3f} m/s, "
            f"peak acceleration {acc:.3f} m/s^2, goal error {goal.residual:.1e}"
        )
        turned = float(np.sum(quat.angle_between(s.orientation[:-1], s.orientation[1:])))
        wpeak = float(np.max(np.linalg.norm(s.angular_velocity, axis=1)))
        o = plan.orientation[name] if plan.orientation else None
        how = f", {plan.orientation_method} in {o.steps} step{'s' if o.steps != 1 else ''}" if o else ""
        lines.append(
            f"               rotation {np.degrees(turned):.1f} deg, peak angular speed {wpeak:.3f} rad/s, "
            f"goal orientation error {goal.details.get('orientation_error_rad', 0.0):.1e} rad{how}"
        )
        if plan.joints is not None:
            lines.append("               " + joint_line(plan.joints[name]))
        if plan.collision is not None:
            lines.append("               " + clearance_line(plan.collision, name))
    if plan.constraints:
        lines.append("  constraints:")
        lines.append(f"    {'#':>2}  {'type':<15} {'arms':<12} {'time':<17} {'residual':>9}  ok   line  notes")
        for r in plan.constraints:
            lines.append(
                f"    {r.index:>2}  {r.type:<15} {','.join(r.arms):<12} {_time(r):<17} "
                f"{r.residual:>9.1e}  {'yes' if r.satisfied else 'NO ':<4} "
                f"{r.line if r.line is not None else '-':>4}  {_detail(r)}"
            )
    else:
        lines.append("  constraints: none")
    c = plan.collision
    if c is not None:
        moved = (f"; the hands' path moved {c.hand_rounds} time{'s' if c.hand_rounds != 1 else ''} to keep clear"
                 if c.hand_rounds else "")
        lines.append(f"  collision: {c.pairs} pairs checked at every sample, closest {_pair(c.pair)} "
                     f"{c.min_distance * 100:.2f} cm at {c.t:.3f} s (clearance {c.clearance * 100:.1f} cm); "
                     f"between samples at most {c.between_samples * 1000:.2f} mm less{moved}")
    sv = plan.solver
    lines.append(
        f"  solver: Clarabel, {sv.form} QP, {sv.status}, {sv.iterations} iterations in "
        f"{sv.solves} solve{'s' if sv.solves != 1 else ''} ({sv.polished} polished to the exact "
        f"optimum), {sv.seconds:.3f} s "
        f"(+ {sv.build_seconds:.3f} s to build), {sv.variables} variables, "
        f"{sv.equalities} equalities, {sv.inequalities} inequalities"
    )
    return "\n".join(lines)
