"""`fondue run RECIPE --plot run.png`: the recipe at a glance, on the kitchen's clock —

* the pot's temperature with the steps along the time axis (green done, red failed);
* the tracking errors of every motion (mm, log scale);
* the joints of every arm against their limits: (q − q_min) / (q_max − q_min) of the
  measured joints over all motions (0 and 1 the limits);
* clearance: each motion's closest planned distance per arm (its plan's collision report, in
  the kitchen with what the hands hold: a triangle at the time of that pair), the step's
  ``planner.clearance`` (a dash at the same time; an object's own clearance, and the pairs a
  grasp lets touch, differ), and the closest pair the simulator saw while tracking it (its
  meshes: a cross). The kitchen's scene changes from motion to motion and is not kept, so the
  distances between are not drawn.

:func:`recipe_figure` builds the figure (its Axes labelled by :data:`PANELS`), :func:`plot_recipe`
writes it.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.logs.record import TRACK
from fondue_cli.output.atomic import atomic_path
from fondue_cli.output.plot_panels import ARM_COLORS, draw_fractions
from fondue_cli.planning.clearance import task_clearance

#: The panels, top to bottom (each Axes' label).
PANELS = ("temperature", "tracking error", "joints", "clearance")


def plot_recipe(result, report: dict, path: str) -> None:
    fig = recipe_figure(result, report)
    import matplotlib.pyplot as plt  # after the figure's function chose the Agg backend

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, bbox_inches="tight")
    finally:
        plt.close(fig)


def recipe_figure(result, report: dict):
    """The recipe's figure (module docstring) from its result and report."""
    import matplotlib  # lazy: matplotlib, ~0.6 s, only to draw

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(len(PANELS), 1, figsize=(13, 14), dpi=110, sharex=True)
    for ax, name in zip(axs, PANELS):
        ax.set_label(name)
    ax_t, ax_e, ax_q, ax_d = axs
    if result.temperatures:
        t, c = np.array(result.temperatures).T
        ax_t.plot(t, c, "-", color="tab:red", lw=1.8, label="pot temperature")
    ax_t.axhline(73.0, color="0.4", ls="--", lw=1, label="73 °C")
    t0 = 0.0
    for s in result.steps:
        color = "tab:green" if s.ok else "tab:red"
        ax_t.axvspan(t0, t0 + s.duration_s, color=color, alpha=0.08 if s.ok else 0.3, lw=0)
        t0 += s.duration_s
    names: list[str] = []
    joints: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for s in result.steps:
        if s.run is None:
            continue
        for name, rec in s.run.record.arms.items():
            if name not in names:
                names.append(name)
            color = ARM_COLORS[names.index(name) % len(ARM_COLORS)]
            a = rec.arrays()
            tr = a["phase"] == TRACK
            ax_e.semilogy(a["t"][tr], np.maximum(a["position_error"][tr], 1e-9) * 1e3, lw=0.8, color=color)
            joints.setdefault(name, []).append((a["t"], a["q"]))
        _motion_clearance(ax_d, s.run, names)
    for name in names:
        ax_e.plot([], [], color=ARM_COLORS[names.index(name) % len(ARM_COLORS)], label=name)
        t = np.concatenate([x[0] for x in joints[name]])
        q = np.concatenate([x[1] for x in joints[name]])
        draw_fractions(ax_q, t, q, name, ARM_COLORS[names.index(name) % len(ARM_COLORS)])
    ax_t.set_ylabel("°C")
    ax_e.set_ylabel("position error [mm]")
    ax_q.set_ylabel("q / range")
    ax_q.set_title("joints: (q − q_min) / (q_max − q_min) of the measured joints; 0 and 1 the limits",
                   fontsize=9)
    ax_d.set_ylabel("distance [m]")
    ax_d.set_title("clearance: each motion's closest planned distance per arm (▼; – the step's clearance) "
                   "and the simulator's closest (×)", fontsize=9)
    ax_d.set_ylim(bottom=min(0.0, ax_d.get_ylim()[0]))
    ax_d.set_xlabel("simulated time [s]")
    ax_t.legend(loc="lower right")
    ax_e.legend(loc="upper right")
    if ax_d.get_legend_handles_labels()[0]:
        ax_d.legend(fontsize=7, loc="upper right")
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.suptitle(f"recipe '{report['task']}': {'done' if report['ok'] else 'stopped'} — "
                 f"{len(report['steps'])} steps, {report['duration_s']:.0f} s simulated")
    return fig


def _motion_clearance(ax, run, names: list[str]) -> None:
    """A motion's planned closest pair per arm (on the kitchen's clock) and the simulator's."""
    c = run.plan.collision
    if c is None:
        return
    a = next(iter(run.record.arms.values())).arrays()
    tr = np.flatnonzero(a["phase"] == TRACK)
    if not len(tr):
        return
    offset = float(a["t"][tr[0]] - a["k"][tr[0]] * run.plan.timeline.dt)
    clearance = task_clearance(run.task)
    for arm, (d, _, t) in c.per_arm.items():
        if arm not in names:
            names.append(arm)
        color = ARM_COLORS[names.index(arm) % len(ARM_COLORS)]
        ax.scatter([offset + t], [d], marker="v", s=30, color=color, zorder=5,
                   label=f"planned: {arm}" if not any(str(h.get_label()) == f"planned: {arm}"
                                                      for h in ax.collections) else None)
        ax.scatter([offset + t], [clearance], marker="_", s=160, color=color)
    if run.clearance_seen is not None:
        d, _, _, t = run.clearance_seen
        ax.scatter([t], [d], marker="x", s=40, color="k", zorder=6,
                   label="simulator" if not any(str(h.get_label()) == "simulator" for h in ax.collections) else None)

