"""What a recipe's motion keeps clear of: the kitchen as it is when the step starts.

The whole-arm planner (:mod:`fondue_cli.planning.clearance`) checks the arms against a
collision model. For a recipe step it is the kitchen now: every object with a shape where
the world has it (with its parts: the pot's handle), the table, what each hand holds attached
to that hand, both arms. The pairs that may touch, besides the model's own exclusions:

* **the object a step reaches for**: a motion whose goal is a frame of an object
  (``relative_to: wine_bottle.grasp``) may bring that arm's hand and fingers to the object;
* **what the step allows**: its ``allow_contact`` (the spatula in the pot while stirring);
* **what already touches, or must**: a held object and what it stands on where the step
  starts (a bottle lifted off the table, the pot off its burner) or ends (put down on its
  place) are not checked in that step; any other pair closer than its clearance where the
  step starts (fingers just opened around what they let go) keeps, for that step, the
  distance it has there minus :data:`SETTLE` instead of the clearance — it may not come
  closer, and everything else keeps the clearance. At the end, only the pairs whose distance
  the goal pose alone fixes (what the hand carries against what stands still) are known
  before planning; they are measured at the goal's inverse kinematics from where the arm is.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.backends.base import RobotState
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.clearance import SceneClearance, object_clearances, task_clearance
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.robot.collision import CollisionModel
from fondue_cli.robot.collision_scene import Held, Obstacle
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.reach import solve_ik
from fondue_cli.task import model as m
from fondue_cli.task.scene import Scene

#: How much closer than where it touches a touching pair may come within the step (m).
SETTLE = 3e-3


def reached_objects(task: m.Task, body) -> list[tuple[str, str]]:
    """(arm, object) for every arm whose goal is written relative to a frame of an object
    (``goal: {relative_to: OBJECT.FRAME, ...}`` in the step's YAML ``body``)."""
    out = []
    arms = body.get("arms") if body is not None else None
    for arm in task.arms:
        node = arms.get(arm) if arms is not None and hasattr(arms, "get") else None
        goal = node.get("goal") if node is not None and hasattr(node, "get") else None
        rel = goal.get("relative_to") if goal is not None and hasattr(goal, "get") else None
        name = getattr(rel, "value", None)
        if isinstance(name, str) and "." in name:
            out.append((arm, name.split(".")[0]))
    return out


def kitchen_model(world: RecipeWorld, models: dict[str, PandaModel], task: m.Task,
                  reached: list[tuple[str, str]], scene: Scene | None = None,
                  poses: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> CollisionModel:
    """The collision model of the kitchen now (module docstring), the objects' shapes from
    ``scene`` and their poses from ``poses`` (the recipe's knowledge; default the world's)."""
    scene = scene or world.scene
    poses = world.poses if poses is None else poses
    held_names = {h.name for h in world.held.values()}
    objects = []
    for name, spec in scene.objects.items():
        if spec.shape is None or name in held_names:
            continue
        p, q = poses.get(name, (spec.position, spec.orientation))
        objects.append(Obstacle(name, np.asarray(p, float), np.asarray(q, float), spec.shape, tuple(spec.parts)))
    held = []
    for i, h in world.held.items():
        spec = scene.objects[h.name]
        if spec.shape is None:
            continue
        held.append(Held(world.arm_names[i], h.name, spec.shape, np.asarray(h.p, float),
                         quat.from_matrix(np.asarray(h.R, float)), tuple(spec.parts)))
    allowed = list(task.allowed) + [(f"{arm}:hand", obj) for arm, obj in reached]
    allowed = [(a, b) for a, b in allowed if _known(a, objects, held, models) and _known(b, objects, held, models)]
    return CollisionModel(models, objects, float(min(p[2] for p, _ in scene.bases.values())), held, (), allowed)


def _known(name: str, objects, held, models) -> bool:
    """Whether a contact's name is in this model (a held object has left the fixed ones)."""
    base = name.split(":")[0]
    return base in models or base == "table" or any(o.name == base for o in objects) or \
        any(h.name == base for h in held)


def kitchen_clearance(world: RecipeWorld, models: dict[str, PandaModel], task: m.Task, body,
                      q_now: dict[str, np.ndarray], scene: Scene | None = None,
                      poses: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> SceneClearance:
    """The step's :class:`SceneClearance`, its touching pairs relaxed (module docstring);
    ``scene`` and ``poses`` as :func:`kitchen_model`'s."""
    model = kitchen_model(world, models, task, reached_objects(task, body), scene, poses)
    scene = SceneClearance(model, task_clearance(task), object_clearances(task))
    if not len(model.pairs):
        return scene
    touching = model.distances(q_now)
    q_goal = dict(q_now)
    for name, arm in task.arms.items():
        R = quat.to_matrix(arm.goal.orientation) if arm.goal.orientation is not None else None
        if R is None:
            _, R = models[name].tool_pose(q_now[name])
        q, pe, re, ok = solve_ik(models[name], arm.goal.position, R, seed=q_now[name])
        if ok:
            q_goal[name] = q
    at_goal = model.distances(q_goal)
    carried = [_fixed_by_poses(model, p.a, p.b) for p in model.pairs]
    for k, pair in enumerate(model.pairs):
        c = scene.pair_clearance[k]
        d = touching[k]
        if carried[k]:
            d = min(d, at_goal[k])
        if d < c:
            held = pair.a.startswith("held ") or pair.b.startswith("held ")
            # a held object taken off (or put down on) what it stands on: they part (or meet)
            # by the step's own motion, which the check cannot tell from a collision
            scene.pair_clearance[k] = -np.inf if held else min(c, d - SETTLE)
    return scene


def _fixed_by_poses(model: CollisionModel, a: str, b: str) -> bool:
    """Whether the pair's distance depends on the hands' poses only (bodies on the last
    joint or fixed in the world)."""
    for name in (a, b):
        if any(p.arm is not None and p.joint != 7 for p in model.pieces(name)):
            return False
    return True


def arm_joints(world: RecipeWorld) -> dict[str, np.ndarray]:
    """Every arm's joint positions now."""
    st = RobotState()
    out = {}
    for i, name in enumerate(world.arm_names):
        world.read(i, st)
        out[name] = st.q.copy()
    return out
