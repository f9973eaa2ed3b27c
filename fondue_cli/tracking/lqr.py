"""LQT gains for the trackers: one axis of a single or double integrator (thesis 2.2.2).

Every tracker runs its LQT per axis (x, y, z of the position; the three axes of the
orientation's tangent space): the axes are independent integrators with the same A, B, Q,
R, so one scalar-axis gain serves all three. The cost is ``Σ eₜᵀ Q eₜ + δuₜᵀ R δuₜ`` with
the tracking error ``e = x − μ`` and ``δu = u − ũ`` the control beyond the plan's own
(the feedforward ũ): the plan is exact, so it needs no control beyond ũ and the tracker
never trades accuracy for effort (penalising the whole u, as the thesis's LQT does, biases
the tracking towards smaller accelerations).

Weights: ``Q = diag(1, 0)`` (position only, like the thesis's Q with ones for the
positions) and ``R = 1/ω⁴`` for the double integrator, ``Q = 1``, ``R = 1/ω²`` for the
single integrator, ω the closed-loop bandwidth (rad/s): in continuous time this gives
``K = [ω², √2 ω]`` (a Butterworth loop, damping 0.707) and ``K = ω``.

Integral action (``integral`` = ω_I > 0). With an imperfect model a constant disturbance
d (a gravity or friction error) leaves the proportional loop a steady error d/k_p. The
axis is then augmented with the leaky integral of its position error, in error
coordinates ``ε = x − μ``::

    z⁺ = ρ z + dt ε₁,   ρ = 1 − dt/T_leak,        ξ = [ε; z],   ξ⁺ = Ā ξ + B̄ δu
    Ā = [[A, 0], [dt e₁ᵀ, ρ]],   B̄ = [B; 0],      Q̄ = diag(Q, ω_I²)

and the same DP LQT gives ``K̄ = [K_ε, k_i]`` (the proportional and derivative gains
change with it): ``δu = K_ε (μ − x) + k_i s`` with ``s = −z`` the integral of μ₁ − x₁.
ω_I² weights the integral against the error's weight 1: up to ω_I ≈ ω/2 the integral's
closed-loop pole is ≈ ω_I (24 rad/s for the default ω_I = 25 rad/s, ω = 50 rad/s, where
the semi-implicit double integrator's gains become k_p = 4008 s⁻², k_v = 87 s⁻¹,
k_i = 57720 s⁻³). The leak (T_leak = 2 s) and a clamp of the integral's contribution (the
trackers: at most what the proportional term gives at the task's error bound) keep it
from winding up when the error cannot be reduced (saturation, a push, a stop).

The DP recursion of 2.2.2 with constant A, B, Q, R converges backwards to the stationary
cost-to-go P∞ (the discrete algebraic Riccati equation): :func:`stationary_gain` returns
that limit, computed by the doubling algorithm (a few steps instead of thousands; the tests
check it against :func:`fondue_cli.lqt.riccati.riccati_gains` over a long horizon).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AxisSystem:
    """One axis: ``x⁺ = A x + B u`` (A (n, n), B (n, 1)), cost weights Q (n, n), R (1, 1).

    ``integral``: the last state is the leaky integral of the position error (see the
    module docstring); ``order`` counts the integrator's own states (1 or 2).
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    integral: bool = False

    @property
    def order(self) -> int:
        return self.A.shape[0] - int(self.integral)

    def plant(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of the integrator alone, without the integral state."""
        n = self.order
        return self.A[:n, :n], self.B[:n]


#: Time constant (s) of the integral state's leak.
LEAK_TIME = 2.0


def axis_system(order: int, dt: float, bandwidth: float, semi_implicit: bool = False,
                integral: float = 0.0, leak_time: float = LEAK_TIME) -> AxisSystem:
    """The per-axis integrator of ``order`` 1 or 2 for step ``dt`` and its LQT weights.

    Double integrator, exact zero-order hold: ``A = [[1, dt], [0, 1]]``, ``B = [dt²/2, dt]``
    (thesis 2.2.5). ``semi_implicit``: ``B = [dt², dt]``, the step of a simulator that
    integrates ``v⁺ = v + a dt, p⁺ = p + v⁺ dt`` (PyBullet), with the velocity state the
    mean velocity over the previous step (see :class:`~fondue_cli.backends.base.Discretization`).
    Single integrator: ``A = 1``, ``B = dt``. ``integral`` = ω_I > 0 appends the leaky
    integral state of the module docstring (weight ω_I², leak ``leak_time``).
    """
    if order == 1:
        A, B, Q, R = np.eye(1), np.full((1, 1), dt), np.eye(1), np.full((1, 1), bandwidth**-2.0)
    elif order == 2:
        A = np.array([[1.0, dt], [0.0, 1.0]])
        B = np.array([[dt * dt if semi_implicit else 0.5 * dt * dt], [dt]])
        Q, R = np.diag([1.0, 0.0]), np.full((1, 1), bandwidth**-4.0)
    else:
        raise ValueError(f"integrator order must be 1 or 2, not {order}")
    if integral <= 0.0:
        return AxisSystem(A, B, Q, R)
    n = order + 1
    Aa = np.zeros((n, n))
    Aa[:order, :order] = A
    Aa[order, 0] = dt
    Aa[order, order] = 1.0 - dt / leak_time
    Ba = np.zeros((n, 1))
    Ba[:order] = B
    Qa = np.zeros((n, n))
    Qa[:order, :order] = Q
    Qa[order, order] = integral * integral
    return AxisSystem(Aa, Ba, Qa, R, integral=True)


def dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, iterations: int = 60) -> np.ndarray:
    """P∞ = lim of the Riccati recursion ``P ← Q + Aᵀ P A − Aᵀ P B (Bᵀ P B + R)⁻¹ Bᵀ P A``.

    Structured doubling algorithm (Chu, Fan, Lin 2005): with ``G₀ = B R⁻¹ Bᵀ``, ``H₀ = Q``::

        W = (I + G H)⁻¹,  A ← A W A,  G ← G + A W G Aᵀ,  H ← H + Aᵀ H W A

    doubles the horizon at each step (H after k steps = P of a 2^k-step recursion from 0).
    Broadcasts over leading axes of R (and of A, B, Q): one call tabulates many weights.
    """
    R = np.asarray(R, float)
    lead = np.broadcast_shapes(A.shape[:-2], B.shape[:-2], Q.shape[:-2], R.shape[:-2])
    n = A.shape[-1]
    Ak = np.broadcast_to(A, lead + (n, n)).copy()
    Bb = np.broadcast_to(B, lead + B.shape[-2:])
    Gk = Bb @ np.linalg.solve(np.broadcast_to(R, lead + R.shape[-2:]), np.swapaxes(Bb, -1, -2))
    Hk = np.broadcast_to(Q, lead + (n, n)).copy()
    eye = np.eye(n)
    for _ in range(iterations):
        W = np.linalg.inv(eye + Gk @ Hk)
        AW = Ak @ W
        H_new = Hk + np.swapaxes(Ak, -1, -2) @ (Hk @ W) @ Ak
        Gk = Gk + AW @ Gk @ np.swapaxes(Ak, -1, -2)
        Ak = AW @ Ak
        done = np.allclose(H_new, Hk, rtol=1e-14, atol=0.0)
        Hk = 0.5 * (H_new + np.swapaxes(H_new, -1, -2))
        if done:
            break
    return Hk


def feedback_gain(A: np.ndarray, B: np.ndarray, R: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``K = (Bᵀ P B + R)⁻¹ Bᵀ P A`` (thesis 2.2.2, with P the next step's cost-to-go)."""
    BtP = np.swapaxes(B, -1, -2) @ P
    return np.linalg.solve(BtP @ B + R, BtP @ A)


def stationary_gain(system: AxisSystem) -> tuple[np.ndarray, np.ndarray]:
    """``(K∞ (1, n), P∞ (n, n))``: the converged DP gain of one axis, ``δu = K∞ (μ − x)``
    (with an integral state: ``δu = K∞ [μ − x; s]``, s the integral of μ₁ − x₁)."""
    P = dare(system.A, system.B, system.Q, system.R)
    return feedback_gain(system.A, system.B, system.R, P), P


def preview_weights(system: AxisSystem, horizon: int) -> np.ndarray:
    """ℓⱼ (horizon, 1, n): the first control's response to the horizon's defects.

    For the horizon's LQT with terminal cost P∞ every stage has P = P∞, G = (BᵀP∞B + R)⁻¹
    and the closed loop F = A − B K∞, and the recursion of 2.2.2 for d gives
    ``f₀ = Σⱼ ℓⱼ cⱼ`` with ``ℓⱼ = −G Bᵀ (Fᵀ)ʲ P∞``, j = 0 … H−1, where the defects
    ``cⱼ = A μⱼ + B ũⱼ − μⱼ₊₁`` measure how far the reference in the horizon is from a
    trajectory of the model (zero for an exact plan in a flat space). With an integral
    state the defects are ``[cⱼ; 0]`` (the integral's reference is 0 and its own
    dynamics are exact), so only ℓⱼ's first ``order`` columns matter.
    """
    K, P = stationary_gain(system)
    A, B, R = system.A, system.B, system.R
    G = np.linalg.inv(B.T @ P @ B + R)
    Ft = (A - B @ K).T
    out = np.empty((horizon, 1, A.shape[0]))
    M = P.copy()
    for j in range(horizon):
        out[j] = -G @ B.T @ M
        M = Ft @ M
    return out
