"""Orientation planning on S^3 against outside oracles (scipy's Slerp) and its own promises."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.orientation import OrientationProblem, geodesic_deviation, plan_sqp
from fondue_cli.planning.orientation_mpc import plan_mpc
from fondue_cli.planning.plan import plan_task
from fondue_cli.planning.samples import Timeline
from fondue_cli.task.load import load_task

ROOT = Path(__file__).resolve().parents[1]


def one_d_profile(order: int, h: float, K: int) -> np.ndarray:
    """The 1-D minimum-effort plan from 0 to 1 at rest, by the least-norm Gramian formula."""
    if order == 2:
        A = np.array([[1.0, h], [0.0, 1.0]])
        B = np.array([0.5 * h * h, h])
        x0, xg = np.zeros(2), np.array([1.0, 0.0])
    else:
        A, B = np.eye(1), np.array([h])
        x0, xg = np.zeros(1), np.ones(1)
    powers = [np.eye(len(x0))]
    for _ in range(K - 1):
        powers.append(A @ powers[-1])
    M = np.stack([powers[K - 2 - j] @ B for j in range(K - 1)], axis=1)
    u = M.T @ np.linalg.solve(M @ M.T, xg - powers[K - 1] @ x0)
    x = [x0]
    for j in range(K - 1):
        x.append(A @ x[-1] + B * u[j])
    return np.array(x)[:, 0]


def problem(q0, q1, order=2, K=101, h=0.01, vias=()):
    return OrientationProblem(order, h, K, np.asarray(q0, float), np.zeros(3), np.asarray(q1, float),
                              np.zeros(3), tuple(vias))


@pytest.mark.parametrize("order", [1, 2])
def test_unconstrained_rest_to_rest_is_slerp_with_the_1d_timing(order):
    q0 = quat.from_rpy(0.0, np.pi / 2, 0.0)
    q1 = quat.from_rpy(np.pi, 0.0, 0.0)
    K, h = 101, 0.01
    plan = plan_sqp(problem(q0, q1, order, K, h))
    s = one_d_profile(order, h, K)
    oracle = Slerp([0.0, 1.0], Rotation.from_quat([quat.to_xyzw(q0), quat.to_xyzw(q1)]))(np.clip(s, 0, 1))
    got = Rotation.from_quat(quat.to_xyzw(plan.q))
    assert np.max((got.inv() * oracle).magnitude()) < 1e-9
    assert plan.steps <= 3


@pytest.mark.parametrize("name", ["orientation-point-down", "turn-180"])
def test_examples_follow_the_geodesic_and_reach_the_goal(name):
    plan = plan_task(load_task(ROOT / "tasks" / f"{name}.yaml"))
    task = plan.task
    arm = task.arms["right"]
    s = plan.arms["right"].samples
    assert geodesic_deviation(s.orientation, arm.planned_start.orientation, arm.goal.orientation) < 1e-9
    assert quat.angle_between(s.orientation[-1], arm.goal.orientation) < 1e-6
    # never the long way round: the total rotation travelled is the angle between the ends
    travelled = np.sum(quat.angle_between(s.orientation[:-1], s.orientation[1:]))
    assert travelled == pytest.approx(quat.angle_between(arm.planned_start.orientation, arm.goal.orientation), abs=1e-7)


def test_half_turn_is_pi_and_does_not_flip():
    plan = plan_task(load_task(ROOT / "tasks" / "turn-180.yaml"))
    q = plan.arms["right"].samples.orientation
    assert quat.angle_between(q[0], q[-1]) == pytest.approx(np.pi, abs=1e-6)
    assert np.min(np.sum(q[:-1] * q[1:], axis=1)) > 0.99  # consecutive samples never change sign


def test_via_orientation_is_met_and_samples_are_exact():
    plan = plan_task(load_task(ROOT / "tasks" / "bottle-tilt.yaml"))
    task, tl = plan.task, plan.timeline
    (via,) = [c for c in task.constraints if c.type == "orientation_via"]
    k = plan.arms["right"].knots
    s = plan.arms["right"].samples
    assert quat.angle_between(k.orientation[via.k], via.orientation) < 1e-6
    assert quat.angle_between(k.orientation[-1], task.arms["right"].goal.orientation) < 1e-6
    # every sample a unit quaternion, every knot passed exactly
    assert np.max(np.abs(np.linalg.norm(s.orientation, axis=1) - 1.0)) <= 1e-12
    np.testing.assert_array_equal(s.orientation[:: tl.D], k.orientation)
    np.testing.assert_array_equal(s.angular_velocity[:: tl.D], k.angular_velocity)
    assert np.min(np.sum(s.orientation[:-1] * s.orientation[1:], axis=1)) > 0.99
    # the angular velocity is that of the samples: central differences of q -> w
    dt = task.dt
    q = s.orientation
    rel = quat.multiply(q[2:], quat.conjugate(q[:-2]))
    w_fd = quat.to_rotvec(rel) / (2 * dt)
    err = np.linalg.norm(w_fd - s.angular_velocity[1:-1], axis=1)
    assert err.max() < 2e-4  # O(dt^2) differencing + (1/4) tau^2 |w x a| of the ZOH model


def test_default_method_beats_the_thesis_lqt_mpc():
    """Optimal for the whole motion: lower cost than the knot-by-knot LQT/MPC on a 3-D task."""
    q0 = quat.from_rpy(np.pi, 0.0, 0.0)
    q1 = quat.from_rpy(np.pi, 0.0, np.pi / 2)
    qv = quat.from_rpy(np.pi - 0.8, 0.5, 0.3)
    p = problem(q0, q1, 2, 101, 0.02, vias=((60, qv),))
    a, b = plan_sqp(p), plan_mpc(p)
    cost = lambda o: float(np.sum(o.a * o.a))  # noqa: E731
    assert quat.angle_between(a.q[60], qv) < 1e-9 and quat.angle_between(b.q[60], qv) < 1e-6
    assert cost(a) < cost(b)


def test_sqp_and_mpc_agree_when_all_rotations_share_an_axis():
    q0 = quat.from_rpy(-np.pi / 2, 0, 0)
    p = problem(q0, q0, 2, 81, 0.02, vias=((40, quat.from_rpy(0.2, 0, 0)),))
    a, b = plan_sqp(p), plan_mpc(p)
    assert np.max(quat.angle_between(a.q, b.q)) < 1e-9


unit = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(q0=unit, q1=unit, kind=st.sampled_from(["random", "near", "antipodal", "half-turn"]),
       eps=st.floats(1e-9, 1e-4))
def test_random_pairs_reach_the_goal_on_the_geodesic(q0, q1, kind, eps):
    if kind == "near":  # nearly the same orientation
        q1 = quat.multiply(quat.from_rotvec(np.array([eps, -eps, 0.5 * eps])), q0)
    elif kind == "antipodal":  # the same orientation written as -q (plus a hair)
        q1 = -quat.multiply(quat.from_rotvec(np.array([0.0, eps, 0.0])), q0)
    elif kind == "half-turn":  # a rotation of nearly pi: q1 almost orthogonal to q0
        q1 = quat.multiply(quat.from_rotvec(np.array([0.0, 0.0, np.pi - eps])), q0)
    plan = plan_sqp(problem(q0, q1, 2, 41, 0.025))
    assert quat.angle_between(plan.q[-1], q1) < 1e-9
    assert geodesic_deviation(plan.q, q0, q1) < 1e-8
    assert np.min(np.sum(plan.q[:-1] * plan.q[1:], axis=1)) > 0.0
    travelled = np.sum(quat.angle_between(plan.q[:-1], plan.q[1:]))
    assert travelled == pytest.approx(quat.angle_between(q0, q1), abs=1e-8)


def test_goal_angular_velocity_is_met():
    q0 = quat.from_rpy(np.pi, 0, 0)
    p = OrientationProblem(2, 0.01, 151, q0, np.zeros(3), quat.from_rpy(np.pi, 0.3, 0.4),
                           np.array([0.0, 0.2, -0.1]))
    o = plan_sqp(p)
    np.testing.assert_allclose(o.w[-1], [0.0, 0.2, -0.1], atol=1e-9)
    tl = Timeline(K=151, D=10, dt=0.001, order=2)
    q, w, a = o.samples(tl)
    np.testing.assert_allclose(w[-1], [0.0, 0.2, -0.1], atol=1e-9)
