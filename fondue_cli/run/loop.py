"""The run: plan → move to the plan's start → settle → track → (stop and hold).

:class:`Run` runs a plan on any backend (:class:`~fondue_cli.backends.base.Backend`) in named
phases, each a loop of control cycles that return a :class:`~fondue_cli.backends.base.Stop`:

* :meth:`Run.start`: the approach follows ruckig's time-optimal jerk-limited joint path from
  the arm's current state to the configuration reaching the plan's start
  (:mod:`fondue_cli.tracking.joint_path`); then the settle phase
  holds the start pose with the task-space tracker for ``settle_time`` (with an imperfect
  model the arm does not end the approach exactly on the pose);
* :meth:`Run.track`: the plan, sample by sample;
* :meth:`Run.stop`: after the first stop (any arm, any reason) every arm is held still by
  :class:`~fondue_cli.tracking.safety.Hold` for ``hold_time``; the result is the run's
  :class:`~.outcome.Outcome`.

Each control cycle, for every arm: read the state, step the tracker, check and saturate
(:class:`~fondue_cli.tracking.safety.Guard`), write the command, record the row; then one
backend step and its collision check. The cycle allocates nothing and formats nothing: a
stop's numbers stay in the guard (or the contact) until :meth:`Run.stop` writes the reason.
A :class:`~fondue_cli.backends.base.BackendFault` (the robot's reflex, a lost connection)
ends the run where it is, as its outcome; the record keeps everything up to then.

:func:`run_task` plans a task from the arms' current poses and runs it; :func:`run_plan`
takes the plan (recipes, tests and benchmarks build their own).
"""

from __future__ import annotations

import math
import time

import numpy as np

from fondue_cli.backends.base import TORQUE, Backend, BackendFault, Command, Contact, RobotState, Stop
from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.record import APPROACH, HOLD, SETTLE, TRACK, ArmRecord, RunRecord, Sink
from fondue_cli.planning.joint_figures import JointTrajectory
from fondue_cli.planning.plan import Plan
from fondue_cli.planning.verdict import feasible_plan
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.model_error import perturb_inertias
from fondue_cli.task import model as tm
from fondue_cli.tracking import safety
from fondue_cli.tracking.factory import make_tracker
from fondue_cli.tracking.joint_path import JointPath, JointPathTracker, start_configuration
from fondue_cli.tracking.reference import Reference

from .outcome import STOPPED_EXIT, Outcome, RunResult, interrupted
from .start import with_current_starts

_clock = time.perf_counter
OK = Stop.OK
COLLISION = Stop.COLLISION
JOINT_ERROR = Stop.JOINT_ERROR
#: rad: the approach stops when an arm is this far from its joint path (any joint).
APPROACH_JOINT_BOUND = 0.05


def arm_models(task: tm.Task, model_error: float = 0.0, seed: int = 0) -> dict[str, PandaModel]:
    """The controller's model of each arm at its base (inertias perturbed by ``model_error``)."""
    out = {}
    for i, (name, arm) in enumerate(task.arms.items()):
        model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)), robot=arm.robot)
        out[name] = perturb_inertias(model, model_error, seed + 31 * i)
    return out


def _row(rec: ArmRecord, st: RobotState, phase: int, cmd: Command, step_time: float, tr) -> None:
    """The record's row of one arm and cycle (the only code that writes one): the joint state,
    the command and the controller's time; with a task-space tracker ``tr`` also its sample,
    the tool pose, the target and the errors (``tr`` None: joint space, ``k`` = -1)."""
    j = rec.n
    rec.t[j] = st.t
    rec.phase[j] = phase
    rec.q[j] = st.q
    rec.dq[j] = st.dq
    rec.command[j] = cmd.tau if cmd.mode == TORQUE else cmd.dq
    rec.tau[j] = st.tau
    rec.step_time[j] = step_time
    if tr is None:
        rec.k[j] = -1
    else:
        k = tr.k
        rec.k[j] = k
        p, R = tr.model.pose()
        rec.p[j] = p
        rec.R[j] = R
        ref = tr.ref
        rec.p_ref[j] = ref.p[k]
        rec.R_ref[j] = ref.R[k]
        rec.position_error[j] = tr.position_error
        rec.orientation_error[j] = tr.orientation_error
    rec.n = j + 1


class Run:
    """One run of ``plan`` on ``backend``: :meth:`start`, :meth:`track`, :meth:`stop` (see the
    module docstring), or all of them with :meth:`run`.

    Args:
        plan: the plan (its task's arms are the backend's, in order).
        backend: the arms.
        controller: ik, osc or mpc (default: the task's).
        models: the controller's model of each arm (default: :func:`arm_models`).
        model_error: recorded in the result (and used for the default models).
        settle_time, hold_time: s at the start pose before tracking, s of hold after a stop.
        sink: streams the record while the run goes on (:class:`~fondue_cli.logs.record.Sink`).
        on_cycle: ``on_cycle(k, backend)`` before each tracking cycle (tests).
        interruptible: Ctrl-C ends the run as :attr:`~Stop.INTERRUPTED` (record kept, no
            hold: the backend's close brings the arms to rest) instead of raising.

    Building a Run reads the arms and finds the joints reaching the plan's start (exit 3 when
    none does); nothing moves before :meth:`start`.
    """

    def __init__(self, plan: Plan, backend: Backend, controller: str | None = None, *,
                 models: dict[str, PandaModel] | None = None, model_error: float = 0.0,
                 settle_time: float = 0.2, hold_time: float = 1.0, sink: Sink | None = None,
                 on_cycle=None, interruptible: bool = False) -> None:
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
        states = [RobotState() for _ in names]
        for i in range(len(names)):
            backend.read(i, states[i])

        # ---- the plan's start in joint space, the trackers
        trackers, settlers, q_starts = [], [], []
        pad = max(64, task.tracking.horizon + 2)
        for i, name in enumerate(names):
            s = plan.arms[name].samples
            model = models[name]
            p0, R0 = s.position[0], quat.to_matrix(s.orientation[0])
            jt = plan.joints[name] if plan.joints is not None else None
            if jt is not None:  # the planned joints: the approach ends on them, the posture follows them
                q0 = jt.q[0].copy()
            else:
                q0, pe, re = start_configuration(model, p0, R0, states[i].q)
                if pe > 1e-6 or re > 1e-6:
                    raise FondueError(f"arm '{name}': no joint configuration reaches the plan's start "
                                      f"within the joint limits (closest: {pe * 1000:.2f} mm, {re:.4f} rad)",
                                      exit_code=3)
            q_starts.append(q0)
            ref = Reference.from_trajectory(s, disc, pad=pad)
            trackers.append(make_tracker(controller, model, ref, task.tracking, q_start=q0,
                                         joints=_followed(jt)))
            settle_ref = Reference.hold(p0, s.orientation[0], disc, pad=pad)
            settlers.append(make_tracker(controller, model, settle_ref, task.tracking, q_start=q0,
                                         joints=(q0[None], np.zeros((1, 7))) if jt is not None else None))
        mode = trackers[0].mode
        # from the arm's measured q and q̇ (it may be moving; q̈ is not measured: 0)
        self.paths = [JointPath(states[i].q, q_starts[i], models[name].limits, dq0=states[i].dq, dt=dt)
                      for i, name in enumerate(names)]
        #: s of the approach: the slowest arm's joint path
        self.approach_time = max(p.duration for p in self.paths)
        n_plan = plan.arms[names[0]].samples.t.size
        n_approach = int(math.ceil(self.approach_time / dt)) + (1 if self.approach_time > 0 else 0)
        n_settle = int(round(settle_time / dt))
        n_hold = int(round(hold_time / dt))
        capacity = n_approach + n_settle + n_plan + n_hold + 2
        self.record = RunRecord(
            {name: ArmRecord(name, capacity, mode) for name in names}, dt,
            meta=dict(task=task.name, controller=controller, backend=backend.name,
                      model_error=model_error, mode="torque" if mode == TORQUE else "velocity",
                      task_text=task.text, duration=plan.arms[names[0]].samples.t[-1]))

        self.plan, self.task, self.backend = plan, task, backend
        self.controller, self.model_error = controller, model_error
        self.names, self.models, self.mode, self.dt = names, models, mode, dt
        self.states = states
        self.trackers = trackers  # the plan's, one per arm
        self.settlers = settlers  # holding the plan's start pose
        self.guards = [safety.Guard(models[name].limits, mode, dt, task.tracking.max_position_error,
                                    task.tracking.max_orientation_error) for name in names]
        self.holds = [safety.Hold(models[name], mode, dt) for name in names]
        self.n_plan, self.n_settle, self.n_hold = n_plan, n_settle, n_hold
        self.sink = sink
        self.on_cycle = on_cycle
        self.interruptible = interruptible
        #: after a stop: the arm (index) whose guard found it; the contact of a collision
        self.stopped_arm = -1
        self.contact: Contact | None = None
        #: cycles tracked, and their wall time (s)
        self.tracked = 0
        self.wall = 0.0
        self._recs = [self.record.arms[name] for name in names]
        self._rec0 = self._recs[0]
        self._active: list = []  # the current phase's trackers (their commands seed the hold)
        self._every = sink.every if sink is not None else 1 << 62
        self._written = 0  # rows handed to the sink
        self._next_flush = self._every

    # ------------------------------------------------------------------ phases

    def start(self) -> Stop:
        """Approach: follow each arm's joint path to the plan's start; then settle on it for
        ``settle_time``. Returns OK, or the stop that ended the phase."""
        backend = self.backend
        self._event("phase", None, f"approach ({self.approach_time:.2f} s)")
        jtrack = [JointPathTracker(self.models[name], path, self.mode, backend.time)
                  for name, path in zip(self.names, self.paths)]
        self._active = jtrack
        lanes = self._lanes(jtrack)
        cycle = self._cycle
        t_end = backend.time + self.approach_time
        while backend.time < t_end - 1e-9:
            stop = cycle(APPROACH, lanes)
            if stop is not OK:
                return stop
        self._event("phase", None, "settle")
        self._active = self.settlers
        for tr in self.settlers:
            tr.start(backend.time)
        lanes = self._lanes(self.settlers)
        for _ in range(self.n_settle):
            stop = cycle(SETTLE, lanes)
            if stop is not OK:
                return stop
        return OK

    def track(self) -> Stop:
        """Track the plan from the settled start (the integral learnt while settling carries
        on); ``tracked`` cycles in ``wall`` s. Returns OK, or the stop."""
        backend = self.backend
        self._event("phase", None, "track")
        self._active = self.trackers
        t0 = backend.time
        for tr, settled in zip(self.trackers, self.settlers):
            tr.start(t0, integral=settled.s)
        watch = getattr(backend, "watch_clearance", None)
        if watch is not None and self.plan.collision is not None:
            watch()  # the simulator's own closest distances, beside the planned ones
        lanes = self._lanes(self.trackers)
        cycle, on_cycle = self._cycle, self.on_cycle
        stop = OK
        tracked = 0
        w0 = _clock()
        try:
            for k in range(self.n_plan):
                if on_cycle is not None:
                    on_cycle(k, backend)
                stop = cycle(TRACK, lanes)
                tracked = k + 1
                if stop is not OK:
                    break
        finally:
            self.wall = _clock() - w0
            self.tracked = tracked
        return stop

    def stop(self, stop: Stop) -> Outcome:
        """The end: after a stop, its reason (an event) and every arm held still for
        ``hold_time``; after the whole plan, the "done" event. Returns the outcome."""
        backend = self.backend
        if stop is OK:
            self._event("phase", None, "done")
            return Outcome()
        t = backend.time
        contact = self.contact
        if stop is COLLISION and contact is not None:
            arm, reason = contact.arm, contact.describe() + "; move the objects or the motion apart"
            self._event("collision", arm, reason)
        else:
            i = self.stopped_arm
            arm = self.names[i]
            reason = self.guards[i].reason(arm, t)
            self._event("stop", arm, reason)
        last = [tr.command for tr in self._active]
        lanes = list(zip(range(len(self.names)), self.states, self.holds, self._recs))
        for i, st, hold, _ in lanes:
            backend.read(i, st)
            hold.start(st, last[i])
        for _ in range(self.n_hold):
            for i, st, hold, rec in lanes:
                backend.read(i, st)
                c0 = _clock()
                cmd = hold.step(st)
                step_time = _clock() - c0
                backend.write(i, cmd)
                _row(rec, st, HOLD, cmd, step_time, None)
            backend.step()
        for i, st, _, _ in lanes:
            backend.read(i, st)
        self._event("held", None, "arms held still after the stop")
        return Outcome(stop, reason, arm, t, stopped=True, exit_code=STOPPED_EXIT)

    def run(self) -> RunResult:
        """:meth:`start`, :meth:`track`, :meth:`stop`; the record handed to the sink, which is
        closed; the result. A backend's fault (or Ctrl-C, if ``interruptible``) ends it where
        it is: its outcome, the record kept and logged up to then."""
        try:
            stop = self.start()
            if stop is OK:
                stop = self.track()
            outcome = self.stop(stop)
            self._flush(self.record.n)
        except BackendFault as fault:
            outcome = self._ended_by(fault)
        except KeyboardInterrupt:
            if not self.interruptible:
                raise
            outcome = self._ended_by(interrupted(self.backend.time))
        if self.sink is not None:
            self.sink.close(self.record)
        return self.result(outcome)

    def result(self, outcome: Outcome) -> RunResult:
        """The run's result with ``outcome``: the tracked time is that of the samples tracked
        (all but the first sample's dt for a whole plan)."""
        if outcome.fault is not None:  # the cycle it broke off is not counted: the record's
            rec0 = self._rec0
            duration = int((rec0.phase[: rec0.n] == TRACK).sum()) * self.dt
        elif outcome.ok:
            duration = max(0, self.tracked - 1) * self.dt
        else:
            duration = self.tracked * self.dt
        seen = getattr(self.backend, "clearance_seen", None)
        return RunResult(self.task, self.plan, self.record, self.controller, self.backend.name,
                         self.model_error, outcome, duration, self.wall, seen() if seen is not None else None)

    # ------------------------------------------------------------------ the cycle

    def _lanes(self, trackers: list) -> list[tuple]:
        """Per arm: (index, state, tracker, guard, record), what a cycle works through."""
        return list(zip(range(len(self.names)), self.states, trackers, self.guards, self._recs))

    def _cycle(self, phase: int, lanes: list[tuple]) -> Stop:
        """One control cycle of every arm, then one backend step; OK or the stop found (its
        numbers kept by the guard, or in ``contact``). The 1 kHz hot path: no allocation,
        no formatting."""
        backend = self.backend
        task_space = phase != APPROACH
        for i, st, tr, guard, rec in lanes:
            backend.read(i, st)
            c0 = _clock()
            cmd = tr.step(st)
            if task_space:
                stop = guard.check(st, cmd, tr.position_error, tr.orientation_error)
            else:
                stop = guard.check(st, cmd)
                if stop is OK and tr.joint_error > APPROACH_JOINT_BOUND:
                    stop = guard.note(JOINT_ERROR, -1, tr.joint_error, APPROACH_JOINT_BOUND)
            step_time = _clock() - c0
            backend.write(i, cmd)
            _row(rec, st, phase, cmd, step_time, tr if task_space else None)
            if stop is not OK:
                self.stopped_arm = i
                return stop
        backend.step()
        contact = backend.contact()
        if contact is not None:
            self.contact = contact
            return COLLISION
        n = self._rec0.n
        if n >= self._next_flush:
            self._flush(n)
        return OK

    # ------------------------------------------------------------------ the sink

    def _flush(self, n: int) -> None:
        """Hand rows [written, n) to the sink."""
        if self.sink is not None:
            self.sink.write(self.record, self._written, n)
            self._written = n
            self._next_flush = n + self._every

    def _event(self, kind: str, arm: str | None, message: str, t: float | None = None) -> None:
        e = self.record.add_event(self.backend.time if t is None else t, kind, arm, message)
        if self.sink is not None:
            self.sink.event(self.record, e)

    def _ended_by(self, fault: BackendFault) -> Outcome:
        """The run ended by ``fault``: the rows not yet handed over, the fault's stop event."""
        n = self.record.n
        if n > self._written:
            self._flush(n)
        self._event("stop", fault.arm, fault.message, t=fault.t)
        return Outcome.of_fault(fault)


def run_plan(plan: Plan, backend: Backend, controller: str | None = None, *,
             models: dict[str, PandaModel] | None = None, model_error: float = 0.0,
             settle_time: float = 0.2, hold_time: float = 1.0, sink: Sink | None = None,
             on_cycle=None, interruptible: bool = False) -> RunResult:
    """Move every arm to the plan's start, settle, track the plan, stop safely if needed:
    ``Run(plan, backend, ...).run()`` (see :class:`Run`)."""
    return Run(plan, backend, controller, models=models, model_error=model_error,
               settle_time=settle_time, hold_time=hold_time, sink=sink, on_cycle=on_cycle,
               interruptible=interruptible).run()


def run_task(task: tm.Task, backend: Backend, controller: str | None = None, *,
             model_error: float = 0.0, seed: int = 0, sink: Sink | None = None, whole_arm: bool = True,
             **kw) -> RunResult:
    """Plan ``task`` (from the arms' current poses where it has no start) and run it
    (``kw``: :func:`run_plan`'s).

    ``whole_arm``: plan the joints too, clear of the scene (and refuse what they cannot do);
    False tracks a Cartesian plan only — the run-time guards are then all that stops a bad
    motion (the tests of those guards)."""
    models = arm_models(task, model_error, seed)
    states = [RobotState() for _ in backend.arm_names]
    poses = {}
    for i, name in enumerate(backend.arm_names):
        backend.read(i, states[i])
        poses[name] = models[name].tool_pose(states[i].q)
    here = {name for name, arm in task.arms.items() if arm.start is None}  # they start where they are
    task = with_current_starts(task, poses)
    plan = feasible_plan(task, joints=whole_arm,  # the verdict of `fondue plan`
                     starts={name: states[i].q.copy() for i, name in enumerate(backend.arm_names)},
                     fixed_starts=here)
    if sink is not None and hasattr(sink, "begin"):  # the log gets the planned paths first
        sink.begin(plan)
    return run_plan(plan, backend, controller, models=models, model_error=model_error, sink=sink, **kw)


def _followed(jt: JointTrajectory | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The planned joints the posture follows, with their self-motion rate (0 where the
    plan has none: an arm that stays still)."""
    if jt is None:
        return None
    return jt.q, jt.self_motion if jt.self_motion is not None else np.zeros_like(jt.q)
