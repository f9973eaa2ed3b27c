"""Whole-arm plans, the joint half: every arm's joints follow its planned hand path exactly,
inside the Panda's limits, checked against Pinocchio at every sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.joint_figures import SINGULAR
from fondue_cli.planning.joint_rollout import project_one
from fondue_cli.planning.joint_samples import Arm, HandPath, null_vectors
from fondue_cli.planning.plan import plan_task
from fondue_cli.robot import panda
from fondue_cli.robot.batch import BatchKinematics, log3
from fondue_cli.robot.model import PandaModel
from fondue_cli.task.load import load_task, load_task_text

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p.stem for p in (ROOT / "tasks").glob("*.yaml") if p.stem != "fondue")


@pytest.fixture(scope="module")
def plans():
    return {name: plan_task(load_task(ROOT / "tasks" / f"{name}.yaml")) for name in EXAMPLES}


def test_batched_kinematics_is_pinocchio_to_round_off():
    base = (np.array([0.1, 0.45, 0.02]), pin.rpy.rpyToMatrix(0.1, -0.2, 0.3))
    model = PandaModel(base=base)
    kin = BatchKinematics(model)
    q = np.random.default_rng(3).uniform(panda.Q_MIN, panda.Q_MAX, (200, 7))
    p, R = kin.frame_pose(q)
    J = kin.jacobian(q)
    for k in range(len(q)):
        pk, Rk = model.tool_pose(q[k])
        assert np.abs(pk - p[k]).max() < 1e-14
        assert np.abs(Rk - R[k]).max() < 1e-14
        assert np.abs(model.tool_jacobian(q[k]) - J[k]).max() < 1e-13
    Rs = np.array([pin.exp3(w) for w in np.random.default_rng(4).normal(size=(300, 3))])
    Rs[0] = pin.exp3(np.array([0.0, 0.0, np.pi - 1e-5]))  # the branch near a half turn
    assert max(np.abs(log3(Rs[i]) - pin.log3(Rs[i])).max() for i in range(len(Rs))) < 1e-9


def test_null_vectors_span_the_self_motion():
    J = np.random.default_rng(5).normal(size=(40, 6, 7))
    n = null_vectors(J)
    assert np.abs(np.einsum("kij,kj->ki", J, n)).max() < 1e-12
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


@pytest.mark.parametrize("name", EXAMPLES)
def test_the_joints_put_the_tool_on_the_planned_pose_at_every_sample(plans, name):
    plan = plans[name]
    for arm, jt in plan.joints.items():
        a = plan.task.arms[arm]
        model = PandaModel(base=(a.base_position, quat.to_matrix(a.base_orientation)))
        s = plan.arms[arm].samples
        assert jt.q.shape == (len(s.t), 7) and jt.dq.shape == (len(s.t), 7)
        R_plan = quat.to_matrix(s.orientation)
        for k in range(len(s.t)):  # Pinocchio's own forward kinematics, every sample
            p, R = model.tool_pose(jt.q[k])
            assert np.linalg.norm(p - s.position[k]) < 1e-6, (arm, k)
            assert np.linalg.norm(pin.log3(R_plan[k] @ R.T)) < 1e-6, (arm, k)
        # the joint velocities move the tool as planned (J q̇ = [v; ω]) and are the q's rate
        J = BatchKinematics(model).jacobian(jt.q)
        nu = np.einsum("kij,kj->ki", J, jt.dq)
        assert np.abs(nu[:, :3] - s.velocity).max() < 1e-6
        assert np.abs(nu[:, 3:] - s.angular_velocity).max() < 1e-6
        rate = (jt.q[2:] - jt.q[:-2]) / (2 * plan.task.dt)
        assert np.abs(rate - jt.dq[1:-1]).max() < 1e-2 * max(1.0, np.abs(jt.dq).max())


@pytest.mark.parametrize("name", EXAMPLES)
def test_the_joints_stay_inside_the_limits(plans, name):
    plan = plans[name]
    dt = plan.task.dt
    for jt in plan.joints.values():
        assert np.all(jt.q >= panda.Q_MIN) and np.all(jt.q <= panda.Q_MAX)
        assert np.all(np.abs(jt.dq) <= panda.DQ_MAX)
        ddq = np.gradient(jt.dq, dt, axis=0)
        assert np.all(np.abs(ddq) <= panda.DDQ_MAX)
        assert np.all(np.abs(np.gradient(ddq, dt, axis=0)) <= panda.DDDQ_MAX)
        # the figures the summary reports are those of the trajectory
        margin = np.minimum(jt.q - panda.Q_MIN, panda.Q_MAX - jt.q) / (panda.Q_MAX - panda.Q_MIN)
        assert jt.limit_margin[0] == pytest.approx(margin.min())
        assert jt.peak_speed[0] == pytest.approx((np.abs(jt.dq) / panda.DQ_MAX).max())
        assert jt.min_singular_value[0] > SINGULAR


def test_a_fixed_start_is_kept_and_a_free_one_is_chosen():
    task = load_task(ROOT / "tasks" / "reach.yaml")
    start = plan_task(task).joints["right"].q[0]
    moved = start.copy()
    # the same start pose with the elbow elsewhere: a step along the self-motion, projected
    model = PandaModel()
    J = model.tool_jacobian(start)
    n = null_vectors(J[None])[0]
    arm = Arm("right", model, HandPath(task.dt, task.D, *_hand(plan_task(task, joints=False), "right")))
    moved, err = project_one(arm, start + 0.3 * n, 0, push=False)
    assert err < 1e-12 and np.abs(moved - start).max() > 0.1
    kept = plan_task(task, starts={"right": moved}, fixed_starts={"right"}).joints["right"]
    assert np.abs(kept.q[0] - moved).max() < 1e-12
    free = plan_task(task, starts={"right": moved}).joints["right"]
    assert np.abs(free.q[0] - kept.q[0]).max() > 0.0  # the start's self-motion is part of the plan


def _hand(plan, arm):
    s = plan.arms[arm].samples
    return s.position, quat.to_matrix(s.orientation), s.velocity, s.angular_velocity


FAST = """fondue: 1
name: fast
duration: {duration}
arms:
  right:
    start: home
    goal: {{position: [0.45, -0.45, 0.25], orientation: {{rpy_deg: [180, 0, 90]}}}}
"""


def test_a_motion_too_fast_for_the_joints_is_refused_with_its_figures():
    ok = plan_task(load_task_text(FAST.format(duration=3.0), "fast.yaml"))
    assert ok.joints["right"].peak_speed[0] < 1.0
    with pytest.raises(FondueError) as err:
        plan_task(load_task_text(FAST.format(duration=0.4), "fast.yaml"))
    assert err.value.exit_code == 3
    text = "\n".join(str(d) for d in err.value.diagnostics)
    assert "joint" in text and "limit" in text and "make the task's duration longer" in text
    assert "nearest target in time" in text and "of arm 'right'" in text and "fast.yaml:" in text


def test_the_plan_file_carries_the_joints(tmp_path, run_cli):
    import json

    out = tmp_path / "plan.json"
    r = run_cli("plan", str(ROOT / "tasks" / "two-arms-meet.yaml"), "-o", str(out))
    assert r.code == 0, r.err
    assert "joints: peak speed" in r.out and "nearest position limit" in r.out
    d = json.loads(out.read_text())
    for arm in ("left", "right"):
        j = d["arms"][arm]["joints"]
        assert j["names"] == list(panda.JOINT_NAMES)
        assert np.array(j["q"]).shape == (len(d["arms"][arm]["t"]), 7)
        assert np.array(j["dq"]).shape == (len(d["arms"][arm]["t"]), 7)
        assert 0.0 < j["peak_speed"]["fraction"] < 1.0
    r = run_cli("plan", str(ROOT / "tasks" / "two-arms-meet.yaml"), "-o", str(out), "--knots")
    d = json.loads(out.read_text())
    assert np.array(d["arms"]["left"]["joints"]["q"]).shape == (len(d["arms"]["left"]["t"]), 7)
