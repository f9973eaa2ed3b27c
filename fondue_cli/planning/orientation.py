r"""Orientation planning on the unit-quaternion sphere S^3 (thesis 2.3, 3.1.2).

The model (docs/task-format.md, "Orientation"): per arm the state at knot k is the orientation
q_k (a unit quaternion) and the world-frame angular velocity w_k; the control is the
world-frame angular acceleration a_k (double integrator) or the angular velocity w_k itself
(single integrator), held over the knot interval h::

    q_{k+1} = Exp(h w_k + h^2/2 a_k) (x) q_k,     w_{k+1} = w_k + h a_k      (double)
    q_{k+1} = Exp(h w_k) (x) q_k                                             (single)

with Exp(phi) the quaternion of the rotation vector phi. On S^3 this is the geodesic step
q_{k+1} = Exp_{q_k}(u_k) along the tangent vector u_k = 1/2 [0, phi_k] (x) q_k = 1/2 H(q_k)^T
phi_k (2.3.3): planning the 3-D world vectors phi is planning in the tangent spaces of S^3,
without the 4-D tangent vectors and their transports of the thesis. The plan minimises
control_weight * sum_k ||a_k||^2 (or ||w_k||^2) subject to the start and goal orientations
and angular velocities and every ``orientation_via``.

The default method solves this whole-horizon problem by sequential quadratic programming
on the manifold: around the current trajectory qbar, every knot gets a correction
q_k = Exp(d_k) (x) qbar_k in its own tangent space; with r_k = Log(qbar_{k+1} (x) qbar_k^{-1})
the dynamics linearise to (:mod:`fondue_cli.geometry.so3`)

    J_l(r_k)^{-1} d_{k+1} - J_r(r_k)^{-1} d_k - h w_k - h^2/2 a_k = -r_k,

an equality-constrained QP over (d, w, a) solved exactly (KKT, SuperLU; the problem and
this QP are in :mod:`fondue_cli.planning.orientation_qp`), then retracted
with Exp, until the corrections vanish (< 1e-13 rad). Started from the start orientation,
the first step is the single LQT in the tangent space of the start (thesis 2.3.3, method
1), and each further step removes the linearisation error, so the answer is optimal for the
whole motion — not knot by knot as the thesis's LQT/MPC (kept in
:mod:`fondue_cli.planning.orientation_mpc` for reference and the benchmark). An
unconstrained rest-to-rest plan is the geodesic (slerp) with the timing of the 1-D position
plan from 0 to 1: every phi_k is then parallel to one axis and the problem is that 1-D
plan; the SQP converges in two steps.

Double cover: targets are orientations, so their corrections are Log of the shortest
rotation (:func:`fondue_cli.geometry.quaternion.to_rotvec`, angle <= pi): the plan never
takes the long way round to a goal or a via, and consecutive samples q_k, q_{k+1} differ by a
small step Exp(phi_k), so they never flip sign.
"""

from __future__ import annotations

import time

import numpy as np

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.exceptions import OrientationFailed
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import sphere
from fondue_cli.planning.orientation_mpc import plan_mpc
from fondue_cli.planning.orientation_qp import (
    ArmOrientation,
    LinearisedSystem,
    OrientationProblem,
    knot_rates,
)
from fondue_cli.task import model as m

CONVERGED_RAD = 1e-13  # largest correction |d_k| at convergence
MAX_STEPS = 30
METHODS = ("sqp", "mpc")


def problem_of(task: m.Task, arm: m.Arm) -> OrientationProblem:
    start = arm.planned_start
    q_goal = arm.goal.orientation if arm.goal.orientation is not None else start.orientation
    w_goal = arm.goal.angular_velocity
    vias = tuple(sorted((c.k, c.orientation) for c in task.constraints
                        if isinstance(c, m.OrientationVia) and c.arm == arm.name))
    # a start is a whole state (the given one, or home's), so is the goal's orientation
    assert start.orientation is not None and start.angular_velocity is not None and q_goal is not None
    return OrientationProblem(task.order, task.knot_dt, task.K, start.orientation,
                              start.angular_velocity, q_goal, w_goal, vias)


def plan_orientation(task: m.Task, arm: m.Arm, method: str = "sqp") -> ArmOrientation:
    """The orientation plan of ``arm``: ``sqp`` (default) or the thesis's ``mpc``."""
    problem = problem_of(task, arm)
    if method == "mpc":
        return plan_mpc(problem)
    try:
        return plan_sqp(problem)
    except OrientationFailed as err:
        raise FondueError([Diagnostic(
            f"the orientation plan of arm '{arm.name}' did not converge ({err})", arm.goal.mark,
            "give the motion more time, or fewer / closer orientation_via targets", task.file)],
            exit_code=3) from None


def plan_sqp(p: OrientationProblem, q_init: np.ndarray | None = None) -> ArmOrientation:
    """Whole-horizon orientation plan by sequential QP on S^3 (module docstring)."""
    t0 = time.perf_counter()
    q = initial_guess(p) if q_init is None else np.array(q_init, float)
    system = LinearisedSystem(p)
    for step in range(1, MAX_STEPS + 1):  # noqa: B007 - the steps taken are returned
        d, w, a = system.solve(q)
        q = quat.multiply(quat.from_rotvec(d), q)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        if np.max(np.abs(d)) < CONVERGED_RAD:
            break
    else:
        raise OrientationFailed(f"corrections still {np.max(np.abs(d)):.1e} rad after {MAX_STEPS} steps")
    q = quat.make_continuous(q)
    w_k, a_k = knot_rates(p, w, a)
    return ArmOrientation(p.order, p.h, q, w_k, a_k, step, time.perf_counter() - t0)


def initial_guess(p: OrientationProblem) -> np.ndarray:
    """Piecewise geodesics start -> vias -> goal, each the short way from the one before.

    The SQP converges to the optimum near its start; starting from this path, every target's
    correction is a small rotation, so the plan turns through the vias the way they are
    given instead of taking a target the long way round (a goal 180 degrees from the start
    and 90 from a via is reached through the via, not back past the start).
    """
    points = [(0, p.q_start)] + list(p.vias) + [(p.K - 1, p.q_goal)]
    q = np.empty((p.K, 4))
    prev = np.asarray(p.q_start, float)
    for (ka, _), (kb, qb) in zip(points[:-1], points[1:]):
        qa = prev
        qb = quat.hemisphere_align(qa, qb)
        u = sphere.log(qa, qb)
        n = max(kb - ka, 1)
        for k in range(ka, kb + 1):
            f = (k - ka) / n
            q[k] = sphere.exp(qa, (3 * f * f - 2 * f ** 3) * u)
        prev = qb
    return q


def geodesic_deviation(q: np.ndarray, q_start: np.ndarray, q_goal: np.ndarray) -> float:
    """Largest rotation angle (rad) between a path q (N, 4) and the start-goal geodesic.

    The geodesic is the great circle through q_start and the hemisphere-aligned q_goal; the
    distance of a unit quaternion x to it is the angle to its projection onto that plane,
    arcsin of the norm of x's component out of the plane (exact to ~1e-16, where an arccos
    of the projection's norm would resolve only ~1e-8), doubled to a rotation angle.
    """
    a = np.asarray(q_start, float)
    e2 = sphere.log(a, quat.hemisphere_align(a, q_goal))  # the geodesic's direction at a
    n2 = np.linalg.norm(e2)
    if n2 < 1e-15:  # start = goal: the geodesic is a point
        return float(np.max(quat.angle_between(np.broadcast_to(a, q.shape), q)))
    e2 /= n2
    out = q - np.outer(q @ a, a) - np.outer(q @ e2, e2)
    return float(np.max(2.0 * np.arcsin(np.clip(np.linalg.norm(out, axis=1), 0.0, 1.0))))


def via_error(plan_q: np.ndarray, k: int, target: np.ndarray) -> float:
    """Rotation angle (rad) between the planned orientation at knot k and the target."""
    return float(quat.angle_between(plan_q[k], target))
