"""A run's phases and its typed outcome on the real simulator: a fault the backend raises or
Ctrl-C ends the run as an :class:`~fondue_cli.run.outcome.Outcome`, with the record kept and
logged up to then; a stop the guard finds holds the arms."""

from __future__ import annotations

import numpy as np
import pytest

from fondue_cli.backends.base import BackendFault, Stop
from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.logs.record import APPROACH, HOLD, SETTLE, TRACK
from fondue_cli.planning.plan import plan_task
from fondue_cli.robot import panda
from fondue_cli.run.loop import Run, run_task
from fondue_cli.run.report import build_report
from fondue_cli.task.load import load_task, load_task_text

from conftest import TASKS


class EventSink:
    """A Sink keeping what it is given (rows handed over, events, close)."""

    every = 100

    def __init__(self) -> None:
        self.rows = 0
        self.events = []
        self.closed = False

    def write(self, record, start: int, stop: int) -> None:
        assert start == self.rows  # contiguous, never twice
        self.rows = stop

    def event(self, record, event) -> None:
        self.events.append(event)

    def close(self, record) -> None:
        self.closed = True


def _sim(task):
    return SimBackend([ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()],
                      dt=task.dt)


def test_the_phases_one_by_one():
    task = load_task(str(TASKS / "reach.yaml"))
    arm = task.arms["right"]
    q0 = np.array(panda.READY_Q) + np.array([0.3, -0.2, 0.0, 0.1, 0.0, 0.0, 0.0])
    with SimBackend([ArmSpec("right", arm.base_position, arm.base_orientation, q0)], dt=task.dt) as sim:
        run = Run(plan_task(task), sim)  # reach starts at home: the approach goes there
        assert run.approach_time > 0.1
        assert run.start() is Stop.OK
        rec = run.record.arms["right"]
        phase = rec.phase[: rec.n]
        assert (phase == SETTLE).sum() == run.n_settle and (phase == APPROACH).sum() >= run.approach_time / task.dt
        assert set(phase.tolist()) == {APPROACH, SETTLE}
        assert (rec.k[: rec.n][phase == APPROACH] == -1).all()  # joint space: no plan sample
        assert run.track() is Stop.OK and run.tracked == run.n_plan
        outcome = run.stop(Stop.OK)
    assert outcome.ok and outcome.kind is None and outcome.exit_code == 0
    assert [e.message for e in run.record.events][-1] == "done"
    result = run.result(outcome)
    assert result.ok and not result.stopped and result.duration_s == pytest.approx(task.duration)


def test_a_backend_fault_ends_the_run_as_its_outcome():
    task = load_task(str(TASKS / "reach.yaml"))
    sink = EventSink()

    def fault_at(k, backend):
        if k == 250:
            raise BackendFault("the robot said no", arm="right", kind="reflex", t=backend.time,
                               stopped=True, errors=["joint_reflex"])

    with _sim(task) as sim:
        result = run_task(task, sim, "osc", sink=sink, on_cycle=fault_at)
    o = result.outcome
    assert o.stop is Stop.REFLEX and o.fault is not None and o.fault.errors == ["joint_reflex"]
    assert not result.ok and result.stopped and result.stop_kind == "reflex"
    assert o.exit_code == 4 and result.reason == "the robot said no"
    rec = result.record.arms["right"]
    phase = rec.phase[: rec.n]
    assert (phase == TRACK).sum() == 250 and not (phase == HOLD).any()  # no hold: the robot's own
    assert result.duration_s == pytest.approx(0.25)
    assert sink.closed and sink.rows == result.record.n  # every row handed over, then closed
    stop = sink.events[-1]
    assert (stop.kind, stop.arm, stop.message) == ("stop", "right", "the robot said no")
    report = build_report(result)
    assert report["ok"] is False and report["stopped"] is True and report["stop_kind"] == "reflex"


def test_ctrl_c_is_an_outcome_only_when_interruptible():
    task = load_task(str(TASKS / "reach.yaml"))

    def interrupt(k, backend):
        if k == 100:
            raise KeyboardInterrupt

    with _sim(task) as sim:
        result = run_task(task, sim, "ik", on_cycle=interrupt, interruptible=True)
    assert result.outcome.stop is Stop.INTERRUPTED and result.outcome.exit_code == 130
    assert result.stop_kind == "interrupted" and "Ctrl-C" in result.reason
    with _sim(task) as sim, pytest.raises(KeyboardInterrupt):
        run_task(task, sim, "ik", on_cycle=interrupt)


def test_a_guard_stop_holds_the_arms_and_says_why():
    """A tracking bound far below what the tracker reaches: the guard stops at once."""
    text = (TASKS / "reach.yaml").read_text().replace("tracking:", "tracking:\n  max_position_error: 1.0e-12")
    task = load_task_text(text, "tight.yaml")
    with _sim(task) as sim:
        result = run_task(task, sim, "osc", hold_time=0.2)
    o = result.outcome
    assert o.stop is Stop.POSITION_ERROR and o.arm == "right" and o.exit_code == 4
    assert result.stop_kind == "position_error" and "max_position_error" in result.reason
    rec = result.record.arms["right"]
    assert (rec.phase[: rec.n] == HOLD).sum() == 200
    assert [e.kind for e in result.record.events][-2:] == ["stop", "held"]
