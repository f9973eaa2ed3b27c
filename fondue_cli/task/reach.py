"""What the robot model says about a task: the home pose, and whether poses are in reach.

Both use the one Panda model of :mod:`fondue_cli.robot` (Pinocchio), placed at the arm's
base, so `fondue validate` rejects exactly what the arm could not do.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from fondue_cli.errors import Diagnostics
from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.panda import READY_Q
from fondue_cli.robot.reach import check_pose
from fondue_cli.task import model as m


@lru_cache(maxsize=16)
def _model(base_p: tuple[float, ...], base_q: tuple[float, ...], robot: str):
    return PandaModel(base=(np.array(base_p), quat.to_matrix(np.array(base_q))), robot=robot)


def arm_model(base_position: np.ndarray, base_orientation: np.ndarray, robot: str = "panda"):
    """The (cached) model of ``robot`` (panda or fr3: its joint limits) placed at this base."""
    return _model(tuple(map(float, base_position)), tuple(map(float, base_orientation)), robot)


def home_pose(base_position: np.ndarray, base_orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool pose (position, [w,x,y,z]) of the ready configuration, in the world frame."""
    p, R = arm_model(base_position, base_orientation).tool_pose(READY_Q)
    return p, quat.from_matrix(R)


def check_reach(arms: dict[str, m.Arm], constraints: list[m.Constraint], diags: Diagnostics) -> None:
    """Report start, goal and point constraints that the arm cannot reach."""
    for arm in arms.values():
        model = arm_model(arm.base_position, arm.base_orientation, arm.robot)
        for label, pose in (("start", arm.start), ("goal", arm.goal)):
            if pose is None or pose.kind == "home":
                continue
            R = quat.to_matrix(pose.orientation) if pose.orientation is not None else None
            reach = check_pose(model, pose.position, R)
            if not reach.ok:
                diags.error(f"arm '{arm.name}' cannot reach its {label} pose: {reach.reason}",
                            pose.mark, "move the pose closer to the arm's base, or the base closer")
        for c in constraints:
            point = None
            if isinstance(c, m.Via) and c.arm == arm.name and c.position is not None \
                    and c.sense == "eq" and c.axes == (0, 1, 2):
                point = c.position
            elif isinstance(c, m.Approach) and c.arm == arm.name:
                point = arm.goal.position + c.distance * c.axis
            if point is None:
                continue
            reach = check_pose(model, point, None)
            if not reach.ok:
                diags.error(f"{c.describe()}: arm '{arm.name}' cannot reach "
                            f"[{point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}]: {reach.reason}",
                            c.mark, "move the point within the arm's reach")
