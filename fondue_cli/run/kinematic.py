"""A run without dynamics: the arms follow the planned joint trajectory exactly (``--fidelity kinematic``).

:func:`follow_plan` is :func:`~fondue_cli.run.loop.run_plan`'s counterpart for sweeps that
want many rollouts fast: instead of a tracker commanding torques at 1 kHz and PyBullet
integrating the arms' dynamics, every ``stride``-th control sample k of the plan puts each
arm's joints exactly at the plan's ``q(t_k)`` (and ``q̇(t_k)``) and lets ``stride·dt`` of the
world's time pass (:meth:`~fondue_cli.backends.sim.SimBackend.coast`): what the world does
besides the arms — a held object carried with the hand, pouring, heat, and the collision
check between the arms and everything else — runs as in a physics run, at that rate.

Why reset the joints rather than PyBullet's position control with the plan's q: position
control still integrates the arms' dynamics (the motor's PD against inertia and gravity, at
1 kHz), which is the cost to avoid, and it lags the plan by its servo error; the reset puts
the arm where the plan says at no cost, and a plan whose joints hold the planned clearances
then meets the objects only where the plan itself does. What is lost: tracking errors (the
record's errors are ``|FK(q(t_k)) − p_ref(t_k)|``, the joint plan's own error against the
hand's path), torques and the model error's effect on the arms (none: no dynamics).

The stride (:data:`STRIDE`, 10 ms) bounds how far an arm moves between two collision
checks: at the Panda's fastest joint (2.61 rad/s) 0.026 rad, about 2.6 cm at 1 m from the
joint; the planner keeps its clearances at every 1 ms sample, so a contact that lasts less
than 10 ms is the only one this can miss.
"""

from __future__ import annotations

import time

import numpy as np

from fondue_cli.backends.base import VELOCITY, Stop
from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.record import TRACK, ArmRecord, RunRecord, Sink
from fondue_cli.planning.plan import Plan
from fondue_cli.robot.model import PandaModel

from .outcome import STOPPED_EXIT, Outcome, RunResult

#: control samples between two placements of the arms (10 ms at 1 kHz)
STRIDE = 10


def samples(n: int, stride: int) -> list[int]:
    """The plan samples visited: 0, stride, 2 stride, ..., and always the last (n − 1)."""
    ks = list(range(0, n, stride))
    if ks[-1] != n - 1:
        ks.append(n - 1)
    return ks


def follow_plan(plan: Plan, backend, models: dict[str, PandaModel], *, stride: int = STRIDE,
                sink: Sink | None = None, model_error: float = 0.0) -> RunResult:
    """Put the arms on the plan's joints sample by sample (see the module docstring).

    ``backend`` is a :class:`~fondue_cli.backends.sim.SimBackend` (``place``, ``coast``,
    ``contact``). The result is a :class:`RunResult` like a physics run's (controller
    ``"kinematic"``, velocity-mode rows of the visited samples); a contact stops it there
    with :attr:`Stop.COLLISION` and the contact's words (the arms stay where they are)."""
    if plan.joints is None:
        raise FondueError("--fidelity kinematic follows a plan's joint trajectories: this plan has none "
                          "(plan the whole arm)", exit_code=2)
    names = backend.arm_names
    task = plan.task
    n = plan.arms[names[0]].samples.t.size
    ks = samples(n, stride)
    record = RunRecord({name: ArmRecord(name, len(ks), VELOCITY) for name in names}, backend.dt,
                       meta=dict(task=task.name, controller="kinematic", backend=backend.name,
                                 model_error=model_error, mode="velocity", task_text=task.text,
                                 duration=plan.arms[names[0]].samples.t[-1]))
    lanes = [(i, plan.joints[name], plan.arms[name].samples, models[name], record.arms[name])
             for i, name in enumerate(names)]
    record.add_event(backend.time, "phase", None, "track (kinematic)")
    outcome = Outcome()
    w0 = time.perf_counter()
    prev = 0
    done = 0
    for k in ks:
        for i, jt, _, _, _ in lanes:
            backend.place(i, jt.q[k], jt.dq[k])
        backend.coast(k - prev)  # the world's time to sample k: carry, pour, heat
        prev = k
        for _, jt, s, model, rec in lanes:
            c0 = time.perf_counter()
            q, dq = jt.q[k], jt.dq[k]
            p, R = model.tool_pose(q)
            j = rec.n
            rec.t[j] = backend.time
            rec.phase[j] = TRACK
            rec.k[j] = k
            rec.q[j] = q
            rec.dq[j] = dq
            rec.command[j] = dq
            rec.p[j] = p
            rec.R[j] = R
            q_ref = s.orientation[k]
            rec.R_ref[j] = quat.to_matrix(q_ref)
            rec.position_error[j] = float(np.linalg.norm(p - s.position[k]))
            rec.orientation_error[j] = float(quat.angle_between(quat.from_matrix(R), q_ref))
            rec.step_time[j] = time.perf_counter() - c0
            rec.n = j + 1
        backend.settle_contacts()
        done = k
        contact = backend.contact()
        if contact is not None:
            reason = contact.describe() + "; move the objects or the motion apart"
            record.add_event(backend.time, "collision", contact.arm, reason)
            outcome = Outcome(Stop.COLLISION, reason, contact.arm, backend.time, stopped=True,
                              exit_code=STOPPED_EXIT)
            break
    wall = time.perf_counter() - w0
    if outcome.ok:
        record.add_event(backend.time, "phase", None, "done")
    if sink is not None:
        sink.write(record, 0, record.n)
        for e in record.events:
            sink.event(record, e)
        sink.close(record)
    return RunResult(task, plan, record, "kinematic", backend.name, model_error, outcome,
                     done * backend.dt, wall, None)
