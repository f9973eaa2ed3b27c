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


def arm_figures(plan: Plan, name: str) -> dict[str, float]:
    """What arm ``name``'s hand does, from the control samples: the path length Σ‖p_{s+1} − p_s‖
    (m), the peak speed max‖v‖ (m/s) and acceleration max‖a‖ (m/s²), the rotation
    Σ angle(q_s, q_{s+1}) (degrees), the peak angular speed max‖ω‖ (rad/s), and the goal's
    residuals (m, rad)."""
    s = plan.arms[name].samples
    goal = next(r for r in plan.items if r.key == ("goal", name))
    turned = float(np.sum(quat.angle_between(s.orientation[:-1], s.orientation[1:])))
    return {
        "path_m": float(np.sum(np.linalg.norm(np.diff(s.position, axis=0), axis=1))),
        "peak_speed_m_s": float(np.max(np.linalg.norm(s.velocity, axis=1))),
        "peak_acceleration_m_s2": float(np.max(np.linalg.norm(s.acceleration, axis=1))),
        "rotation_deg": float(np.degrees(turned)),
        "peak_angular_speed_rad_s": float(np.max(np.linalg.norm(s.angular_velocity, axis=1))),
        "goal_error_m": float(goal.residual),
        "goal_orientation_error_rad": float(goal.details.get("orientation_error_rad", 0.0)),
    }


def plan_summary(plan: Plan) -> str:
    task, tl = plan.task, plan.timeline
    lines = [
        f"plan '{task.name}': {len(plan.arms)} arm{'s' if len(plan.arms) > 1 else ''}, "
        f"{task.duration:g} s, {task.system}, {tl.K} knots every {task.knot_dt * 1e3:g} ms, "
        f"{tl.N} samples every {task.dt * 1e3:g} ms"
    ]
    for name in plan.arms:
        f = arm_figures(plan, name)
        lines.append(
            f"  arm {name:<8} path {f['path_m']:.3f} m, peak speed {f['peak_speed_m_s']:.3f} m/s, "
            f"peak acceleration {f['peak_acceleration_m_s2']:.3f} m/s^2, goal error {f['goal_error_m']:.1e}"
        )
        o = plan.orientation[name] if plan.orientation else None
        how = f", {plan.orientation_method} in {o.steps} step{'s' if o.steps != 1 else ''}" if o else ""
        lines.append(
            f"               rotation {f['rotation_deg']:.1f} deg, peak angular speed "
            f"{f['peak_angular_speed_rad_s']:.3f} rad/s, "
            f"goal orientation error {f['goal_orientation_error_rad']:.1e} rad{how}"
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


def summary_json(plan: Plan) -> dict:
    """The summary as `fondue plan --json` prints it (docs/json-output.md): the task, its
    timing, per arm :func:`arm_figures` (with the joints' and the clearance's figures of the
    plan file), per constraint the plan file's entry, the collision block and the solver."""
    from fondue_cli.output.planfile import collision_json, item_json, joints_json, solver_json

    task, tl = plan.task, plan.timeline
    arms: dict[str, dict] = {}
    for name in plan.arms:
        arms[name] = dict(arm_figures(plan, name))
        if plan.joints is not None:
            joints = joints_json(plan.joints[name])
            arms[name]["joints"] = {k: v for k, v in joints.items() if k not in ("names", "q", "dq")}
    return {
        "ok": True,
        "exit_code": 0,
        "task": task.name,
        "file": task.file,
        "duration": task.duration,
        "dt": task.dt,
        "knot_dt": task.knot_dt,
        "knots": tl.K,
        "samples": tl.N,
        "system": task.system,
        "arms": arms,
        "constraints": [item_json(r) for r in plan.constraints],
        **({"collision": collision_json(plan.collision)} if plan.collision is not None else {}),
        "solver": solver_json(plan),
        "cost": plan.cost,
    }
