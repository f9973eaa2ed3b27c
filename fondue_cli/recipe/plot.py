"""`fondue run RECIPE --plot run.png`: the recipe at a glance — the pot's temperature with the
steps along the time axis, and the tracking errors of every motion."""

from __future__ import annotations

import numpy as np

from fondue_cli.logs.record import TRACK
from fondue_cli.output.atomic import atomic_path


def plot_recipe(result, report: dict, path: str) -> None:
    import matplotlib  # lazy: matplotlib, ~0.6 s, only to draw

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_e) = plt.subplots(2, 1, figsize=(13, 8), dpi=110, sharex=True)
    if result.temperatures:
        t, c = np.array(result.temperatures).T
        ax_t.plot(t, c, "-", color="tab:red", lw=1.8, label="pot temperature")
    ax_t.axhline(73.0, color="0.4", ls="--", lw=1, label="73 °C")
    t0 = 0.0
    for s in result.steps:
        color = "tab:green" if s.ok else "tab:red"
        ax_t.axvspan(t0, t0 + s.duration_s, color=color, alpha=0.08 if s.ok else 0.3, lw=0)
        t0 += s.duration_s
    for s in result.steps:
        if s.run is None:
            continue
        for name, rec in s.run.record.arms.items():
            a = rec.arrays()
            tr = a["phase"] == TRACK
            ax_e.semilogy(a["t"][tr], np.maximum(a["position_error"][tr], 1e-9) * 1e3, lw=0.8,
                          color="tab:orange" if name == "left" else "tab:purple")
    ax_e.plot([], [], color="tab:orange", label="left")
    ax_e.plot([], [], color="tab:purple", label="right")
    ax_t.set_ylabel("°C")
    ax_e.set_ylabel("position error [mm]")
    ax_e.set_xlabel("simulated time [s]")
    ax_t.legend(loc="lower right")
    ax_e.legend(loc="upper right")
    for ax in (ax_t, ax_e):
        ax.grid(alpha=0.3)
    fig.suptitle(f"recipe '{report['task']}': {'done' if report['ok'] else 'stopped'} — "
                 f"{len(report['steps'])} steps, {report['duration_s']:.0f} s simulated")
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, bbox_inches="tight")
    finally:
        plt.close(fig)
