"""What a tracker reads and what it returns, once per control cycle (1 kHz).

Both are *mutable* and preallocated: a backend fills a :class:`RobotState` in place, a
tracker overwrites its own :class:`Command` in place and returns it, so that the control
cycle allocates nothing. Copy the arrays to keep them past the cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Command modes: joint torques (τ, N m) or joint velocities (q̇, rad/s).
TORQUE = 0
VELOCITY = 1
MODE_NAMES = {TORQUE: "torque", VELOCITY: "velocity"}

NQ = 7


def _zeros() -> np.ndarray:
    return np.zeros(NQ)


@dataclass
class RobotState:
    """The measured state of one arm at time ``t``.

    t: s since the backend started. q: (7,) rad, joint positions. dq: (7,) rad/s, joint
    velocities (in PyBullet: the mean velocity over the last step, see
    :class:`fondue_cli.tracking.reference.Discretization`). tau: (7,) N m, the joint torque
    applied during the last step (commanded torque, or what the joint velocity servo used).
    """

    t: float = 0.0
    q: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)
    tau: np.ndarray = field(default_factory=_zeros)


@dataclass
class Command:
    """One cycle's command for one arm: ``mode`` is :data:`TORQUE` or :data:`VELOCITY`.

    tau: (7,) N m, used in torque mode (gravity and Coriolis included: the backend applies
    it as is). dq: (7,) rad/s, used in velocity mode.
    """

    mode: int = TORQUE
    tau: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)

    @property
    def values(self) -> np.ndarray:
        """The array that is sent: ``tau`` in torque mode, ``dq`` in velocity mode."""
        return self.tau if self.mode == TORQUE else self.dq
