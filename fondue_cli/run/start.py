"""Plan from where the arms are: a task whose ``start`` is left out starts at the arm's
current pose when run (task format: "start: ... left out (then: the arm's current pose)")."""

from __future__ import annotations

import dataclasses

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.task import model as m


def with_current_starts(task: m.Task, poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> m.Task:
    """``task`` with every arm whose start is None starting at rest at ``poses[name]``
    (position (3,), rotation (3, 3)); other arms unchanged."""
    arms = {}
    for name, arm in task.arms.items():
        if arm.start is None:
            p, R = poses[name]
            start = m.Pose(position=np.asarray(p, float).copy(), orientation=quat.from_matrix(R),
                           velocity=np.zeros(3), angular_velocity=np.zeros(3), mark=arm.mark)
            arm = dataclasses.replace(arm, start=start)
        arms[name] = arm
    return dataclasses.replace(task, arms=arms)
