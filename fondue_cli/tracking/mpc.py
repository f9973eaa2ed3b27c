"""``mpc``: the thesis's position LQT/MPC in torques (3.2.1 case 2), at 1 kHz.

Each cycle linearises the task-space dynamics at the measured (q, q̇) and solves the
H-step LQT with those constant matrices; the first control is applied (2.2.4). With the
gravity and Coriolis torques compensated (τ = τ_u + h, as the thesis assumes), the tool's
linear acceleration is ``ẍ = J̇_T q̇ + J_T M⁻¹ τ_u``, so over the horizon::

    x_{i+1} = A x_i + B τ_i + b,   A = [[I, dt I], [0, I]],   B = [[dt²/2 J_T M⁻¹], [dt J_T M⁻¹]]

with the drift ``b = [dt²/2; dt] J̇_T q̇`` (the thesis folds it into A as J̇J⁺ẋ, which assumes
no nullspace velocity — false once orientation and posture move the nullspace — and which
would make A depend on the state), and the cost ``Σ (x − μ)ᵀQ(x − μ) + δτᵀ R δτ``,
``R = r I₇``, δτ the torque beyond the plan's feedforward.

Why it is cheap. Only ``v = J_T M⁻¹ τ`` moves the position, and for a given v the cheapest
torque is ``τ = X (XᵀX)⁻¹ v`` (X = M⁻¹J_Tᵀ), costing ``vᵀ Λ_R v`` with
``Λ_R = r (J_T M⁻² J_Tᵀ)⁻¹``. With ``Λ_R = V diag(λ) Vᵀ`` and the position rotated into V's
axes the H-step problem splits into three scalar-axis double integrators with control
weights λⱼ (Q = diag(1, 0) ⊗ I is rotation invariant). The H-step Riccati recursion of one
axis depends on nothing but λ: :class:`HorizonGains` runs it once, before the run, for a
grid of λ (vectorised over the grid), and the cycle interpolates its first gain
``K₀(λⱼ)`` — one 3×3 eigendecomposition and a table look-up instead of H stages of a
6-state, 7-input recursion (≈ 25 µs each in numpy). The plan is exact, so the horizon's
defects vanish and the first control is ``v₀ = ūₖ − J̇_Tq̇ + V diag(K₀(λ)) Vᵀ (μ₀ − x₀)``
(with integral action each axis carries its integral state too, :mod:`.lqr`, and
K₀ = [k_p, k_v, k_i] acts on [μ₀ − x₀; s]);
its torque is then merged with the orientation and posture tasks as in ``osc``
(:mod:`.priority`: the position torque is fixed, the rest goes to its nullspace).

Terminal cost: ``terminal="dare"`` (default) ends the horizon with the infinite-horizon
cost-to-go P∞(λ) of the axis, which keeps the receding-horizon loop stable for every H;
``terminal="q"`` is the thesis's P_H = Q, whose first gain is much weaker for short
horizons (its H = 5 hardly corrects anything).

Torque weight: r is chosen so that at the start configuration the largest λⱼ is 1/ω⁴,
the weight of ``osc``: the weakest axis has the task's bandwidth, the others are stiffer.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dsyev as _syev

from .lqr import axis_system, dare
from .osc import OSCTracker


class HorizonGains:
    """First gains K₀(λ) = [k_p, k_v] (with ``integral`` > 0: [k_p, k_v, k_i], the augmented
    axis of :func:`~.lqr.axis_system`) of the H-step LQT of one axis, tabulated in ln λ.

    Args:
        dt, semi_implicit: the axis integrator (:func:`~.lqr.axis_system`).
        horizon: H (control steps).
        lam_nominal: centre of the table; it spans ``span`` decades either side.
        terminal: ``"dare"`` (P_H = P∞(λ)) or ``"q"`` (P_H = Q, the thesis).
    """

    def __init__(self, dt: float, semi_implicit: bool, horizon: int, lam_nominal: float,
                 terminal: str = "dare", span: float = 6.0, step: float = 0.005,
                 integral: float = 0.0) -> None:
        if horizon < 1:
            raise ValueError("the horizon must be at least 1 step")
        if terminal not in ("dare", "q"):
            raise ValueError("terminal must be 'dare' or 'q'")
        sysm = axis_system(2, dt, 1.0, semi_implicit, integral)
        A, B, Q = sysm.A, sysm.B, sysm.Q
        self.lo = float(np.log(lam_nominal) - span * np.log(10.0))
        self.step = float(step)
        n = int(np.ceil(2 * span * np.log(10.0) / step)) + 1
        lam = np.exp(self.lo + step * np.arange(n))
        R = lam[:, None, None]
        ns = A.shape[0]
        P = dare(A, B, Q, R) if terminal == "dare" else np.broadcast_to(Q, (n, ns, ns)).copy()
        At, Bt = A.T, B.T
        # P_{i} from P_{i+1}, i = H-1 … 1; then K₀ = (BᵀP₁B + R)⁻¹ BᵀP₁A
        for _ in range(horizon - 1):
            BtP = Bt @ P
            S = BtP @ B + R
            P = Q + At @ P @ A - np.swapaxes(BtP @ A, -1, -2) @ ((BtP @ A) / S)
            P = 0.5 * (P + np.swapaxes(P, -1, -2))
        BtP = Bt @ P
        K = (BtP @ A) / (BtP @ B + R)  # (n, 1, 2), with an integral state (n, 1, 3)
        self.table = np.ascontiguousarray(K[:, 0, :])
        self.n = n
        self.lam = lam
        # the same table as Python floats: three look-ups per cycle cost less in plain
        # Python than in numpy's dispatch (13 µs → 5 µs measured)
        self._rows = [tuple(row) for row in self.table.tolist()]
        self._inv_step = 1.0 / self.step
        self._x_max = self.n - 1.000001

    def gains(self, lam: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out (3, 2)`` (with an integral state (3, 3)) = K₀ at the three λ (linear in
        ln λ, clamped to the table)."""
        out[:] = self.gains_list(lam.tolist())
        return out

    def gains_list(self, lam: list[float]) -> list[list[float]]:
        """:meth:`gains` on and to Python lists (the control cycle's form)."""
        rows, lo, inv, x_max = self._rows, self.lo, self._inv_step, self._x_max
        K = []
        for lam_j in lam:
            x = (math.log(lam_j) - lo) * inv if lam_j > 0.0 else 0.0
            x = 0.0 if x < 0.0 else x_max if x > x_max else x
            i = int(x)
            f = x - i
            a, b = rows[i], rows[i + 1]
            K.append([aa + f * (bb - aa) for aa, bb in zip(a, b)])
        return K


class MPCTracker(OSCTracker):
    """Torque control: position LQT/MPC in torques (H steps) + manifold orientation MPC."""

    name = "mpc"

    def __init__(self, model, reference, *, terminal: str = "dare", q_start=None, **kw) -> None:
        super().__init__(model, reference, **kw)
        q0 = np.asarray(q_start if q_start is not None else self.posture.q_stable, float)
        s = self._axis_inertias(q0)
        lam_nominal = self.bandwidth**-4.0
        # r such that the weakest axis at q0 (largest λ = r / s) has the bandwidth ω
        self.r = lam_nominal * float(np.min(s))
        self.terminal = terminal
        self.gains = HorizonGains(self.dt, self.disc.semi_implicit, self.horizon, lam_nominal, terminal,
                                  integral=self.integral)
        self._S = np.zeros((3, 3))
        self.lam = np.ones(3)

    def _axis_inertias(self, q: np.ndarray) -> np.ndarray:
        """Eigenvalues of ``J_T M⁻² J_Tᵀ`` at q (the λ of the axes are r over them)."""
        m = self.model
        m.update(q, np.zeros(7))
        X = m.mass_matrix_inverse() @ m.jacobian()[:3].T
        return np.linalg.eigvalsh(X.T @ X)

    def _gains(self, k: int, e: np.ndarray, ev: np.ndarray, out: np.ndarray) -> None:
        """Orientation rows as in ``osc``; position rows from the H-step LQT in torques:
        ``v₀ = ū − J̇q̇ + V diag(K₀(λ)) Vᵀ [μ₀ − x₀; s_T]``, i.e. ẍ* = v₀ + J̇q̇."""
        self.resolver.prepare(self.model)  # X = M⁻¹Jᵀ, shared with the torque resolution
        XT = self.resolver.X[:, :3]
        np.matmul(XT.T, XT, out=self._S)
        s, V, _ = _syev(self._S)
        # the rest on 3 axes in plain Python floats (numpy's per-call cost exceeds 3×3 work):
        # λⱼ = r / sⱼ, K₀(λⱼ) from the table, then v = Σⱼ Vⱼ (K₀(λⱼ) · [Vⱼᵀe, Vⱼᵀev, Vⱼᵀs])
        r = self.r
        lam = [r / sj if sj > 1e-300 else r * 1e300 for sj in s.tolist()]
        K = self.gains.gains_list(lam)
        Vl = V.tolist()
        ex, ey, ez = e[:3].tolist()
        vx, vy, vz = ev[:3].tolist()
        if self.ki:
            sx, sy, sz = self.s[:3].tolist()
        ox = oy = oz = 0.0
        for j in range(3):
            a, b, c = Vl[0][j], Vl[1][j], Vl[2][j]
            Kj = K[j]
            w = Kj[0] * (a * ex + b * ey + c * ez) + Kj[1] * (a * vx + b * vy + c * vz)
            if self.ki:
                w += Kj[2] * (a * sx + b * sy + c * sz)
            ox += a * w
            oy += b * w
            oz += c * w
        self.lam[:] = lam
        out[0], out[1], out[2] = ox, oy, oz
        np.multiply(e[3:], self.kp, out=out[3:])
        out[3:] += self.kv * ev[3:]
        if self.ki:
            out[3:] += self.ki * self.s[3:]
        out += self.ff[k]
