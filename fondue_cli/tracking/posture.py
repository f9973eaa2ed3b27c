"""The posture task: pull the arm towards a stable configuration in the nullspace (4.2.4).

The thesis adds ``N (q_stable − q_t)/dt`` to the joint velocity command. 1/dt is a gain of
1000 s⁻¹ (the nullspace would jump to q_stable in one step), so here the same term has a
finite gain, and a damped spring for torque control:

* velocity:      ``q̇₀ = k (q_stable − q)``,                 k = ``bandwidth`` (s⁻¹),
* acceleration:  ``q̈₀ = k² (q_stable − q) − 2 k q̇``,        critically damped,

which :class:`~.priority.Resolver` projects into the nullspace of the tasks.
"""

from __future__ import annotations

import numpy as np


class Posture:
    """Posture term towards ``q_stable`` (7,) rad with gain ``bandwidth`` (rad/s)."""

    def __init__(self, q_stable: np.ndarray, bandwidth: float = 5.0) -> None:
        self.q_stable = np.array(q_stable, float)
        if self.q_stable.shape != (7,):
            raise ValueError("q_stable must have 7 joint angles")
        self.k = float(bandwidth)
        self.out = np.zeros(7)

    def velocity(self, q: np.ndarray) -> np.ndarray:
        """q̇₀ (a preallocated array, overwritten at the next call)."""
        np.subtract(self.q_stable, q, out=self.out)
        self.out *= self.k
        return self.out

    def acceleration(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q̈₀ (a preallocated array, overwritten at the next call)."""
        np.subtract(self.q_stable, q, out=self.out)
        self.out *= self.k * self.k
        self.out -= (2.0 * self.k) * dq
        return self.out
