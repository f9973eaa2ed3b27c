"""`fondue plan --plot plan.png`: the plan drawn for a person.

Left: the 3-D path of every arm with its start, goal and constraint markers (via points,
approach lines, meeting points, keep-out spheres, half-space planes, boxes). Right, against
time, with the knots of point constraints marked:

* position, velocity (and speed), acceleration (held between knots: steps) per axis;
* jerk: the finite-difference jerk ``(a_{s+1} − a_s)/dt`` of the 1 kHz samples per axis — 0
  between knots, the acceleration's steps at the knots, and at the end its drop to 0
  (:func:`.plot_panels.jerk`), on a symmetric-log axis (linear within ±1 m/s³);
* rotation: the angle from the start orientation and the angular speed;
* clearance: each arm's smallest distance to the scene, the table and the other arms (its
  planned joints' capsules), with the clearance of the closest pair dashed and the plan's
  closest pair marked (:func:`.plot_panels.clearance_curves`);
* joints: each joint's q(t) as a fraction of its range, 0 and 1 the position limits.

A quantity constant to round-off (span below :data:`TOLERANCES` in the panel's unit, or 1e-9
of its size) is drawn flat, on an axis of sensible width (:func:`.plot_panels.settle_constant`).
:func:`plan_figure` builds the figure (its axes named by :data:`PANELS`), :func:`plot_plan`
writes it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.output.atomic import atomic_path
from fondue_cli.output.plot_panels import (
    ARM_COLORS,
    clearance_curves,
    draw_clearance,
    draw_fractions,
    jerk,
    settle_constant,
)
from fondue_cli.planning.plan import Plan
from fondue_cli.task import model as m

AXIS_COLORS = ("tab:red", "tab:green", "tab:blue")
#: The time panels, top to bottom (each Axes' label).
PANELS = ("position", "velocity", "acceleration", "jerk", "rotation", "clearance", "joints")
#: The jerk axis is linear within ± this (m/s³) and logarithmic beyond: the knots' steps and
#: the end's (the acceleration drops to 0 at the last sample) differ by orders of magnitude.
JERK_LINEAR = 1.0
#: Per panel: (span under which a line is constant, smallest half-height of a flat panel), in
#: the panel's unit (m, m/s, m/s², m/s³, deg and deg/s).
TOLERANCES = {"position": (1e-9, 0.01), "velocity": (1e-9, 0.01), "acceleration": (1e-9, 0.1),
              "jerk": (1e-6, 1.0), "rotation": (1e-9, 1.0)}


def plot_plan(plan: Plan, path: str) -> None:
    """Draw ``plan`` into the PNG ``path`` (:func:`plan_figure`)."""
    fig = plan_figure(plan)
    import matplotlib.pyplot as plt  # after the figure's function chose the Agg backend

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, bbox_inches="tight")
    finally:
        plt.close(fig)


def plan_figure(plan: Plan, clearance=None):
    """The figure of ``plan`` (module docstring); ``clearance``: precomputed
    :func:`.plot_panels.clearance_curves` (default: computed here from the plan's joints)."""
    import matplotlib  # lazy: matplotlib, ~0.6 s, only to draw

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = plan.task
    fig = plt.figure(figsize=(15, 17), dpi=100)
    gs = fig.add_gridspec(len(PANELS), 2, width_ratios=(1.25, 1.0), hspace=0.45, wspace=0.18)
    ax3 = fig.add_subplot(gs[:5, 0], projection="3d")
    ax3.set_label("path")
    axes: dict[str, Any] = {}
    for i, name in enumerate(PANELS):
        ax = fig.add_subplot(gs[i, 1], sharex=axes["position"] if axes else None)
        ax.set_label(name)
        axes[name] = ax
    axp, axv, axa, axj, axo = (axes[n] for n in PANELS[:5])

    styles = ("-", "--", ":", "-.")
    for i, (name, ap) in enumerate(plan.arms.items()):
        color = ARM_COLORS[i % len(ARM_COLORS)]
        s, k = ap.samples, ap.knots
        ax3.plot(*s.position.T, color=color, lw=2, label=f"{name}")
        ax3.scatter(*k.position[:: max(1, len(k.t) // 40)].T, color=color, s=4, alpha=0.5)
        ax3.scatter(*s.position[0], color=color, marker="o", s=60, edgecolor="k", zorder=5)
        ax3.scatter(*s.position[-1], color=color, marker="*", s=160, edgecolor="k", zorder=5)
        _gripper_axes(ax3, s.position, s.orientation)
        ls = styles[i % len(styles)]
        j = jerk(s.acceleration, plan.timeline.dt)
        for c in range(3):
            axp.plot(s.t, s.position[:, c], ls, color=AXIS_COLORS[c], lw=1.4,
                     label=f"{name} {'xyz'[c]}")
            axv.plot(s.t, s.velocity[:, c], ls, color=AXIS_COLORS[c], lw=1.2)
            axa.plot(s.t, s.acceleration[:, c], ls, color=AXIS_COLORS[c], lw=1.0,
                     drawstyle="steps-post")
            axj.plot(s.t[:-1], j[:, c], ls="none", marker="os^D"[i % 4], ms=1.5 + i, color=AXIS_COLORS[c],
                     label=f"{name} {'xyz'[c]}")
        axv.plot(s.t, np.linalg.norm(s.velocity, axis=1), ls, color="k", lw=1.6,
                 label=f"{name} speed")
        angle = quat.angle_between(np.broadcast_to(s.orientation[0], s.orientation.shape), s.orientation)
        axo.plot(s.t, np.degrees(angle), ls, color=color, lw=1.6, label=f"{name} angle from start")
        axo.plot(s.t, np.degrees(np.linalg.norm(s.angular_velocity, axis=1)), ls, color="0.4", lw=1.0,
                 label=f"{name} angular speed [deg/s]")
    flat = {name: settle_constant(axes[name], tol, floor) for name, (tol, floor) in TOLERANCES.items()}
    draw_clearance(axes["clearance"], list(plan.arms), clearance_curves(plan) if clearance is None else clearance,
                   why="no joint plan: no clearance" if plan.joints is None else "nothing to keep clear of")
    _joints_panel(axes["joints"], plan)

    for obj in task.objects.values():
        _object_3d(ax3, obj)
    for c in task.constraints:
        _constraint_3d(ax3, plan, c)
        t = getattr(c, "t", None)
        if t is not None:
            for ax in axes.values():
                ax.axvline(t, color="0.5", lw=0.8, ls=":")
            axp.annotate(f"{c.index}:{c.type}", (t, axp.get_ylim()[1]), fontsize=7,
                         rotation=90, va="top", ha="right", color="0.3")
        w = getattr(c, "window", None)
        if w is not None and (w.t0 > 0 or w.t1 < task.duration):
            for ax in axes.values():
                ax.axvspan(w.t0, w.t1, color="0.85", alpha=0.4, lw=0)

    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]", labelpad=2)
    ax3.set_box_aspect((1, 1, 1))
    _equal_3d(ax3, np.vstack([ap.samples.position for ap in plan.arms.values()]))
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title("path (o start, * goal; gripper axes x y z in red green blue)")
    axp.set_ylabel("position [m]")
    axv.set_ylabel("velocity [m/s]")
    axa.set_ylabel("accel. [m/s²]" if task.order == 2 else "(single integrator)")
    axj.set_ylabel("jerk [m/s³]")
    if not flat["jerk"]:
        axj.set_yscale("symlog", linthresh=JERK_LINEAR)
    axj.set_title(f"jerk (a[s+1] − a[s]) / dt, a dot per 1 ms: 0 between knots, the acceleration's steps at "
                  f"the knots (linear within ±{JERK_LINEAR:g}, logarithmic beyond)", fontsize=8)
    axo.set_ylabel("rotation [deg]")
    axes["joints"].set_xlabel("time [s]")
    axo.legend(fontsize=7, loc="best")
    axp.legend(fontsize=7, ncol=3, loc="best")
    axv.legend(fontsize=7, loc="best")
    for ax in axes.values():
        ax.grid(alpha=0.3)
    sv = plan.solver
    ok = "all constraints met" if plan.satisfied else "SOME CONSTRAINTS MISSED"
    fig.suptitle(f"{task.name}: {task.duration:g} s, {task.system}, knots every "
                 f"{task.knot_dt * 1e3:g} ms — {sv.status}, {sv.seconds * 1e3:.1f} ms, {ok}",
                 fontsize=12)
    return fig


def _joints_panel(ax, plan: Plan) -> None:
    """Each joint's q(t) as a fraction of its range; 0 and 1 the limits."""
    ax.set_ylabel("q / range")
    if plan.joints is None:
        ax.text(0.5, 0.5, "no joint plan", ha="center", va="center", transform=ax.transAxes, color="0.4")
        return
    names = list(plan.arms)
    for arm, jt in plan.joints.items():
        draw_fractions(ax, jt.t, jt.q, arm, ARM_COLORS[names.index(arm) % len(ARM_COLORS)])
    ax.set_title("joints: (q − q_min) / (q_max − q_min); 0 and 1 the position limits", fontsize=8)


def _gripper_axes(ax, p: np.ndarray, q: np.ndarray, n: int = 8, length: float = 0.05) -> None:
    """The tool's x, y, z axes (red, green, blue) at a few samples along the path."""
    for i in np.linspace(0, len(p) - 1, n).astype(int):
        R = quat.to_matrix(q[i])
        for c in range(3):
            ax.quiver(*p[i], *(R[:, c] * length), color=AXIS_COLORS[c], lw=0.8, alpha=0.7)


def _constraint_3d(ax, plan: Plan, c: m.Constraint) -> None:
    task = plan.task
    if isinstance(c, m.Via) and c.position is not None:
        ax.scatter(*c.position, marker="D", s=50, color="k", zorder=6)
        ax.text(*c.position, f" {c.index} via", fontsize=8)
    elif isinstance(c, m.Approach):
        goal = task.arms[c.arm].goal.position
        pt = goal + c.distance * c.axis
        ax.plot(*np.vstack([goal, pt]).T, color="k", lw=1, ls="--")
        ax.scatter(*pt, marker="^", s=50, color="k", zorder=6)
        ax.text(*pt, f" {c.index} approach", fontsize=8)
    elif isinstance(c, m.Meet):
        k = c.k
        pa = plan.arms[c.arm_a].knots.position[k]
        pb = plan.arms[c.arm_b].knots.position[k]
        ax.plot(*np.vstack([pa, pb]).T, color="k", lw=2)
        ax.text(*((pa + pb) / 2), f" {c.index} meet", fontsize=8)
    elif isinstance(c, m.KeepOut):
        u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
        xs = c.center[0] + c.radius * np.cos(u) * np.sin(v)
        ys = c.center[1] + c.radius * np.sin(u) * np.sin(v)
        zs = c.center[2] + c.radius * np.cos(v)
        ax.plot_wireframe(xs, ys, zs, color="tab:red", lw=0.4, alpha=0.6)
    elif isinstance(c, m.Halfspace):
        pts = np.vstack([ap.samples.position for ap in plan.arms.values()])
        lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
        n = c.normal
        i = int(np.argmax(np.abs(n)))
        a, b = [j for j in range(3) if j != i]
        A, B = np.meshgrid(np.linspace(lo[a], hi[a], 2), np.linspace(lo[b], hi[b], 2))
        C = (c.offset - n[a] * A - n[b] * B) / n[i]
        grid: list[np.ndarray | None] = [None, None, None]
        grid[a], grid[b], grid[i] = A, B, C
        ax.plot_surface(*grid, color="tab:gray", alpha=0.15)
    elif isinstance(c, m.Box) and (c.position_min is not None or c.position_max is not None):
        pts = np.vstack([ap.samples.position for ap in plan.arms.values()])
        lo = np.where(np.isnan(_arr(c.position_min)), pts.min(axis=0), _arr(c.position_min))
        hi = np.where(np.isnan(_arr(c.position_max)), pts.max(axis=0), _arr(c.position_max))
        for e in _box_edges(lo, hi):
            ax.plot(*e.T, color="tab:gray", lw=0.8)


def _object_3d(ax, obj: m.SceneObject) -> None:
    """A scene object's shape as a grey wireframe, and its name."""
    shape = obj.shape or {}
    R = quat.to_matrix(obj.orientation)
    kind = shape.get("type")
    if kind == "cylinder":
        a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 20), np.linspace(-0.5, 0.5, 2) * shape["height"])
        pts = np.stack([shape["radius"] * np.cos(a), shape["radius"] * np.sin(a), z], axis=-1)
    elif kind == "sphere":
        u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 8j]
        r = shape["radius"]
        pts = np.stack([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)], axis=-1)
    elif kind == "box":
        for e in _box_edges(-shape["size"] / 2, shape["size"] / 2):
            ax.plot(*(obj.position + e @ R.T).T, color="0.4", lw=0.8)
        pts = None
    else:
        pts = None
    if pts is not None:
        w = obj.position + pts @ R.T
        ax.plot_wireframe(w[..., 0], w[..., 1], w[..., 2], color="0.4", lw=0.5, alpha=0.7)
    ax.text(*obj.position, f" {obj.name}", fontsize=8, color="0.3")


def _arr(v: np.ndarray | None) -> np.ndarray:
    return np.full(3, np.nan) if v is None else v


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(corners[i] != corners[j]) == 1:
                edges.append(corners[[i, j]])
    return edges


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05) * 1.15
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
