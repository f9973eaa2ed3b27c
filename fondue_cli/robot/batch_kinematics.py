"""Forward kinematics of an arm for many configurations at once (numpy, no Python loop over samples).

The joint frames of a serial chain of revolute joints about their local z axes (the
Panda's seven, as Pinocchio builds them from the URDF)::

    R_1 = R°_1 R_z(q_1),              p_1 = p°_1
    R_j = R_{j−1} R°_j R_z(q_j),       p_j = p_{j−1} + R_{j−1} p°_j      (j = 2 … 7)

with ``(R°_j, p°_j)`` joint j's placement in its parent (``model.jointPlacements``; the
arm's base placement is in joint 1's) and ``R°_j R_z(θ)`` = the columns
``(cos θ r₁ + sin θ r₂, −sin θ r₁ + cos θ r₂, r₃)`` of ``R°_j``. Arrays are coordinates-first,
``R[j]`` of shape (3, 3, n) and ``p[j]`` (3, n), so every product runs on rows of n samples
(:mod:`.distance` explains the layout). :class:`Chain` is checked against Pinocchio's
``forwardKinematics`` in the tests.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class Chain:
    """Batched forward kinematics of a Pinocchio model of revolute-z joints in a chain."""

    def __init__(self, model: pin.Model) -> None:
        nj = model.njoints - 1
        for j in range(1, nj + 1):
            if model.joints[j].shortname() != "JointModelRZ" or model.parents[j] != j - 1:
                raise ValueError(f"{model.names[j]}: batched kinematics needs a chain of "
                                 f"revolute-z joints, not {model.joints[j].shortname()}")
        self.nq = nj
        self._R0 = [model.jointPlacements[j].rotation.copy() for j in range(1, nj + 1)]
        self._p0 = [model.jointPlacements[j].translation.copy() for j in range(1, nj + 1)]

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations ``R`` (nq, 3, 3, n) and origins ``p`` (nq, 3, n) of the joint
        frames for the configurations ``q`` (n, nq); ``R[j − 1]``, ``p[j − 1]`` is joint j."""
        q = np.asarray(q, float)
        n = q.shape[0]
        c, s = np.cos(q.T), np.sin(q.T)
        R = np.empty((self.nq, 3, 3, n))
        p = np.empty((self.nq, 3, n))
        for j in range(self.nq):
            A, t = self._R0[j], self._p0[j]
            cols = (A[:, 0, None] * c[j] + A[:, 1, None] * s[j],
                    A[:, 1, None] * c[j] - A[:, 0, None] * s[j],
                    A[:, 2, None])
            if j == 0:
                for k in range(3):
                    R[0, :, k] = cols[k]
                p[0] = t[:, None]
                continue
            Rp = R[j - 1]
            p[j] = p[j - 1] + Rp[:, 0] * t[0] + Rp[:, 1] * t[1] + Rp[:, 2] * t[2]
            for k in range(3):
                M = cols[k]
                R[j, :, k] = Rp[:, 0] * M[0] + Rp[:, 1] * M[1] + Rp[:, 2] * M[2]
        return R, p

