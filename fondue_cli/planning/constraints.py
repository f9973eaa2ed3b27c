"""Task constraints -> state-space rows A_S z (=, <=) b_S (thesis 2.2.3, fig. 4.30).

Each start, goal and constraint of the task becomes a :class:`Block` of rows over the
variables z of its arm group, tagged with the :class:`Item` it came from so that reports
and the infeasibility explanation can name it. ``ge`` rows are negated into ``le`` rows.

Where rows bind:

* point constraints (via, meet, linear, the approach point) at their knot;
* ``approach`` with ``straight``: the two components of p_k - goal orthogonal to the axis
  are zero at every knot after ``at`` (the goal itself is on the line);
* ``halfspace``, ``box`` positions and ``keep_out``: at every control sample of the window,
  so that they hold between knots too;
* ``box`` speeds at the knots of the window: velocity is affine between knots (double
  integrator) or held (single), so its extremes are at knots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fondue_cli.errors import Mark
from fondue_cli.lqt.problem import Layout, Rows
from fondue_cli.planning.samples import Timeline, per_sample_rows, sample_rows, weighted_rows
from fondue_cli.task import model as m


@dataclass(frozen=True, eq=False)
class Item:
    """Something the plan must satisfy: a start, a goal, or a constraint of the task.

    Items are equal when their keys are.
    """

    key: tuple  # ("start", arm) | ("goal", arm) | ("constraint", index)
    label: str
    mark: Mark | None
    constraint: m.Constraint | None = None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Item) and other.key == self.key

    def __hash__(self) -> int:
        return hash(self.key)

    def where(self) -> str:
        return f"{self.mark.file}:{self.mark.line}" if self.mark else "?"


@dataclass(frozen=True)
class Block:
    """Rows of one item: C z = b (``sense == "eq"``) or C z <= b (``"le"``).

    ``t`` (m,) is the time of the sample each row binds at (s), for reports.
    """

    item: Item
    sense: str
    rows: Rows
    t: np.ndarray


@dataclass(frozen=True)
class HandRow:
    """A linear row on the hands' positions at one control sample ``s``:
    ``Σ_arm g[arm] · p_arm(s) ≥ rhs``, for ``item`` (a clearance the joints could not keep,
    linearised in the hands' positions: :mod:`fondue_cli.planning.plan`)."""

    item: Item
    s: int
    gradients: tuple[tuple[str, np.ndarray], ...]  # (arm, (3,)) m per m
    rhs: float

    @property
    def arms(self) -> tuple[str, ...]:
        return tuple(arm for arm, _ in self.gradients)


def start_item(arm: m.Arm) -> Item:
    pose = arm.planned_start
    label = f"start of arm '{arm.name}'" + (" (home)" if pose.kind == "home" else "")
    return Item(("start", arm.name), label, pose.mark)


def goal_item(arm: m.Arm) -> Item:
    return Item(("goal", arm.name), f"goal of arm '{arm.name}'", arm.goal.mark)


def constraint_item(c: m.Constraint) -> Item:
    return Item(("constraint", c.index), c.describe(), c.mark, c)


class Compiler:
    """Builds the blocks of one arm group (the arms that share a QP)."""

    def __init__(self, task: m.Task, arms: list[str], tl: Timeline, L: Layout):
        self.task, self.arms, self.tl, self.L = task, arms, tl, L
        self.index = {name: i for i, name in enumerate(arms)}

    # -- helpers ---------------------------------------------------------------------------

    def _S(self, arm: str, s: np.ndarray, quantity: str) -> sp.csr_matrix:
        return sample_rows(self.L, self.tl, self.index[arm], s, quantity)

    def _block(self, item: Item, sense: str, C: sp.spmatrix, b: np.ndarray, t: np.ndarray | float) -> Block:
        C = sp.csr_matrix(C)
        b = np.asarray(b, float).reshape(-1)
        t = np.broadcast_to(np.asarray(t, float), b.shape).copy()
        if sense == "ge":
            C, b, sense = -C, -b, "le"
        return Block(item, sense, Rows(C, b), t)

    def _state_rows(self, item: Item, arm: str, k: int, position, velocity, axes=(0, 1, 2),
                    sense: str = "eq") -> list[Block]:
        s = np.array([k * self.tl.D])
        t = k * self.tl.knot_dt
        W = np.eye(3)[list(axes)]
        out = []
        for qty, value in (("position", position), ("velocity", velocity)):
            if value is None:
                continue
            C = weighted_rows(self._S(arm, s, qty), W)
            out.append(self._block(item, sense, C, W @ value, t))
        return out

    def hand_rows(self, rows: list[HandRow]) -> list[Block]:
        """The blocks of :class:`HandRow` s (one block per item, a row per HandRow):
        ``Σ_arm g · p_arm(s) ≥ rhs`` with p(s) the sample's position rows (:func:`sample_rows`),
        all rows of an item and arm built at once."""
        by_item: dict[Item, list[HandRow]] = {}
        for r in rows:
            by_item.setdefault(r.item, []).append(r)
        out = []
        for item, rs in by_item.items():
            C = None
            for arm in dict.fromkeys(a for r in rs for a in r.arms):
                mine = [(i, r.s, g) for i, r in enumerate(rs) for a, g in r.gradients if a == arm]
                idx = np.array([i for i, _, _ in mine])
                S = self._S(arm, np.array([s for _, s, _ in mine]), "position")
                part = per_sample_rows(S, np.array([g for _, _, g in mine]))
                # place each row at its HandRow's index
                P = sp.csr_matrix((np.ones(len(idx)), (idx, np.arange(len(idx)))), shape=(len(rs), len(idx)))
                part = P @ part
                C = part if C is None else C + part
            b = np.array([r.rhs for r in rs])
            out.append(self._block(item, "ge", C, b, np.array([r.s for r in rs]) * self.tl.dt))
        return out

    # -- start and goal --------------------------------------------------------------------

    def start(self, arm: m.Arm) -> list[Block]:
        pose = arm.planned_start
        v = pose.velocity if self.tl.order == 2 else None
        return self._state_rows(start_item(arm), arm.name, 0, pose.position, v)

    def goal(self, arm: m.Arm) -> list[Block]:
        pose = arm.goal
        v = pose.velocity if self.tl.order == 2 else None
        return self._state_rows(goal_item(arm), arm.name, self.tl.K - 1, pose.position, v)

    # -- constraints -----------------------------------------------------------------------

    def constraint(self, c: m.Constraint) -> list[Block]:
        """Rows of a linear constraint (keep_out is linearised by :mod:`.keep_out`)."""
        item = constraint_item(c)
        return getattr(self, f"_{c.type}")(c, item)

    def _via(self, c: m.Via, item: Item) -> list[Block]:
        return self._state_rows(item, c.arm, c.k, c.position, c.velocity, c.axes, c.sense)

    def _approach(self, c: m.Approach, item: Item) -> list[Block]:
        goal = self.task.arms[c.arm].goal.position
        point = goal + c.distance * c.axis
        blocks = self._state_rows(item, c.arm, c.k, point, None)
        if c.straight and c.k + 1 <= self.tl.K - 2:
            e1, e2 = _orthonormal_complement(c.axis)
            W = np.vstack([e1, e2])
            knots = np.arange(c.k + 1, self.tl.K - 1)
            C = weighted_rows(self._S(c.arm, knots * self.tl.D, "position"), W)
            b = np.tile(W @ goal, knots.size)
            blocks.append(self._block(item, "eq", C, b, np.repeat(knots * self.tl.knot_dt, 2)))
        return blocks

    def _window_samples(self, w: m.Window) -> np.ndarray:
        return self.tl.samples_between(w.k0, w.k1)

    def _halfspace(self, c: m.Halfspace, item: Item) -> list[Block]:
        s = self._window_samples(c.window)
        C = weighted_rows(self._S(c.arm, s, "position"), c.normal[None, :])
        return [self._block(item, "ge", C, np.full(s.size, c.offset), s * self.tl.dt)]

    def _box(self, c: m.Box, item: Item) -> list[Block]:
        blocks = []
        s = self._window_samples(c.window)
        S = None
        for bound, sign in ((c.position_max, 1.0), (c.position_min, -1.0)):
            if bound is None:
                continue
            axes = np.flatnonzero(~np.isnan(bound))
            if axes.size == 0:
                continue
            S = self._S(c.arm, s, "position") if S is None else S
            W = sign * np.eye(3)[axes]
            C = weighted_rows(S, W)
            b = np.tile(sign * bound[axes], s.size)
            blocks.append(self._block(item, "le", C, b, np.repeat(s * self.tl.dt, axes.size)))
        if c.speed_max is not None:
            axes = np.flatnonzero(~np.isnan(c.speed_max))
            k1 = c.window.k1 if self.tl.order == 2 else min(c.window.k1, self.tl.K - 2)
            knots = np.arange(c.window.k0, k1 + 1)
            if axes.size and knots.size:
                Sv = self._S(c.arm, knots * self.tl.D, "velocity")
                W = np.vstack([np.eye(3)[axes], -np.eye(3)[axes]])
                C = weighted_rows(Sv, W)
                b = np.tile(np.concatenate([c.speed_max[axes]] * 2), knots.size)
                t = np.repeat(knots * self.tl.knot_dt, W.shape[0])
                blocks.append(self._block(item, "le", C, b, t))
        return blocks

    def _meet(self, c: m.Meet, item: Item) -> list[Block]:
        s = np.array([c.k * self.tl.D])
        blocks = []
        C = self._S(c.arm_a, s, "position") - self._S(c.arm_b, s, "position")
        blocks.append(self._block(item, "eq", C, c.offset, c.t))
        if c.match_velocity:
            C = self._S(c.arm_a, s, "velocity") - self._S(c.arm_b, s, "velocity")
            blocks.append(self._block(item, "eq", C, np.zeros(3), c.t))
        return blocks

    def _linear(self, c: m.Linear, item: Item) -> list[Block]:
        C = None
        for term in c.terms:
            part = weighted_rows(self._S(term.arm, np.array([term.k * self.tl.D]), term.quantity), term.W)
            C = part if C is None else C + part
        t = max(term.t for term in c.terms)
        return [self._block(item, c.sense, C, c.rhs, t)]

    def keep_out(self, c: m.KeepOut, positions: np.ndarray, offsets: np.ndarray | None = None) -> Block:
        """Half-spaces n_s . (p_s + o_s) >= radius + max_{y in S} n_s . y at every sample of
        the window.

        ``positions`` (N, 3) is the current plan of the arm at the control samples and
        ``offsets`` (N, 3) the hand point's offset o_s = R_s o from the tool there (None: the
        tool point); S is the kept-out segment (a point for a sphere). Whatever the unit
        normal n_s, the half-space lies outside the sphere or capsule (every point of S is at
        least radius away from it along n_s), so every iterate of the sequential convex steps
        keeps out. Outside, n_s is the unit vector from the nearest point y_s of S to the
        sample x_s = p_s + o_s: the half-space is then the tangent one,
        n_s . (x_s - y_s) >= radius. Inside, the radial normals of a path crossing the
        obstacle flip from one side to the other within a few samples, which no motion can
        follow; each run of samples inside shares one normal instead: the mean of their
        radial normals (the side the path passes on), or, for a path through the middle,
        the normal of the crossing closest to up.
        """
        s = self._window_samples(c.window)
        o = np.zeros((s.size, 3)) if offsets is None else offsets[s]
        xs = positions[s] + o
        d = xs - c.closest(xs)
        dist = np.linalg.norm(d, axis=1)
        n = np.empty_like(d)
        ok = dist > 1e-9
        n[ok] = d[ok] / dist[ok, None]
        n[~ok] = np.array([0.0, 0.0, 1.0])
        _share_normals_inside(n, xs, dist < c.radius)
        ends = np.stack([c.center + c.half, c.center - c.half])  # (2, 3)
        C = per_sample_rows(self._S(c.arm, s, "position"), n)
        b = c.radius + np.max(n @ ends.T, axis=1) - np.einsum("ij,ij->i", n, o)
        return self._block(constraint_item(c), "ge", C, b, s * self.tl.dt)


def _share_normals_inside(n: np.ndarray, xs: np.ndarray, inside: np.ndarray) -> None:
    """One normal per run of consecutive samples inside (in place): see
    :meth:`Compiler.keep_out`."""
    if not inside.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    up = np.array([0.0, 0.0, 1.0])
    for i0, i1 in zip(edges[::2], edges[1::2]):
        mean = n[i0:i1].mean(axis=0)
        norm = float(np.linalg.norm(mean))
        if norm < 0.2:  # through the middle: across the chord, as near to up as can be
            chord = xs[i1 - 1] - xs[i0]
            cn = float(np.linalg.norm(chord))
            mean = up - (up @ chord) * chord / cn**2 if cn > 1e-9 else up
            norm = float(np.linalg.norm(mean))
            if norm < 1e-9:
                mean, norm = np.array([1.0, 0.0, 0.0]), 1.0
        n[i0:i1] = mean / norm


def _orthonormal_complement(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to ``axis`` and to each other."""
    a = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return e1, e2


def separation_rows(comp: Compiler, c: m.Separation, pa: np.ndarray, pb: np.ndarray) -> Block:
    """Tangent half-spaces n_s . (p_a,s - p_b,s) >= distance at every sample of the window.

    n_s is the unit vector from b's tool to a's at the current plan's samples (pa, pb:
    (N, 3)); like keep_out's tangent planes (:meth:`Compiler.keep_out`), each lies inside the
    non-convex set ||p_a - p_b|| >= distance, so every sequential convex step keeps it.
    """
    s = comp._window_samples(c.window)
    d = pa[s] - pb[s]
    dist = np.linalg.norm(d, axis=1)
    n = np.empty_like(d)
    ok = dist > 1e-9
    n[ok] = d[ok] / dist[ok, None]
    n[~ok] = np.array([0.0, 1.0, 0.0])
    Sa = comp._S(c.arm_a, s, "position")
    Sb = comp._S(c.arm_b, s, "position")
    C = per_sample_rows(Sa - Sb, n)
    return comp._block(constraint_item(c), "ge", C, np.full(s.size, c.distance), s * comp.tl.dt)
