"""What the joint planner keeps clear of, from the task: the scene's collision model and each
pair's clearance.

:func:`scene_model` builds the :class:`~fondue_cli.robot.collision.CollisionModel` of a task:
its arms at their bases, every object of ``objects:`` that has a shape, the table under the
bases (its top at the lowest base, as the simulator puts it) and the contacts the task
allows. :class:`SceneClearance` is what :mod:`.joints` asks of it: per configuration the
smallest *margin* ``m = d − c`` over the checked pairs, with d the signed distance and c the
pair's clearance (the task's ``planner.clearance``, or an object's own ``clearance`` for the
pairs with that object), and the linearised margins of the pairs near their clearance.

Between samples: a sample's margin bounds its neighbours' through the speed of the bodies,
``|d(t) − d(t_s)| ≤ v_max |t − t_s|`` with v_max the largest speed of any point of the two
bodies; at 1 kHz and the Panda's speeds (a link point moves at most ~2.5 m/s) the distance
between two samples is at most 1.3 mm below the smaller of theirs (:func:`between_samples`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot.collision import CollisionModel
from fondue_cli.robot.collision_results import Sweep
from fondue_cli.robot.collision_scene import Held, Obstacle, Table
from fondue_cli.robot.model import PandaModel
from fondue_cli.task import model as m

#: The clearance every pair keeps unless the task says otherwise (m).
DEFAULT_CLEARANCE = 0.02
#: The clearance between two links of one arm (m): their capsules may not overlap. They
#: contain the meshes with 1 mm to spare and are loose around the wrist (link5's capsule is
#: up to 5 cm off its mesh), so that at the ready pose link5 and link7 are 7 mm apart and
#: link6 and the hand 16 mm: the default clearance would refuse the arm's own home.
SELF_CLEARANCE = 0.0


def _same_arm(a: str, b: str) -> bool:
    """Whether two body names are links of one arm (``arm 'x' link``)."""
    return a.startswith("arm '") and b.startswith("arm '") and a.split("'")[1] == b.split("'")[1]


def task_clearance(task: m.Task) -> float:
    """The task's ``planner.clearance`` (m), or the default."""
    value = getattr(task, "clearance", None)
    return float(value) if value else DEFAULT_CLEARANCE


def object_clearances(task: m.Task) -> dict[str, float]:
    """The objects' own ``clearance`` (m), where given."""
    return {name: float(o.clearance) for name, o in task.objects.items() if o.clearance is not None}


def task_arms(task: m.Task) -> dict[str, PandaModel]:
    """Each arm's model at its base (nominal: the planner's)."""
    return {name: PandaModel(base=(a.base_position, quat.to_matrix(a.base_orientation)), robot=a.robot)
            for name, a in task.arms.items()}


def table_height(task: m.Task) -> float:
    """The table's top: at the lowest base (the simulator's table, backends/sim.py)."""
    return float(min(a.base_position[2] for a in task.arms.values()))


def scene_model(task: m.Task, arms: Mapping[str, PandaModel] | None = None, *,
                objects: Iterable[Obstacle] | None = None, table: Table | float | None = None,
                held: Iterable[Held] = (), grasps: Iterable[tuple[str, str]] = (),
                allowed: Iterable[tuple[str, str]] = ()) -> CollisionModel:
    """The collision model of ``task`` (module docstring), with the contacts it allows
    (``allow_contact``); a recipe passes its scene's ``objects`` (with their parts), its
    table, what the hands hold, what they grasp and what a step allows besides."""
    if objects is None:
        objects = [o for o in (Obstacle.of(x) for x in task.objects.values()) if o is not None]
    return CollisionModel(arms if arms is not None else task_arms(task), objects,
                          table if table is not None else table_height(task), held, grasps,
                          tuple(task.allowed) + tuple(allowed))


class SceneClearance:
    """A collision model seen by the joint planner: margins ``d − c`` (module docstring).

    Args:
        model: the scene.
        clearance: the default clearance c (m).
        per_object: clearances of the pairs with a given object (its name, m).
        threshold: distances are exact below this margin (m): the sweep's bound.
    """

    def __init__(self, model: CollisionModel, clearance: float = DEFAULT_CLEARANCE,
                 per_object: Mapping[str, float] | None = None, threshold: float = 0.05) -> None:
        self.model = model
        self.clearance = float(clearance)
        self.threshold = float(threshold)
        per = {f"object '{name}'": float(v) for name, v in (per_object or {}).items()}
        per.update({f"held '{name}'": float(v) for name, v in (per_object or {}).items()})
        c = np.full(len(model.pairs), self.clearance)
        for k, pair in enumerate(model.pairs):
            own = [v for body, v in per.items() if pair.a.startswith(body) or pair.b.startswith(body)]
            if own:
                c[k] = max(own)
            elif _same_arm(pair.a, pair.b):
                c[k] = SELF_CLEARANCE
        self.pair_clearance = c
        self._index = {(p.a, p.b): k for k, p in enumerate(model.pairs)}
        self._last: tuple[tuple, Sweep] | None = None

    @property
    def largest(self) -> float:
        return float(self.pair_clearance.max()) if len(self.pair_clearance) else self.clearance

    def sample_distances(self, q: dict[str, np.ndarray]) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """Per configuration (rows of the (N, 7) arrays) the smallest margin (N,) and its pair."""
        sw = self.sweep(q)
        if not len(self.model.pairs):
            n = next(iter(q.values())).shape[0]
            return np.full(n, np.inf), [("", "")] * n
        margins = sw.distances - self.pair_clearance[None, :]
        k = margins.argmin(1)
        mins = margins[np.arange(len(k)), k]
        pairs = [(self.model.pairs[i].a, self.model.pairs[i].b) for i in k]
        return mins, pairs

    def sweep(self, q: dict[str, np.ndarray]):
        """The model's sweep (distances, not margins) at the same threshold; the last one is
        kept, so that the checks of one trajectory share it."""
        key = tuple((name, np.asarray(v).shape, hash(np.ascontiguousarray(v).tobytes()))
                    for name, v in sorted(q.items()))
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        sw = self.model.sweep(q, threshold=self.largest + self.threshold)
        self._last = (key, sw)
        return sw

    def linearise(self, q: dict[str, np.ndarray], threshold: float):
        """Every pair whose margin is under ``threshold`` at one configuration per arm:
        (pair, margin, {arm: ∂d/∂q (7,)})."""
        lin = self.model.jacobians(q, threshold + self.largest)
        out = []
        for r, pair in enumerate(lin.pairs):
            k = int(lin.index[r])
            margin = float(lin.distance[r] - self.pair_clearance[k])
            if margin >= threshold:
                continue
            grads = {arm: lin.of(arm)[r] for arm in lin.arms}
            grads = {arm: g for arm, g in grads.items() if np.any(g != 0.0)}
            out.append(((pair.a, pair.b), margin, grads))
        return out

    def clearance_of(self, pair: tuple[str, str]) -> float:
        k = self._index.get(pair)
        return self.clearance if k is None else float(self.pair_clearance[k])


def between_samples(model: CollisionModel, q: Mapping[str, np.ndarray], dt: float) -> float:
    """The most any checked pair's distance can dip between two samples below the smaller
    of theirs: ``(v_a + v_b) dt / 2`` with v the largest speed of a point of a body's capsule
    — on a rigid body the speed is convex along the segment, so the end points' speeds plus
    ``|ω| r`` bound it — from differences of the samples' kinematics; the two fastest arms'
    fastest bodies make the pair (a fixed object has v = 0)."""
    from fondue_cli.robot.batch import BatchKinematics, log3
    from fondue_cli.robot.capsules import CAPSULES

    speeds = []
    for arm, model_arm in model.arm_models.items():
        qa = np.asarray(q[arm], float)
        if qa.ndim == 1 or len(qa) < 2:
            speeds.append(0.0)
            continue
        kin = BatchKinematics(model_arm)
        X = kin.placements(qa)
        fastest = 0.0
        mm = model_arm.model
        for cap in CAPSULES.values():
            fid = mm.getFrameId(cap.link)
            j, Rf, pf = kin.frame(fid)
            if j == 0:
                continue  # panda_link0: fixed to the base
            R = X.R[:, j - 1]
            turn = np.linalg.norm(log3(R[1:] @ np.swapaxes(R[:-1], 1, 2)), axis=1)  # |ω| dt
            for end in (cap.a, cap.b):
                point = pf + Rf @ np.asarray(end, float)
                world = X.p[:, j - 1] + np.einsum("nij,j->ni", R, point)
                step = np.linalg.norm(np.diff(world, axis=0), axis=1) + turn * cap.radius
                fastest = max(fastest, float(step.max()) / dt)
        speeds.append(fastest)
    speeds.sort(reverse=True)
    pair = speeds[0] + (speeds[1] if len(speeds) > 1 else 0.0)
    return 0.5 * pair * dt
