"""Are a recipe's goals within the arms' reach in a perturbed kitchen? Decided before the rollout.

The recipe's motions are built as `fondue validate` builds them — each arm where the motions
before leave it, the objects where the perturbed scene places them
(:func:`fondue_cli.task.recipe.validate_motions`) — and every goal as the recipe writes it
(its position, and its orientation where the recipe gives one: a frame of an object such as
``wine_bottle.grasp``) and every approach and via point goes through the planner's own reach
check (:func:`fondue_cli.task.reach.check_reach`, i.e. :func:`fondue_cli.robot.reach.check_pose`:
the reach sphere, then inverse kinematics within the joint limits). A draw with such a pose out
of reach is *unreachable*: the kitchen asks what no Panda standing there could do, which says
nothing about the recipe, so it is reported apart from the recipe's failures and not rolled out.

What is not checked here is what follows from the recipe's own choices: the starts (where the
motions before leave an arm), the orientation a goal without one keeps from its start, a
``goal: here``, and a goal at a frame with candidate grasps (the run chooses among them where
the arm is, :mod:`fondue_cli.recipe.grasps`; the frame as written may be out of reach when a
turned one is not). A pose of those out of reach is the recipe's failure, found by the rollout.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Diagnostics
from fondue_cli.task import recipe as rc
from fondue_cli.task.reach import check_reach
from fondue_cli.task.scene import Scene


@dataclass(frozen=True)
class OutOfReach:
    """The first motion of the recipe with a pose out of reach, and why."""

    path: str  # the step's place in the recipe ("0", "24.1")
    step: str  # its name
    reason: str  # the reach check's words


def _steps(steps, out: dict[str, rc.Step]) -> dict[str, rc.Step]:
    for s in steps:
        out[s.path] = s
        if isinstance(s, rc.RepeatStep):
            _steps(s.steps, out)
    return out


def out_of_reach(recipe: rc.Recipe, scene: Scene) -> OutOfReach | None:
    """None when every pose of every motion of ``recipe`` is reachable in ``scene``."""
    variant = dataclasses.replace(recipe, scene=scene)
    previews = rc.validate_motions(variant, Diagnostics(recipe.file), check_reach=False)
    steps = _steps(recipe.steps, {})
    for path, task in previews:
        step = steps.get(path)
        chosen = {arm for arm, frame in rc.goal_frames(step.body).items() if rc.candidates_of(variant, frame)} \
            if isinstance(step, rc.MoveStep) else set()
        diags = Diagnostics(recipe.file)
        arms = {name: dataclasses.replace(arm, start=None) for name, arm in task.arms.items()
                if not _holds(arm) and name not in chosen}
        check_reach(arms, list(task.constraints), diags)
        if diags:
            return OutOfReach(path, step.name if step is not None else path, diags.items[0].message)
    return None


def _holds(arm) -> bool:
    """Whether the motion keeps the arm where it starts (``goal: here``)."""
    s, g = arm.start, arm.goal
    return s is not None and g.orientation is not None and s.orientation is not None and \
        np.array_equal(s.position, g.position) and np.array_equal(s.orientation, g.orientation)
