"""The figures of a run as a PNG: ``fondue log plot LOG -o X.png`` and ``fondue run --plot``.

The same four panels as ``fondue log view``'s layout, for people without a viewer and for
CI artefacts:

* 3-D: each arm's planned path (line) and measured tool path, scene objects (world frame).
* tracking error against time: position (mm) and orientation (mrad), per arm.
* joint torques against their limits: τ_i / τ_max,i per joint (±1 = the limit).
* joint positions against their limits: (q − q_min) / (q_max − q_min) of the measured
  joints (0 and 1 = the limits).
* clearance (``fondue run --plot``): each arm's closest distance to the scene, the table and
  the other arms over the plan, from the planned joints
  (:func:`fondue_cli.output.plot_panels.clearance_curves`), on the run's time axis, with the
  closest pair the simulator saw while tracking (its meshes, every 10 ms) marked; a log holds
  no clearance, so ``fondue log plot`` says so in the panel.
* temperatures (°C) against time, when the log has any.

Steps (started, failed) are marked on the time axes. :func:`plot_log` reads a log file;
:func:`plot_run` draws a run straight from its :class:`~fondue_cli.logs.record.RunRecord`
and its plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.logs.load import ArmData, LogData
from fondue_cli.logs.record import TRACK, RunRecord
from fondue_cli.output.atomic import atomic_path
from fondue_cli.robot import panda

if TYPE_CHECKING:
    from fondue_cli.planning.plan import Plan

ARM_COLORS = ("tab:orange", "tab:purple", "tab:cyan", "tab:brown")


def plot_log(log: str | Path, out: str | Path) -> LogData:
    """Draw the log at ``log`` into the PNG ``out``; returns what was read."""
    from fondue_cli.logs.load import load_log

    data = load_log(log, pose_every=10)
    if not data.drawable():  # an empty figure is no answer
        why = "; ".join(d.why for d in data.damaged[:3]) if data.damaged else "it has no paths, errors, " \
            "torques or temperatures"
        raise FondueError([Diagnostic(f"{log}: nothing in it can be drawn ({why})", None,
                                      "fondue log inspect says what the log holds")], exit_code=1)
    plot_data(data, out)
    return data


@dataclass(frozen=True)
class RunClearance:
    """The clearance panel of a run: the plan's per-arm curves, the run time of the plan's
    t = 0 (``t_offset``, s), and the simulator's closest pair (distance m, body, body, t s)."""

    curves: dict
    t_offset: float
    seen: tuple[float, str, str, float] | None = None


def plot_run(record: RunRecord, plan: Plan, out: str | Path,
             seen: tuple[float, str, str, float] | None = None) -> None:
    """Draw a finished run (``fondue run --plot``) without writing a log first; ``seen``: the
    simulator's closest pair while tracking, if it watched."""
    plot_data(data_from_record(record, plan), out, run_clearance(record, plan, seen))


def run_clearance(record: RunRecord, plan: Plan, seen=None) -> RunClearance | None:
    """The plan's clearance curves on the run's time axis: the tracked sample k is the plan's
    t = k dt, so t_run = t_offset + t with t_offset = t_run(first tracked row) − k dt."""
    from fondue_cli.output.plot_panels import clearance_curves

    if plan.joints is None:
        return None
    offset = 0.0
    for rec in record.arms.values():
        a = rec.arrays()
        tr = np.flatnonzero(a["phase"] == TRACK)
        if len(tr):
            offset = float(a["t"][tr[0]] - a["k"][tr[0]] * plan.timeline.dt)
            break
    return RunClearance(clearance_curves(plan), offset, seen)


def data_from_record(record: RunRecord, plan: Plan) -> LogData:
    """A run's record (of ``plan``) as :class:`LogData` (the run's time axis, world frame)."""
    arms = {}
    for name, rec in record.arms.items():
        a = rec.arrays()
        tracked = a["phase"] != 0  # the approach has no task-space target
        ap = plan.arms[name]
        arms[name] = ArmData(
            t=a["t"], q=a["q"], dq=a["dq"], tau=a["tau"],
            t_error=a["t"][tracked], error=np.stack([a["position_error"], a["orientation_error"]], 1)[tracked],
            t_pose=a["t"][tracked], position=a["p"][tracked], t_target=a["t"][a["phase"] == TRACK],
            target=a["p_ref"][a["phase"] == TRACK], plan=[ap.knots.position], joint_names=panda.JOINT_NAMES)
    objects = []
    for o in plan.task.objects.values():
        shape = o.shape or {}
        kind = shape.get("type", "sphere")
        if kind == "box":
            size = np.asarray(shape["size"], float)
        elif kind == "cylinder":
            size = np.array([2 * shape["radius"], 2 * shape["radius"], shape["height"]])
        else:
            size = np.full(3, 2 * shape.get("radius", 0.01))
        objects.append({"name": o.name, "kind": kind, "position": o.position, "orientation": o.orientation,
                        "size": size})
    events = [{"t_s": e.t, "level": "error" if e.kind in ("stop", "collision") else "info", "kind": e.kind,
               "message": e.message, "step": None} for e in record.events]
    return LogData("", 0, arms, {}, None, objects, events, False)


def plot_data(data: LogData, out: str | Path, clearance: RunClearance | None = None) -> None:
    """Draw ``data`` into the PNG ``out`` (:func:`run_figure`)."""
    fig = run_figure(data, clearance)
    import matplotlib.pyplot as plt  # after the figure's function chose the Agg backend

    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, bbox_inches="tight")
    finally:
        plt.close(fig)


#: The time panels, top to bottom (each Axes' label).
PANELS = ("tracking error", "torques", "joints", "clearance", "temperature")


def run_figure(data: LogData, clearance: RunClearance | None = None):
    """The run's figure (module docstring); its Axes are labelled ``path`` and :data:`PANELS`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fondue_cli.output.plot_panels import draw_clearance, draw_fractions

    fig = plt.figure(figsize=(15, 15), dpi=100)
    gs = fig.add_gridspec(len(PANELS), 2, width_ratios=(1.1, 1.0), hspace=0.45, wspace=0.18)
    ax3 = fig.add_subplot(gs[:3, 0], projection="3d")
    axe = fig.add_subplot(gs[0, 1])
    axt = fig.add_subplot(gs[1, 1], sharex=axe)
    axq = fig.add_subplot(gs[2, 1], sharex=axe)
    axd = fig.add_subplot(gs[3, 1], sharex=axe)
    axc = fig.add_subplot(gs[4, 1], sharex=axe)
    ax3.set_label("path")
    for ax, name in zip((axe, axt, axq, axd, axc), PANELS):
        ax.set_label(name)
    title = Path(data.path).name if data.path else "run"
    if data.truncated:
        title += " (truncated: what could be recovered)"
    fig.suptitle(title)

    pts = []
    for i, (name, a) in enumerate(data.arms.items()):
        color = ARM_COLORS[i % len(ARM_COLORS)]
        for j, path in enumerate(a.plan):
            ax3.plot(*path.T, color=color, lw=1.2, ls="--", label=f"{name} planned" if j == 0 else None)
            pts.append(path)
        if len(a.position):
            ax3.plot(*a.position.T, color=color, lw=2.0, alpha=0.8, label=f"{name} measured")
            pts.append(a.position)
        _error_panel(axe, a, name, color)
        _torque_panel(axt, a, name, color, first=i == 0)
        if len(a.t):
            draw_fractions(axq, a.t, a.q, name, color)
    for o in data.objects:
        _object(ax3, o)
        pts.append(o["position"][None, :])
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("tool paths, world frame")
    if pts:
        _equal_3d(ax3, np.concatenate(pts))
    ax3.legend(loc="upper left", fontsize=8)

    axe.set_yscale("log")
    axe.set_ylabel("tracking error")
    axe.set_title("tracking error: position (mm, solid), orientation (mrad, dotted)")
    axe.legend(fontsize=8, ncol=2)
    axt.axhline(1.0, color="k", lw=0.8)
    axt.axhline(-1.0, color="k", lw=0.8)
    axt.set_ylim(-1.1, 1.1)
    axt.set_ylabel("τ / τ_max")
    axt.set_title("joint torques / their limits (±1; 87 N m joints 1-4, 12 N m 5-7)")
    axq.set_ylabel("q / range")
    axq.set_title("measured joints: (q − q_min) / (q_max − q_min); 0 and 1 the position limits")
    names = list(data.arms)
    if clearance is None:
        draw_clearance(axd, names, {}, why="no clearance in a log: fondue run --plot draws the plan's")
    else:
        draw_clearance(axd, names, clearance.curves, clearance.t_offset)
        if clearance.seen is not None:
            d, a_body, b_body, t_seen = clearance.seen
            axd.scatter([t_seen], [d], marker="x", s=60, color="k", zorder=6,
                        label=f"simulator's closest (meshes): {d * 100:.1f} cm, {a_body} – {b_body}")
            axd.legend(fontsize=7, loc="upper right")
    if data.temperatures:
        for sensor, (t, c) in data.temperatures.items():
            axc.plot(t, c, lw=1.5, label=sensor)
        axc.legend(fontsize=8)
    else:
        axc.text(0.5, 0.5, "no temperature readings in this log", ha="center", va="center",
                 transform=axc.transAxes, color="0.4")
    axc.set_ylabel("°C")
    axc.set_xlabel("time since the run's start (s)")
    axc.set_title("temperature")
    for e in data.events:
        if e["kind"] in ("step_started", "phase"):
            for ax in (axe, axt, axq, axd, axc):
                ax.axvline(e["t_s"], color="0.6", lw=0.6, ls=":")
        elif e["level"] in ("error", "fatal"):
            for ax in (axe, axt, axq, axd, axc):
                ax.axvline(e["t_s"], color="tab:red", lw=1.0)
    return fig


def _error_panel(ax, a: ArmData, name: str, color: str) -> None:
    if len(a.t_error) == 0:
        return
    floor = 1e-6  # mm / mrad: zero errors stay on the log axis
    ax.plot(a.t_error, np.maximum(a.error[:, 0] * 1e3, floor), color=color, lw=1.2, label=f"{name} position")
    ax.plot(a.t_error, np.maximum(a.error[:, 1] * 1e3, floor), color=color, lw=1.0, ls=":",
            label=f"{name} orientation")


def _torque_panel(ax, a: ArmData, name: str, color: str, first: bool) -> None:
    if len(a.t) == 0:
        return
    frac = a.tau / np.asarray(panda.TAU_MAX)
    worst = int(np.argmax(np.abs(frac).max(axis=0)))
    for j in range(frac.shape[1]):
        ax.plot(a.t, frac[:, j], color=color, lw=1.4 if j == worst else 0.6, alpha=1.0 if j == worst else 0.5,
                label=f"{name} joint {j + 1} (peak {np.abs(frac[:, j]).max() * 100:.0f} %)" if j == worst else None)
    ax.legend(fontsize=8)


def _object(ax, o: dict) -> None:
    from fondue_cli.geometry import quaternion as quat

    R = quat.to_matrix(o["orientation"])
    s = o["size"]
    if o["kind"] == "cylinder":
        a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 20), np.array([-0.5, 0.5]) * s[2])
        local = np.stack([s[0] / 2 * np.cos(a), s[1] / 2 * np.sin(a), z], axis=-1)
    elif o["kind"] == "sphere":
        u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:8j]
        local = np.stack([s[0] / 2 * np.cos(u) * np.sin(v), s[1] / 2 * np.sin(u) * np.sin(v),
                          s[2] / 2 * np.cos(v)], axis=-1)
    else:
        c = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)]) * s
        for i in range(8):
            for j in range(i + 1, 8):
                if np.count_nonzero(c[i] != c[j]) == 1:
                    seg = o["position"] + np.stack([c[i], c[j]]) @ R.T
                    ax.plot(*seg.T, color="0.4", lw=0.8)
        ax.text(*o["position"], f" {o['name']}", fontsize=8, color="0.3")
        return
    w = o["position"] + local @ R.T
    ax.plot_wireframe(w[..., 0], w[..., 1], w[..., 2], color="0.4", lw=0.5, alpha=0.7)
    ax.text(*o["position"], f" {o['name']}", fontsize=8, color="0.3")


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
