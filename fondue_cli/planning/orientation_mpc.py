r"""The thesis's orientation planner (3.1.2): LQT/MPC in the tangent space of the current knot.

Kept as the reference the default method (:mod:`fondue_cli.planning.orientation`) is
benchmarked against. At every knot t, with the current orientation q_t and angular
velocity w_t:

1. express the task in the tangent space of q_t: the targets become Log_{q_t}(q_goal) and
   Log_{q_t}(q_via) (world rotation vectors, the 3-D form of the thesis's 4-D
   Log_{eps_t}), the goal angular velocity is parallel-transported from q_goal to q_t
   (Gamma_{eps_T -> eps_t}) and the state starts at (0, w_t);
2. plan the rest of the motion (horizon = K - 1 - t steps) as one linear LQT in that
   tangent space — the equality-constrained QP of a double (single) integrator with those
   targets, minimising the sum of squared controls;
3. apply only its first control on the manifold:
   q_{t+1} = Exp(h w_t + h^2/2 a_0) (x) q_t, w_{t+1} = w_t + h a_0.

That is K - 1 QPs of shrinking size (O(K^2) work) and a plan that is optimal only knot by
knot: each tangent space is a different linearisation, so the motion strays from the
geodesic even when nothing forbids it. The per-knot QP is solved exactly like the default
method's (same sparse KKT solve), so the benchmark compares the two algorithms, not two
solvers.
"""

from __future__ import annotations

import time

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import sphere
from fondue_cli.planning.orientation_qp import (
    ArmOrientation,
    LinearisedSystem,
    OrientationProblem,
    knot_rates,
)


def transport_angular_velocity(w: np.ndarray, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """Parallel transport of a world angular velocity on S^3 (thesis 2.3.2, Gamma).

    The tangent vector of S^3 at q for w is u = 1/2 [0, w] (x) q; it is transported along the
    geodesic from q_from to (the hemisphere-aligned) q_to and mapped back, w' = 2 (u' (x) q_to^*).
    """
    q_to = quat.hemisphere_align(q_from, q_to)
    u = 0.5 * quat.multiply(np.r_[0.0, w], q_from)
    u2 = sphere.transport(q_from, q_to, u)
    return 2.0 * quat.multiply(u2, quat.conjugate(q_to))[1:]


def plan_mpc(p: OrientationProblem) -> ArmOrientation:
    """The thesis's LQT/MPC orientation plan of problem ``p``."""
    t0 = time.perf_counter()
    K, h = p.K, p.h
    q = np.empty((K, 4))
    w_all = np.zeros((K if p.order == 2 else K - 1, 3))
    a_all = np.zeros((K - 1, 3))
    q[0] = p.q_start
    w_t = np.asarray(p.w_start, float).copy()
    a_prev = None
    for t in range(K - 1):
        n = K - t  # knots of the remaining horizon, t .. K-1
        if p.order == 2 and n == 2 and a_prev is not None:
            # one control left cannot meet both the goal orientation and angular velocity
            # (2 x 3 equations, 3 unknowns): apply the previous horizon's last control
            w, a = None, a_prev[1:]
        else:
            vias = tuple((k - t, qv) for k, qv in p.vias if k > t)
            w_goal = None if p.w_goal is None else transport_angular_velocity(p.w_goal, p.q_goal, q[t])
            sub = OrientationProblem(p.order, h, n, q[t], w_t, p.q_goal, w_goal, vias)
            # the linearisation at the constant trajectory q_t is the LQT in q_t's tangent space
            _, w, a = LinearisedSystem(sub).solve(np.tile(q[t], (n, 1)))
            a_prev = a
        if p.order == 2:
            w_all[t] = w_t
            a_all[t] = a[0]
            phi = h * w_t + 0.5 * h * h * a[0]
            w_t = w_t + h * a[0]
        else:
            assert w is not None  # a first-order plan solves every horizon
            w_all[t] = w[0]
            phi = h * w[0]
        q[t + 1] = quat.normalize(quat.multiply(quat.from_rotvec(phi), q[t]))
    if p.order == 2:
        w_all[K - 1] = w_t
    q = quat.make_continuous(q)
    w_k, a_k = knot_rates(p, w_all, a_all)
    return ArmOrientation(p.order, h, q, w_k, a_k, K - 1, time.perf_counter() - t0)
