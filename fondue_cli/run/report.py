"""The run's figures: the JSON report of docs/run-report.md and the terminal
summary, both from the :class:`~fondue_cli.logs.record.RunRecord` (one computation, two
renderings); a run on the robots adds the 1 kHz loop's figures (``realtime``) to both.

Errors are over the tracked motion only (phase "track"), from the joint state by forward
kinematics of the robot model, against the plan at the same sample: ‖p_plan − p‖ and the
geodesic angle of R_plan Rᵀ. ``peak_torque_fraction`` is max |τ|/τ_max over joints and all
samples of the run, with τ the command in torque control and the torque the joint velocity
servo applied in velocity control; ``peak_joint_velocity_fraction`` likewise with the
command in velocity control and the measured q̇ in torque control. ``control_step_us``:
the controller's computation per arm and cycle (tracker step, checks and saturation),
over the tracked motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fondue_cli.backends.base import BackendFault
from fondue_cli.logs.record import TRACK
from fondue_cli.robot.model import limits_of

from .outcome import RunResult


@dataclass
class FinishedRun:
    """A run and its report (:func:`build_report`, plus a backend's own figures)."""

    result: RunResult
    report: dict[str, Any]

    @property
    def fault(self) -> BackendFault | None:
        """The backend's fault that ended the run, if one did."""
        return self.result.outcome.fault


def stats(x: np.ndarray, keys: tuple[str, ...]) -> dict[str, float | None]:
    """The statistics ``keys`` (median, p95, p99, max, final) of ``x``; None each when empty."""
    if x.size == 0:
        return {k: None for k in keys}
    out: dict[str, float | None] = {}
    for k in keys:
        if k == "median":
            out[k] = float(np.median(x))
        elif k == "p95":
            out[k] = float(np.percentile(x, 95))
        elif k == "p99":
            out[k] = float(np.percentile(x, 99))
        elif k == "max":
            out[k] = float(np.max(x))
        elif k == "final":
            out[k] = float(x[-1])
    return out


def arm_figures(result: RunResult) -> dict[str, dict[str, Any]]:
    """Per arm: position / orientation error statistics and peak limit fractions."""
    out = {}
    for name, rec in result.record.arms.items():
        arm = result.task.arms.get(name)
        lim = limits_of(arm.robot if arm is not None else "panda")  # the arm's robot's (panda, fr3)
        tau_max, dq_max = np.asarray(lim.tau_max), np.asarray(lim.dq_max)
        a = rec.arrays()
        track = a["phase"] == TRACK
        torque_mode = rec.mode == 0
        tau = a["command"] if torque_mode else a["tau"]
        vel = a["dq"] if torque_mode else a["command"]
        out[name] = {
            "position_error_m": stats(a["position_error"][track], ("median", "p95", "max", "final")),
            "orientation_error_rad": stats(a["orientation_error"][track], ("median", "max", "final")),
            "peak_torque_fraction": float(np.max(np.abs(tau) / tau_max)) if len(tau) else 0.0,
            "peak_joint_velocity_fraction": float(np.max(np.abs(vel) / dq_max)) if len(vel) else 0.0,
        }
    return out


def step_times(result: RunResult) -> np.ndarray:
    """Controller time per arm and tracked cycle (s)."""
    parts = [rec.arrays()["step_time"][rec.arrays()["phase"] == TRACK]
             for rec in result.record.arms.values()]
    return np.concatenate(parts) if parts else np.zeros(0)


def build_report(result: RunResult, log: str | None = None) -> dict[str, Any]:
    """The run report, keys as docs/run-report.md describes them (more may be added)."""
    st = step_times(result) * 1e6
    rtf = result.duration_s / result.wall_s if result.wall_s > 0 else None
    return {
        "fondue": 1,
        "task": result.task.name,
        "backend": result.backend,
        "controller": result.controller,
        "model_error": float(result.model_error),
        "ok": bool(result.ok),
        "stopped": bool(result.stopped),
        "reason": result.reason,
        "duration_s": float(result.duration_s),
        "wall_s": float(result.wall_s),
        "real_time_factor": None if rtf is None else float(rtf),
        "control_step_us": stats(st, ("median", "p99", "max")),
        "arms": arm_figures(result),
        "log": log,
        "stop_kind": result.stop_kind,
        **({"clearance": clearance_figures(result)} if result.plan.collision is not None else {}),
    }


def clearance_figures(result: RunResult) -> dict[str, Any]:
    """The planned closest pair with the scene and the other arms (capsules), and the one the
    simulator saw (its meshes' closest points, every 10 ms of the tracked motion)."""
    c = result.plan.collision
    assert c is not None, "clearance figures of a plan without a collision report"
    planned = min(c.per_arm.values(), key=lambda x: x[0]) if c.per_arm else (float("inf"), ("", ""), 0.0)
    out: dict[str, Any] = {"planned_min_m": planned[0], "planned_pair": list(planned[1]),
                           "planned_t": planned[2], "between_samples_m": c.between_samples}
    seen = result.clearance_seen
    if seen is not None:
        out.update(simulated_min_m=seen[0], simulated_pair=[seen[1], seen[2]], simulated_t=seen[3])
    return out


def camera_lines(cameras: dict[str, Any] | None) -> list[str]:
    """The report's ``cameras`` for people: frames and drops per camera, the renderer."""
    if not cameras:
        return []
    each = ", ".join(f"{name} {c['frames']}" + (f" ({c['dropped']} dropped: the renderer, on spare CPU, was behind)"
                                                 if c["dropped"] else "")
                     for name, c in cameras["cameras"].items())
    line = f"  cameras: {each} frames"
    if cameras["renderer"]:
        line += f"; {cameras['renderer']} renderer"
    if cameras["stopped"]:
        line += f"; the renderer stopped: {cameras['stopped']}"
    return [line]


def format_summary(report: dict[str, Any]) -> str:
    """The same figures for people."""
    lines = [f"{report['task']}: {report['controller']} on {report['backend']}"
             + (f", model error {report['model_error']:g}" if report["model_error"] else "")
             + f" — {report['duration_s']:.3f} s tracked"
             + (" (stopped before the plan's first sample: moving to or settling at its start)"
                if report["stopped"] and report["duration_s"] == 0.0 else "")]
    cl = report.get("clearance")
    if cl:
        a, b = cl["planned_pair"]
        line = f"  clearance: planned {cl['planned_min_m'] * 100:.1f} cm ({a} – {b})"
        if "simulated_min_m" in cl:
            line += (f"; the simulator saw {cl['simulated_min_m'] * 100:.1f} cm "
                     f"({cl['simulated_pair'][0]} – {cl['simulated_pair'][1]})")
        lines.append(line)
    for name, a in report["arms"].items():
        pe, oe = a["position_error_m"], a["orientation_error_rad"]
        if pe["median"] is None:
            lines.append(f"  {name}: no tracked samples")
            continue
        lines.append(
            f"  {name}: position error median {pe['median'] * 1e3:.4f} / p95 {pe['p95'] * 1e3:.4f} / "
            f"max {pe['max'] * 1e3:.4f} mm, final {pe['final'] * 1e3:.4f} mm")
        lines.append(
            f"  {name}: orientation error median {oe['median']:.2e} / max {oe['max']:.2e} rad, "
            f"final {oe['final']:.2e} rad")
        lines.append(
            f"  {name}: peak torque {a['peak_torque_fraction'] * 100:.0f} % and joint velocity "
            f"{a['peak_joint_velocity_fraction'] * 100:.0f} % of the limits")
    cs = report["control_step_us"]
    if cs["median"] is not None:
        rtf = report["real_time_factor"]
        lines.append(f"  control step median {cs['median']:.0f} µs, p99 {cs['p99']:.0f} µs; "
                     f"real-time factor {rtf:.1f}" if rtf else "")
    lines += camera_lines(report.get("cameras"))
    if report["log"]:
        lines.append(f"  log: {report['log']}")
    lines += _realtime_lines(report.get("realtime") or {})
    if not report["ok"]:
        lines.append(f"stopped: {report['reason']}")
    return "\n".join(lines)


def _realtime_lines(rt: dict[str, Any]) -> list[str]:
    """The 1 kHz loop's figures of a run on the robots (the report's ``realtime``), if any."""
    lines = []
    c, w = rt.get("cycle_us") or {}, rt.get("compute_us") or {}
    if c.get("median") is not None and w.get("median") is not None:
        lines.append(f"  1 kHz loop (tracked motion): cycle median {c['median']:.0f} µs / p99 "
                     f"{c['p99']:.0f} / max {c['max']:.0f} µs; work per cycle median {w['median']:.0f} / "
                     f"p99 {w['p99']:.0f} / max {w['max']:.0f} µs (budget {rt['budget_us']:.0f} µs, "
                     f"{rt['over_budget_cycles']} over)")
    for name, missed in (rt.get("missed_cycles") or {}).items():
        rate = (rt.get("command_success_rate") or {}).get(name) or {}
        lo = rate.get("min")
        lines.append(f"  {name}: {missed} missed cycle{'s' if missed != 1 else ''}, command success "
                     f"rate min {lo * 100:.0f} %" if lo is not None else
                     f"  {name}: {missed} missed cycles")
    if rt.get("scheduling"):
        lines.append(f"  real-time scheduling: {rt['scheduling']} ({rt.get('scheduling_why')})")
    return lines
