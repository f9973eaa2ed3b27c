"""The plan file of `fondue plan -o plan.json` (docs/task-format.md, "The plan file").

The core keys that outside checks read: fondue, task, dt, duration, system,
arms.<name>.{t, position, velocity, orientation, angular_velocity}, constraints[{index,
type, t, residual, satisfied}], solver{status, iterations, seconds}. fondue adds more keys
beside them (knot_dt, resolution, acceleration, per-constraint arms/window/margin/line,
boundary residuals, solver details, cost), never changing the core ones.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from fondue_cli.output.atomic import atomic_path
from fondue_cli.planning.joint_figures import JointTrajectory
from fondue_cli.planning.plan import Plan
from fondue_cli.planning.report import ItemReport
from fondue_cli.robot.panda import JOINT_NAMES as PANDA_JOINTS

PLAN_FILE_VERSION = 1


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def item_json(r: ItemReport) -> dict:
    d: dict[str, Any] = {
        "type": r.type,
        "t": _finite(r.t),
        "residual": float(r.residual),
        "satisfied": bool(r.satisfied),
        "arms": list(r.arms),
    }
    if r.index is not None:
        d = {"index": r.index, **d}
    if r.window is not None:
        d["window"] = [float(r.window[0]), float(r.window[1])]
    if r.margin is not None:
        d["margin"] = float(r.margin)
    if r.line is not None:
        d["line"] = r.line
    for k, v in r.details.items():
        d[k] = v
    return d


def joints_json(jt: JointTrajectory, knots: bool = False) -> dict:
    """An arm's ``joints`` block: names, q and q̇ at every sample (or knot), and the figures."""
    def peak(x: tuple[float, int, float]) -> dict:
        return {"fraction": x[0], "joint": PANDA_JOINTS[x[1]], "t": x[2]}

    return {
        "names": list(PANDA_JOINTS),
        "q": (jt.q_knots if knots else jt.q).tolist(),
        "dq": (jt.dq_knots if knots else jt.dq).tolist(),
        "peak_speed": peak(jt.peak_speed),
        "peak_acceleration": peak(jt.peak_acceleration),
        "peak_jerk": peak(jt.peak_jerk),
        "limit_margin": peak(jt.limit_margin),
        "min_singular_value": {"value": jt.min_singular_value[0], "t": jt.min_singular_value[1]},
        "pose_error_m": jt.pose_error,
        "rotation_error_rad": jt.rotation_error,
    }


def plan_dict(plan: Plan, knots: bool = False) -> dict:
    """The plan file as a dict; ``knots`` selects knot resolution instead of the control rate."""
    task = plan.task
    arms = {}
    for name, ap in plan.arms.items():
        tr = ap.knots if knots else ap.samples
        arms[name] = {
            "t": tr.t.tolist(),
            "position": tr.position.tolist(),
            "velocity": tr.velocity.tolist(),
            "acceleration": tr.acceleration.tolist(),
            "orientation": tr.orientation.tolist(),
            "angular_velocity": tr.angular_velocity.tolist(),
            "angular_acceleration": tr.angular_acceleration.tolist(),
        }
        if plan.joints is not None:
            arms[name]["joints"] = joints_json(plan.joints[name], knots)
    return {
        "fondue": PLAN_FILE_VERSION,
        "task": task.name,
        "dt": task.dt,
        "duration": task.duration,
        "system": task.system,
        "knot_dt": task.knot_dt,
        "resolution": "knots" if knots else "control",
        "arms": arms,
        "constraints": [item_json(r) for r in plan.constraints],
        "boundary": [item_json(r) for r in plan.items if r.key[0] in ("start", "goal")],
        "solver": solver_json(plan),
        "cost": plan.cost,
        **({"collision": collision_json(plan.collision)} if plan.collision is not None else {}),
    }


def solver_json(plan: Plan) -> dict:
    """The plan file's ``solver`` block."""
    s = plan.solver
    return {
        "status": s.status,
        "iterations": s.iterations,
        "seconds": s.seconds,
        "name": "clarabel",
        "form": s.form,
        "build_seconds": s.build_seconds,
        "solves": s.solves,
        "polished": s.polished,
        "variables": s.variables,
        "equalities": s.equalities,
        "inequalities": s.inequalities,
        "groups": s.groups,
    }


def collision_json(c) -> dict:
    """The plan file's ``collision`` block (:class:`fondue_cli.planning.plan.CollisionReport`)."""
    def closest(x: tuple[float, tuple[str, str], float]) -> dict:
        return {"min_distance_m": _finite(x[0]), "pair": list(x[1]), "t": x[2]}

    return {
        "min_clearance_m": _finite(c.min_distance),
        "pair": list(c.pair),
        "t": c.t,
        "clearance_m": c.clearance,
        "between_samples_m": c.between_samples,
        "pairs_checked": c.pairs,
        "hand_rounds": c.hand_rounds,
        "arms": {arm: {**closest(x), **({"self": closest(c.self_collision[arm])} if arm in c.self_collision else {})}
                 for arm, x in c.per_arm.items()},
    }


def write_plan(plan: Plan, path: str | Path, knots: bool = False) -> None:
    """Write the plan file (atomically: a partial file never replaces a good one)."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        json.dump(plan_dict(plan, knots), f, separators=(",", ":"))
        f.write("\n")
