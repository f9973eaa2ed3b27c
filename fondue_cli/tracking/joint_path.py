"""Move an arm to the plan's start on a smooth joint-space path, before tracking begins.

:func:`start_configuration` finds the joints that put the tool exactly on the plan's start
pose, close to the arm's current configuration: the reach check's damped least squares
(:func:`fondue_cli.robot.reach.solve_ik`, seeded with the current q, 0.1 mm / 1 mrad)
refined by Newton steps to 1e-10 m / 1e-10 rad, since tracking then starts from it.

:class:`JointPath` is the minimum-jerk path ``q(s) = q₀ + (q₁ − q₀)(10s³ − 15s⁴ + 6s⁵)``,
s = t/T, at rest at both ends, with T the shortest time that keeps every joint within
``fraction`` of its velocity and acceleration limits (peak |q̇| = 1.875 Δq/T,
peak |q̈| = 5.774 Δq/T²). :class:`JointPathTracker` follows it: computed torque
``τ = M (q̈_d + 2ω (q̇_d − q̇) + ω² (q_d − q)) + h`` (torque control) or
``q̇ = q̇_d + ω (q_d − q)`` (velocity control), a backend-agnostic ``step(state)``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from fondue_cli.backends.base import TORQUE, Command, RobotState
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.reach import ik_seeds, solve_ik

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def start_configuration(model: PandaModel, position: np.ndarray, rotation: np.ndarray,
                        seed: np.ndarray, tol: float = 1e-10, margin: float = 0.05
                        ) -> tuple[np.ndarray, float, float]:
    """Joints reaching the pose (position (3,), rotation (3, 3)) near ``seed``.

    Tries the seed, READY_Q and the reach check's seeds (:func:`fondue_cli.robot.reach.ik_seeds`),
    keeps the solutions at least ``margin`` (rad) inside every joint range (tracking then
    has room: a start at a limit is stopped by the first check; ``margin/5`` if none is) and returns the one
    closest to ``seed``. Returns ``(q, position_error, rotation_error)``; the errors are above
    ``tol`` only when the pose cannot be reached within the joint limits.
    """
    lim = model.limits
    seed = np.asarray(seed, float)
    seeds = [seed, np.array(panda.READY_Q)] + ik_seeds(model, position, 16)
    for m in (margin, 0.2 * margin):  # room inside the limits if possible, else less
        found = _closest(model, seeds, position, rotation, lim.q_min + m, lim.q_max - m, tol, seed)
        if found[1] < 1e-9 and found[2] < 1e-9:
            break
    return found


def _closest(model, seeds, position, rotation, lo, hi, tol, seed):
    best, best_cost, fallback = None, np.inf, None
    for i, s0 in enumerate(seeds):
        q = _refine(model, np.clip(s0, lo, hi), position, rotation, lo, hi, tol)
        pe, re = _pose_error(model, q, position, rotation)
        if fallback is None or pe + 0.1 * re < fallback[1] + 0.1 * fallback[2]:
            fallback = (q, pe, re)
        if pe < 1e-9 and re < 1e-9:
            cost = float(np.sum((q - seed) ** 2))
            if cost < best_cost:
                best, best_cost = (q, pe, re), cost
            if i == 0 and cost < 1e-6:
                break  # already there
    return best if best is not None else fallback


def _refine(model: PandaModel, q: np.ndarray, position, rotation, lo, hi, tol) -> np.ndarray:
    """Damped least squares from q (the reach check's), then Newton to ``tol``, in [lo, hi]."""
    p_err, R_err = _pose_error(model, q, position, rotation)
    if max(p_err, R_err) > 1e-4:
        q, _, _, _ = solve_ik(model, position, rotation, seed=q, max_iterations=200)
        q = np.clip(q, lo, hi)
    e = np.zeros(6)
    for _ in range(30):
        pin.forwardKinematics(model.model, model.query_data, q)
        oMf = pin.updateFramePlacement(model.model, model.query_data, model.tool_frame_id)
        e[:3] = position - oMf.translation
        e[3:] = pin.log3(rotation @ oMf.rotation.T)
        if np.abs(e).max() < tol:
            break
        J = model.tool_jacobian(q)
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), e), lo, hi)
    return q


def _pose_error(model: PandaModel, q, position, rotation) -> tuple[float, float]:
    p, R = model.tool_pose(q)
    return float(np.linalg.norm(position - p)), float(np.linalg.norm(pin.log3(rotation @ R.T)))


class JointPath:
    """Minimum-jerk joint path from q0 to q1 (see the module docstring)."""

    def __init__(self, q0: np.ndarray, q1: np.ndarray, dq_max: np.ndarray, ddq_max: np.ndarray,
                 fraction: float = 0.3, min_duration: float = 0.0) -> None:
        self.q0 = np.array(q0, float)
        self.q1 = np.array(q1, float)
        d = np.abs(self.q1 - self.q0)
        t_v = 1.875 * d / (fraction * np.asarray(dq_max))
        t_a = np.sqrt(5.7735 * d / (fraction * np.asarray(ddq_max)))
        T = float(max(t_v.max(), t_a.max(), min_duration))
        self.duration = T if T > 0 else 0.0

    def sample(self, t: float, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
        """q, q̇, q̈ of the path at time t (s from its start), into the given arrays."""
        T = self.duration
        delta = self.q1 - self.q0
        if T <= 0.0 or t >= T:
            q[:] = self.q1
            dq[:] = 0.0
            ddq[:] = 0.0
            return
        s = max(t, 0.0) / T
        s2 = s * s
        pos = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        vel = 30.0 * s2 * (1.0 - s) ** 2 / T
        acc = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (T * T)
        np.multiply(delta, pos, out=q)
        q += self.q0
        np.multiply(delta, vel, out=dq)
        np.multiply(delta, acc, out=ddq)


class JointPathTracker:
    """Follows a :class:`JointPath` from backend time ``t0`` (see the module docstring).

    ``joint_error`` (rad, max over joints) describes the last cycle.
    """

    def __init__(self, model: PandaModel, path: JointPath, mode: int, t0: float,
                 bandwidth: float = 30.0) -> None:
        self.model = model
        self.path = path
        self.mode = mode
        self.t0 = float(t0)
        self.k = float(bandwidth)
        self.command = Command(mode=mode)
        self.q_d, self.dq_d, self.ddq_d = np.zeros(7), np.zeros(7), np.zeros(7)
        self._a = np.zeros(7)
        self.joint_error = 0.0

    @property
    def end_time(self) -> float:
        return self.t0 + self.path.duration

    def step(self, state: RobotState) -> Command:
        self.path.sample(state.t - self.t0, self.q_d, self.dq_d, self.ddq_d)
        e = self.q_d - state.q
        self.joint_error = float(np.abs(e).max())
        if self.mode == TORQUE:
            m = self.model
            m.update(state.q, state.dq)
            a = self._a
            np.subtract(self.dq_d, state.dq, out=a)
            a *= 2.0 * self.k
            a += (self.k * self.k) * e
            a += self.ddq_d
            np.matmul(m.mass_matrix(), a, out=self.command.tau)
            self.command.tau += m.nonlinear_effects()
        else:
            np.multiply(e, self.k, out=self.command.dq)
            self.command.dq += self.dq_d
        return self.command
