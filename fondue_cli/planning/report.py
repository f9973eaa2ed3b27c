"""How well the plan meets each constraint: residuals in the constraint's own units.

``residual`` is how far a constraint is from holding — 0 when it holds; for an equality
the largest |row - value|, for an inequality the largest violation — evaluated at every
row (every control sample for windowed inequalities, so "the worst sample" is reported
with its time). ``margin`` is the smallest slack of an inequality (>= 0 when it holds).
keep_out is evaluated on the true sphere, not its linearisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fondue_cli.planning.constraints import Block, Item
from fondue_cli.task import model as m

TOLERANCE = 1e-6  # a constraint holds when its residual is at most this


@dataclass(frozen=True)
class ItemReport:
    """One start, goal or constraint of the plan and how well it holds."""

    key: tuple
    label: str
    type: str  # start | goal | via | approach | ...
    arms: tuple[str, ...]
    t: float | None  # binding time (s): the knot it binds at, or the worst sample of a window
    window: tuple[float, float] | None
    residual: float
    satisfied: bool
    margin: float | None = None
    line: int | None = None
    details: dict = field(default_factory=dict)

    @property
    def index(self) -> int | None:
        return self.key[1] if self.key[0] == "constraint" else None


def evaluate_blocks(blocks: list[Block], z: np.ndarray) -> dict[Item, dict]:
    """Residual, worst time and margin per item from its rows."""
    out: dict[Item, dict] = {}
    for b in blocks:
        r = b.rows.C @ z - b.rows.b
        e = out.setdefault(b.item, {"residual": 0.0, "worst_t": None, "margin": None, "worst": -np.inf})
        if r.size == 0:
            continue
        if b.sense == "eq":
            i = int(np.argmax(np.abs(r)))
            val = float(abs(r[i]))
            if val >= e["worst"]:
                e["worst"], e["worst_t"] = val, float(b.t[i])
            e["residual"] = max(e["residual"], val)
        else:
            i = int(np.argmax(r))
            val = float(r[i])
            e["residual"] = max(e["residual"], max(0.0, val))
            e["margin"] = -val if e["margin"] is None else min(e["margin"], -val)
            if val >= e["worst"]:
                e["worst"], e["worst_t"] = val, float(b.t[i])
    return out


def item_report(item: Item, e: dict, task: m.Task, extra: dict | None = None) -> ItemReport:
    c = item.constraint
    kind, name = item.key
    window = None
    t = e.get("worst_t")
    if c is None:
        arms = (name,)
        ctype = kind
        t = 0.0 if kind == "start" else task.duration
    else:
        arms = c.arms
        ctype = c.type
        w = getattr(c, "window", None)
        if w is not None:
            window = (w.t0, w.t1)
        elif hasattr(c, "t"):
            t = c.t
        elif isinstance(c, m.Linear):
            t = max(term.t for term in c.terms)
    residual = float(e["residual"])
    details = dict(extra or {})
    if "orientation_error_rad" in details:  # a start or goal: position and orientation both hold
        residual = max(residual, details["orientation_error_rad"])
    if c is not None and c.name:
        details = {"name": c.name, **details}
    if "residual" in details:
        residual = float(details.pop("residual"))
    margin = details.pop("margin", e.get("margin"))
    if "worst_t" in details:
        t = details.pop("worst_t")
    return ItemReport(
        key=item.key, label=item.label, type=ctype, arms=tuple(arms), t=t, window=window,
        residual=residual, satisfied=residual <= TOLERANCE,
        margin=None if margin is None else float(margin),
        line=item.mark.line if item.mark else None, details=details,
    )


def keep_out_details(c: m.KeepOut, t: np.ndarray, positions: np.ndarray, steps: int,
                     rotations: np.ndarray | None = None) -> dict:
    """True distance of the constrained point (the tool, or the hand point p + R o with the
    sample rotations R) to the sphere's centre (the capsule's segment) over the window."""
    sel = (t >= c.window.t0 - 1e-12) & (t <= c.window.t1 + 1e-12)
    x = positions[sel]
    if c.on_hand and rotations is not None:
        x = x + rotations[sel] @ c.point
    d = c.distance(x)
    i = int(np.argmin(d))
    return {
        "residual": max(0.0, c.radius - float(d[i])),
        "margin": float(d[i]) - c.radius,
        "worst_t": float(t[sel][i]),
        "min_distance": float(d[i]),
        "steps": steps,
    }


def approach_details(c: m.Approach, goal: np.ndarray, t: np.ndarray, positions: np.ndarray) -> dict:
    """Largest distance from the approach line over every control sample after ``at``."""
    if not c.straight:
        return {}
    sel = t >= c.t - 1e-12
    d = positions[sel] - goal
    off = d - np.outer(d @ c.axis, c.axis)
    return {"max_off_line_m": float(np.max(np.linalg.norm(off, axis=1)))}


def separation_details(c: m.Separation, t: np.ndarray, pa: np.ndarray, pb: np.ndarray, steps: int) -> dict:
    """True distance between the two tools over the window's samples."""
    sel = (t >= c.window.t0 - 1e-12) & (t <= c.window.t1 + 1e-12)
    d = np.linalg.norm(pa[sel] - pb[sel], axis=1)
    i = int(np.argmin(d))
    return {"residual": max(0.0, c.distance - float(d[i])), "margin": float(d[i]) - c.distance,
            "worst_t": float(t[sel][i]), "min_distance": float(d[i]), "steps": steps}
