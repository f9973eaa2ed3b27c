"""Rows that move the hands' path where the joints alone cannot keep a pair clear.

The joint stage (:mod:`.joints`) moves the elbows, not the hands. When it reports pairs
closer than their clearance, the hands' QP gets rows on the hands' positions at the
samples around each such run, of one of two kinds:

* **a body fixed to the hand against a fixed obstacle** (the hand, the fingers, link7, a
  held object against an object or the table): with the orientation planned, the body at
  sample s is its shape in the tool frame moved to (p_s, R_s), and for a direction u the
  half-space ::

      u · p_s ≥ c + h_O(u) + max_i h_{B_i}(−R_sᵀ u)

  (h the support functions: h_O of the obstacle's shapes in the world, h_{B_i} of the
  body's shapes in the tool frame, :class:`~fondue_cli.robot.collision.Piece`) holds
  exactly when a plane with normal u separates the body from the obstacle by c — so any
  path meeting the rows keeps that clearance there, whatever u (the keep_out construction
  of :meth:`fondue_cli.planning.constraints.Compiler.keep_out`, for any convex shapes). u is
  shared over a run: the mean of the witness normals (obstacle to body) over it, or, for a
  path through the middle (normals that cancel), the direction across the path closest to
  up — one normal per run, as keep_out's, so that the path passes on one side;
* **two bodies fixed to two hands** (the hands of two arms, what they hold): the same with
  both positions, ``u · (p_a,s − p_b,s) ≥ c + h_{A}(−R_a,sᵀ u) + h_{B}(R_b,sᵀ u)``
  (separation of the two arms' tools, for their real shapes);
* **any other pair** (a forearm, an elbow): no row — moving the hand would move such a
  link only through the joints, to first order, and a linearised row pulls the path far
  off where the link is deep in the obstacle. The elbow's self-motion is what clears them;
  when it cannot, the plan is refused naming the two bodies, the time and the nearest target.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.clearance import SceneClearance
from fondue_cli.planning.constraints import HandRow, Item
from fondue_cli.robot.collision import Piece
from fondue_cli.task import model as m

#: A row asks for this much more than the clearance (m).
ROW_MARGIN = 0.003
#: Every sample of a run (margin under ACTIVE) gets a row, and EXTEND samples on either side.
ACTIVE = 0.005
EXTEND = 60

_UP = np.array([0.0, 0.0, 1.0])


def clearance_item(task: m.Task, pair: tuple[str, str]) -> Item:
    """The item of an automatic clearance: named for the two bodies, at the line of the
    object (``objects:``) when one is an object of the task."""
    mark = None
    for body in pair:
        if body.startswith("object '"):
            obj = task.objects.get(body[len("object '"):].split("'")[0])
            if obj is not None:
                mark = obj.mark
    return Item(("clearance", pair), f"the clearance between {pair[0]} and {pair[1]} (automatic)", mark)


def clearance_rows(task: m.Task, scene: SceneClearance, q: dict[str, np.ndarray],
                   positions: dict[str, np.ndarray], rotations: dict[str, np.ndarray]) -> list[HandRow]:
    """Rows for every pair of carried bodies closer than its clearance along the hands' path
    (``q``: joints (N, 7) per arm that put the hands at ``positions`` (N, 3) and ``rotations``
    (N, 3, 3); any such joints give the same distances for those pairs). Pairs between the
    same hand and obstacle (or the same two hands) share one normal over each run of close
    samples, so that their rows agree on the side to pass on (module docstring)."""
    model = scene.model
    if not len(model.pairs):
        return []
    sw = scene.sweep(q)
    margins = sw.distances - scene.pair_clearance[None, :]
    N = margins.shape[0]
    D = task.D
    groups: dict[tuple, list[tuple[int, tuple]]] = {}
    for k in np.flatnonzero(margins.min(0) < 0.0):
        pair = model.pairs[k]
        rigid = _rigid_pair(model, (pair.a, pair.b))
        if rigid is None:
            continue  # a link the hand does not carry: the elbow's to clear, or refused
        (arm_a, _), (arm_b, body_b) = rigid
        key = (arm_a, arm_b) if arm_b is not None else (arm_a, body_b)
        if arm_b is not None and arm_b < arm_a:  # one orientation per pair of arms
            key, rigid = (arm_b, arm_a), (rigid[1], rigid[0])
        groups.setdefault(key, []).append((int(k), rigid))
    out: list[HandRow] = []
    for members in groups.values():
        close = np.zeros(N, bool)
        for k, _ in members:
            close |= margins[:, k] < ACTIVE
        near = np.flatnonzero(close)
        for run in np.split(near, np.flatnonzero(np.diff(near) > 1) + 1):
            if not len(run) or min(margins[run, k].min() for k, _ in members) >= 0.0:
                continue
            lo, hi = max(0, int(run[0]) - EXTEND), min(N - 1, int(run[-1]) + EXTEND)
            samples = np.arange(lo, hi + 1)
            u = _run_normal(scene, q, run, members, positions)
            # the members' rows share their left-hand side u · (p_a − p_b): the largest
            # right-hand side per sample is the one row that holds them all
            rhs = np.array([_support_rhs(model, rigid, u, float(scene.pair_clearance[k]), samples, rotations)
                            for k, rigid in members])
            worst = int(np.argmax(rhs.max(1)))  # the member that asks most: the item named
            k, rigid = members[worst]
            item = clearance_item(task, (model.pairs[k].a, model.pairs[k].b))
            (arm_a, _), (arm_b, _) = rigid
            terms = ((arm_a, u.copy()),) if arm_b is None else ((arm_a, u.copy()), (arm_b, -u))
            out += _at_knots(item, terms, samples, rhs.max(0), D)
    return out


def _at_knots(item: Item, terms, samples: np.ndarray, rhs: np.ndarray, D: int) -> list[HandRow]:
    """One row per knot of the samples, its right-hand side the largest of the samples
    within half a knot interval. Rows at every sample would be ~D-fold redundant (the
    samples of an interval are combinations of a few knot variables), which the interior
    point method does not take well; between knots the position is a parabola that bows
    at most a h²/8 off its chord (0.05 mm at 1 m/s², h = 20 ms), inside ROW_MARGIN, and the
    joint stage's check at every sample finds any that slips through."""
    knots = np.unique(np.clip(np.round(samples / D).astype(int) * D, samples[0] - samples[0] % D, None))
    out = []
    for s in knots:
        near = np.abs(samples - s) <= D // 2 + 1
        if near.any():
            out.append(HandRow(item, int(s), terms, float(rhs[near].max())))
    return out


def _carrier(model, name: str) -> str | None:
    """The arm whose last joint carries every shape of the body (None: fixed in the world;
    "" : anything else)."""
    pieces = model.pieces(name)
    arms = {p.arm for p in pieces}
    if arms == {None}:
        return None
    if len(arms) == 1 and {p.joint for p in pieces} == {7}:
        return next(iter(arms))
    return ""


def _rigid_pair(model, names: tuple[str, str]) -> tuple[tuple[str | None, str], tuple[str | None, str]] | None:
    """((carrier, body), (carrier, body)) when each body is carried by a hand or fixed in the
    world (and not both fixed), the first one carried; else None."""
    carriers = [_carrier(model, n) for n in names]
    if "" in carriers or carriers == [None, None]:
        return None
    first = 0 if carriers[0] is not None else 1
    return (carriers[first], names[first]), (carriers[1 - first], names[1 - first])


def _run_normal(scene: SceneClearance, q: dict[str, np.ndarray], run: np.ndarray, members,
                positions: dict[str, np.ndarray]) -> np.ndarray:
    """One direction (unit, from each pair's second body to its first, the carried one) for
    a run of samples: the mean witness normal of the members, or, when they cancel (a path
    through the middle), across the relative path, nearest up."""
    idx = np.unique(np.concatenate([run[:: max(1, len(run) // 8)], run[[0, -1]]]))
    wanted = {(scene.model.pairs[k].a, scene.model.pairs[k].b): rigid for k, rigid in members}
    normals = []
    for s in idx:
        lin = scene.model.jacobians({a: v[s] for a, v in q.items()}, threshold=ACTIVE + scene.largest)
        for r, p in enumerate(lin.pairs):
            rigid = wanted.get((p.a, p.b))
            if rigid is not None:
                n = lin.normals[r]  # from a to b
                normals.append(-n if p.a == rigid[0][1] else n)
    u = np.mean(normals, axis=0) if normals else np.zeros(3)
    norm = float(np.linalg.norm(u))
    if norm >= 0.3:
        return u / norm
    (arm_a, _), (arm_b, _) = members[0][1]
    rel = positions[arm_a] - (positions[arm_b] if arm_b is not None else 0.0)
    chord = rel[run[-1]] - rel[run[0]]  # through the middle: across the path, nearest up
    cn = float(np.linalg.norm(chord))
    u = _UP - (_UP @ chord) * chord / cn**2 if cn > 1e-9 else _UP.copy()
    norm = float(np.linalg.norm(u))
    return u / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def _tool_pieces(model, arm: str, body: str) -> list[Piece]:
    """A carried body's shapes in its arm's tool frame."""
    tool = model.tool_placement(arm)  # in joint 7
    Rt, pt = tool.rotation.T, -tool.rotation.T @ tool.translation  # joint 7 in the tool frame
    return [dataclasses.replace(x, R=Rt @ x.R, p=Rt @ x.p + pt) for x in model.pieces(body)]


def _support_rhs(model, rigid, u: np.ndarray, c: float, samples: np.ndarray,
                 rotations: dict[str, np.ndarray]) -> np.ndarray:
    """The right-hand sides of a plane of normal u keeping c between the bodies (module
    docstring), per sample::

        u · p_a,s − u · p_b,s ≥ c + margin + max_i h_{A_i}(−R_a,sᵀ u) + max_j h_{B_j}(R_b,sᵀ u)

    with b's term constant (h_B(u) in the world) when b is fixed (p_b = 0)."""
    (arm_a, body_a), (arm_b, body_b) = rigid
    A = _tool_pieces(model, arm_a, body_a)
    h_a = np.max([x.support(-np.einsum("nji,j->ni", rotations[arm_a][samples], u)) for x in A], axis=0)
    if arm_b is None:
        h_b = np.full(len(samples), max(float(x.support(u)) for x in model.pieces(body_b)))
    else:
        B = _tool_pieces(model, arm_b, body_b)
        h_b = np.max([x.support(np.einsum("nji,j->ni", rotations[arm_b][samples], u)) for x in B], axis=0)
    return c + ROW_MARGIN + h_a + h_b


def hand_rotations(arms) -> dict[str, np.ndarray]:
    """R_s (N, 3, 3) of each arm's planned tool orientation at the samples."""
    return {name: quat.to_matrix(ap.samples.orientation) for name, ap in arms.items()}
