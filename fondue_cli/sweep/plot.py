"""`fondue sweep --plot sweep.png`: where the recipe's envelope ends.

One panel per perturbation (an object's two position values together, as the distance it
was moved, ``|d| = √(dx² + dy²)``; an arm base's likewise): every rollout as a dot at its
drawn value — at 1 when it succeeded, at 0 when it failed, grey crosses at 0.5 when it was
out of reach — and over them the success rate of the reachable rollouts in
:data:`BINS` equal bins of the value's range, with its 95 % Wilson interval.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fondue_cli.sweep.stats import wilson

BINS = 5
REACHABLE = ("ok", "failed", "error")


def _range(spec: dict[str, Any]) -> tuple[float, float]:
    lo, hi = spec.get("uniform") or spec["range"]
    return float(lo), float(hi)


def panels(report: dict[str, Any]) -> list[tuple[str, str, tuple[float, float], np.ndarray, np.ndarray]]:
    """(title, unit, the value's range, x, outcome) per panel; x and the outcomes per rollout drawn."""
    rows = [r for r in report["rollouts"] if r["outcome"] in REACHABLE + ("unreachable",)]
    names = list(report["perturbations"])
    out = []
    done: set[str] = set()
    for name in names:
        if name in done:
            continue
        spec = report["perturbations"][name]
        unit = spec.get("unit", "")
        lo, hi = _range(spec)
        for axis in ("position", "base_position"):
            if name.endswith(f".{axis}_x") and name[:-1] + "y" in names:
                other = name[:-1] + "y"
                done |= {name, other}
                x = np.array([math.hypot(r["values"].get(name, 0.0), r["values"].get(other, 0.0)) for r in rows])
                far = math.hypot(max(abs(lo), abs(hi)), max(abs(v) for v in _range(report["perturbations"][other])))
                out.append((f"{name[:-2]} (distance)", unit, (0.0, far), x, np.array([r["outcome"] for r in rows])))
                break
        else:
            done.add(name)
            x = np.array([r["values"].get(name, np.nan) for r in rows], float)
            out.append((name, unit, (lo, hi), x, np.array([r["outcome"] for r in rows])))
    return out


def plot_sweep(report: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = panels(report)
    cols = 4
    rows = max(1, math.ceil(len(ps) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 2.6 * rows), dpi=100, squeeze=False)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ax, (title, unit, (lo_x, hi_x), x, outcome) in zip(axes.flat, ps, strict=False):
        ok = outcome == "ok"
        reach = np.isin(outcome, REACHABLE)
        jitter = rng.uniform(-0.04, 0.04, len(x))
        ax.plot(x[ok], 1.0 + jitter[ok], ".", color="tab:green", ms=4, alpha=0.6)
        ax.plot(x[reach & ~ok], jitter[reach & ~ok], ".", color="tab:red", ms=4, alpha=0.6)
        ax.plot(x[~reach], 0.5 + jitter[~reach], "x", color="0.6", ms=4)
        finite = np.isfinite(x) & reach
        if finite.any() and hi_x > lo_x:
            edges = np.linspace(lo_x, hi_x, BINS + 1)
            idx = np.clip(np.digitize(x, edges) - 1, 0, BINS - 1)
            centre, rate, lo, hi = [], [], [], []
            for b in range(BINS):
                sel = finite & (idx == b)
                n = int(sel.sum())
                if n == 0:
                    continue
                s = int((sel & ok).sum())
                w = wilson(s, n)
                centre.append(0.5 * (edges[b] + edges[b + 1]))
                rate.append(s / n)
                lo.append(s / n - w[0])
                hi.append(w[1] - s / n)
            ax.errorbar(centre, rate, yerr=[lo, hi], fmt="o-", color="tab:blue", capsize=3, lw=1.5, ms=4)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel({"deg": "degrees", "degC": "°C", "scale": "× the scene's"}.get(unit, unit), fontsize=8)
        ax.set_ylim(-0.12, 1.12)
        if hi_x > lo_x:
            ax.set_xlim(lo_x - 0.03 * (hi_x - lo_x), hi_x + 0.03 * (hi_x - lo_x))
        ax.set_yticks([0, 0.5, 1])
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(ps):]:
        ax.axis("off")
    rate = report["success_rate"]
    lo, hi = report["success_interval"]
    fig.suptitle(f"sweep of '{report['recipe']}' ({report['fidelity']}): "
                 + (f"{rate * 100:.0f} % of {report['reachable']} reachable rollouts succeeded "
                    f"(95 % interval {lo * 100:.0f}-{hi * 100:.0f} %)" if rate is not None else "no reachable rollout")
                 + f", {report['unreachable']} out of reach", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
