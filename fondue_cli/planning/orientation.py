"""Orientation of the plan (thesis 3.1.2).

Position planning comes first; until orientation planning on S^3 lands, a task whose arm
keeps its orientation (goal orientation left out, or equal to the start's) is planned with
that constant orientation and zero angular velocity, and a task that needs a rotation — a
goal orientation that differs from the start or an ``orientation_via`` — fails with a
clear "not supported yet" instead of being silently ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.samples import Timeline
from fondue_cli.task import model as m

SAME_ORIENTATION_RAD = 1e-9


@dataclass(frozen=True)
class ArmOrientation:
    """Orientation at the knots: q (K, 4) [w, x, y, z] and world angular velocity (K, 3)."""

    q: np.ndarray
    w: np.ndarray

    @property
    def knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q (K, 4), angular velocity (K, 3), angular acceleration (K, 3)."""
        return self.q, self.w, np.zeros_like(self.w)

    def samples(self, tl: Timeline) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the control rate: constant orientation, zero angular velocity and acceleration."""
        return np.tile(self.q[0], (tl.N, 1)), np.zeros((tl.N, 3)), np.zeros((tl.N, 3))


def plan_orientation(task: m.Task, arm: m.Arm) -> ArmOrientation:
    """The orientation plan of ``arm`` (constant), or FondueError if it must rotate."""
    start = arm.planned_start
    q0 = start.orientation
    problems = []
    goal = arm.goal
    if goal.orientation is not None:
        angle = quat.angle_between(q0, goal.orientation)
        if angle > SAME_ORIENTATION_RAD:
            problems.append(Diagnostic(
                f"arm '{arm.name}' must turn by {np.degrees(angle):.1f} degrees between start and "
                "goal: orientation planning is not supported yet",
                goal.orientation_mark or goal.mark,
                "leave the goal orientation out (or equal to the start's) to plan positions now",
                task.file))
    for c in task.constraints:
        if isinstance(c, m.OrientationVia) and c.arm == arm.name:
            problems.append(Diagnostic(
                f"{c.describe()}: orientation_via is not supported yet", c.mark,
                "remove it to plan positions now", task.file))
    if problems:
        raise FondueError(problems, exit_code=2)
    q = np.tile(q0, (task.K, 1))
    return ArmOrientation(q, np.zeros((task.K, 3)))

