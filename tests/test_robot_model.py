"""The Panda model: FK, Jacobians, dynamics, operational space, checked independently.

Independent references: finite differences of our own FK, Pinocchio's ABA, and PyBullet
loading the same URDF (our PyBullet copy, with ``URDF_USE_INERTIA_FROM_FILE``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from fondue_cli.robot import panda
from fondue_cli.robot.model import (
    DEFAULT_DAMPING,
    Damping,
    PandaModel,
    nullspace,
    torque_nullspace,
    weighted_pinv,
)

FINGER = 0.04  # m, the locked finger position used on both sides


def random_states(n: int, seed: int, margin: float = 0.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(panda.Q_MIN + margin, panda.Q_MAX - margin)
        dq = rng.uniform(-panda.DQ_MAX, panda.DQ_MAX)
        yield q, dq


@pytest.fixture(scope="module")
def model() -> PandaModel:
    return PandaModel(finger_position=FINGER)


@pytest.fixture(scope="module")
def bullet():
    """A DIRECT PyBullet client with the Panda, set up for torque control."""
    cid = pb.connect(pb.DIRECT)
    body = pb.loadURDF(
        str(panda.pybullet_urdf_path()),
        useFixedBase=True,
        flags=pb.URDF_USE_INERTIA_FROM_FILE,
        physicsClientId=cid,
    )
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setTimeStep(1e-3, physicsClientId=cid)
    joints = {}
    links = {}
    for j in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    movable = [joints[n] for n in panda.JOINT_NAMES + panda.FINGER_JOINT_NAMES]
    # default joint motors off, PyBullet's hidden damping off
    pb.setJointMotorControlArray(
        body, movable, pb.VELOCITY_CONTROL, forces=[0.0] * 9, physicsClientId=cid
    )
    for link in range(-1, pb.getNumJoints(body, physicsClientId=cid)):
        pb.changeDynamics(
            body, link, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=cid
        )
    yield {"cid": cid, "body": body, "movable": movable, "links": links}
    pb.disconnect(cid)


def bullet_set(bullet, q, dq=None):
    dq = np.zeros(7) if dq is None else dq
    q9 = np.r_[q, FINGER, FINGER]
    dq9 = np.r_[dq, 0.0, 0.0]
    for j, x, v in zip(bullet["movable"], q9, dq9):
        pb.resetJointState(bullet["body"], j, x, v, physicsClientId=bullet["cid"])
    return q9.tolist(), dq9.tolist()


# ---------------------------------------------------------------- constants and limits


def test_limits_match_urdf_and_pinocchio(model):
    urdf = panda.urdf_limits()
    np.testing.assert_array_equal(urdf["q_min"], panda.Q_MIN)
    np.testing.assert_array_equal(urdf["q_max"], panda.Q_MAX)
    np.testing.assert_array_equal(urdf["dq_max"], panda.DQ_MAX)
    np.testing.assert_array_equal(urdf["tau_max"], panda.TAU_MAX)
    np.testing.assert_array_equal(panda.TAU_MAX, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(model.model.lowerPositionLimit, panda.Q_MIN)
    np.testing.assert_array_equal(model.model.upperPositionLimit, panda.Q_MAX)
    np.testing.assert_array_equal(model.model.effortLimit, panda.TAU_MAX)
    lim = model.limits
    assert lim.q_min.shape == lim.dq_max.shape == lim.tau_max.shape == lim.ddq_max.shape == (7,)
    assert np.all(panda.Q_MIN < panda.READY_Q) and np.all(panda.READY_Q < panda.Q_MAX)
    ready = [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
    np.testing.assert_allclose(panda.READY_Q, ready)


def test_model_is_the_arm_with_locked_fingers(model):
    assert model.model.nq == model.model.nv == 7
    assert tuple(model.model.names[1:]) == panda.JOINT_NAMES
    assert model.model.existFrame(panda.TOOL_FRAME)
    full = pin.buildModelFromUrdf(str(panda.urdf_path()))
    total = sum(i.mass for i in full.inertias)
    assert sum(i.mass for i in model.model.inertias) == pytest.approx(total, abs=1e-12)
    with pytest.raises(ValueError):
        PandaModel(finger_position=0.05)
    with pytest.raises(ValueError):
        PandaModel(base=(np.zeros(3), 2 * np.eye(3)))


# ---------------------------------------------------------------- forward kinematics


def test_ready_pose_is_the_known_tool_pose(model, bullet):
    p, R = model.tool_pose(panda.READY_Q)
    np.testing.assert_allclose(p, [0.3069, 0.0, 0.4869], atol=1e-4)
    np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    # independently: PyBullet's link state of panda_hand_tcp with the same URDF
    bullet_set(bullet, panda.READY_Q)
    state = pb.getLinkState(
        bullet["body"], bullet["links"][panda.TOOL_FRAME], computeForwardKinematics=True,
        physicsClientId=bullet["cid"],
    )
    np.testing.assert_allclose(p, state[4], atol=1e-6)  # getLinkState is ~1e-7 accurate
    R_bullet = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    np.testing.assert_allclose(R, R_bullet, atol=1e-6)


def test_forward_kinematics_matches_pybullet(model, bullet):
    for q, _ in random_states(10, seed=1):
        p, R = model.tool_pose(q)
        bullet_set(bullet, q)
        state = pb.getLinkState(
            bullet["body"], bullet["links"][panda.TOOL_FRAME], computeForwardKinematics=True,
            physicsClientId=bullet["cid"],
        )
        np.testing.assert_allclose(p, state[4], atol=1e-6)
        np.testing.assert_allclose(
            R, np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3), atol=1e-6
        )


def test_base_placement_moves_everything_into_the_world(model):
    B = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0.2, -0.7), np.array([0.4, -0.3, 1.1]))
    placed = PandaModel(base=B, finger_position=FINGER)
    same = PandaModel(base=(B.translation, B.rotation), finger_position=FINGER)
    RB = B.rotation
    shoulder = B.act(np.array([0, 0, 0.333]))
    np.testing.assert_allclose(placed.shoulder_position(), shoulder, atol=1e-12)
    for q, dq in random_states(5, seed=2):
        p0, R0 = model.tool_pose(q)
        p, R = placed.tool_pose(q)
        np.testing.assert_allclose(p, RB @ p0 + B.translation, atol=1e-12)
        np.testing.assert_allclose(R, RB @ R0, atol=1e-12)
        np.testing.assert_allclose(same.tool_pose(q)[0], p, atol=1e-15)
        model.update(q, dq)
        placed.update(q, dq)
        X = np.kron(np.eye(2), RB)
        np.testing.assert_allclose(placed.jacobian(), X @ model.jacobian(), atol=1e-12)
        np.testing.assert_allclose(placed.jdot_qdot(), X @ model.jdot_qdot(), atol=1e-10)
        np.testing.assert_allclose(placed.mass_matrix(), model.mass_matrix(), atol=1e-12)
        np.testing.assert_allclose(placed.coriolis(), model.coriolis(), atol=1e-10)
        # gravity stays -z in the world: in the base frame it is RBᵀ (0, 0, -9.81)
        tilted = pin.Model(model.model)
        tilted.gravity = pin.Motion(RB.T @ np.array([0, 0, -9.81]), np.zeros(3))
        g_ref = pin.computeGeneralizedGravity(tilted, tilted.createData(), q)
        np.testing.assert_allclose(placed.gravity(), g_ref, atol=1e-12)
        assert not np.allclose(placed.gravity(), model.gravity(), atol=1e-3)


# ---------------------------------------------------------------- differential kinematics


def test_jacobian_matches_finite_differences_of_fk(model):
    h = 1e-6
    for q, dq in random_states(5, seed=3):
        model.update(q, dq)
        J = model.jacobian()
        J_fd = np.zeros((6, 7))
        for i in range(7):
            dq_i = np.zeros(7)
            dq_i[i] = h
            p1, R1 = model.tool_pose(q + dq_i)
            p0, R0 = model.tool_pose(q - dq_i)
            J_fd[:3, i] = (p1 - p0) / (2 * h)
            J_fd[3:, i] = pin.log3(R1 @ R0.T) / (2 * h)  # world-frame angular velocity
        np.testing.assert_allclose(J, J_fd, atol=1e-8)
        np.testing.assert_allclose(J, model.tool_jacobian(q), atol=1e-15)


def test_jdot_qdot_matches_finite_differences_of_j_qdot(model):
    h = 1e-6
    for q, dq in random_states(5, seed=4):
        model.update(q, dq)
        drift = model.jdot_qdot().copy()
        Jp = model.tool_jacobian(q + h * dq)
        Jm = model.tool_jacobian(q - h * dq)
        drift_fd = (Jp - Jm) @ dq / (2 * h)
        np.testing.assert_allclose(drift, drift_fd, atol=1e-6 * max(1.0, np.abs(drift_fd).max()))


# ---------------------------------------------------------------- dynamics vs PyBullet


def test_mass_matrix_is_symmetric_positive_definite_and_read_only(model):
    for q, dq in random_states(5, seed=5):
        model.update(q, dq)
        M = model.mass_matrix()
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        with pytest.raises(ValueError):
            M[0, 0] = 1.0
        h = model.nonlinear_effects()
        np.testing.assert_allclose(h, model.coriolis() + model.gravity(), atol=1e-14)
        rnea = pin.rnea(model.model, model.model.createData(), q, dq, np.zeros(7))
        np.testing.assert_allclose(h, rnea, atol=1e-12)
    with pytest.raises(RuntimeError):
        PandaModel().jacobian()


def test_pybullet_and_pinocchio_agree_on_j_m_g_h(model, bullet):
    body, cid = bullet["body"], bullet["cid"]
    tcp, hand = bullet["links"][panda.TOOL_FRAME], bullet["links"]["panda_hand"]
    zeros = [0.0] * 9
    worst = dict(J=0.0, M=0.0, g=0.0, h=0.0)
    for q, dq in random_states(20, seed=6):
        model.update(q, dq)
        q9, dq9 = bullet_set(bullet, q, dq)
        # the fixed panda_hand_tcp link, and the hand link with the 0.1034 m offset
        for link, offset in ((tcp, [0, 0, 0]), (hand, [0, 0, 0.1034])):
            Jl, Ja = pb.calculateJacobian(body, link, offset, q9, zeros, zeros, physicsClientId=cid)
            J = np.vstack([np.array(Jl)[:, :7], np.array(Ja)[:, :7]])
            worst["J"] = max(worst["J"], np.abs(J - model.jacobian()).max())
        M = np.array(pb.calculateMassMatrix(body, q9, physicsClientId=cid))[:7, :7]
        worst["M"] = max(worst["M"], np.abs(M - model.mass_matrix()).max())
        g = np.array(pb.calculateInverseDynamics(body, q9, zeros, zeros, physicsClientId=cid))
        worst["g"] = max(worst["g"], np.abs(g[:7] - model.gravity()).max())
        h = np.array(pb.calculateInverseDynamics(body, q9, dq9, zeros, physicsClientId=cid))
        worst["h"] = max(worst["h"], np.abs(h[:7] - model.nonlinear_effects()).max())
    print("PyBullet vs Pinocchio, max abs difference:", worst)
    assert max(worst.values()) < 1e-10, worst


def test_one_pybullet_step_matches_aba(model, bullet):
    """Torque control, 1 ms semi-implicit Euler step: v+ = v + a dt, q+ = q + v+ dt."""
    body, cid, movable = bullet["body"], bullet["cid"], bullet["movable"]
    full = pin.buildModelFromUrdf(str(panda.urdf_path()))
    full_data = full.createData()
    dt = 1e-3
    rng = np.random.default_rng(7)
    worst = 0.0
    for q, dq in random_states(10, seed=7, margin=0.2):  # away from the joint limits
        tau = rng.uniform(-0.2, 0.2) * panda.TAU_MAX
        ddq = pin.aba(model.model, model.model.createData(), q, dq, tau)
        # finger forces that keep the (PyBullet-free) fingers still: the locked joints'
        # constraint forces, from the full 9-DoF model
        q9, dq9 = np.r_[q, FINGER, FINGER], np.r_[dq, 0.0, 0.0]
        tau9 = pin.rnea(full, full_data, q9, dq9, np.r_[ddq, 0.0, 0.0])
        np.testing.assert_allclose(tau9[:7], tau, atol=1e-10)
        bullet_set(bullet, q, dq)
        pb.setJointMotorControlArray(
            body, movable, pb.TORQUE_CONTROL, forces=tau9.tolist(), physicsClientId=cid
        )
        pb.stepSimulation(physicsClientId=cid)
        states = pb.getJointStates(body, movable, physicsClientId=cid)
        q_next = np.array([s[0] for s in states])
        dq_next = np.array([s[1] for s in states])
        ddq_bullet = (dq_next - dq9) / dt
        np.testing.assert_allclose(q_next, q9 + dq_next * dt, atol=1e-12)
        worst = max(worst, np.abs(ddq_bullet - np.r_[ddq, 0.0, 0.0]).max())
    print("PyBullet step vs ABA, max |Δq̈| (rad/s²):", worst)
    assert worst < 1e-9


def test_pybullet_copy_keeps_link_indices_and_mass(bullet):
    body, cid = bullet["body"], bullet["cid"]
    links = bullet["links"]
    assert [links[f"panda_link{i}"] for i in range(1, 8)] == list(range(7))
    assert links[panda.TOOL_FRAME] == 9
    assert bullet["movable"] == [0, 1, 2, 3, 4, 5, 6, 10, 11]
    mass = sum(pb.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(len(links)))
    full = pin.buildModelFromUrdf(str(panda.urdf_path()))
    assert mass == pytest.approx(sum(i.mass for i in full.inertias[1:]), abs=1e-12)


def test_pybullet_urdf_copy_is_cached_and_loadable(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = panda.pybullet_urdf_path()
    assert path.parent == tmp_path / "fondue"
    assert panda.package_version() in path.name
    text = path.read_text()
    assert "package://" not in text and ".dae" not in text
    mtime = path.stat().st_mtime_ns
    assert panda.pybullet_urdf_path() == path and path.stat().st_mtime_ns == mtime
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(
            str(path), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        assert pb.getNumJoints(body, physicsClientId=cid) == 19  # 12 URDF joints + 7 inertia links
    finally:
        pb.disconnect(cid)


# ---------------------------------------------------------------- operational space


def test_operational_space_terms_follow_the_thesis(model):
    for q, dq in random_states(10, seed=8):
        model.update(q, dq)
        if model.damping_lambda2() > 0:
            continue
        J, M, Jd = model.jacobian(), model.mass_matrix(), model.jdot_qdot()
        Minv = np.linalg.inv(M)
        Lambda = np.linalg.inv(J @ Minv @ J.T)
        np.testing.assert_allclose(model.mass_matrix_inverse(), Minv, rtol=1e-9, atol=1e-9)
        scale = np.abs(Lambda).max()
        np.testing.assert_allclose(model.task_inertia(), Lambda, atol=1e-9 * scale)
        mu = Lambda @ (J @ Minv @ model.coriolis() - Jd)
        p = Lambda @ J @ Minv @ model.gravity()
        np.testing.assert_allclose(model.task_coriolis(), mu, atol=1e-9 * max(1, np.abs(mu).max()))
        np.testing.assert_allclose(model.task_gravity(), p, atol=1e-9 * max(1, np.abs(p).max()))


def test_operational_space_control_produces_the_commanded_acceleration(model):
    """τ = Jᵀ (Λ a + μ + p) gives J q̈ + J̇ q̇ = a under the true dynamics (ABA)."""
    rng = np.random.default_rng(9)
    data = model.model.createData()
    checked = 0
    for q, dq in random_states(10, seed=9):
        model.update(q, dq)
        if model.damping_lambda2() > 0:
            continue
        a = rng.normal(size=6)
        F = model.task_inertia() @ a + model.task_coriolis() + model.task_gravity()
        ddq = pin.aba(model.model, data, q, dq, model.jacobian().T @ F)
        np.testing.assert_allclose(model.jacobian() @ ddq + model.jdot_qdot(), a, atol=1e-7)
        checked += 1
    assert checked >= 5


def test_weighted_pseudo_inverse_identities(model):
    for q, dq in random_states(10, seed=10):
        model.update(q, dq)
        if model.damping_lambda2() > 0:
            continue
        J, Minv = model.jacobian(), model.mass_matrix_inverse()
        Jp = model.weighted_pinv()
        np.testing.assert_allclose(J @ Jp, np.eye(6), atol=1e-9)
        N = model.nullspace()
        np.testing.assert_allclose(N @ Jp, 0, atol=1e-9)
        np.testing.assert_allclose(J @ N, 0, atol=1e-9)
        np.testing.assert_allclose(N @ N, N, atol=1e-9)
        Nt = model.torque_nullspace()
        np.testing.assert_allclose(J @ Minv @ Nt, 0, atol=1e-9)  # dynamic consistency
        np.testing.assert_allclose(Nt, N.T, atol=0)
        # the same from the free functions, and W = I is the Moore-Penrose inverse
        np.testing.assert_allclose(weighted_pinv(J, model.mass_matrix()), Jp, rtol=1e-8, atol=1e-8)
        if np.linalg.svd(J, compute_uv=False)[-1] > DEFAULT_DAMPING.threshold:
            J_mp = weighted_pinv(J)
            np.testing.assert_allclose(J_mp, np.linalg.pinv(J), atol=1e-9)
            N_mp = np.eye(7) - np.linalg.pinv(J) @ J
            np.testing.assert_allclose(nullspace(J, J_mp), N_mp, atol=1e-9)
            np.testing.assert_allclose(torque_nullspace(J, J_mp), nullspace(J, J_mp).T, atol=0)



def test_damping_rises_near_singularities(model):
    rule = Damping(threshold=0.05, max_damping=0.05)
    assert rule.lambda2(0.06) == 0.0 and rule.lambda2(0.05) == 0.0
    assert rule.lambda2(0.0) == pytest.approx(0.05**2)
    assert 0 < rule.lambda2(0.04) < rule.lambda2(0.01) < rule.lambda2(0.0)
    # a singular configuration (found numerically: elbow folded at its limit,
    # σ_min(J M^-1/2) = 2.5e-5): λ² is almost λ_max² and Λ stays bounded by 1/λ²
    q = np.array([-0.952, 0.0, 0.94, -3.0718, -0.108, -0.0175, 2.8973])
    model.update(q, np.zeros(7))
    assert model.damping_lambda2() == pytest.approx(DEFAULT_DAMPING.max_damping**2, rel=1e-3)
    eps = DEFAULT_DAMPING.threshold
    assert np.linalg.eigvalsh(model.task_inertia()).max() == pytest.approx(1 / eps**2, rel=1e-6)
    assert np.all(np.isfinite(model.weighted_pinv()))
    # a constant damping λ
    J = model.jacobian()
    Jp = model.weighted_pinv(J, np.eye(7), damping=0.1)
    np.testing.assert_allclose(Jp, J.T @ np.linalg.inv(J @ J.T + 0.01 * np.eye(6)), atol=1e-12)
