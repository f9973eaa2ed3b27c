"""The Franka backend: the real pylibfranka client against the FCI emulator (`fondue fci-sim`,
a separate process, lockstep clock) on 127.0.0.1 — connect and read, then every example task,
with the tracking accuracy of the PyBullet backend."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import TASKS

EXAMPLES = ["reach", "insert-peg", "two-arms-meet", "via-table", "vase", "speed-limit",
            "linear-general", "orientation-point-down", "bottle-tilt", "turn-180"]


pytestmark = pytest.mark.usefixtures("pylibfranka")


def test_connect_and_read():
    from fondue_cli.backends.base import RobotState
    from fondue_cli.backends.fci.testing import Emulator
    from fondue_cli.backends.franka import FrankaBackend
    from fondue_cli.robot import panda
    from fondue_cli.robot.model import PandaModel

    lines = []
    with Emulator(standard=True) as emu:  # fondue fci-sim's own address
        assert emu.addresses == ["127.0.0.1"]
        backend = FrankaBackend({"right": "127.0.0.1"}, {"right": PandaModel()}, log=lines.append)
        try:
            st = RobotState()
            backend.read(0, st)
            assert backend.arm_names == ("right",) and backend.name == "franka"
            assert backend.discretization.semi_implicit is False  # a continuous robot
            np.testing.assert_allclose(st.q, panda.READY_Q, atol=1e-6)  # float32 on the wire
            np.testing.assert_allclose(st.dq, 0.0, atol=1e-9)
            m = PandaModel()
            m.update(st.q, st.dq)
            np.testing.assert_allclose(st.tau, m.gravity(), atol=1e-4)  # held: τ_J = g(q)
            assert st.t == 0.0 and backend.time == 0.0  # control time starts with the motion
            assert backend.realtime == "ignore" and "loopback" in backend.realtime_why
            robots = backend.robots_figures()["right"]
            assert robots["fci_protocol"] == 10 and robots["mode_at_start"] == "idle"
            assert robots["gravity_model_difference_nm"] < 1e-4
        finally:
            backend.close()
    assert any("connected" in line and "real-time scheduling ignore" in line for line in lines)
    assert "arm 1: client 127.0.0.1 connected" in emu.log


def _sim_report(task):
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.run.loop import run_task
    from fondue_cli.run.report import build_report

    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    with SimBackend(specs, dt=task.dt, objects=task.objects.values()) as sim:
        return build_report(run_task(task, sim))


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_tracks_like_the_simulator(name):
    """The task's default tracker at 1 kHz through pylibfranka; the emulated robot adds gravity
    itself, limits the torque rate (1000 N m/s) and reports float32 states."""
    from fondue_cli.backends.fci.testing import Emulator
    from fondue_cli.run.robots import run_on_robots
    from fondue_cli.task.load import load_task

    path = str(TASKS / f"{name}.yaml")
    task = load_task(path)
    sim = _sim_report(task)
    with Emulator(["--task", path, "--quiet"], arms=len(task.arms)) as emu:
        robots = dict(zip(task.arms, emu.addresses))
        run = run_on_robots(task, robots)
    r = run.report
    assert r["ok"] and sim["ok"], r["reason"]
    assert r["backend"] == "franka" and r["controller"] == sim["controller"]
    assert r["duration_s"] == pytest.approx(task.duration)
    for arm in task.arms:
        f, s = r["arms"][arm], sim["arms"][arm]
        fp, sp = f["position_error_m"], s["position_error_m"]
        # sub-micrometre like the simulator; the few µm more at most come from the torque-rate
        # limit at the plan's first samples (the plan starts with its largest acceleration)
        assert fp["median"] < sp["median"] + 2e-7, (fp, sp)
        assert fp["max"] < sp["max"] + 4e-5, (fp, sp)
        assert fp["final"] < 1e-6
        # and the orientation within the tracking target (5e-5 rad, README "Tracking") of the
        # simulator's: the torque-rate limit's transient at the start turns the hand by ~2e-5 rad
        assert f["orientation_error_rad"]["max"] < s["orientation_error_rad"]["max"] + 5e-5
        assert f["peak_torque_fraction"] == pytest.approx(s["peak_torque_fraction"], abs=0.02)
        rt = r["realtime"]
        assert rt["missed_cycles"][arm] == 0  # lockstep: the robot waits for every command
        assert rt["command_success_rate"][arm]["min"] >= 0.98
    assert rt["cycles"] == task.duration * 1000 + 1
    assert rt["cycle_us"]["median"] > 0 and rt["compute_us"]["median"] > 0
    assert run.fault is None


def test_velocity_control_and_the_mpc_tracker():
    """ik commands joint velocities (the robot's internal controller follows them), mpc torques."""
    from fondue_cli.backends.fci.testing import Emulator
    from fondue_cli.run.robots import run_on_robots
    from fondue_cli.task.load import load_task

    task = load_task(str(TASKS / "reach.yaml"))
    with Emulator() as emu:
        ik = run_on_robots(task, {"right": emu.addresses[0]}, "ik").report
        mpc = run_on_robots(task, {"right": emu.addresses[0]}, "mpc").report
    assert "joint velocity control started" in emu.log and "torque control started" in emu.log
    for r, name in ((ik, "ik"), (mpc, "mpc")):
        assert r["ok"] and r["controller"] == name, r["reason"]
        pe = r["arms"]["right"]["position_error_m"]
        assert pe["median"] < 2e-7 and pe["max"] < 1e-5
    assert ik["arms"]["right"]["peak_joint_velocity_fraction"] < 0.95  # the backend's own margin
