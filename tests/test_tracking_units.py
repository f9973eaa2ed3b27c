"""Tracker building blocks, checked against independent computations (no simulator)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.backends.base import TORQUE, VELOCITY, Command, Discretization, RobotState
from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry import sphere
from fondue_cli.lqt.riccati import riccati_gains
from fondue_cli.robot import panda
from fondue_cli.robot.model import PANDA_LIMITS, PandaModel
from fondue_cli.task.load import load_task_text
from fondue_cli.tracking import orientation as ori
from fondue_cli.tracking import safety
from fondue_cli.tracking.lqr import axis_system, preview_weights, stationary_gain
from fondue_cli.tracking.mpc import HorizonGains
from fondue_cli.tracking.osc import OSCTracker
from fondue_cli.tracking.priority import Resolver, hierarchical
from fondue_cli.tracking.reference import Reference


@pytest.fixture(scope="module")
def model() -> PandaModel:
    return PandaModel()


def test_stationary_gain_is_the_limit_of_the_dp_recursion():
    for order, semi, integral in ((1, False, 0.0), (2, False, 0.0), (2, True, 0.0), (1, False, 25.0),
                                  (2, True, 25.0)):
        s = axis_system(order, 1e-3, 50.0, semi, integral)
        n = s.A.shape[0]
        assert s.order == order and n == order + (integral > 0)
        K, P = stationary_gain(s)
        T = 20000 if integral else 4000  # the integral's slow pole needs a longer horizon
        g = riccati_gains(s.A, s.B, np.zeros((T, n)), np.repeat(s.Q[None], T, 0),
                          np.repeat(s.R[None], T - 1, 0))
        np.testing.assert_allclose(K, g.K[0], rtol=1e-9)
    # close to the continuous-time Butterworth gains [ω², √2 ω] (and ω for order 1)
    K2, _ = stationary_gain(axis_system(2, 1e-3, 50.0))
    np.testing.assert_allclose(K2[0], [2500.0, np.sqrt(2) * 50.0], rtol=0.1)
    K1, _ = stationary_gain(axis_system(1, 1e-3, 50.0))
    assert K1[0, 0] == pytest.approx(50.0, rel=0.05)


def test_integral_state_removes_a_constant_disturbance(model):
    """One axis of the osc loop, semi-implicit Euler, a constant disturbance acceleration d:
    without the integral the error settles at d/k_p; with it at d/(k_p + k_i T_leak) (the
    leak), and the integral's clamp bounds what it can push."""
    dt, d = 1e-3, 0.5
    settled = {}
    for integral in (0.0, 25.0):
        s = axis_system(2, dt, 50.0, True, integral)
        K, _ = stationary_gain(s)
        kp, kv = K[0, 0], K[0, 1]
        ki = K[0, 2] if integral else 0.0
        rho = s.A[-1, -1] if integral else 1.0
        p = v = z = 0.0
        for _ in range(20000):
            e = -p
            u = kp * e - kv * v + ki * z + d
            z = rho * z + dt * e
            v += dt * u
            p += dt * v
        expected = d / (kp + ki / (1.0 - rho) * dt) if integral else d / kp
        assert p == pytest.approx(expected, rel=1e-6)
        settled[integral] = p
    assert settled[25.0] < 0.03 * settled[0.0]  # more than 30× smaller

    # the clamp, in the tracker: held 5 cm and 0.2 rad off its reference, the osc tracker's
    # integral grows until k_i s = k_p e_max (the task's error bounds) and stops there
    q = np.array(panda.READY_Q)
    model.update(q, np.zeros(7))
    p0, R0 = model.pose()
    offset = 0.05 * np.array([1.0, -1.0, 0.9]) / np.linalg.norm([1.0, -1.0, 0.9])
    phi = 0.2 * np.array([0.0, 0.6, 0.8])  # rotation vector, world axes
    n = 400
    ref = Reference(np.arange(n) * dt, np.tile(p0 + offset, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)),
                    np.tile(quat.multiply(quat.from_rotvec(phi), quat.from_matrix(R0)), (n, 1)),
                    np.zeros((n, 3)), np.zeros((n, 3)), Discretization(dt, semi_implicit=True))
    tracker = OSCTracker(model, ref, integral=25.0, max_position_error=0.01, max_orientation_error=0.1)
    bound = tracker.kp * np.array([0.01] * 3 + [0.1] * 3)  # k_p e_max
    np.testing.assert_allclose(tracker.ki * tracker.s_max, bound, rtol=1e-12)
    tracker.start(0.0)
    steps = 300
    for k in range(steps):  # the arm does not move: the error stays
        tracker.step(RobotState(t=k * dt, q=q, dq=np.zeros(7)))
        assert np.all(tracker.ki * np.abs(tracker.s) <= bound * (1 + 1e-12))
    e = np.concatenate([offset, phi])
    np.testing.assert_allclose(tracker.e, e, atol=1e-9)
    unclamped = e * dt * (1 - tracker.rho**steps) / (1 - tracker.rho)  # s_{k+1} = rho s_k + dt e
    held = np.abs(e) > 0
    assert np.all(tracker.ki * np.abs(unclamped[held]) > 2 * bound[held])  # the clamp is needed ...
    np.testing.assert_allclose(tracker.ki * tracker.s[held], np.sign(e[held]) * bound[held], rtol=1e-12)
    assert tracker.s[3] == pytest.approx(0.0, abs=1e-12)  # ... and holds the integral at the bound


def test_chart_maps_are_the_sphere_maps():
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = quat.normalize(rng.normal(size=4))
        y = quat.normalize(x + 0.3 * rng.normal(size=4))
        w = rng.normal(size=3)
        expected = quat.angular_velocity(x, sphere.transport(quat.hemisphere_align(x, y), x,
                                                            quat.quat_rate(quat.hemisphere_align(x, y), w)))
        np.testing.assert_allclose(ori.chart_transport(x, y, w), expected, atol=1e-12)
        np.testing.assert_allclose(ori.rotation_vector(ori.qmul(y, ori.qconj(x))),
                                   2 * quat.H(x) @ quat.log_orientation(x, y), atol=1e-12)


def rotating_reference(disc: Discretization, n: int = 800, angle: float = 1.0) -> Reference:
    """Minimum-jerk slerp about a tilted axis, plus a curved position, exact derivatives."""
    t = np.arange(n) * disc.dt
    T = t[-1]
    s = t / T
    th = angle * (10 * s**3 - 15 * s**4 + 6 * s**5)
    dth = angle * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    ddth = angle * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q0 = quat.from_rpy(np.pi, 0.0, 0.0)
    q = ori.qmul(quat.from_axis_angle(np.broadcast_to(axis, (n, 3)), th), np.broadcast_to(q0, (n, 4)))
    # position: 15 cm along d on the same timing, bent sideways by 3 cm (exact derivatives)
    sg, dsg, ddsg = (x / angle for x in (th, dth, ddth))
    d, e, c = np.array([0.1, 0.05, -0.1]), np.array([0.0, 1.0, 0.0]), 0.03
    p0 = np.array([0.4, 0.0, 0.45])
    p = p0 + sg[:, None] * d + (c * np.sin(np.pi * sg))[:, None] * e
    dir_ = d + (c * np.pi * np.cos(np.pi * sg))[:, None] * e
    v = dsg[:, None] * dir_
    a = ddsg[:, None] * dir_ - (dsg**2 * c * np.pi**2 * np.sin(np.pi * sg))[:, None] * e
    return Reference(t, p, v, a, q, dth[:, None] * axis, ddth[:, None] * axis, disc)


@pytest.mark.parametrize("order", [1, 2])
def test_orientation_mpc_first_control_matches_the_full_projection(order):
    """f_k (precomputed in the plan's chart) + the per-cycle terms = the thesis's per-cycle
    projection of the horizon at the current orientation and a DP LQT over it."""
    disc = Discretization(1e-3, semi_implicit=(order == 2))
    ref = rotating_reference(disc)
    system = axis_system(order, disc.dt, 50.0, disc.semi_implicit)
    H = 20
    prev = ori.OrientationPreview(ref, system, H)
    K, P = stationary_gain(system)
    ell = preview_weights(system, H)[:, 0, :]
    for k, angle, tol in ((400, 0.0, 1e-9), (400, 2e-4, 2e-3), (700, 2e-4, 2e-3)):
        check_first_control(ref, system, prev, K, ell, H, order, disc, k, angle, tol)
    assert np.abs(prev.f).max() < 1e-2 * np.abs(ref.dw).max()  # small, but not nothing


def check_first_control(ref, system, prev, K, ell, H, order, disc, k, angle, tol):
    """On the plan (angle 0) the precomputed f_k is exact; off it, the defects' dependence on
    the error is O(|φ| |w| H dt): relative tolerance ``tol``."""
    err = quat.from_axis_angle(np.array([1.0, 2.0, -1.0]) / np.sqrt(6), angle)
    x = ori.qmul(err, ref.quat[k])  # the current orientation, slightly off the plan
    w_now = ref.w_ref[k] + (np.array([1e-4, -2e-4, 5e-5]) if angle else 0.0)
    mu, u = ori.project_horizon(ref, k, x, H, order)
    c = ori.defects(system, mu, u)
    x0 = np.zeros(3 * order)
    if order == 2:
        x0[3:] = w_now
    mu0 = mu[0].reshape(order, 3)
    full = u[0] + (K[0] @ (mu0 - x0.reshape(order, 3))) + np.einsum("ja,jac->c", ell, c)
    # the tracker's cycle: φ, first-order transport, precomputed f_k
    phi = pin.log3(quat.to_matrix(ref.quat[k]) @ quat.to_matrix(x).T)
    half = lambda v: v - 0.5 * np.cross(phi, v)  # noqa: E731
    if order == 2:
        fast = half(ref.dw_ff[k]) + K[0, 0] * phi + K[0, 1] * (half(ref.w_ref[k]) - w_now) + prev.f[k]
    else:
        fast = half(ref.w[k] + 0.5 * disc.dt * ref.dw[k]) + K[0, 0] * phi + prev.f[k]
    scale = max(np.abs(full).max(), np.abs(ref.dw).max())
    np.testing.assert_allclose(fast, full, atol=tol * scale)


def test_stacked_resolution_is_the_hierarchy_and_realises_the_task(model):
    rng = np.random.default_rng(3)
    data = model.model.createData()
    for _ in range(5):
        q = rng.uniform(panda.Q_MIN + 0.3, panda.Q_MAX - 0.3)
        dq = rng.uniform(-0.5, 0.5, 7)
        model.update(q, dq)
        if model.damping_lambda2() > 0:
            continue
        a, ddq0 = rng.normal(size=6), rng.normal(size=7)
        res = Resolver("position")
        tau = np.zeros(7)
        res.torque(model, a, ddq0, tau)
        assert res.stacked
        ddq = pin.aba(model.model, data, q, dq, tau)
        np.testing.assert_allclose(model.jacobian() @ ddq + model.jdot_qdot(), a, atol=1e-8)
        r = a - model.jdot_qdot()
        h = hierarchical(model.jacobian(), model.mass_matrix_inverse(), r, ddq0, "position", model.damping)
        np.testing.assert_allclose(ddq, h, atol=1e-7)
        # the formula of 2.1.3: τ = Jᵀ(Λ a + μ + p) + Nᵀ(M q̈₀ + h)
        ref = model.jacobian().T @ (model.task_inertia() @ a + model.task_coriolis() + model.task_gravity()) \
            + model.torque_nullspace() @ (model.mass_matrix() @ ddq0 + model.nonlinear_effects())
        np.testing.assert_allclose(tau, ref, atol=1e-8)
        v = np.zeros(7)
        res.velocity(model, a, ddq0, v)
        np.testing.assert_allclose(model.jacobian() @ v, a, atol=1e-9)


def test_position_priority_keeps_the_position_when_orientation_conflicts(model):
    # the singular configuration of test_robot_model: the 6-D task needs damping
    q = np.array([-0.952, 0.0, 0.94, -3.0718, -0.108, -0.0175, 2.8973])
    model.update(q, np.zeros(7))
    assert model.damping_lambda2() > 0
    a = np.array([0.1, -0.2, 0.3, 2.0, -1.0, 0.5])
    out = {}
    for prio in ("position", "none"):
        res = Resolver(prio)
        tau = np.zeros(7)
        res.torque(model, a, np.zeros(7), tau)
        ddq = pin.aba(model.model, model.model.createData(), q, np.zeros(7), tau)
        out[prio] = model.jacobian() @ ddq + model.jdot_qdot() - a
    assert np.abs(out["position"][:3]).max() < 1e-6  # the primary task is met
    assert np.abs(out["none"][:3]).max() > 1e3 * np.abs(out["position"][:3]).max()


@pytest.mark.parametrize("integral", [0.0, 25.0])
def test_mpc_table_gain_is_the_horizon_lqt_in_torques(model, integral):
    """The tabulated per-axis gain equals the thesis's H-step LQT with the 6-state, 7-torque
    A, B of 3.2.1 solved directly (riccati_gains), terminal cost Q; with integral action the
    9-state system with the three leaky integrals of the position error."""
    dt, H, r = 1e-3, 20, 1e-9
    rng = np.random.default_rng(5)
    q = rng.uniform(panda.Q_MIN + 0.3, panda.Q_MAX - 0.3)
    model.update(q, np.zeros(7))
    JM = model.jacobian()[:3] @ model.mass_matrix_inverse()
    I3, O3 = np.eye(3), np.zeros((3, 3))
    A = np.block([[I3, dt * I3], [O3, I3]])
    B = np.vstack([0.5 * dt**2 * JM, dt * JM])
    Q = np.diag([1.0] * 3 + [0.0] * 3)
    n = 6
    if integral:
        rho = axis_system(2, dt, 1.0, False, integral).A[-1, -1]
        A = np.block([[A, np.zeros((6, 3))], [dt * I3, O3, rho * I3]])
        B = np.vstack([B, np.zeros((3, 7))])
        Q = np.diag([1.0] * 3 + [0.0] * 3 + [integral**2] * 3)
        n = 9
    g = riccati_gains(A, B, np.zeros((H + 1, n)), np.repeat(Q[None], H + 1, 0),
                      np.repeat(r * np.eye(7)[None], H, 0))
    x0 = rng.normal(size=n) * 1e-3
    v_direct = JM @ (g.K[0] @ (-x0))
    X = model.mass_matrix_inverse() @ model.jacobian()[:3].T
    s, V = np.linalg.eigh(X.T @ X)
    table = HorizonGains(dt, False, H, r / np.median(s), terminal="q", integral=integral)
    K = table.gains(r / s, np.zeros((3, 3 if integral else 2)))
    rot = K[:, 0] * (V.T @ -x0[:3]) + K[:, 1] * (V.T @ -x0[3:6])
    if integral:
        rot += K[:, 2] * (V.T @ -x0[6:])
    v_table = V @ rot
    np.testing.assert_allclose(v_table, v_direct, rtol=1e-4, atol=1e-6 * np.abs(v_direct).max())


def test_velocity_resolution_moves_the_nullspace_towards_the_posture(model):
    """tasks/vase.yaml at 1.2 s, joint 2 near 0 (joints 1 and 3 about to line up), the
    posture READY_Q far away: the velocity resolution (W = I, what ik uses) projects the
    posture q̇₀ = k (q_s − q) orthogonally, a descent direction of ‖q_s − q‖² (q̇₀ᵀ N q̇₀ ≥ 0,
    Liégeois' projected gradient); the M-weighted projector's oblique N_M q̇₀ climbs it, the
    wrong-way drift that later swung joints 1 and 3 to their velocity limit."""
    q = np.array([-0.04, -0.16, 0.44, -2.6, 0.11, 2.45, 1.09])
    model.update(q, np.zeros(7))
    J = model.jacobian()
    dq0 = 5.0 * (np.array(panda.READY_Q) - q)
    plain, weighted = np.zeros(7), np.zeros(7)
    Resolver("position", weighted=False).velocity(model, np.zeros(6), dq0, plain)
    Resolver("position", weighted=True).velocity(model, np.zeros(6), dq0, weighted)
    np.testing.assert_allclose(J @ plain, 0.0, atol=1e-9)  # both keep the tool still
    np.testing.assert_allclose(J @ weighted, 0.0, atol=1e-9)
    P = np.eye(7) - np.linalg.pinv(J) @ J  # the orthogonal projector
    np.testing.assert_allclose(plain, P @ dq0, atol=1e-9)
    assert np.linalg.norm(plain) <= np.linalg.norm(dq0)
    assert dq0 @ plain > 1.5  # towards the posture
    assert dq0 @ weighted < -1.0  # away from it


def test_the_integral_key_is_read_and_checked():
    base = ("fondue: 1\nname: t\nduration: 1.0\narms:\n"
            "  right:\n    start: home\n    goal: {position: [0.45, 0.1, 0.4]}\n")
    assert load_task_text(base, "t.yaml").tracking.integral == 25.0
    assert load_task_text(base + "tracking: {integral: 0}\n", "t.yaml").tracking.integral == 0.0
    with pytest.raises(FondueError) as err:
        load_task_text(base + "tracking: {integral: 150}\n", "t.yaml")
    assert "tracking.integral" in str(err.value) and "100" in str(err.value)


def test_guard_saturates_then_stops_and_catches_nan():
    g = safety.Guard(PANDA_LIMITS, TORQUE, 1e-3, 0.01, 0.1, saturation_time=0.005)
    st = RobotState(q=np.array(panda.READY_Q))
    cmd = Command(TORQUE)
    for _ in range(4):
        cmd.tau[:] = 100.0
        assert g.check(st, cmd) == safety.OK
        assert np.all(np.abs(cmd.tau) <= panda.TAU_MAX)
    cmd.tau[:] = 100.0
    assert g.check(st, cmd) == safety.SATURATION
    assert "joint" in g.reason("right", 1.0) and "N m" in g.reason("right", 1.0)
    g2 = safety.Guard(PANDA_LIMITS, VELOCITY, 1e-3, 0.01, 0.1)
    cmd2 = Command(VELOCITY)
    cmd2.dq[3] = np.nan
    assert g2.check(st, cmd2) == safety.NAN
    assert g2.check(st, Command(VELOCITY), position_error=0.02) == safety.POSITION_ERROR
    st.q[5] = panda.Q_MIN[5]
    assert g2.check(st, Command(VELOCITY)) == safety.POSITION_LIMIT
