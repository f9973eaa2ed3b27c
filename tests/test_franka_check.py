"""`fondue check --backend franka`, and the messages of the franka commands for user mistakes."""

from __future__ import annotations

import json

import pytest

from conftest import TASKS, need_pylibfranka

REACH = str(TASKS / "reach.yaml")


def test_check_reports_a_healthy_robot(run_cli, tmp_path):
    need_pylibfranka()
    from fondue_cli.backends.fci.testing import Emulator

    js, md = tmp_path / "check.json", tmp_path / "check.md"
    with Emulator() as emu:
        res = run_cli("check", "--backend", "franka", "--robot", emu.addresses[0], "--json", str(js),
                      "--markdown", str(md))
    assert res.code == 0, res.err
    report = json.loads(js.read_text())
    assert report["ok"] is True
    by_name = {c["check"].split(": ", 1)[-1]: c for c in report["checks"]}
    assert by_name["firmware/library"]["status"] == "ok"
    assert "protocol v10" in by_name["firmware/library"]["detail"]
    assert by_name["robot model"]["status"] == "ok"
    assert by_name["joint positions"]["status"] == "ok"
    assert by_name["robot mode"]["detail"] == "idle"
    assert by_name["dynamics model"]["status"] == "ok"
    motion = by_name["tiny motion"]
    assert motion["status"] == "ok" and "0 missed cycles" in motion["detail"], motion
    robot = report["robots"][0]
    assert robot["motion"]["return_error_rad"] < 1e-3 and robot["motion"]["max_error_rad"] < 1e-3
    assert report["environment"]["pylibfranka"] == "0.21.3"
    text = md.read_text()
    assert text.startswith("# fondue check: franka") and "| tiny motion" not in text  # named per arm
    assert f"arm1 ({emu.addresses[0]}): tiny motion | ok" in text
    assert "joint velocity control started" in emu.log and "motion finished" in emu.log


def test_check_without_a_robot_says_what_to_check(run_cli):
    need_pylibfranka()
    from fondue_cli.backends.fci.testing import free_loopback

    res = run_cli("check", "--robot", free_loopback(1)[0], "--no-motion")
    assert res.code == 1 and "Traceback" not in res.err
    assert "FAIL" in res.out and "connection refused" in res.out and "FCI" in res.out


def test_run_franka_needs_an_address_per_arm(run_cli):
    res = run_cli("run", REACH, "--backend", "franka")
    assert res.code == 2 and "no robot address for arm 'right'" in res.err
    assert "--robot right=ADDRESS" in res.err
    res = run_cli("run", REACH, "--backend", "franka", "--robot", "left=127.0.0.1")
    assert res.code == 2 and "the task has no arm 'left'" in res.err
    res = run_cli("run", REACH, "--robot", "right=127.0.0.1")
    assert res.code == 2 and "options of --backend franka" in res.err


def test_run_franka_against_nothing_is_a_clear_error(run_cli):
    need_pylibfranka()
    from fondue_cli.backends.fci.testing import free_loopback

    address = free_loopback(1)[0]
    res = run_cli("run", REACH, "--backend", "franka", "--robot", f"right={address}")
    assert res.code == 1 and "Traceback" not in res.err
    assert f"arm 'right' ({address})" in res.err and "connection refused" in res.err


def test_real_time_scheduling_is_enforced_when_asked(run_cli):
    """auto enforces it off loopback (a real robot) and ignores it for the emulator; enforced on
    a kernel without real-time capabilities, libfranka refuses and the message says what to do."""
    need_pylibfranka()
    from pathlib import Path

    from fondue_cli.backends.fci.testing import Emulator
    from fondue_cli.backends.franka_link import is_loopback

    assert is_loopback("127.0.0.2") and is_loopback("localhost") and not is_loopback("172.16.0.2")
    rt = Path("/sys/kernel/realtime")
    if rt.is_file() and rt.read_text().strip() == "1":
        pytest.skip("this kernel is real-time: libfranka would accept kEnforce")
    import os

    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with Emulator() as emu:
        res = run_cli("run", REACH, "--backend", "franka", "--robot", f"right={emu.addresses[0]}",
                      "--realtime", "enforce")
    assert res.code == 1 and "Traceback" not in res.err
    assert "real-time scheduling" in res.err and "--realtime ignore" in res.err
    assert "PREEMPT_RT" in res.err
    # libfranka raised this thread to SCHED_FIFO 99 before refusing the kernel: the failed run
    # puts it back, or every process started from here after it (a log reader) runs real-time
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_fci_sim_serves_loopback_only(run_cli):
    res = run_cli("fci-sim", "--address", "172.16.0.2")
    assert res.code == 2 and "not a loopback address" in res.err and "--allow-remote" in res.err
    res = run_cli("fci-sim", "--arms", "2", "--address", "127.0.0.1")
    assert res.code == 2 and "one per arm" in res.err
    res = run_cli("fci-sim", "--fault", "explode@1")
    assert res.code == 2 and "not a fault" in res.err


def test_the_fci_client_listens_for_states_on_the_interface_that_reaches_the_robot(monkeypatch):
    """Its UDP socket was bound to every interface (""); now to the TCP connection's own address."""
    import socket

    from fondue_cli.backends.fci.client import probe
    from fondue_cli.backends.fci.testing import Emulator

    bound = []
    real_bind = socket.socket.bind

    def bind(self, address):
        if self.type == socket.SOCK_DGRAM:
            bound.append(address)
        return real_bind(self, address)

    monkeypatch.setattr(socket.socket, "bind", bind)
    with Emulator() as emu:
        result = probe(emu.addresses[0], model=False)
    assert result.compatible and result.state is not None  # the states arrived on that socket
    import ipaddress

    assert len(bound) == 1 and bound[0][0] not in ("", "0.0.0.0")  # not every interface
    assert ipaddress.ip_address(bound[0][0]).is_loopback  # the interface that reaches this robot


@pytest.mark.parametrize("model", ["panda", "fr3"])
def test_check_says_which_robot_it_found(run_cli, tmp_path, model):
    """The FCI does not name the robot: its URDF's joint limits tell a Panda from an FR3
    (the emulator serves either), and the joint margins are the robot's."""
    need_pylibfranka()
    from fondue_cli.backends.fci.testing import Emulator

    js = tmp_path / "check.json"
    with Emulator(["--robot-model", model]) as emu:
        res = run_cli("check", "--backend", "franka", "--robot", emu.addresses[0], "--no-motion", "--json", str(js))
    assert res.code == 0, res.err
    report = json.loads(js.read_text())
    by_name = {c["check"].split(": ", 1)[-1]: c for c in report["checks"]}
    assert by_name["robot"]["status"] == "ok"
    assert by_name["robot"]["detail"].startswith({"panda": "a Panda (Franka Emika Robot, FER)",
                                                  "fr3": "an FR3 (Franka Research 3)"}[model])
    assert report["robots"][0]["robot"] == model
    # joint 6 at READY_Q = pi/2: 1.588 rad above the Panda's -0.0175, 1.026 above the FR3's 0.5445
    margin6 = report["robots"][0]["joint_margins_rad"][5]
    assert margin6 == pytest.approx({"panda": 1.5883, "fr3": 1.0263}[model], abs=2e-3)


def test_a_run_refuses_a_robot_that_is_not_the_tasks_and_runs_an_fr3_task_on_an_fr3(run_cli, tmp_path):
    need_pylibfranka()
    from fondue_cli.backends.fci.testing import Emulator

    with Emulator(["--robot-model", "fr3"]) as emu:
        res = run_cli("run", REACH, "--backend", "franka", "--robot", f"right={emu.addresses[0]}")
    assert res.code == 1 and "Traceback" not in res.err
    assert "the robot is an FR3 (its URDF's joint limits), the task's arm is robot: panda" in res.err
    assert "write robot: fr3 on arm 'right'" in res.err
    fr3 = tmp_path / "reach-fr3.yaml"
    fr3.write_text((TASKS / "reach.yaml").read_text().replace("robot: panda", "robot: fr3"))
    report = tmp_path / "run.json"
    with Emulator(["--task", str(fr3)]) as emu:  # the task's robot: fr3
        res = run_cli("run", str(fr3), "--backend", "franka", "--robot", f"right={emu.addresses[0]}",
                      "--report", str(report))
    assert res.code == 0, res.err
    run = json.loads(report.read_text())
    assert run["ok"] is True and run["stopped"] is False
