"""The run loop: plan → move to the plan's start → settle → track → (stop and hold).

:func:`run_task` does it all for a task on a backend; :func:`run_plan` takes the plan
(tests and benchmarks build their own). Each control cycle, for every arm: read the state,
step the tracker, check and saturate (:class:`~fondue_cli.tracking.safety.Guard`), write the
command, record the row; then one backend step and its collision check. The first stop
(any arm, any reason) puts every arm into :class:`~fondue_cli.tracking.safety.Hold` for
``hold_time`` and ends the run; the record keeps everything up to then.

Phases (see :mod:`.record`): the approach follows a minimum-jerk joint path to the
configuration reaching the plan's start (:mod:`fondue_cli.backends.joint_path`); the
settle phase holds the start pose with the task-space tracker for ``settle_time`` (with an
imperfect model the arm does not end the approach exactly on the pose); then the plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass


from fondue_cli.backends.joint_path import JointPath, JointPathTracker, start_configuration
from fondue_cli.backends.model_error import perturb_inertias
from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.plan import Plan
from fondue_cli.planning.verdict import feasible_plan
from fondue_cli.robot.model import PandaModel
from fondue_cli.task import model as tm
from fondue_cli.tracking import safety
from fondue_cli.tracking.factory import make_tracker
from fondue_cli.tracking.reference import Reference
from fondue_cli.tracking.state import TORQUE, RobotState

from .record import APPROACH, HOLD, SETTLE, TRACK, ArmRecord, RunRecord, Sink
from .start import with_current_starts

_clock = time.perf_counter


@dataclass
class RunResult:
    """What a run did: the record, the plan and the outcome (see :mod:`.report`)."""

    task: tm.Task
    plan: Plan
    record: RunRecord
    controller: str
    backend: str
    model_error: float
    ok: bool
    stopped: bool
    reason: str | None
    duration_s: float  # tracked motion time (s)
    wall_s: float  # wall time of the tracked motion (s)
    stop_kind: str | None = None


def arm_models(task: tm.Task, model_error: float = 0.0, seed: int = 0) -> dict[str, PandaModel]:
    """The controller's model of each arm at its base (inertias perturbed by ``model_error``)."""
    out = {}
    for i, (name, arm) in enumerate(task.arms.items()):
        model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)))
        out[name] = perturb_inertias(model, model_error, seed + 31 * i)
    return out


def run_task(task: tm.Task, backend, controller: str | None = None, *, model_error: float = 0.0,
             seed: int = 0, sink: Sink | None = None, **kw) -> RunResult:
    """Plan ``task`` (from the arms' current poses where it has no start) and run it."""
    models = arm_models(task, model_error, seed)
    states = [RobotState() for _ in backend.arm_names]
    poses = {}
    for i, name in enumerate(backend.arm_names):
        backend.read(i, states[i])
        poses[name] = models[name].tool_pose(states[i].q)
    task = with_current_starts(task, poses)
    plan = feasible_plan(task)  # the verdict of `fondue plan`: no motion for a refused plan
    if sink is not None and hasattr(sink, "begin"):  # the log gets the planned paths first
        sink.begin(plan)
    return run_plan(plan, backend, controller, models=models, model_error=model_error, sink=sink, **kw)


def run_plan(plan: Plan, backend, controller: str | None = None, *, models: dict[str, PandaModel] | None = None,
             model_error: float = 0.0, settle_time: float = 0.2, hold_time: float = 1.0,
             sink: Sink | None = None, on_cycle=None) -> RunResult:
    """Move every arm to the plan's start, settle, track the plan, stop safely if needed.

    ``on_cycle(k, backend)`` (optional, tests) is called before each tracking step.
    """
    task = plan.task
    controller = controller or task.tracking.controller
    names = backend.arm_names
    if tuple(names) != tuple(task.arms):
        raise ValueError(f"backend arms {names} are not the task's {tuple(task.arms)}")
    models = models or arm_models(task, model_error)
    dt = backend.dt
    if abs(dt - task.dt) > 1e-12:
        raise FondueError(f"the task's dt = {task.dt:g} s is not the backend's control period "
                          f"{dt:g} s", exit_code=2)
    disc = backend.discretization
    n_arms = len(names)
    states = [RobotState() for _ in names]
    for i in range(n_arms):
        backend.read(i, states[i])

    # ---- the plan's start in joint space, the trackers
    trackers, holds_at_start, q_starts = [], [], []
    for i, name in enumerate(names):
        s = plan.arms[name].samples
        model = models[name]
        p0, R0 = s.position[0], quat.to_matrix(s.orientation[0])
        q0, pe, re = start_configuration(model, p0, R0, states[i].q)
        if pe > 1e-6 or re > 1e-6:
            raise FondueError(f"arm '{name}': no joint configuration reaches the plan's start "
                              f"within the joint limits (closest: {pe * 1000:.2f} mm, {re:.4f} rad)",
                              exit_code=3)
        q_starts.append(q0)
        ref = Reference.from_trajectory(s, disc, pad=max(64, task.tracking.horizon + 2))
        trackers.append(make_tracker(controller, model, ref, task.tracking, q_start=q0))
        settle_ref = Reference.hold(p0, s.orientation[0], disc, pad=max(64, task.tracking.horizon + 2))
        holds_at_start.append(make_tracker(controller, model, settle_ref, task.tracking, q_start=q0))
    mode = trackers[0].mode
    lim = models[names[0]].limits
    paths = [JointPath(states[i].q, q_starts[i], lim.dq_max, lim.ddq_max) for i in range(n_arms)]
    approach_T = max(p.duration for p in paths)
    N = plan.arms[names[0]].samples.t.size
    n_approach = int(math.ceil(approach_T / dt)) + (1 if approach_T > 0 else 0)
    n_settle = int(round(settle_time / dt))
    n_hold = int(round(hold_time / dt))
    capacity = n_approach + n_settle + N + n_hold + 2
    record = RunRecord({name: ArmRecord(name, capacity, mode) for name in names}, dt,
                       meta=dict(task=task.name, controller=controller, backend=backend.name,
                                 model_error=model_error, mode="torque" if mode == TORQUE else "velocity",
                                 task_text=task.text, duration=plan.arms[names[0]].samples.t[-1]))
    arm_recs = [record.arms[name] for name in names]
    guards = [safety.Guard(lim, mode, dt, task.tracking.max_position_error,
                           task.tracking.max_orientation_error) for _ in names]
    holds = [safety.Hold(models[name], mode, dt) for name in names]
    last_sink = 0
    row = 0

    def flush(force: bool = False) -> None:
        nonlocal last_sink
        if sink is not None and (force or row - last_sink >= sink.every):
            sink.write(record, last_sink, row)
            last_sink = row

    def event(kind: str, arm: str | None, message: str) -> None:
        e = record.add_event(backend.time, kind, arm, message)
        if sink is not None:
            sink.event(record, e)

    def cycle(phase: int, ctrls, joint_bound: float | None) -> tuple[int, int] | None:
        """One control cycle for every arm; returns (arm, code) on a stop."""
        nonlocal row
        for i in range(n_arms):
            st = states[i]
            backend.read(i, st)
            c0 = _clock()
            tr = ctrls[i]
            cmd = tr.step(st)
            if phase == APPROACH:
                code = guards[i].check(st, cmd)
                if code == safety.OK and joint_bound is not None and tr.joint_error > joint_bound:
                    code = guards[i]._stop(safety.JOINT_ERROR, -1, tr.joint_error, joint_bound)
            else:
                code = guards[i].check(st, cmd, tr.position_error, tr.orientation_error)
            dt_step = _clock() - c0
            backend.write(i, cmd)
            rec = arm_recs[i]
            j = rec.n
            rec.t[j] = st.t
            rec.phase[j] = phase
            rec.q[j] = st.q
            rec.dq[j] = st.dq
            rec.command[j] = cmd.tau if cmd.mode == TORQUE else cmd.dq
            rec.tau[j] = st.tau
            rec.step_time[j] = dt_step
            if phase != APPROACH:
                rec.k[j] = tr.k
                p, R = tr.model.pose()
                rec.p[j] = p
                rec.R[j] = R
                rec.p_ref[j] = tr.ref.p[tr.k]
                rec.R_ref[j] = tr.ref.R[tr.k]
                rec.position_error[j] = tr.position_error
                rec.orientation_error[j] = tr.orientation_error
            else:
                rec.k[j] = -1
            rec.n = j + 1
            if code != safety.OK:
                row = j + 1
                return i, code
        row = arm_recs[0].n
        backend.step()
        contact = backend.contact()
        if contact is not None:
            return -1, safety.COLLISION, contact
        if sink is not None and row - last_sink >= sink.every:
            flush()
        return None

    def stopped(result) -> str:
        i, code = result[0], result[1]
        if code == safety.COLLISION:
            msg = result[2].describe() + "; move the objects or the motion apart"
            event("collision", result[2].arm, msg)
            return msg
        msg = guards[i].reason(names[i], backend.time)
        event("stop", names[i], msg)
        return msg

    # ---- approach
    event("phase", None, f"approach ({approach_T:.2f} s)")
    jtrack = [JointPathTracker(models[names[i]], paths[i], mode, backend.time) for i in range(n_arms)]
    active = jtrack
    t_end = backend.time + approach_T
    result = None
    while backend.time < t_end - 1e-9 and result is None:
        result = cycle(APPROACH, jtrack, 0.05)
    # ---- settle at the start
    if result is None:
        event("phase", None, "settle")
        active = holds_at_start
        for tr in holds_at_start:
            tr.start(backend.time)
        for _ in range(n_settle):
            result = cycle(SETTLE, holds_at_start, None)
            if result is not None:
                break
    # ---- track
    wall = 0.0
    tracked = 0
    if result is None:
        event("phase", None, "track")
        active = trackers
        t0 = backend.time
        for tr, settled in zip(trackers, holds_at_start):
            tr.start(t0, integral=settled.s)  # the integral learnt while settling carries on
        w0 = _clock()
        for k in range(N):
            if on_cycle is not None:
                on_cycle(k, backend)
            result = cycle(TRACK, trackers, None)
            tracked = k + 1
            if result is not None:
                break
        wall = _clock() - w0
    reason = None
    kind = None
    if result is not None:
        kind = safety.KINDS.get(result[1], "stop")
        reason = stopped(result)
        # every arm: hold still
        last = [tr.command for tr in active]
        for i in range(n_arms):
            backend.read(i, states[i])
            holds[i].start(states[i], last[i])
        for _ in range(n_hold):
            for i in range(n_arms):
                st = states[i]
                backend.read(i, st)
                c0 = _clock()
                cmd = holds[i].step(st)
                dt_step = _clock() - c0
                backend.write(i, cmd)
                rec = arm_recs[i]
                j = rec.n
                rec.t[j], rec.phase[j], rec.k[j] = st.t, HOLD, -1
                rec.q[j], rec.dq[j], rec.tau[j] = st.q, st.dq, st.tau
                rec.command[j] = cmd.tau if cmd.mode == TORQUE else cmd.dq
                rec.step_time[j] = dt_step
                rec.n = j + 1
            row = arm_recs[0].n
            backend.step()
        for i in range(n_arms):
            backend.read(i, states[i])
        event("held", None, "arms held still after the stop")
    else:
        event("phase", None, "done")
    row = min(r.n for r in arm_recs)
    flush(force=True)
    if sink is not None:
        sink.close(record)
    return RunResult(task, plan, record, controller, backend.name, model_error,
                     ok=result is None, stopped=result is not None, reason=reason,
                     duration_s=max(0, tracked - 1) * dt if result is None else tracked * dt,
                     wall_s=wall, stop_kind=kind)
