"""Forward kinematics and Jacobians of many configurations at once (plain numpy).

A joint trajectory checked or refined at every 1 ms sample means thousands of
configurations; one Pinocchio call per configuration costs ~10 µs of Python overhead each.
The Panda is a serial chain of seven revolute joints about their local z axes, so the
placement of joint i in the world is (thesis 2.1.2, H_ee = H_0^1 … H_{n-1}^n)::

    oMi(q) = oMi-1(q) · Mi · Rz(qi),      oM0 = the base placement (in M1),

with Mi the fixed placement of joint i in its parent (Pinocchio's ``jointPlacements``),
and a frame f fixed to joint j is at ``oMj · jMf``. :class:`BatchKinematics` evaluates this
recursion for arrays of configurations (N, 7) as (N, 3, 3) rotation and (N, 3) translation
products, taking every constant from the arm's Pinocchio model so that the two agree to
round-off (``tests/test_joint_plan.py`` compares them at every sample).

The Jacobian of a point x fixed to joint j, world axes (Pinocchio's LOCAL_WORLD_ALIGNED)::

    J_x[:, i] = z_i × (x − o_i)   (linear),   J_ω[:, i] = z_i   (angular),   i ≤ j,

with o_i, z_i the origin and z axis of joint i in the world; columns of joints beyond j
are zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import PandaModel


@dataclass(frozen=True)
class Placements:
    """Joint placements of N configurations: ``R`` (N, n, 3, 3) and ``p`` (N, n, 3), world
    frame, joint i of the arm at index i − 1."""

    R: np.ndarray
    p: np.ndarray


class BatchKinematics:
    """Batched forward kinematics of one arm (see the module docstring).

    Args:
        model: the arm (its base placement and locked fingers are taken as they are).
    """

    def __init__(self, model: PandaModel) -> None:
        m = model.model
        self.model = model
        self.nq = m.nq
        self._Mr = np.array([m.jointPlacements[i].rotation for i in range(1, m.njoints)])
        self._Mp = np.array([m.jointPlacements[i].translation for i in range(1, m.njoints)])
        self._parents = [m.parents[i] for i in range(1, m.njoints)]
        if any(p != i for i, p in enumerate(self._parents)):
            raise ValueError("BatchKinematics needs a serial chain")
        for i in range(1, m.njoints):
            if m.joints[i].shortname() != "JointModelRZ":
                raise ValueError(f"joint {i} is {m.joints[i].shortname()}, not a revolute z joint")
        self.tool = self.frame(model.tool_frame_id)

    def frame(self, frame_id: int) -> tuple[int, np.ndarray, np.ndarray]:
        """(parent joint index 1..n, rotation (3, 3), translation (3,)) of a model frame."""
        f = self.model.model.frames[frame_id]
        return int(f.parentJoint), f.placement.rotation.copy(), f.placement.translation.copy()

    def placements(self, q: np.ndarray) -> Placements:
        """oMi for every joint of every configuration ``q`` (N, 7)."""
        q = np.asarray(q, float)
        N, n = q.shape
        c, s = np.cos(q), np.sin(q)
        R = np.empty((N, n, 3, 3))
        p = np.empty((N, n, 3))
        R_prev = np.broadcast_to(np.eye(3), (N, 3, 3))
        p_prev = np.zeros((N, 3))
        for i in range(n):
            # oMi = oMi-1 · Mi · Rz(qi): p = p_prev + R_prev Mi_p; R = (R_prev Mi_R) Rz(qi),
            # whose columns are (a c + b s, b c − a s, z) for the columns a, b, z of R_prev Mi_R
            # (one (3N, 3) product instead of N small ones)
            RM = (R_prev.reshape(-1, 3) @ self._Mr[i]).reshape(N, 3, 3)
            p[:, i] = p_prev + (R_prev.reshape(-1, 3) @ self._Mp[i]).reshape(N, 3)
            a, b = RM[:, :, 0], RM[:, :, 1]
            ci, si = c[:, i, None], s[:, i, None]
            Ri = R[:, i]
            Ri[:, :, 0] = a * ci + b * si
            Ri[:, :, 1] = b * ci - a * si
            Ri[:, :, 2] = RM[:, :, 2]
            R_prev, p_prev = Ri, p[:, i]
        return Placements(R, p)

    def frame_pose(self, q: np.ndarray, frame: tuple[int, np.ndarray, np.ndarray] | None = None,
                   placements: Placements | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World position (N, 3) and rotation (N, 3, 3) of a frame (default: the tool)."""
        j, Rf, pf = frame if frame is not None else self.tool
        X = placements if placements is not None else self.placements(q)
        Rj, pj = X.R[:, j - 1], X.p[:, j - 1]
        N = Rj.shape[0]
        return pj + (Rj.reshape(-1, 3) @ pf).reshape(N, 3), (Rj.reshape(-1, 3) @ Rf).reshape(N, 3, 3)

    def jacobian(self, q: np.ndarray, points: np.ndarray | None = None, joint: int | None = None,
                 placements: Placements | None = None) -> np.ndarray:
        """(N, 6, 7) Jacobians ``[J_x; J_ω]`` of world points x (N, 3) fixed to ``joint``
        (default: the tool point on the last joint), world axes (module docstring)."""
        X = placements if placements is not None else self.placements(q)
        if points is None:
            points, _ = self.frame_pose(q, placements=X)
            joint = self.tool[0]
        joint = self.nq if joint is None else joint
        N = X.p.shape[0]
        J = np.zeros((N, 6, self.nq))
        z = X.R[:, :joint, :, 2]  # (N, j, 3)
        r = points[:, None, :] - X.p[:, :joint]
        zx, zy, zz = z[..., 0], z[..., 1], z[..., 2]
        rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
        J[:, 0, :joint] = zy * rz - zz * ry
        J[:, 1, :joint] = zz * rx - zx * rz
        J[:, 2, :joint] = zx * ry - zy * rx
        J[:, 3, :joint] = zx
        J[:, 4, :joint] = zy
        J[:, 5, :joint] = zz
        return J


def pose_error(p_target: np.ndarray, R_target: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N, 6) errors ``[p* − p; log(R* Rᵀ)]`` (world axes), the rotation vector by the
    closed-form log of SO(3) (angle θ from the trace, axis from the skew part; the exact
    branch near θ = π)."""
    E = R_target @ np.swapaxes(R, -1, -2)
    out = np.empty(p.shape[:-1] + (6,))
    out[..., :3] = p_target - p
    out[..., 3:] = log3(E)
    return out


def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3): ``θ u`` with
    ``cos θ = (tr R − 1)/2`` and ``[u]× sin θ = (R − Rᵀ)/2``; near θ = π from the
    symmetric part (Pinocchio's ``log3`` per matrix there)."""
    R = np.asarray(R, float)
    flat = R.reshape(-1, 3, 3)
    tr = np.trace(flat, axis1=1, axis2=2)
    cos = np.clip(0.5 * (tr - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    w = np.stack([flat[:, 2, 1] - flat[:, 1, 2], flat[:, 0, 2] - flat[:, 2, 0],
                  flat[:, 1, 0] - flat[:, 0, 1]], axis=1) * 0.5
    s = np.sin(theta)
    out = np.empty_like(w)
    small = theta < 1e-6
    # θ/sin θ = 1 + θ²/6 + ... near 0
    scale = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, s))
    out[:] = w * scale[:, None]
    far = theta > np.pi - 1e-3
    for i in np.flatnonzero(far):
        out[i] = pin.log3(flat[i])
    return out.reshape(R.shape[:-2] + (3,))
