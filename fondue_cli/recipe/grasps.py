"""Candidate grasps: which of an object's candidate frames a motion reaches for.

A scene's frame may offer ``candidates`` (docs/recipe-format.md): the frame turned about the
object's z axis every ``every_deg`` degrees, and ``extra`` poses (a top grasp). When a move
step's goal is written ``relative_to`` such a frame, the step is materialised once per
candidate (goal, approach axes and via orientations written relative to the frame turn with
it) and every candidate is scored where the arm would be:

* ``q_g``: the goal's inverse kinematics from the arm's joints now (the planner's start), and
  ``q_a``: the approach pose's (``goal + d · axis``) from ``q_g``, when the step has an
  ``approach`` for that arm; a candidate whose goal or approach pose cannot be reached within
  the joint limits, or whose task is refused (its reach check), is out;
* the joint margin ``f = min_j min(q_j − q_min,j, q_max,j − q_j) / (q_max,j − q_min,j)`` over
  both configurations (0 at a limit, 0.5 when every joint is mid-range);
* the clearance margin ``δ = min_k (d_k − c_k)`` over the pairs of the kitchen's collision
  model that involve the arm and are checked in this step (d: distance, c: the pair's
  clearance; pairs the step may touch, e.g. the hand and the object it reaches, excluded).

The margin is ``μ = min(f / 0.5, δ / 0.10 m)`` (1 = every joint mid-range and 10 cm beyond
the clearance). Candidates are planned in decreasing ``μ`` (margins within 0.02 of each other
count as equal and the larger ``f / 0.5 + δ / 0.10 m`` goes first); the first whose whole-arm plan is
feasible is the grasp — the planner then does not depend on an inverse-kinematics branch that
the recipe's author happened to write.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Diagnostics
from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.reach import solve_ik
from fondue_cli.task import model as m

#: Scales of the margin μ: a joint margin of 0.5 (mid-range) and a clearance margin of 10 cm
#: count as 1.
JOINT_SCALE = 0.5
CLEARANCE_SCALE = 0.10  # m
#: An arm whose tool is within this of a frame's chosen pose is at that grasp (it backs away
#: from it, or grasps again where it let go): the choice stays.
AT_FRAME_M = 0.02
#: The most candidates planned (best margins first) before a step is refused.
MAX_PLANNED = 3

Pose = tuple[np.ndarray, np.ndarray]  # (position (3,), [w, x, y, z]) in the object frame


@dataclass(frozen=True)
class Candidate:
    """One candidate frame of a reach, scored (module docstring)."""

    frame: str  # object.frame
    index: int  # 0 = the frame as written
    pose: Pose  # in the object frame
    turn_deg: float | None  # its turn about the object's z axis from the frame as written
    ok: bool
    margin: float  # μ; -inf when not ok
    joint_margin: float  # f
    clearance_margin: float  # δ (m)
    reason: str  # why not, when not ok; the closest pair when ok


def turn_of(nominal: Pose, pose: Pose) -> float | None:
    """The turn (degrees) about the object's z axis that takes the frame as written to
    ``pose``, or None when ``pose`` is not such a turn (an ``extra`` pose)."""
    dq = quat.multiply(pose[1], quat.conjugate(nominal[1]))
    w, x, y, z = (float(v) for v in dq)
    if abs(x) > 1e-9 or abs(y) > 1e-9:
        return None
    return float(np.degrees(2.0 * np.arctan2(z, w)))


def joint_margin(model: PandaModel, q: np.ndarray) -> float:
    """``f = min_j min(q_j − q_min,j, q_max,j − q_j) / (q_max,j − q_min,j)``."""
    return float(np.min(model.limits.margin(q)))


def score(frame: str, index: int, pose: Pose, nominal: Pose, arm: str, task: m.Task | None,
          diags: Diagnostics, models: Mapping[str, PandaModel], q_now: Mapping[str, np.ndarray],
          scene) -> Candidate:
    """The margin μ of one candidate (module docstring); ``task`` is the step materialised
    with it (None when refused, ``diags`` saying why), ``scene`` its
    :class:`~fondue_cli.planning.clearance.SceneClearance`."""
    turn = turn_of(nominal, pose)
    if task is None:
        why = diags.items[0].message if diags.items else "refused"
        return Candidate(frame, index, pose, turn, False, -np.inf, np.nan, np.nan, why)
    model = models[arm]
    goal = task.arms[arm].goal
    R = quat.to_matrix(goal.orientation) if goal.orientation is not None else None
    q_g, pe, re, ok = solve_ik(model, goal.position, R, seed=np.asarray(q_now[arm], float))
    if not ok:
        return Candidate(frame, index, pose, turn, False, -np.inf, np.nan, np.nan,
                         f"the goal is out of reach from the arm's joints now ({pe * 1e3:.1f} mm, "
                         f"{np.degrees(re):.1f} degrees off)")
    configs = [q_g]
    for c in task.constraints:
        if isinstance(c, m.Approach) and c.arm == arm and c.distance > 0:
            q_a, pe, re, ok = solve_ik(model, goal.position + c.distance * c.axis, R, seed=q_g)
            if not ok:
                return Candidate(frame, index, pose, turn, False, -np.inf, np.nan, np.nan,
                                 f"the approach pose {c.distance * 100:.0f} cm before the goal is out of reach")
            configs.append(q_a)
    f = min(joint_margin(model, q) for q in configs)
    delta = np.inf
    mine = [k for k, p in enumerate(scene.model.pairs)
            if (_moves_with(p.a, arm) or _moves_with(p.b, arm)) and np.isfinite(scene.pair_clearance[k])]
    closest = ""
    if mine:
        for q in configs:
            d = scene.model.distances({**q_now, arm: q})
            margins = d[mine] - scene.pair_clearance[mine]
            k = int(np.argmin(margins))
            if margins[k] < delta:
                delta = float(margins[k])
                pair = scene.model.pairs[mine[k]]
                closest = f"{pair.a} – {pair.b}"
    mu = min(f / JOINT_SCALE, delta / CLEARANCE_SCALE)
    return Candidate(frame, index, pose, turn, True, float(mu), f, float(delta), closest)


def _moves_with(body: str, arm: str) -> bool:
    """Whether a body of the collision model moves with the arm: one of its links
    (``arm 'right' panda_link4``) or an object it holds (``held 'x' (arm 'right')``)."""
    return body.startswith(f"arm '{arm}' ") or (body.startswith("held ") and body.endswith(f"(arm '{arm}')"))


#: Margins μ closer than this count as equal: the sum of both margins then decides.
TIE = 0.02


def rank_key(c: Candidate) -> tuple[float, float, int]:
    """Larger μ first, in steps of :data:`TIE`; then the larger ``f / 0.5 + δ / 0.10 m``; then
    the order written."""
    both = c.joint_margin / JOINT_SCALE + min(c.clearance_margin, 1.0) / CLEARANCE_SCALE
    return (-float(np.floor(c.margin / TIE)), -both, c.index)


def ranked(cands: list[Candidate]) -> list[Candidate]:
    """Reachable candidates, the largest margin first (:func:`rank_key`)."""
    return sorted((c for c in cands if c.ok), key=rank_key)


def describe(c: Candidate) -> str:
    """``wine_bottle.grasp turned -30°`` / ``wine_bottle.grasp as written`` / ``extra pose 2``."""
    if c.index == 0:
        return f"{c.frame} as written"
    if c.turn_deg is not None:
        return f"{c.frame} turned {c.turn_deg:+.0f} degrees"
    return f"{c.frame} candidate {c.index}"
