"""The Franka Panda robot model shared by every stage of fondue.

* :mod:`.panda`: the URDF (``example-robot-data``, Gaz et al. 2019 inertias), READY_Q,
  joint names, Franka's published limits, the tool frame, a PyBullet-loadable URDF copy;
* :mod:`.model`: :class:`PandaModel`, Pinocchio kinematics and dynamics of the 7-DoF arm
  with locked fingers (thesis 2.1.2–2.1.3): FK, J, J̇q̇, M, h, g, Λ, μ, p, weighted J⁺, N;
* :mod:`.reach`: :func:`check_pose`, is a tool pose within the arm's reach;
* :mod:`.capsules`: the capsules that contain each link's URDF collision geometry;
* :mod:`.collision`: :class:`CollisionModel`, signed distances between the arms, the
  objects, a table and held objects, per configuration (coal) and over a trajectory
  (:meth:`CollisionModel.sweep`, :mod:`.collision_sweep`), of the scene of
  :mod:`.collision_scene` (:class:`Table`, :class:`Obstacle`, :class:`Held`) made of the
  convex pieces of :mod:`.collision_shapes`, checking the pairs of :mod:`.collision_pairs`,
  answering with :mod:`.collision_results` (:class:`Pair`, :class:`Closest`,
  :class:`Linearization`, :class:`Sweep`); with :mod:`.distance` (closed-form kernels),
  :mod:`.batch_kinematics` and :mod:`.self_collision` (which self pairs are checked).
* :mod:`.model_error`: ``--model-error``, the controller's inertias perturbed and the
  simulated joints' friction and torque noise.
"""

from .model import (
    DEFAULT_DAMPING,
    DEFAULT_FINGER_POSITION,
    PANDA_LIMITS,
    Damping,
    JointLimits,
    PandaModel,
    nullspace,
    torque_nullspace,
    weighted_pinv,
)
from .panda import JOINT_NAMES, READY_Q, TOOL_FRAME, pybullet_urdf_path, urdf_path
from .reach import Reach, check_pose, reach_radius

# The collision model loads on first use: it costs about 50 ms of imports that the commands
# which never check collisions should not pay.
_LAZY = (
    {name: ".capsules" for name in ("CAPSULES", "Capsule")}
    | {"CollisionModel": ".collision"}
    | {name: ".collision_scene" for name in ("Held", "Obstacle", "Table")}
    | {name: ".collision_results" for name in ("Closest", "Linearization", "Pair", "Sweep")}
)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CAPSULES",
    "Capsule",
    "Closest",
    "CollisionModel",
    "Held",
    "Linearization",
    "Obstacle",
    "Pair",
    "Sweep",
    "Table",
    "DEFAULT_DAMPING",
    "DEFAULT_FINGER_POSITION",
    "Damping",
    "JOINT_NAMES",
    "JointLimits",
    "PANDA_LIMITS",
    "PandaModel",
    "READY_Q",
    "Reach",
    "TOOL_FRAME",
    "check_pose",
    "nullspace",
    "pybullet_urdf_path",
    "reach_radius",
    "torque_nullspace",
    "urdf_path",
    "weighted_pinv",
]
