"""The run report of a recipe (docs/run-report.md, "A recipe": with ``steps``) and its summary."""

from __future__ import annotations

from typing import Any

import numpy as np

from fondue_cli.logs.record import TRACK
from fondue_cli.recipe.runner import RecipeResult
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.robot import panda
from fondue_cli.run.report import stats


def _arm_figures(result: RecipeResult) -> dict[str, dict[str, Any]]:
    """Per arm over every motion step: errors on the tracked samples, peaks on all samples."""
    tau_max, dq_max = np.asarray(panda.TAU_MAX), np.asarray(panda.DQ_MAX)
    acc: dict[str, dict[str, Any]] = {}
    for step in result.steps:
        if step.run is None:
            continue
        for name, rec in step.run.record.arms.items():
            a = rec.arrays()
            track = a["phase"] == TRACK
            torque_mode = rec.mode == 0
            d = acc.setdefault(name, {"pe": [], "oe": [], "tau": 0.0, "dq": 0.0})
            d["pe"].append(a["position_error"][track])
            d["oe"].append(a["orientation_error"][track])
            tau = a["command"] if torque_mode else a["tau"]
            vel = a["dq"] if torque_mode else a["command"]
            if len(tau):
                d["tau"] = max(d["tau"], float(np.max(np.abs(tau) / tau_max)))
                d["dq"] = max(d["dq"], float(np.max(np.abs(vel) / dq_max)))
    out = {}
    for name, d in acc.items():
        pe = np.concatenate(d["pe"]) if d["pe"] else np.zeros(0)
        oe = np.concatenate(d["oe"]) if d["oe"] else np.zeros(0)
        out[name] = {
            "position_error_m": stats(pe, ("median", "p95", "max", "final")),
            "orientation_error_rad": stats(oe, ("median", "max", "final")),
            "peak_torque_fraction": d["tau"],
            "peak_joint_velocity_fraction": d["dq"],
        }
    return out


def build_recipe_report(result: RecipeResult, world: RecipeWorld, controller: str, backend: str = "sim",
                        model_error: float = 0.0, log: str | None = None, hidden: bool = False) -> dict[str, Any]:
    times = []
    tracked = 0.0
    wall = 0.0
    for step in result.steps:
        if step.run is not None:
            for rec in step.run.record.arms.values():
                a = rec.arrays()
                times.append(a["step_time"][a["phase"] == TRACK])
            tracked += step.run.duration_s
            wall += step.run.wall_s
    st = np.concatenate(times) * 1e6 if times else np.zeros(0)
    temps = {name: {"final_c": pot.temperature, "max_c": world.state.max_temperature[name]}
             for name, pot in world.state.pots.items()}
    return {
        "fondue": 1,
        "task": result.recipe.name,
        "backend": backend,
        "controller": controller,
        "model_error": float(model_error),
        "ok": bool(result.ok),
        "stopped": bool(result.stopped),
        "reason": result.reason,
        "duration_s": float(result.sim_s),
        "wall_s": float(result.wall_s),
        "real_time_factor": float(result.sim_s / result.wall_s) if result.wall_s > 0 else None,
        "control_step_us": stats(st, ("median", "p99", "max")),
        "arms": _arm_figures(result),
        "log": log,
        "steps": [step_entry(s) for s in result.steps],
        "tracked_motion_s": tracked,
        "physics_s": world.physics_steps * world.dt,
        "fast_forwarded_s": world.fast_forwarded_s,
        "kinematic_s": world.kinematic_steps * world.dt,
        "tracked_real_time_factor": tracked / wall if wall > 0 else None,
        "temperatures": temps,
        "contents": {n: c for n, c in world.state.contents.items() if c},
        "spilled": dict(world.state.spilled),
        "hidden": bool(hidden),
        "locate": dict(result.located),
    }


def step_entry(s) -> dict[str, Any]:
    """One entry of the report's ``steps`` (docs/run-report.md); ``grasps`` only for a motion
    that chose among a frame's candidates."""
    grasps = [{"arm": arm, "frame": frame, "candidate": index, "turn_deg": turn, "margin": float(mu)}
              for arm, frame, index, turn, mu in s.grasps]
    return {"name": s.name, "path": s.path, "kind": s.kind, "ok": s.ok, "duration_s": s.duration_s,
            "reason": s.reason, "attempts": s.attempts, **({"grasps": grasps} if grasps else {})}


def step_lines(steps: list[dict[str, Any]]) -> list[str]:
    """One line per step; a repeat's sub-steps that succeeded once per round are summarised,
    one line per sub-step with its rounds and total time (``(30 times)``), before the repeat's
    own line; a failed one keeps its own line and reason."""
    lines: list[str] = []
    rounds: dict[str, list] = {}  # sub-step path -> [name, times, total s], in first-seen order

    def flush() -> None:
        for path, (name, n, total) in rounds.items():
            times = f" ({n} times)" if n > 1 else ""
            lines.append(f"  ok   {path:>5}  {name:<45} {total:8.1f} s{times}")
        rounds.clear()

    for s in steps:
        if "." in s["path"] and s["ok"] and s["attempts"] == 1 and not s.get("grasps"):
            row = rounds.setdefault(s["path"], [s["name"], 0, 0.0])
            row[1] += 1
            row[2] += s["duration_s"]
            continue
        flush()  # the rounds so far, then this row: the order stays the run's
        mark = "ok  " if s["ok"] else "FAIL"
        retry = f" (attempt {s['attempts']})" if s["attempts"] > 1 else ""
        lines.append(f"  {mark} {s['path']:>5}  {s['name']:<45} {s['duration_s']:8.1f} s{retry}"
                     + (f"\n         {s['reason']}" if s["reason"] and not s["ok"] else ""))
        for g in s.get("grasps", ()):
            how = "as written" if g["candidate"] == 0 else (
                f"turned {g['turn_deg']:+.0f} degrees" if g["turn_deg"] is not None else f"candidate {g['candidate']}")
            lines.append(f"         arm {g['arm']} takes {g['frame']} {how} (margin {g['margin']:.2f})")
    flush()
    return lines


def format_recipe_summary(report: dict[str, Any]) -> str:
    lines = [f"recipe '{report['task']}': {'done' if report['ok'] else 'STOPPED'} — "
             f"{report['duration_s']:.1f} s simulated ({report['tracked_motion_s']:.1f} s of motion) "
             f"in {report['wall_s']:.1f} s"]
    lines += step_lines(report["steps"])
    for name, a in report["arms"].items():
        pe, oe = a["position_error_m"], a["orientation_error_rad"]
        if pe["max"] is not None:
            lines.append(f"  arm {name}: position error median {pe['median'] * 1e3:.4f} / max "
                         f"{pe['max'] * 1e3:.4f} mm, orientation max {oe['max']:.1e} rad, peak torque "
                         f"{a['peak_torque_fraction'] * 100:.0f} %, joint velocity "
                         f"{a['peak_joint_velocity_fraction'] * 100:.0f} % of the limits")
    for name, t in report["temperatures"].items():
        lines.append(f"  {name}: {t['final_c']:.1f} °C at the end, {t['max_c']:.1f} °C at most")
    for obj, c in report["contents"].items():
        lines.append(f"  {obj}: " + ", ".join(f"{k} {v:.1f}" for k, v in c.items()))
    for obj, e in report.get("locate", {}).items():
        err = "" if e["position_error_m"] is None else f", {e['position_error_m'] * 1e3:.1f} mm" + (
            f" and {abs(e['yaw_error_deg']):.1f} deg" if e["yaw_error_deg"] is not None else "") + " from the truth"
        lines.append(f"  located {obj}: [{', '.join(f'{x:.3f}' for x in e['position'])}] m, yaw {e['yaw_deg']:.1f} deg"
                     f"{'' if e['yaw_observed'] else ' (not observable)'}, residual {e['residual_m'] * 1e3:.2f} mm, "
                     f"{e['pixels']} pixels{err}")
    if report.get("hidden"):
        lines.append("  hidden: the recipe was not told the kitchen's perturbations")
    if report["spilled"]:
        lines.append("  spilled: " + ", ".join(f"{k} {v:.1f}" for k, v in report["spilled"].items()))
    if report["log"]:
        lines.append(f"  log: {report['log']}")
    if not report["ok"]:
        lines.append(f"stopped: {report['reason']}")
    return "\n".join(lines)
