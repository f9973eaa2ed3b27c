"""Rows that move the hands' path where the joints alone cannot keep a pair clear.

The joint stage (:mod:`.joints`) moves the elbows, not the hands, and what the last joints
carry — link6, link7, the hand, the fingers and what they hold — hardly moves with the
elbow: for a pair of those against a fixed obstacle or against the other arm's, only the
hands' path can make room. So before the joint SQP, the roll-out's joints (any joints that
put the hands on their path) are checked for such pairs, and every run of samples where one
is closer than its clearance gives the hands' QP a row per knot: for a direction u ::

    u · p_a,s − u · p_b,s ≥ c + h_{A(s)}(−u) + h_{B(s)}(u) + u · (p⁰_a,s − p⁰_b,s)

with h the support functions (:class:`~fondue_cli.robot.collision_shapes.Piece`) of the bodies
where the current joints put them, p⁰ the hands' current positions, and b's terms a
constant (p_b = 0) for a fixed obstacle. Moving the hand by δp at fixed orientation moves
the bodies it carries by δp, so a path meeting the row keeps the two bodies apart by c
across a plane of normal u — exactly for the bodies on joint 7, to within the last
joint's turn for link6 — for any convex shapes (keep_out's tangent planes,
:meth:`fondue_cli.planning.constraints.Compiler.keep_out`, generalised). u is shared over a
run and over every pair of the same two carriers (a hand and an object, or the two hands):
the mean of their witness normals, or for a path through the middle (normals that cancel)
the direction across the relative path closest to up — one side to pass on. Their rows
share the left-hand side, so one row per knot carries the largest right-hand side.

Any other pair (a forearm, an elbow) gets no row: the hand moves such a link only through
the joints, and a linearised row pulls the path far off where the link is deep in the
obstacle. The elbow's self-motion clears those; when it cannot, the plan is refused naming
the two bodies, the time and the nearest target.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.clearance import SceneClearance
from fondue_cli.planning.constraints import HandRow, Item
from fondue_cli.robot.batch import BatchKinematics
from fondue_cli.task import model as m

#: The joints whose bodies the hand carries: joint 7 carries link7, the hand, the fingers and
#: what they hold rigidly — the elbow cannot change their distances, so they are checked on
#: the roll-out before the joint SQP. Joint 6's link6 also moves with the hand but for the
#: last joint's turn, which the self-motion changes: its pairs go to the joint SQP first,
#: and to the hands' path (``joints=WITH_LINK6``) only when the elbow could not clear them.
CARRIED = frozenset({7})
WITH_LINK6 = frozenset({6, 7})

#: A row where the pair is clear already asks for no more than now, less this (m): not
#: tight against a goal or via that pins the same position.
SLACK = 1e-5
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
                   positions: dict[str, np.ndarray], rotations: dict[str, np.ndarray],
                   joints: frozenset[int] = CARRIED) -> list[HandRow]:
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
    frames = {arm: BatchKinematics(mdl).placements(q[arm]) for arm, mdl in model.arm_models.items()}
    groups: dict[tuple, list[tuple[int, tuple]]] = {}
    for k in np.flatnonzero(margins.min(0) < 0.0):
        pair = model.pairs[k]
        rigid = _rigid_pair(model, (pair.a, pair.b), joints)
        if rigid is None:
            continue  # a link the hand does not carry: the elbow's to clear, or refused
        (arm_a, _), (arm_b, body_b) = rigid
        key = (arm_a, arm_b) if arm_b is not None else (arm_a, body_b)
        if arm_b is not None and arm_a is not None and arm_b < arm_a:  # one orientation per pair of arms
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
            rhs = np.array([_support_rhs(model, rigid, u, float(scene.pair_clearance[k]), samples, frames,
                                         positions) for k, rigid in members])
            worst = int(np.argmax(rhs.max(1)))  # the member that asks most: the item named
            k, rigid = members[worst]
            item = clearance_item(task, (model.pairs[k].a, model.pairs[k].b))
            (arm_a, _), (arm_b, _) = rigid
            terms = ((arm_a, u.copy()),) if arm_b is None else ((arm_a, u.copy()), (arm_b, -u))
            top = rhs.max(0)
            # where the pairs are clear already (around the run, and the fixed start or goal
            # when the run reaches them): no worse along u than now, rather than the margin
            now = positions[arm_a][samples] @ u - (positions[arm_b][samples] @ u if arm_b is not None else 0.0)
            clear = np.min([margins[samples, k] for k, _ in members], axis=0) >= 0.0
            clear |= samples == 0  # the start is where the arms are: a row there cannot ask more
            top[clear] = np.minimum(top[clear], now[clear] - SLACK)
            out += _at_knots(item, terms, samples, top, D)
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
        if s == 0:
            near = samples == 0  # the start is where the arms are: its own row only
        if near.any():
            out.append(HandRow(item, int(s), terms, float(rhs[near].max())))
    return out


def _carrier(model, name: str, joints: frozenset[int] = CARRIED) -> str | None:
    """The arm whose last joints carry every shape of the body (None: fixed in the world;
    "": anything else)."""
    pieces = model.pieces(name)
    arms = {p.arm for p in pieces}
    if arms == {None}:
        return None
    if len(arms) == 1 and {p.joint for p in pieces} <= joints:
        return next(iter(arms))
    return ""


def _rigid_pair(model, names: tuple[str, str], joints: frozenset[int] = CARRIED
                ) -> tuple[tuple[str | None, str], tuple[str | None, str]] | None:
    """((carrier, body), (carrier, body)) when each body is carried by a hand or fixed in the
    world (and not both fixed), the first one carried; else None."""
    carriers = [_carrier(model, n, joints) for n in names]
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


def _world_support(model, arm: str | None, body: str, v: np.ndarray, frames) -> np.ndarray:
    """``max_{x ∈ body(s)} v_s · x`` per sample: the body where the joint plan puts it
    (``frames``: per arm the joint placements of the samples) or fixed; v (n, 3) or (3,)."""
    out: np.ndarray | None = None
    for x in model.pieces(body):
        if x.arm is None:
            h = x.support(v)
        else:
            X = frames[x.arm]
            Rj, pj = X.R[:, x.joint - 1], X.p[:, x.joint - 1]  # (n, 3, 3), (n, 3)
            # the piece in the world is the joint's frame times the piece's pose in it:
            # support_world(v) = v · p_j + support_joint(R_jᵀ v)
            vw = np.broadcast_to(v, pj.shape)
            h = np.einsum("ni,ni->n", vw, pj) + x.support(np.einsum("nji,nj->ni", Rj, vw))
        out = h if out is None else np.maximum(out, h)
    assert out is not None, f"{body} has no pieces"
    return out


def _support_rhs(model, rigid, u: np.ndarray, c: float, samples: np.ndarray, frames, positions) -> np.ndarray:
    """The right-hand sides of a plane of normal u keeping c between the bodies (module
    docstring), per sample, with the bodies where the current joints put them::

        u · p_a,s − u · p_b,s ≥ c + margin + h_{A(s)}(−u) + h_{B(s)}(u) + u · (p⁰_a,s − p⁰_b,s)

    (p⁰ the current hand positions; b fixed: p_b = 0 and h_B constant): moving the hand by
    δp moves the bodies it carries by δp, so that the plane then separates them by c."""
    (arm_a, body_a), (arm_b, body_b) = rigid
    sub = {arm: _Frames(f.R[samples], f.p[samples]) for arm, f in frames.items()}
    h_a = _world_support(model, arm_a, body_a, -u, sub)
    h_b = _world_support(model, arm_b, body_b, u, sub)
    rhs = c + ROW_MARGIN + h_a + h_b + positions[arm_a][samples] @ u
    if arm_b is not None:
        rhs = rhs - positions[arm_b][samples] @ u
    return rhs


@dataclasses.dataclass(frozen=True)
class _Frames:
    R: np.ndarray
    p: np.ndarray


def hand_rotations(arms) -> dict[str, np.ndarray]:
    """R_s (N, 3, 3) of each arm's planned tool orientation at the samples."""
    return {name: quat.to_matrix(ap.samples.orientation) for name, ap in arms.items()}
