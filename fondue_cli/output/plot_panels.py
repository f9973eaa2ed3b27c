"""Panels shared by the plan's and the run's figures: clearance, joints against their limits,
jerk, and quantities constant to round-off drawn as constant.

* :func:`clearance_curves`: per arm and control sample, the smallest distance of the arm's
  bodies (capsules) to anything but itself — the scene's objects, the table, the other arms —
  ``d_arm(t) = min over the arm's pairs of d_pair(t)``, and the clearance c of that closest
  pair (the task's ``planner.clearance`` or the object's own), from the plan's joints.
  Distances are exact up to the pairs' clearance + :data:`REACH` and drawn at that value
  beyond (the sweep computes farther pairs only as a lower bound).
* :func:`joint_fractions`: each joint's position as a fraction of its range,
  ``f_j = (q_j − q_min,j) / (q_max,j − q_min,j)``: 0 and 1 are the limits.
* :func:`jerk`: the finite-difference jerk of the 1 kHz samples, ``j_s = (a_{s+1} − a_s)/dt``
  over the interval [t_s, t_{s+1}). The plan's acceleration is held between knots, so j is 0
  there and Δa/dt at each knot: the acceleration steps, drawn as what the samples do.
* :func:`settle_constant`: a line whose span is below ``tol`` (absolute, in the panel's unit)
  or :data:`RELATIVE` of its magnitude is drawn flat at its median, and a panel all of whose
  lines are flat gets the y-limits ``c ± max(5 % |c|, floor)`` without an offset: an
  orientation constant to 1e-15 rad shows as a constant, not on a ×1e-29 axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fondue_cli.robot.panda import Q_MAX, Q_MIN

ARM_COLORS = ("tab:orange", "tab:purple", "tab:cyan", "tab:brown")
#: Distances are exact up to each pair's clearance plus this (m); drawn at that value beyond.
REACH = 0.10
#: A span below this fraction of a line's magnitude is round-off.
RELATIVE = 1e-9


@dataclass(frozen=True)
class ArmClearance:
    """One arm's closest distance over the plan: ``t`` (N,) s, ``distance`` (N,) m (exact below
    ``cap``, ``cap`` beyond), ``clearance`` (N,) m of the closest pair at each sample, and the
    closest pair of all (``minimum`` m at ``t_min`` s between ``pair``)."""

    t: np.ndarray
    distance: np.ndarray
    clearance: np.ndarray
    cap: float
    minimum: float
    t_min: float
    pair: tuple[str, str]


def arm_pairs(pairs, arm: str) -> list[int]:
    """Indices of the pairs of ``arm``'s bodies (links, or what it holds) with anything but
    the arm itself."""
    tag = f"arm '{arm}'"

    def mine(name: str) -> bool:
        return name.startswith(tag) or name.endswith(f"({tag})")

    return [k for k, p in enumerate(pairs) if (mine(p.a) or mine(p.b))
            and not (p.a.startswith(tag) and p.b.startswith(tag))]


def clearance_curves(plan, scene=None) -> dict[str, ArmClearance]:
    """:class:`ArmClearance` per arm of a plan with joints (module docstring); ``scene``: a
    :class:`~fondue_cli.planning.clearance.SceneClearance` (default: the task's, as planned)."""
    from fondue_cli.planning.clearance import SceneClearance, object_clearances, scene_model, task_clearance

    if plan.joints is None:
        return {}
    task = plan.task
    if scene is None:
        scene = SceneClearance(scene_model(task), task_clearance(task), object_clearances(task))
    pairs = scene.model.pairs
    if not len(pairs):
        return {}
    q = {name: jt.q for name, jt in plan.joints.items()}
    cap = scene.largest + REACH
    sw = scene.model.sweep(q, threshold=cap)
    dt = plan.timeline.dt
    out = {}
    for arm in plan.joints:
        cols = arm_pairs(pairs, arm)
        if not cols:
            continue
        d = sw.distances[:, cols]
        k = d.argmin(axis=1)
        rows = np.arange(len(k))
        dmin = d[rows, k]
        s = int(np.argmin(dmin))
        p = pairs[cols[int(k[s])]]
        out[arm] = ArmClearance(np.arange(len(dmin)) * dt, np.minimum(dmin, cap),
                                scene.pair_clearance[np.asarray(cols)][k], cap, float(dmin[s]), s * dt, (p.a, p.b))
    return out


def joint_fractions(q: np.ndarray) -> np.ndarray:
    """(q − q_min) / (q_max − q_min) per joint: 0 and 1 are the position limits."""
    return (np.asarray(q, float) - Q_MIN) / (Q_MAX - Q_MIN)


def jerk(a: np.ndarray, dt: float) -> np.ndarray:
    """(a_{s+1} − a_s) / dt, (N−1, 3): the finite-difference jerk over [t_s, t_{s+1})."""
    a = np.asarray(a, float)
    return np.diff(a, axis=0) / dt


def settle_constant(ax, tol: float, floor: float) -> bool:
    """Draw the lines of ``ax`` that are constant to round-off as constant (module
    docstring); True when the whole panel is constant (its y-limits then set here)."""
    values = []
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), float)
        if y.size < 2 or not np.all(np.isfinite(y)):
            continue
        span = float(np.ptp(y))
        if span <= max(tol, RELATIVE * float(np.max(np.abs(y)))):
            c = float(np.median(y))
            line.set_ydata(np.full_like(y, c))
            values.append((True, c))
        else:
            values.append((False, 0.0))
    ax.ticklabel_format(axis="y", useOffset=False)
    if values and all(flat for flat, _ in values):
        cs = [c for _, c in values]
        lo, hi = min(cs), max(cs)
        mid = 0.5 * (lo + hi)
        half = max(0.5 * (hi - lo) * 1.2, 0.05 * abs(mid), floor)
        ax.set_ylim(mid - half, mid + half)
        return True
    ax.relim()
    ax.autoscale_view()
    return False


def draw_clearance(ax, names: list[str], curves: dict[str, ArmClearance], t_offset: float = 0.0,
                   why: str = "nothing to keep clear of") -> None:
    """Each arm's smallest distance against time (``t_offset`` + the plan's time), its closest
    pair's clearance dashed, the closest sample marked; ``why`` shown when there is none."""
    ax.set_ylabel("distance [m]")
    if not curves:
        ax.text(0.5, 0.5, why, ha="center", va="center", transform=ax.transAxes, color="0.4")
        return
    cap = 0.0
    for arm, cv in curves.items():
        color = ARM_COLORS[names.index(arm) % len(ARM_COLORS)]
        t = cv.t + t_offset
        ax.plot(t, cv.distance, "-", color=color, lw=1.4, label=f"{arm}: closest {cv.minimum * 100:.1f} cm")
        ax.plot(t, cv.clearance, "--", color=color, lw=0.9, label=f"{arm}: its clearance")
        ax.scatter([cv.t_min + t_offset], [cv.minimum], color=color, marker="v", s=30, zorder=5)
        cap = max(cap, cv.cap)
    ax.set_ylim(min(0.0, *(cv.minimum for cv in curves.values())) - 0.005, cap * 1.05)
    ax.set_title(f"clearance: each arm's closest distance to the scene, table, other arms "
                 f"(exact below {cap * 100:.0f} cm)", fontsize=8)
    ax.legend(fontsize=7, loc="upper right")  # "best" searches every point: ~1 s per figure


def draw_fractions(ax, t: np.ndarray, q: np.ndarray, arm: str, color: str) -> None:
    """Each joint's q(t) as a fraction of its range (:func:`joint_fractions`), the joint
    closest to a limit bold; 0 and 1 the limits."""
    f = joint_fractions(q)
    margin = np.minimum(f, 1.0 - f).min(axis=0)
    worst = int(np.argmin(margin))
    for j in range(f.shape[1]):
        ax.plot(t, f[:, j], color=color, lw=1.4 if j == worst else 0.6, alpha=1.0 if j == worst else 0.5,
                label=f"{arm} joint {j + 1} (closest, {margin[j] * 100:.0f} % from a limit)" if j == worst else None)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7, loc="upper right")  # "best" searches every point: ~1 s per figure
