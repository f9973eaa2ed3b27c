"""The plan as a tracker sees it: per-sample references, precomputed once before the run.

A :class:`Reference` holds one arm's planned trajectory at the control rate (the plan is
exact: its dt samples satisfy the integrator dynamics, see
:mod:`fondue_cli.planning.samples`), padded past its end with the final pose held still,
and converted to what the per-axis LQT of each tracker compares with the measured state.

Discretization (:class:`~fondue_cli.backends.base.Discretization`, the backend's). A real
arm integrates continuously: the measured velocity is the instantaneous one and a task
acceleration ``a`` held over a step moves the tool by ``v dt + a dt²/2`` (the plan's
zero-order hold). PyBullet integrates with
semi-implicit Euler, ``v⁺ = v + a dt, q⁺ = q + v⁺ dt``: its joint velocity is the mean
velocity over the last step and the step moves by ``v dt + a dt²``. Tracking the exact plan
on such a simulator to well below a micrometre needs the same convention on both sides:

* measured task velocity: ``ν = J q̇ − lag J̇ q̇`` (the mean over the last step, to O(dt²)),
* reference velocity: ``wₖ = vₖ − lag aₖ₋₁`` (the plan's mean velocity over that step),
* feedforward: ``ūₖ = (aₖ + aₖ₋₁)/2`` and ``B = [dt², dt]`` (exact for the plan:
  ``pₖ₊₁ = pₖ + dt wₖ + dt² ūₖ`` and ``wₖ₊₁ = wₖ + dt ūₖ`` hold sample by sample),

with ``lag = dt/2``; ``lag = 0`` (exact) uses vₖ, aₖ and ``B = [dt²/2, dt]``.
"""

from __future__ import annotations

import numpy as np

from fondue_cli.backends.base import Discretization
from fondue_cli.geometry import quaternion as quat


class Reference:
    """One arm's plan sampled at the control rate, with what the LQTs need per sample.

    Args:
        t, position, velocity, acceleration, orientation ([w, x, y, z]), angular_velocity,
        angular_acceleration: the plan's samples (a :class:`fondue_cli.planning.plan.Trajectory`
            has exactly these fields), world frame, shapes (N,), (N, 3) and (N, 4).
        disc: the backend's :class:`Discretization`.
        pad: samples appended after the end, the last pose held at rest (the horizon of an
            MPC looks that far past the end of the plan).

    Arrays (length N + pad): ``p`` (m), ``v``, ``a``, ``w`` (rad/s), ``dw``, ``quat`` (made
    continuous), ``R`` (rotation matrices); and for the double-integrator LQT ``v_ref``,
    ``a_ff`` (position) and ``w_ref``, ``dw_ff`` (orientation) per the discretization; for
    the single integrator ``v_step`` = (pₖ₊₁ − pₖ)/dt, the exact velocity over step k.
    """

    def __init__(
        self,
        t: np.ndarray,
        position: np.ndarray,
        velocity: np.ndarray,
        acceleration: np.ndarray,
        orientation: np.ndarray,
        angular_velocity: np.ndarray,
        angular_acceleration: np.ndarray,
        disc: Discretization,
        pad: int = 64,
    ) -> None:
        n = len(t)
        if n < 2:
            raise ValueError("a reference needs at least two samples")
        self.disc = disc
        self.dt = disc.dt
        self.n = n
        self.pad = pad
        self.duration = float((n - 1) * disc.dt)
        total = n + pad

        def held(x: np.ndarray, rest: bool) -> np.ndarray:
            out = np.empty((total,) + x.shape[1:])
            out[:n] = x
            out[n:] = 0.0 if rest else x[-1]
            return out

        self.p = held(np.asarray(position, float), False)
        self.v = held(np.asarray(velocity, float), True)
        self.a = held(np.asarray(acceleration, float), True)
        q = quat.make_continuous(np.asarray(orientation, float))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        self.quat = held(q, False)
        self.w = held(np.asarray(angular_velocity, float), True)
        self.dw = held(np.asarray(angular_acceleration, float), True)
        self.R = np.ascontiguousarray(quat.to_matrix(self.quat))

        lag = disc.lag

        def previous(x: np.ndarray) -> np.ndarray:
            out = np.empty_like(x)
            out[0] = 0.0  # the plan starts from rest: nothing before sample 0
            out[1:] = x[:-1]
            return out

        if disc.semi_implicit:
            a_prev, dw_prev = previous(self.a), previous(self.dw)
            self.v_ref = self.v - lag * a_prev
            self.a_ff = 0.5 * (self.a + a_prev)
            self.w_ref = self.w - lag * dw_prev
            self.dw_ff = 0.5 * (self.dw + dw_prev)
        else:
            self.v_ref, self.a_ff = self.v.copy(), self.a.copy()
            self.w_ref, self.dw_ff = self.w.copy(), self.dw.copy()
        self.v_step = np.zeros_like(self.p)
        self.v_step[:-1] = np.diff(self.p, axis=0) / disc.dt
        for arr in (self.p, self.v, self.a, self.quat, self.w, self.dw, self.R, self.v_ref,
                    self.a_ff, self.w_ref, self.dw_ff, self.v_step):
            arr.flags.writeable = False

    @classmethod
    def from_trajectory(cls, traj, disc: Discretization, pad: int = 64) -> Reference:
        """From a :class:`fondue_cli.planning.plan.Trajectory` (the plan's ``samples``)."""
        return cls(traj.t, traj.position, traj.velocity, traj.acceleration, traj.orientation,
                   traj.angular_velocity, traj.angular_acceleration, disc, pad)

    @classmethod
    def hold(cls, position: np.ndarray, orientation: np.ndarray, disc: Discretization,
             samples: int = 2, pad: int = 64) -> Reference:
        """A reference that holds one pose still (settling, or a pause)."""
        p = np.repeat(np.asarray(position, float)[None], samples, axis=0)
        q = np.repeat(np.asarray(orientation, float)[None], samples, axis=0)
        z = np.zeros((samples, 3))
        return cls(np.arange(samples) * disc.dt, p, z, z, q, z, z, disc, pad)

    def index(self, k: int) -> int:
        """Sample index k clipped to the padded arrays (beyond them the pose stays held)."""
        if k < 0:
            return 0
        last = self.n + self.pad - 1
        return k if k < last else last
