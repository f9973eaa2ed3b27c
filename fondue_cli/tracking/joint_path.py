"""Move an arm to the plan's start on a smooth joint-space path, before tracking begins.

:func:`start_configuration` finds the joints that put the tool exactly on the plan's start
pose, close to the arm's current configuration: the reach check's damped least squares
(:func:`fondue_cli.robot.reach.solve_ik`, seeded with the current q, 0.1 mm / 1 mrad)
refined by Newton steps to 1e-10 m / 1e-10 rad, since tracking then starts from it.

:class:`JointPath` is ruckig's time-optimal jerk-limited trajectory (the library franky
uses for the same move; Berscheid & Kröger 2021, "Jerk-limited Real-time Trajectory
Generation with Arbitrary Target States") from the arm's current state (q₀, q̇₀, q̈₀; the
arm may be moving) to q₁ at rest: the shortest T with |q̇ⱼ| ≤ f·q̇ⱼ,max, |q̈ⱼ| ≤ f·q̈ⱼ,max,
|q⃛ⱼ| ≤ f·q⃛ⱼ,max for every joint j and all t (f = ``fraction`` of the robot's limits; an arm
already faster than that is first braked within them), all joints synchronised to arrive
together (each on its own profile if ruckig's synchronisation fails, which it can for a joint
with next to nothing to do; a move of rounding noise, |Δq|, |q̇₀| < 1e-9, is no move). It
is computed once, sampled at the control period into a table before the move (ruckig's
``Trajectory.at_time``), and read in the control cycle by index.
:func:`minimum_jerk_duration` is the duration of the minimum-jerk path fondue used before,
``q(s) = q₀ + (q₁ − q₀)(10s³ − 15s⁴ + 6s⁵)`` (peak |q̇| = 1.875 Δq/T, |q̈| = 5.774 Δq/T²,
|q⃛| = 60 Δq/T³), for comparison (benchmarks/start_move.py).
:class:`JointPathTracker` follows the path: computed torque
``τ = M (q̈_d + 2ω (q̇_d − q̇) + ω² (q_d − q)) + h`` (torque control) or
``q̇ = q̇_d + ω (q_d − q)`` (velocity control), a backend-agnostic ``step(state)``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import ruckig

from fondue_cli.backends.base import TORQUE, Command, RobotState
from fondue_cli.robot import panda
from fondue_cli.robot.model import JointLimits, PandaModel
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


def minimum_jerk_duration(q0: np.ndarray, q1: np.ndarray, limits: JointLimits, fraction: float = 0.3) -> float:
    """T of the minimum-jerk path from rest to rest within ``fraction`` of the limits:
    ``max_j max(1.875 Δqⱼ/v, √(5.7735 Δqⱼ/a), ∛(60 Δqⱼ/j))`` (v, a, j = fraction · limits)."""
    d = np.abs(np.asarray(q1, float) - np.asarray(q0, float))
    t_v = 1.875 * d / (fraction * limits.dq_max)
    t_a = np.sqrt(5.7735 * d / (fraction * limits.ddq_max))
    t_j = np.cbrt(60.0 * d / (fraction * limits.dddq_max))
    return float(max(t_v.max(), t_a.max(), t_j.max()))


class JointPath:
    """ruckig's time-optimal joint trajectory to q1 (see the module docstring).

    Args:
        q0, q1: the arm's joints now and the target (rad, (7,)).
        limits: the robot's joint limits (velocity, acceleration, jerk are used).
        fraction: of those limits the move keeps within.
        min_duration: s, the move takes at least this long.
        dq0, ddq0: the arm's joint velocity and acceleration now (default at rest).
        dt: the control period the table is sampled at (s).
    """

    def __init__(self, q0: np.ndarray, q1: np.ndarray, limits: JointLimits, fraction: float = 0.3,
                 min_duration: float = 0.0, dq0: np.ndarray | None = None, ddq0: np.ndarray | None = None,
                 dt: float = 0.001) -> None:
        self.q0 = np.array(q0, float)
        self.q1 = np.array(q1, float)
        self.dt = float(dt)
        n = self.q0.size
        dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, float)
        ddq0 = np.zeros(n) if ddq0 is None else np.asarray(ddq0, float)
        self.limits = (fraction * np.asarray(limits.dq_max), fraction * np.asarray(limits.ddq_max),
                       fraction * np.asarray(limits.dddq_max))
        # rounding noise (a settled arm: |Δq|, |q̇| ~ 1e-14) is no move: ruckig's time
        # synchronisation can fail on it ("error in step 2"), and there is nothing to do
        noise = np.abs(self.q1 - self.q0).max() < 1e-9 and np.abs(dq0).max() < 1e-9 and not ddq0.any()
        traj = None if noise and min_duration <= 0.0 else _ruckig(self.q0, dq0, ddq0, self.q1, self.limits,
                                                                 min_duration)
        if traj is None:
            self.duration = 0.0
            self.table = (self.q1[None].copy(), np.zeros((1, n)), np.zeros((1, n)))
            return
        self.duration = float(traj.duration)
        steps = int(math.ceil(self.duration / self.dt - 1e-9))
        q, dq, ddq = np.empty((steps + 1, n)), np.empty((steps + 1, n)), np.empty((steps + 1, n))
        for k in range(steps + 1):
            q[k], dq[k], ddq[k] = traj.at_time(min(k * self.dt, self.duration))
        q[steps], dq[steps], ddq[steps] = self.q1, 0.0, 0.0  # at T: the target, at rest (ruckig's to 1e-15)
        self.table = (q, dq, ddq)

    def sample(self, t: float, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
        """q, q̇, q̈ of the path at time t (s from its start), into the given arrays: the
        table's row at t/dt, linearly interpolated between the two rows around it (off the
        control period's grid only)."""
        tq, tdq, tddq = self.table
        last = tq.shape[0] - 1
        f = max(t, 0.0) / self.dt
        k = int(f)
        if k >= last:
            q[:], dq[:], ddq[:] = tq[last], tdq[last], tddq[last]
            return
        w = f - k
        if w < 1e-6:
            q[:], dq[:], ddq[:] = tq[k], tdq[k], tddq[k]
            return
        for out, tab in ((q, tq), (dq, tdq), (ddq, tddq)):
            np.subtract(tab[k + 1], tab[k], out=out)
            out *= w
            out += tab[k]


def _ruckig(q0, dq0, ddq0, q1, limits, min_duration: float):
    """ruckig's trajectory from (q0, q̇0, q̈0) to q1 at rest within ``limits`` (v, a, j),
    the joints synchronised to arrive together; if ruckig's synchronisation fails (a joint
    with almost nothing to do: it then raises, or returns an error), each joint on its own
    time-optimal profile (``Synchronization.No``: still within the limits, ending at rest)."""
    n = len(q0)
    last = None
    for sync in (ruckig.Synchronization.Time, ruckig.Synchronization.No):
        inp = ruckig.InputParameter(n)
        inp.current_position, inp.current_velocity, inp.current_acceleration = q0, dq0, ddq0
        inp.target_position, inp.target_velocity, inp.target_acceleration = q1, np.zeros(n), np.zeros(n)
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits
        inp.synchronization = sync
        if min_duration > 0.0:
            inp.minimum_duration = float(min_duration)
        traj = ruckig.Trajectory(n)
        try:
            result = ruckig.Ruckig(n).calculate(inp, traj)
        except ruckig.RuckigError as err:  # raised rather than returned by some failures
            last = str(err).strip().splitlines()[0]
            continue
        if result in (ruckig.Result.Working, ruckig.Result.Finished):
            return traj
        last = str(result)
    raise ValueError(f"ruckig cannot compute the move to the start ({last}): q0 {list(q0)}, "
                     f"dq0 {list(dq0)}, q1 {list(q1)}")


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
