"""The FR3 beside the Panda (issue 14, item 6): ``robot: fr3`` per arm in a task gives the
arm the FR3's joint limits (Franka's "Limits for Franka Research 3") on the same kinematics,
in the planner's joint figures, the run's approach and guards and the franka backend's
command limits."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.backends.franka_limits import VELOCITY_MARGIN, CommandLimits
from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.planning.verdict import feasible_plan
from fondue_cli.robot import panda
from fondue_cli.robot.model import FR3_LIMITS, PANDA_LIMITS, PandaModel, identify
from fondue_cli.run.loop import Run, arm_models
from fondue_cli.task.load import load_task

TASK = """fondue: 1
name: reach-fr3
duration: 1.5
planner: {knot_dt: 0.01}
arms:
  right:
    robot: ROBOT
    start: home
    goal: {position: [0.55, 0.20, 0.25]}
"""


def _task(tmp_path, robot="fr3"):
    path = tmp_path / "t.yaml"
    path.write_text(TASK.replace("ROBOT", robot))
    return path


def test_the_fr3_has_the_panda_kinematics_and_its_own_limits():
    fr3, pd = PandaModel(robot="fr3"), PandaModel()
    assert fr3.limits is FR3_LIMITS and pd.limits is PANDA_LIMITS
    q = np.array(panda.READY_Q)
    for a, b in zip(fr3.tool_pose(q), pd.tool_pose(q)):
        np.testing.assert_array_equal(a, b)
    assert FR3_LIMITS.q_min[5] == 0.5445 and FR3_LIMITS.dq_max[4] == 5.26 and (FR3_LIMITS.ddq_max == 10).all()
    assert identify(FR3_LIMITS.q_min, FR3_LIMITS.q_max, FR3_LIMITS.dq_max) == "fr3"
    assert identify(PANDA_LIMITS.q_min, PANDA_LIMITS.q_max, PANDA_LIMITS.dq_max) == "panda"
    assert identify(PANDA_LIMITS.q_min, FR3_LIMITS.q_max, PANDA_LIMITS.dq_max) is None
    lim = CommandLimits(0.001, FR3_LIMITS)
    np.testing.assert_allclose(lim.v_max, VELOCITY_MARGIN * FR3_LIMITS.dq_max)
    np.testing.assert_allclose(lim.q_lo, FR3_LIMITS.q_min + 0.01)


def test_an_unknown_robot_is_a_clear_error(tmp_path, run_cli):
    res = run_cli("validate", "--no-plan", str(_task(tmp_path, "fr4")))
    assert res.code == 2
    assert "arms.right.robot" in res.err and "fr3" in res.err and "panda" in res.err
    assert "Traceback" not in res.err


def test_robot_fr3_flows_into_the_plan_and_the_run(tmp_path):
    task = load_task(_task(tmp_path))
    assert task.arms["right"].robot == "fr3"
    assert arm_models(task)["right"].limits is FR3_LIMITS
    plan = feasible_plan(task)
    jt = plan.joints["right"]
    # the joint figures are fractions of the FR3's velocity limits
    assert jt.peak_speed[0] == pytest.approx(float(np.max(np.abs(jt.dq) / FR3_LIMITS.dq_max)), rel=1e-9)
    spec = ArmSpec("right", task.arms["right"].base_position, task.arms["right"].base_orientation,
                   q0=np.array(panda.READY_Q) + 0.2, robot="fr3")
    with SimBackend([spec]) as sim:
        run = Run(plan, sim)
        assert run.guards[0].limits is FR3_LIMITS
        path = run.paths[0]
        assert (np.abs(path.table[1]) <= 0.3 * FR3_LIMITS.dq_max + 1e-12).all()
        result = run.run()
    assert result.outcome.exit_code == 0, result.outcome.reason
    from fondue_cli.run.report import arm_figures

    dq = result.record.arms["right"].arrays()["dq"]  # torque control (osc): the measured speeds
    assert arm_figures(result)["right"]["peak_joint_velocity_fraction"] == \
        pytest.approx(float(np.max(np.abs(dq) / FR3_LIMITS.dq_max)), rel=1e-12)


def test_a_posture_outside_the_fr3_range_is_refused_for_an_fr3_arm(tmp_path, run_cli):
    """The Panda's joint 6 goes down to -0.0175 rad, the FR3's to 0.5445: a posture at 0.3 is
    a Panda's but no FR3's."""
    text = TASK + "tracking: {posture: [0.0, -0.785, 0.0, -2.356, 0.0, 0.3, 0.785]}\n"
    for robot, code in (("panda", 0), ("fr3", 2)):
        path = tmp_path / f"{robot}.yaml"
        path.write_text(text.replace("ROBOT", robot))
        res = run_cli("validate", "--no-plan", str(path))
        assert res.code == code, res.err
    assert "joint 6 outside the FR3's joint range" in res.err and "0.5445" in res.err
