"""Build the tracker a task asks for: ``make_tracker("osc", model, reference, tracking)``."""

from __future__ import annotations

from typing import Any

import numpy as np

from fondue_cli.robot.model import PandaModel
from fondue_cli.task.model import CONTROLLERS, Tracking

from .base import TaskTracker
from .ik import IKTracker
from .mpc import MPCTracker
from .osc import OSCTracker
from .reference import Reference

TRACKERS: dict[str, type[TaskTracker]] = {"ik": IKTracker, "osc": OSCTracker, "mpc": MPCTracker}
if tuple(TRACKERS) != CONTROLLERS:  # the names a task may give are the trackers there are
    raise RuntimeError(f"tracking.factory.TRACKERS {tuple(TRACKERS)} != task.model.CONTROLLERS {CONTROLLERS}")


def make_tracker(controller: str, model: PandaModel, reference: Reference, tracking: Tracking,
                 q_start: np.ndarray | None = None,
                 joints: tuple[np.ndarray, np.ndarray] | None = None) -> TaskTracker:
    """The tracker ``controller`` (ik | osc | mpc) for one arm, with the task's settings.

    ``q_start`` is the arm's configuration at the plan's start: the posture task pulls
    towards it unless the task sets ``tracking.posture``. ``joints``: the plan's joint
    trajectory (q, q̇) (N, 7) at the reference's samples: the posture then follows it
    (:meth:`~.posture.Posture.follow`), so that the arm moves like the plan, elbow included.
    """
    if controller not in TRACKERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, not {controller!r}")
    posture = tracking.posture if tracking.posture is not None else q_start
    kw: dict[str, Any] = dict(priority=tracking.priority, bandwidth=tracking.bandwidth, horizon=tracking.horizon,
              posture=posture, integral=tracking.integral,
              max_position_error=tracking.max_position_error,
              max_orientation_error=tracking.max_orientation_error)
    if controller == "mpc":
        kw["q_start"] = q_start
    tracker = TRACKERS[controller](model, reference, **kw)
    if joints is not None and tracking.posture is None:
        tracker.posture.follow(*joints)
    return tracker
