"""Faults on the way to the robot, injected in the FCI emulator: each run stops with a message
naming the robot and its own reason, never a traceback or a hang, and leaves a readable log."""

from __future__ import annotations

import json
import time

import pytest

from conftest import TASKS

REACH = str(TASKS / "reach.yaml")


pytestmark = pytest.mark.usefixtures("pylibfranka")


def _run(run_cli, tmp_path, emu, *extra, name="run"):
    log, report = tmp_path / f"{name}.mcap", tmp_path / f"{name}.json"
    res = run_cli("run", REACH, "--backend", "franka", "--robot", f"right={emu.addresses[0]}",
                  "--log", str(log), "--report", str(report), *extra)
    assert "Traceback" not in res.err and "internal error" not in res.err, res.err
    return res, log, (json.loads(report.read_text()) if report.exists() else None)


def _stop_events(log_path, samples: int = 100):
    from fondue_cli.logs.load import load_log

    data = load_log(log_path)
    assert data.arms["right"].t.size >= samples  # the samples up to the stop are in the log
    return [e for e in data.events if e.get("kind") == "stop"]


def test_a_torque_reflex_stops_the_run_then_recover_clears_it(run_cli, tmp_path):
    from fondue_cli.backends.fci.testing import Emulator

    with Emulator(["--fault", "torque-limit:0.3"]) as emu:
        res, log, report = _run(run_cli, tmp_path, emu)
        assert res.code == 4
        assert f"arm 'right' ({emu.addresses[0]})" in res.err and "reflex" in res.err
        assert "tau_J_range_violation" in res.err and "--recover" in res.err
        assert report["ok"] is False and report["stopped"] is True and report["stop_kind"] == "reflex"
        assert report["fault"]["errors"] == ["tau_J_range_violation"]
        assert 0 < report["duration_s"] < 2.0  # stopped during the motion
        (stop,) = _stop_events(log)
        assert "tau_J_range_violation" in stop["message"]
        # the robot stays in reflex: the next run refuses to start and says how to go on
        res2, _, _ = _run(run_cli, tmp_path, emu, name="again")
        assert res2.code == 4 and "reflex mode" in res2.err and "--recover" in res2.err
        # --recover clears it before the motion (and after the reflex that follows)
        res3, _, report3 = _run(run_cli, tmp_path, emu, "--recover", name="recovered")
        assert res3.code == 4 and report3["robots"]["right"]["recovered"] is True
        assert report3["robots"]["right"]["mode_at_start"] == "reflex"
    assert emu.log.count("automatic error recovery") == 2
    assert emu.log.count("reflex at t") == 2


def test_a_silent_robot_ends_the_run_instead_of_hanging(run_cli, tmp_path):
    """The robot stops answering and streaming, its connection left open: libfranka's state
    wait times out after 1 s (robot time here is the state the client last saw)."""
    from fondue_cli.backends.fci.testing import Emulator

    with Emulator(["--fault", "silent@0.5"]) as emu:
        res, log, report = _run(run_cli, tmp_path, emu)
    assert res.code == 4
    assert "stopped sending its state" in res.err and "UDP receive: Timeout" in res.err
    assert report["stop_kind"] == "network" and report["stopped"] is False
    # the emulator's 0.5 s also count the ticks before the first command: the backend saw fewer
    assert 0.3 < report["fault"]["t"] <= 0.502
    (stop,) = _stop_events(log)
    assert "stopped sending its state" in stop["message"]


def test_a_dropped_connection(run_cli, tmp_path):
    from fondue_cli.backends.fci.testing import Emulator

    with Emulator(["--fault", "drop-tcp@0.4"]) as emu:
        res, log, report = _run(run_cli, tmp_path, emu)
    # the watchdog saw the robot close its end (libfranka itself reports "server closed
    # connection" on its next command, or a UDP timeout if it was waiting for a state)
    assert res.code == 4 and "the robot closed the connection" in res.err
    assert 0.2 < report["fault"]["t"] <= 0.402
    assert len(_stop_events(log)) == 1


def test_a_command_the_robot_never_answers(run_cli, tmp_path, monkeypatch):
    """libfranka would wait for ever (and keep the GIL); fondue's watchdog process closes the
    connection after the deadline and the run says which command got no answer."""
    import fondue_cli.backends.franka as franka
    from fondue_cli.backends.fci.testing import Emulator

    monkeypatch.setattr(franka, "TIMEOUT_COMMAND", 0.5)
    with Emulator(["--fault", "ignore:move"]) as emu:  # the motion never starts
        res, log, report = _run(run_cli, tmp_path, emu)
    assert res.code == 4
    assert "did not answer (starting torque control) within 0.5 s" in res.err
    assert report["stop_kind"] == "timeout"
    assert "connection error" in emu.log  # the robot saw its connection reset
    assert len(_stop_events(log, samples=0)) == 1  # the plan and the stop (no sample: never moved)
    with Emulator(["--fault", "ignore:set_collision_behavior"]) as emu:  # before any motion
        res = run_cli("run", REACH, "--backend", "franka", "--robot", f"right={emu.addresses[0]}")
    assert res.code == 4 and "Traceback" not in res.err
    assert "did not answer (setting the collision behaviour) within 0.5 s" in res.err


def _wall_run(on_cycle, tmp_path):
    from fondue_cli.backends.fci.testing import Emulator
    from fondue_cli.logs.run_sink import McapSink
    from fondue_cli.run.robots import run_on_robots
    from fondue_cli.task.load import load_task

    task = load_task(REACH)
    log = tmp_path / "wall.mcap"
    sink = McapSink(log, task, info={"backend": "franka"})
    with Emulator(["--clock", "wall"]) as emu:
        run = run_on_robots(task, {"right": emu.addresses[0]}, sink=sink, log_file=str(log),
                            on_cycle=on_cycle)
    sink.finish(run.report)
    return run, log


def test_slow_tracker_steps_miss_cycles_and_the_report_says_so(tmp_path, monkeypatch):
    """Wall clock at 1 kHz: 10 tracker steps of 6 ms (every 200th of the plan's tracker) each
    miss cycles (about 5 when the emulator keeps pace; at least one however loaded the machine)."""
    import fondue_cli.run.loop as loop

    slow = []
    make = loop.make_tracker

    class Slow:
        def __init__(self, tracker):
            self._tracker, self._calls = tracker, 0

        def __getattr__(self, name):
            return getattr(self._tracker, name)

        def step(self, state):
            self._calls += 1
            if self._calls % 200 == 100:
                slow.append(self._calls)
                time.sleep(0.006)
            return self._tracker.step(state)

    def slow_tracker(controller, model, reference, *args, **kw):
        tracker = make(controller, model, reference, *args, **kw)
        return Slow(tracker) if reference.n > 2 else tracker  # the plan's, not the settling one

    monkeypatch.setattr(loop, "make_tracker", slow_tracker)
    run, log = _wall_run(None, tmp_path)
    r = run.report
    assert r["ok"], r["reason"]
    rt = r["realtime"]
    assert len(slow) == 10
    assert rt["missed_cycles"]["right"] >= len(slow)
    assert rt["over_budget_cycles"] >= len(slow)  # the work between a state and its command
    assert rt["compute_us"]["max"] > 6000
    assert rt["command_success_rate"]["right"]["min"] < 0.995  # the robot counted them too
    _stop_events(log)


def test_twenty_lost_commands_in_a_row_stop_the_robot(tmp_path):
    def on_cycle(k, backend):
        if k == 300:
            time.sleep(0.05)

    run, log = _wall_run(on_cycle, tmp_path)
    assert run.fault is not None and run.fault.kind == "reflex"
    assert run.fault.errors == ["communication_constraints_violation"]
    assert "20 missed in a row" in run.fault.message
    (stop,) = _stop_events(log)
    assert "communication_constraints_violation" in stop["message"]
