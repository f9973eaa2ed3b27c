r"""Jacobians of the rotation exponential (the tangent spaces of S^3 in world coordinates).

A tangent vector of S^3 at q is u = 1/2 [0, phi] (x) q with phi a world-frame rotation
vector (thesis 2.3.2-2.3.3: u = 1/2 H(q)^T phi), so orientation planning can work with
phi in R^3. Composing small rotations is then linear to first order through the Jacobians
of Exp (Barfoot, *State estimation for robotics*, 7.1.3)::

    Log(Exp(d) Exp(r)) = r + J_l(r)^{-1} d + O(|d|^2)
    Log(Exp(r) Exp(d)) = r + J_r(r)^{-1} d + O(|d|^2),     J_r(r) = J_l(-r)

with, for theta = |r| and [r]x the cross-product matrix,

    J_l(r)^{-1} = I - 1/2 [r]x + (1/theta^2 - (1 + cos theta) / (2 theta sin theta)) [r]x^2.
"""

from __future__ import annotations

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x for v (..., 3): the matrices with [v]x w = v x w."""
    v = np.asarray(v, float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def left_jacobian_inv(r: np.ndarray) -> np.ndarray:
    """J_l(r)^{-1} for rotation vectors r (..., 3) -> (..., 3, 3); series below 1e-4 rad."""
    r = np.asarray(r, float)
    th = np.linalg.norm(r, axis=-1)[..., None, None]
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    coef = np.where(small, 1.0 / 12.0 + th * th / 720.0,
                    1.0 / (ths * ths) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    K = skew(r)
    return np.eye(3) - 0.5 * K + coef * (K @ K)


def right_jacobian_inv(r: np.ndarray) -> np.ndarray:
    """J_r(r)^{-1} = J_l(-r)^{-1}."""
    return left_jacobian_inv(-np.asarray(r, float))
