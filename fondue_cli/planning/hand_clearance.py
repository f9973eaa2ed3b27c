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
* **any other pair** (a forearm, the other arm): the distance linearised at the sample,
  ``d + Σ_arm ∂d/∂q_arm J⁺_arm,p δp_arm ≥ c`` with J⁺_p the first three columns of J⁺ (the
  joints' least motion for a hand translation at fixed orientation), where the pair is
  near the surface (deeper, the witness normals are not a direction to leave by).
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
#: Samples of a run (margin under ACTIVE) get rows, and EXTEND samples on either side.
ACTIVE = 0.005
EXTEND = 60
STRIDE = 5
#: Linearised rows only where the pair is at most this deep (m).
DEEPEST = 0.01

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
    """Rows for every pair closer than its clearance in the joint plan ``q`` (arm → (N, 7)),
    the hands at ``positions`` (N, 3) and ``rotations`` (N, 3, 3) (module docstring)."""
    model = scene.model
    sw = scene.sweep(q)
    if not len(model.pairs):
        return []
    margins = sw.distances - scene.pair_clearance[None, :]
    N = margins.shape[0]
    out: list[HandRow] = []
    for k in np.flatnonzero(margins.min(0) < 0.0):
        pair = model.pairs[k]
        names = (pair.a, pair.b)
        item = clearance_item(task, names)
        c = float(scene.pair_clearance[k])
        near = np.flatnonzero(margins[:, k] < ACTIVE)
        for run in np.split(near, np.flatnonzero(np.diff(near) > 1) + 1):
            if not len(run) or margins[run, k].min() >= 0.0:
                continue
            lo, hi = max(0, int(run[0]) - EXTEND), min(N - 1, int(run[-1]) + EXTEND)
            samples = np.unique(np.append(np.arange(lo, hi + 1, STRIDE), hi))
            rigid = _hand_and_obstacle(model, names)
            if rigid is not None:
                arm, body, obstacle = rigid
                u = _run_normal(scene, q, run, names, body, positions[arm])
                out += _support_rows(item, model, arm, body, obstacle, u, c, samples, positions[arm],
                                     rotations[arm])
            else:
                out += _linear_rows(item, scene, q, names, samples, positions)
    return out


def _hand_and_obstacle(model, names: tuple[str, str]) -> tuple[str, str, str] | None:
    """(arm, hand body, obstacle) when one body is fixed to an arm's last joint and the
    other to the world; else None."""
    kinds = []
    for name in names:
        pieces = model.pieces(name)
        arms = {p.arm for p in pieces}
        joints = {p.joint for p in pieces}
        kinds.append((arms, joints))
    for i in (0, 1):
        (arms_a, joints_a), (arms_b, joints_b) = kinds[i], kinds[1 - i]
        if len(arms_a) == 1 and None not in arms_a and joints_a == {7} and arms_b == {None}:
            return next(iter(arms_a)), names[i], names[1 - i]
    return None


def _run_normal(scene: SceneClearance, q: dict[str, np.ndarray], run: np.ndarray, names: tuple[str, str],
                body: str, tool: np.ndarray) -> np.ndarray:
    """One direction (unit, from the obstacle to the hand's body) for a run of samples."""
    idx = np.unique(np.concatenate([run[:: max(1, len(run) // 8)], run[[0, -1]]]))
    normals = []
    for s in idx:
        lin = scene.model.jacobians({a: v[s] for a, v in q.items()}, threshold=np.inf)
        for r, p in enumerate(lin.pairs):
            if (p.a, p.b) == names:
                n = lin.normals[r]  # from a to b
                normals.append(-n if p.a == body else n)
    u = np.mean(normals, axis=0) if normals else np.zeros(3)
    norm = float(np.linalg.norm(u))
    if norm >= 0.3:
        return u / norm
    chord = tool[run[-1]] - tool[run[0]]  # through the middle: across the path, nearest up
    cn = float(np.linalg.norm(chord))
    u = _UP - (_UP @ chord) * chord / cn**2 if cn > 1e-9 else _UP.copy()
    norm = float(np.linalg.norm(u))
    return u / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def _support_rows(item: Item, model, arm: str, body: str, obstacle: str, u: np.ndarray, c: float,
                  samples: np.ndarray, p: np.ndarray, R: np.ndarray) -> list[HandRow]:
    """``u · p_s ≥ c + margin + h_O(u) + max_i h_{B_i}(−R_sᵀ u)`` at the samples."""
    tool = model.tool_placement(arm)  # in joint 7
    Rt, pt = tool.rotation.T, -tool.rotation.T @ tool.translation  # joint 7 in the tool frame
    hand = [dataclasses.replace(x, R=Rt @ x.R, p=Rt @ x.p + pt) for x in model.pieces(body)]
    h_obstacle = max(float(x.support(u)) for x in model.pieces(obstacle))
    v = -np.einsum("nji,j->ni", R[samples], u)  # −R_sᵀ u
    h_body = np.max([x.support(v) for x in hand], axis=0)
    return [HandRow(item, int(s), ((arm, u.copy()),), c + ROW_MARGIN + h_obstacle + float(hb))
            for s, hb in zip(samples, h_body)]


def _linear_rows(item: Item, scene: SceneClearance, q: dict[str, np.ndarray], names: tuple[str, str],
                 samples: np.ndarray, positions: dict[str, np.ndarray]) -> list[HandRow]:
    """The pair's margin linearised in the hands' positions at the samples (module doc)."""
    out = []
    models = scene.model.arm_models
    for s in samples:
        qs = {a: v[s] for a, v in q.items()}
        for pair, margin, grads in scene.linearise(qs, ROW_MARGIN):
            if pair != names or margin < -DEEPEST:
                continue
            terms, rhs = [], ROW_MARGIN - margin
            for arm, g in grads.items():
                J = models[arm].tool_jacobian(qs[arm])
                gp = g @ (J.T @ np.linalg.inv(J @ J.T))[:, :3]
                if np.linalg.norm(gp) < 1e-9:
                    continue
                terms.append((arm, gp))
                rhs += float(gp @ positions[arm][s])
            if terms:
                out.append(HandRow(item, int(s), tuple(terms), rhs))
    return out


def hand_rotations(arms) -> dict[str, np.ndarray]:
    """R_s (N, 3, 3) of each arm's planned tool orientation at the samples."""
    return {name: quat.to_matrix(ap.samples.orientation) for name, ap in arms.items()}
