"""The PyBullet backend against the model: the velocity servo, torque steps, contacts,
pushes, and trackers on a rotating reference built here (the planner's orientations are
constant for now)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fondue_cli.backends.base import TORQUE, VELOCITY, Command
from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.robot import panda
from fondue_cli.robot.model import PANDA_LIMITS, PandaModel
from fondue_cli.task.model import SceneObject, Tracking
from fondue_cli.tracking import RobotState, make_tracker, safety

from test_tracking_units import rotating_reference

RIGHT = ArmSpec("right", np.zeros(3), np.array([1.0, 0, 0, 0]))


@pytest.fixture
def sim():
    with SimBackend([RIGHT], table=False) as backend:  # random configurations would hit it
        yield backend


def test_torque_step_matches_aba_and_velocity_servo_hits_its_command(sim):
    model = PandaModel()
    rng = np.random.default_rng(1)
    st = RobotState()
    for _ in range(3):
        q = rng.uniform(panda.Q_MIN + 0.3, panda.Q_MAX - 0.3)
        dq = rng.uniform(-0.5, 0.5, 7)
        sim.reset(0, q, dq)
        tau = rng.uniform(-0.1, 0.1, 7) * panda.TAU_MAX
        sim.write(0, Command(TORQUE, tau=tau))
        sim.step()
        sim.read(0, st)
        ddq = pin.aba(model.model, model.model.createData(), q, dq, tau)
        # fingers held by stiff position motors: exact to ~1e-6 of the acceleration
        np.testing.assert_allclose((st.dq - dq) / sim.dt, ddq, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(st.q, q + sim.dt * st.dq, atol=1e-12)  # semi-implicit Euler
        target = st.dq + rng.uniform(-0.01, 0.01, 7)
        sim.write(0, Command(VELOCITY, dq=target))
        q1 = st.q.copy()
        sim.step()
        sim.read(0, st)
        np.testing.assert_allclose(st.dq, target, atol=1e-7)  # (the held fingers: ~1e-8)
        np.testing.assert_allclose(st.q, q1 + sim.dt * target, atol=1e-12)
        assert np.abs(st.tau).max() > 0  # the servo's torque is reported


def test_contacts_name_the_bodies_and_the_table_under_the_base_is_not_one():
    box = SceneObject("block", np.array([0.31, 0.0, 0.45]), np.array([1.0, 0, 0, 0]),
                      {"type": "box", "size": np.array([0.1, 0.1, 0.1])})
    with SimBackend([RIGHT]) as sim:
        sim.step()
        assert sim.contact() is None  # the base stands on the table
    with SimBackend([RIGHT], objects=[box]) as sim:
        sim.step()
        c = sim.contact()
        assert c is not None and c.other == "object 'block'" and c.arm == "right"
        assert "block" in c.describe()


def run_reference(controller: str, ref_builder, *, model_error: float = 0.0, push=None, steps=None):
    """Track a hand-made reference from its start (no planner), return errors."""
    from fondue_cli.geometry import quaternion as quat
    from fondue_cli.robot.model_error import perturb_inertias
    from fondue_cli.tracking.joint_path import start_configuration

    with SimBackend([RIGHT], model_error=model_error) as sim:
        ref = ref_builder(sim.discretization)
        model = perturb_inertias(PandaModel(), model_error, 0)
        q0, pe, _ = start_configuration(model, ref.p[0], quat.to_matrix(ref.quat[0]), np.array(panda.READY_Q))
        assert pe < 1e-9
        sim.reset(0, q0)
        tr = make_tracker(controller, model, ref, Tracking(), q_start=q0)
        guard = safety.Guard(PANDA_LIMITS, tr.mode, sim.dt)
        tr.start(0.0)
        st = RobotState()
        n = steps or ref.n
        pos, ang = np.zeros(n), np.zeros(n)
        if push is not None:
            sim.push(0, *push)
        for k in range(n):
            sim.read(0, st)
            cmd = tr.step(st)
            assert guard.check(st, cmd) == safety.OK
            sim.write(0, cmd)
            pos[k], ang[k] = tr.position_error, tr.orientation_error
            sim.step()
        return pos, ang


@pytest.mark.parametrize("controller", ["ik", "osc", "mpc"])
def test_trackers_follow_a_rotating_reference_to_micrometres(controller):
    pos, ang = run_reference(controller, lambda d: rotating_reference(d, n=1500, angle=1.0))
    assert pos.max() < 10e-6, pos.max()
    assert ang.max() < 5e-5, ang.max()
