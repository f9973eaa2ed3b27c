"""Orientation LQT/MPC on the manifold S³ (thesis 2.3.3, 3.2.2), as a tracker runs it.

At each cycle the thesis projects the horizon's reference ``ε_{t..t+H}`` into the tangent
space of the current orientation ``ε_t`` (Log for the quaternions, parallel transport Γ for
their derivatives) and solves a double-integrator LQT there (single integrator for velocity
control); the first control, a quaternion acceleration in ``T_{ε_t}S³``, is the angular
acceleration ``ẇ = 2 H(ε) ε̈`` (2.3.3) sent through the operational space dynamics.

Coordinates. The tangent space ``T_εS³`` has the orthonormal-up-to-½ chart
``ω = 2 H(ε) v`` (H of 2.3.3; ``v = ½ H(ε)ᵀ ω`` back): a tangent vector becomes a world-frame
3-vector, ``2 H(ε) Log_ε(y)`` is the rotation vector of ``y ⊗ ε*`` (world axes, |·| the
rotation angle) and ``2 H(ε) ε̇`` the angular velocity. The LQT in the chart is three
independent axes of the integrator of :mod:`.lqr`; its first control is directly ``ẇ``
(the normal part of ε̈ drops out of ``2 H(ε) ε̈``).

Speed. With constant A, B, Q, R and the terminal cost P∞ every stage of the horizon's
Riccati recursion is the same, so the first control is ``ũ₀ + K∞ (μ₀ − x₀) + Σⱼ ℓⱼ cⱼ``
(see :func:`~.lqr.preview_weights`) with the defects ``cⱼ = A μⱼ + B ũⱼ − μⱼ₊₁`` of the
projected reference: what is left of the manifold's curvature and of the plan's own
discretisation over the horizon. The defect term is itself small and depends on the
current orientation only through products of the error φ with the horizon's own rotation,
O(|φ| |w| H dt): :class:`OrientationPreview` evaluates it once per sample in the tangent
space of the planned orientation, before the run (exact on the plan), and the cycle adds
``f_k``. The cycle then only needs the current error ``log(R_plan Rᵀ)`` and the
first-order transport of the reference's velocity and acceleration, a few 3-vector
operations. (The tests compare this with the full per-cycle projection and LQT.)
"""

from __future__ import annotations

import numpy as np

from .lqr import AxisSystem, preview_weights
from .reference import Reference

# ------------------------------------------------------------------ vectorised S³ helpers


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of [w, x, y, z] quaternions, broadcasting over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """ε* = [w, −x, −y, −z]."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotation_vector(q: np.ndarray) -> np.ndarray:
    """The rotation vector (axis × angle, angle in [0, π]) of unit quaternions (…, 4).

    Equals ``2 H(x) Log_x(y)`` for ``q = y ⊗ x*`` with y in x's hemisphere (the short-way Log
    of :func:`fondue_cli.geometry.quaternion.log_orientation`, in the chart).
    """
    s = np.where(q[..., :1] < 0.0, -1.0, 1.0)
    w = s[..., 0] * q[..., 0]
    v = s * q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(n, w)
    scale = np.where(n > 1e-12, angle / np.where(n > 1e-12, n, 1.0), 2.0 / np.maximum(w, 1e-300))
    return v * scale[..., None]


def chart_transport(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """World 3-vector w at y (the tangent vector ½ [0, w] ⊗ y), parallel-transported along
    the S³ geodesic to x and read in x's chart: ``2 H(x) Γ_{y→x}(½ H(y)ᵀ w)`` (…, 3).

    Γ is :func:`fondue_cli.geometry.sphere.transport` (the reflection about the bisector
    s = x + y), vectorised; y is taken in x's hemisphere first.
    """
    y = np.where(np.sum(x * y, axis=-1, keepdims=True) < 0.0, -y, y)
    zero = np.zeros(w.shape[:-1] + (1,))
    v = 0.5 * qmul(np.concatenate([zero, w], axis=-1), y)
    s = x + y
    g = v - (2.0 * np.sum(s * v, axis=-1, keepdims=True) / np.sum(s * s, axis=-1, keepdims=True)) * s
    g = g - np.sum(x * g, axis=-1, keepdims=True) * x
    return 2.0 * qmul(g, qconj(x))[..., 1:]


# ------------------------------------------------------------------ the horizon's projection


def project_horizon(ref: Reference, k: int, x: np.ndarray, horizon: int, order: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's μ_t: samples k … k+H of ``ref`` in the chart of the orientation ``x``.

    Returns ``(mu (H+1, 3·order), u (H+1, 3))``: rotation vectors of ``ε_{k+j} ⊗ x*`` and
    (double integrator) the transported reference velocities; ``u`` the transported
    feedforward (angular acceleration, or the step's mean angular velocity for the single
    integrator). Used before the run (:class:`OrientationPreview`) and by the tests.
    """
    idx = np.minimum(np.arange(k, k + horizon + 1), ref.n + ref.pad - 1)
    return _in_chart(ref, idx, x, order)


def _in_chart(ref: Reference, idx: np.ndarray, x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(μ, u) of the reference samples ``idx`` (…, H+1) in the chart of ``x`` (broadcast to
    them): see :func:`project_horizon`, which this is for one sample and
    :class:`OrientationPreview` for blocks of samples."""
    y = ref.quat[idx]
    xb = np.broadcast_to(x, y.shape)
    phi = rotation_vector(qmul(y, qconj(xb)))
    if order == 2:
        mu = np.concatenate([phi, chart_transport(xb, y, ref.w_ref[idx])], axis=-1)
        u = chart_transport(xb, y, ref.dw_ff[idx])
    else:
        mu = phi
        u = chart_transport(xb, y, ref.w[idx] + 0.5 * ref.dt * ref.dw[idx])
    return mu, u


def defects(system: AxisSystem, mu: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``cⱼ = A μⱼ + B uⱼ − μⱼ₊₁`` per axis (…, H, order, 3) from μ (…, H+1, 3·order)."""
    order = system.order
    m = mu.reshape(mu.shape[:-1] + (order, 3))
    A, B = system.plant()
    B = B[:, 0]
    nxt = np.einsum("ab,...jbc->...jac", A, m[..., :-1, :, :])
    nxt = nxt + B[:, None] * u[..., :-1, None, :]
    return nxt - m[..., 1:, :, :]


class OrientationPreview:
    """The defect term ``f_k = Σⱼ ℓⱼ cⱼ`` (N + pad, 3) of the orientation LQT/MPC.

    Evaluated for every sample k of ``ref`` in the tangent space of the planned orientation
    ``ε_k`` (see the module docstring), vectorised over blocks of samples.
    """

    def __init__(self, ref: Reference, system: AxisSystem, horizon: int, block: int = 2048) -> None:
        self.horizon = int(horizon)
        # (H, order): with an integral state its defect is 0 (see preview_weights)
        self.ell = np.ascontiguousarray(preview_weights(system, self.horizon)[:, 0, :system.order])
        total = ref.n + ref.pad
        f = np.zeros((total, 3))
        order = system.order
        last = total - 1
        for k0 in range(0, total, block):
            ks = np.arange(k0, min(total, k0 + block))
            idx = np.minimum(ks[:, None] + np.arange(self.horizon + 1)[None, :], last)
            mu, u = _in_chart(ref, idx, ref.quat[ks][:, None, :], order)  # idx (b, H+1)
            c = defects(system, mu, u)  # (b, H, order, 3)
            f[ks] = np.einsum("ja,bjac->bc", self.ell, c)
        f.flags.writeable = False
        self.f = f
