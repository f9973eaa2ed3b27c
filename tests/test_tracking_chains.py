"""Chained motions: each starts where the previous one left the arm, so the joint
configuration drifts through the redundancy and the posture's nullspace term has work to
do. The trackers must not move a joint faster than its limit when the plan itself is slow.

The chain is the FondueBot's first two motions (tasks/fondue.yaml on tasks/scenes/
fonduebot.yaml, the bottle in the scene's place): reach the bottle from the side, the hand
turning 90°, then lift it. With the dynamically consistent (M-weighted) posture torque the
first motion stopped ``osc`` and ``mpc`` at 2.7 s ("joint 3 moved at 2.20 rad/s"): the
self-motion ran away, joints 1 and 3 counter-rotating (see :mod:`fondue_cli.tracking.
priority`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.logs.record import TRACK
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.run.loop import run_task
from fondue_cli.run.report import build_report
from fondue_cli.task.load import load_task_text
from fondue_cli.tracking.posture import Posture
from fondue_cli.tracking.priority import Resolver

REACH = """fondue: 1
name: reach-the-bottle
duration: 5.0
planner: {knot_dt: 0.01}
arms:
  right:
    base: {position: [0.0, -0.45, 0.0]}
    start: home
    goal: {position: [0.45, -0.32, 0.11], orientation: {rpy_deg: [0, 90, 0]}}
constraints:
  - {type: approach, arm: right, at: 0.7, axis: [-1, 0, 0], distance: 0.10}
  - {type: halfspace, arm: right, normal: [0, 0, 1], offset: 0.03}
"""

LIFT = """fondue: 1
name: lift-the-bottle
duration: 1.5
planner: {knot_dt: 0.01}
arms:
  right:
    base: {position: [0.0, -0.45, 0.0]}
    goal: {position: [0.45, -0.32, 0.23]}
"""


@pytest.mark.parametrize("controller", ["osc", "mpc", "ik"])
def test_a_chain_of_motions_keeps_every_joint_well_below_its_velocity_limit(controller):
    tasks = [load_task_text(REACH, "reach.yaml"), load_task_text(LIFT, "lift.yaml")]
    arm = tasks[0].arms["right"]
    with SimBackend([ArmSpec("right", arm.base_position, arm.base_orientation)], dt=1e-3) as sim:
        for task in tasks:  # the second starts where the first left the arm
            result = run_task(task, sim, controller)
            report = build_report(result)
            assert report["ok"], (task.name, controller, report["reason"])
            a = report["arms"]["right"]
            # the plan peaks at 0.15 m/s and 0.7 rad/s: so do the joints, about (the
            # M-weighted posture reached 101 % of joint 3's limit)
            assert a["peak_joint_velocity_fraction"] < 0.6, (task.name, controller, a)
            assert a["position_error_m"]["max"] < 10e-6, (task.name, controller, a)
            assert a["orientation_error_rad"]["max"] < 5e-5, (task.name, controller, a)
            rec = result.record.arms["right"].arrays()
            q = rec["q"][rec["phase"] == TRACK]
            assert np.min(np.minimum(q - panda.Q_MIN, panda.Q_MAX - q)) > 0.1, (task.name, controller)


# the chain's first motion at 1.9 s with the M-weighted posture (osc), the posture READY_Q
Q_DRIFT = np.array([0.28, -0.663, 0.335, -2.875, -0.555, 2.044, 0.877])
BASE_RIGHT = (np.array([0.0, -0.45, 0.0]), np.eye(3))


def _null_direction(model: PandaModel, e: np.ndarray) -> np.ndarray:
    """The unit kernel vector n of J, signed so that nᵀe > 0."""
    n = np.linalg.svd(model.jacobian())[2][-1]
    return n if n @ e > 0 else -n


def test_the_posture_torque_moves_the_self_motion_down_the_posture_error():
    """With a 6-D task the self-motion is one direction n. The posture must accelerate it
    along the descent of ‖q_s − q‖² (the sign of nᵀ(q_s − q)); the M-weighted q̈₀ = k² e
    projected with N_M follows the sign of nᵀM e instead, which here is the other one."""
    model = PandaModel(base=BASE_RIGHT)
    model.update(Q_DRIFT, np.zeros(7))
    posture = Posture(panda.READY_Q, 5.0)
    e = posture.error(Q_DRIFT).copy()
    n = _null_direction(model, e)
    M = model.mass_matrix()
    assert n @ e > 0.05 and n @ M @ e < 0  # the two metrics disagree here
    data = model.model.createData()
    a = model.jdot_qdot().copy()  # zero task acceleration: the motion is pure self-motion

    def nullspace_acceleration(ddq0):
        res, tau = Resolver("position"), np.zeros(7)
        res.torque(model, a, ddq0, tau)
        ddq = pin.aba(model.model, data, Q_DRIFT, np.zeros(7), tau)
        np.testing.assert_allclose(model.jacobian() @ ddq + model.jdot_qdot(), a, atol=1e-9)  # the task holds
        return ddq

    old = nullspace_acceleration(25.0 * e)  # the M-weighted spring of the thesis
    res = Resolver("position")
    new = nullspace_acceleration(res.nullspace_acceleration(model, 2.5 * e, np.zeros(7), 10.0))
    assert n @ old < 0 < n @ new
    # the orthogonal projection: exactly 2k · N(k e/2) = k² n nᵀe, unbounded here
    np.testing.assert_allclose(new, 25.0 * (n @ e) * n, rtol=0.02, atol=1e-6)


def test_the_posture_is_bounded_after_the_projection():
    """A far posture (‖k e‖ ≈ 7 rad/s, joint 4 in its limit's band too) projects to a
    self-motion of 0.39 rad/s here: bounded to 0.2 rad/s it keeps its direction; a near one
    is not touched. Bounding k e *before* the projection would have left 0.39 × 0.2/6.8."""
    model = PandaModel(base=BASE_RIGHT)
    model.update(Q_DRIFT, np.zeros(7))
    far = Posture(panda.READY_Q, 5.0)
    v0 = far.velocity(Q_DRIFT).copy()
    assert np.linalg.norm(v0) > 5.0
    res, dq, bound = Resolver("position", weighted=False), np.zeros(7), 0.2
    res.velocity(model, np.zeros(6), v0, dq, max_speed=bound)
    assert 0.99 * bound < np.linalg.norm(dq) <= bound  # (N removes N_λ's small leak)
    assert res.posture_speed > 1.5 * bound  # what it asked for
    np.testing.assert_allclose(model.jacobian() @ dq, 0.0, atol=1e-12)
    unbounded = np.zeros(7)
    Resolver("position", weighted=False).velocity(model, np.zeros(6), v0, unbounded)
    assert np.linalg.norm(unbounded) == pytest.approx(res.posture_speed, rel=0.01)
    np.testing.assert_allclose(dq / np.linalg.norm(dq), unbounded / np.linalg.norm(unbounded), atol=1e-12)
    near = Posture(Q_DRIFT + 0.01, 5.0)
    res.velocity(model, np.zeros(6), near.velocity(Q_DRIFT), dq, max_speed=bound)
    assert res.posture_speed == -1.0  # within the bound
    P = np.eye(7) - np.linalg.pinv(model.jacobian()) @ model.jacobian()
    np.testing.assert_allclose(dq, P @ near.velocity(Q_DRIFT), atol=1e-12)
    # torque control: the nullspace velocity the damper aims at is bounded the same way
    x0 = Resolver("position").nullspace_acceleration(model, 0.5 * v0, np.zeros(7), 10.0, 0.5 * bound)
    assert np.linalg.norm(x0) == pytest.approx(10.0 * 0.5 * bound, rel=1e-9)


def test_the_posture_keeps_away_from_the_joint_limits():
    """Within ``margin`` of a limit the posture's descent direction points away from it,
    continuously from the band's edge; elsewhere it is q_s − q; q_s itself is clipped out
    of the bands."""
    lim = panda.Q_MIN, panda.Q_MAX
    P = Posture(panda.READY_Q, 5.0)
    q = np.array(panda.READY_Q)
    np.testing.assert_allclose(P.error(q), 0.0, atol=1e-12)
    for j in range(7):
        for side, limit in ((-1, lim[0][j]), (1, lim[1][j])):
            edge = limit - side * P.margin
            prev = None
            depths = np.linspace(-0.05, P.margin, 31)  # outside the band, then into it
            for depth in depths:
                q = np.array(panda.READY_Q)
                q[j] = edge + side * depth
                ej = float(P.error(q)[j])
                attraction = panda.READY_Q[j] - q[j]
                if depth <= 0:
                    assert ej == pytest.approx(attraction, abs=1e-12)
                else:
                    assert ej == pytest.approx(attraction - side * P.barrier * depth, abs=1e-12)
                    assert -side * ej > 0  # away from the limit
                if prev is not None:
                    assert abs(ej - prev) <= (1 + P.barrier) * (depths[1] - depths[0]) + 1e-12  # continuous
                prev = ej
    near = Posture(np.array(panda.Q_MAX) - 0.01, 5.0)
    np.testing.assert_allclose(near.q_stable, np.array(panda.Q_MAX) - near.margin)


def _path_to_singularity(n: int = 4001):
    """A straight joint path from a regular configuration to the singular one of
    test_robot_model (joint 4 at its limit, joints 6 and 7 at theirs)."""
    q0 = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 0.6, 0.7])
    q1 = np.array([-0.952, 0.0, 0.94, -3.0718, -0.108, -0.0175, 2.8973])
    return [q0 + s * (q1 - q0) for s in np.linspace(0.0, 1.0, n)]


@pytest.mark.parametrize("weighted", [True, False])
def test_the_resolution_is_continuous_across_the_damping_threshold(weighted):
    """The Resolver switches from the undamped stacked solution to the damped hierarchy
    where σ_min crosses the threshold; there λ² = 0 in both, so the command does not jump:
    the step across the switch is no larger than the steps around it."""
    model = PandaModel()
    a = np.array([0.2, -0.1, 0.3, 0.5, -0.4, 0.2])
    e = np.array([0.5, -0.3, 0.4, 0.2, -0.6, 0.3, 0.1])
    res = Resolver("position", weighted=weighted)
    out, prev, stacked, steps = np.zeros(7), None, [], []
    for q in _path_to_singularity():
        model.update(q, np.zeros(7))
        if weighted:
            res.torque(model, a, res.nullspace_acceleration(model, 2.5 * e, np.zeros(7), 10.0, 1.0), out)
        else:
            res.velocity(model, a, 5.0 * e, out, 1.0)
        if prev is not None:
            steps.append(np.abs(out - prev).max())
        prev = out.copy()
        stacked.append(res.stacked)
    flips = [i for i in range(1, len(stacked)) if stacked[i] != stacked[i - 1]]
    assert len(flips) == 1 and stacked[0] and not stacked[-1], flips
    i = flips[0] - 1  # steps[i] goes from the last stacked sample to the first damped one
    around = np.array(steps[i - 20:i] + steps[i + 1:i + 21])
    assert steps[i] < 1.5 * np.median(around), (steps[i], np.median(around))
