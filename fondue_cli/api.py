"""fondue's Python API: load a task, plan it, run it on a backend, read a log (docs/api.md).

A thin, typed facade over the stages the ``fondue`` command uses, with the same verdicts::

    import fondue_cli

    task = fondue_cli.load_task("tasks/reach.yaml")     # a path, YAML text or a dict
    plan = fondue_cli.plan_task(task)                    # refused (exit 3's error) unless it holds
    plan.joint_trajectory("right")                       # a trajectory_msgs/JointTrajectory record
    result = fondue_cli.run_task(plan, backend="sim")    # PyBullet at 1 kHz: result.ok, result.report
    log = fondue_cli.read_log("run.mcap")                # the log's arrays

Errors: everything the user can act on raises :class:`~fondue_cli.errors.FondueError` (a
:class:`~fondue_cli.exceptions.FondueException`) with ``diagnostics`` (file, line, column,
message, hint) and the ``exit_code`` the command would return (:data:`EXIT_CODES`: 2 bad
input, 3 infeasible, 1 a problem outside the input). A run that was stopped is no error: its
:class:`RunResult` says so (``ok`` False, ``exit_code`` 4). An argument of the wrong Python
type raises :class:`TypeError`.

The names avoid those of fondue_cli's subpackages (``task``, ``planning``, ``run``, ``logs``),
which ``fondue_cli.NAME`` would otherwise mean once imported: hence ``plan_task`` and
``run_task``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

from fondue_cli.errors import EXIT_CODES, Diagnostic, FondueError
from fondue_cli.exceptions import FondueException
from fondue_cli.logs.facts import LogInfo
from fondue_cli.logs.load import LogData
from fondue_cli.planning import plan as _plan
from fondue_cli.planning.plan import Trajectory
from fondue_cli.robot.panda import JOINT_NAMES
from fondue_cli.task.model import Task

__all__ = ["EXIT_CODES", "Diagnostic", "Duration", "FondueError", "FondueException", "Header",
           "JointTrajectoryPoint", "JointTrajectoryRecord", "LogData", "LogInfo", "Plan", "RunResult",
           "Task", "Time", "Trajectory", "inspect_log", "load_task", "plan_task", "read_log", "run_task"]

#: What :func:`load_task` reads: a path, YAML text, or the task as a mapping.
TaskSource = str | os.PathLike[str] | Mapping[str, Any]
NANO = 1_000_000_000


# -- ROS 2 messages, as records ------------------------------------------------------------

class Time(TypedDict):
    """``builtin_interfaces/Time``."""

    sec: int
    nanosec: int


class Duration(TypedDict):
    """``builtin_interfaces/Duration``: ``sec`` + ``nanosec`` · 1e-9 s, 0 ≤ nanosec < 1e9."""

    sec: int
    nanosec: int


class Header(TypedDict):
    """``std_msgs/Header``: stamp 0 (start when received), ``frame_id`` the arm's base frame."""

    stamp: Time
    frame_id: str


class JointTrajectoryPoint(TypedDict):
    """``trajectory_msgs/JointTrajectoryPoint``: rad, rad/s; an empty list is "not given"."""

    positions: list[float]
    velocities: list[float]
    accelerations: list[float]
    effort: list[float]
    time_from_start: Duration


class JointTrajectoryRecord(TypedDict):
    """``trajectory_msgs/JointTrajectory`` with the same field names and types, for a ROS 2
    node to copy into the message (or ``rosidl_runtime_py.set_message_fields``)."""

    header: Header
    joint_names: list[str]
    points: list[JointTrajectoryPoint]


def duration(ns: int) -> Duration:
    """``ns`` nanoseconds as a Duration: (sec, nanosec) = divmod(ns, 1e9)."""
    sec, nanosec = divmod(int(ns), NANO)
    return {"sec": sec, "nanosec": nanosec}


# -- loading --------------------------------------------------------------------------------

def load_task(source: TaskSource, *, file: str | None = None) -> Task:
    """A validated task from ``source``: a path (:class:`os.PathLike`, or a ``str`` without a
    newline), YAML text (a ``str`` with a newline), or a mapping with the keys of a task file
    (docs/task-format.md; lists, tuples and numpy arrays for vectors).

    ``file`` names the source in messages (default: the path, ``<text>`` or ``<dict>``). A
    mapping is read as its YAML rendering (``task.text``): the lines of its diagnostics are
    that text's. Raises FondueError (exit code 2) listing every mistake; the reach of every
    pose is checked too.
    """
    from fondue_cli.task.load import load_task as _load_file
    from fondue_cli.task.load import load_task_text

    if isinstance(source, Mapping):
        import yaml

        text = yaml.safe_dump(_plain(source), sort_keys=False)
        return load_task_text(text, file or "<dict>")
    if isinstance(source, str) and "\n" in source:
        return load_task_text(source, file or "<text>")
    if isinstance(source, (str, os.PathLike)):
        if file is not None:
            from fondue_cli.task.yamlnodes import read_source

            return load_task_text(read_source(Path(source)), file)
        return _load_file(Path(source) if isinstance(source, os.PathLike) else source)
    raise TypeError(f"load_task takes a path, YAML text or a mapping, not {type(source).__name__}")


def _plain(value: Any) -> Any:
    """``value`` with numpy arrays and scalars, tuples and mappings made plain YAML types."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _plain(value.tolist())
    return value


# -- planning -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Plan:
    """A plan of every arm of a task: the hands' trajectories at the control rate and at the
    knots, each arm's joints, the constraints' reports and the solver's (``raw``: the planner's
    own :class:`fondue_cli.planning.plan.Plan`)."""

    raw: _plan.Plan

    def __repr__(self) -> str:
        return (f"Plan(task={self.task.name!r}, arms={self.arms!r}, duration={self.duration!r}, "
                f"satisfied={self.satisfied!r})")

    @property
    def task(self) -> Task:
        return self.raw.task

    @property
    def arms(self) -> tuple[str, ...]:
        """The arms' names, in the task's order."""
        return tuple(self.raw.arms)

    @property
    def duration(self) -> float:
        """s."""
        return self.raw.task.duration

    @property
    def satisfied(self) -> bool:
        """Every start, goal and constraint holds within its tolerance (residual ≤ 1e-6)."""
        return self.raw.satisfied

    def samples(self, arm: str) -> Trajectory:
        """Arm ``arm``'s hand at every control sample (t, position, velocity, acceleration,
        orientation [w, x, y, z], angular velocity and acceleration; world frame, SI units)."""
        return self._arm(arm).samples

    def knots(self, arm: str) -> Trajectory:
        """Arm ``arm``'s hand at the knots (every ``planner.knot_dt``)."""
        return self._arm(arm).knots

    def constraints(self) -> list[dict[str, Any]]:
        """Each constraint's report as in the plan file: index, type, t, residual, satisfied,
        arms, window, margin, line and the type's own figures."""
        from fondue_cli.output.planfile import item_json

        return [item_json(r) for r in self.raw.constraints]

    def summary(self) -> str:
        """The summary ``fondue plan`` prints."""
        from fondue_cli.output.summary import plan_summary

        return plan_summary(self.raw)

    def report(self) -> dict[str, Any]:
        """The summary as ``fondue plan --json`` prints it (docs/json-output.md)."""
        from fondue_cli.output.summary import summary_json

        return summary_json(self.raw)

    def to_dict(self, knots: bool = False) -> dict[str, Any]:
        """The plan file as a dict (docs/task-format.md, "The plan file")."""
        from fondue_cli.output.planfile import plan_dict

        return plan_dict(self.raw, knots)

    def write(self, path: str | os.PathLike[str], knots: bool = False) -> Path:
        """Write the plan file (JSON), or the plan's MCAP log if ``path`` ends in ``.mcap``;
        atomically (a partial file never replaces a good one). Returns the path."""
        p = Path(path)
        if p.suffix == ".mcap":
            from fondue_cli.logs.plan_log import write_plan_log

            write_plan_log(self.raw, p, knots=knots)
        else:
            from fondue_cli.output.planfile import write_plan

            write_plan(self.raw, p, knots=knots)
        return p

    def plot(self, path: str | os.PathLike[str]) -> Path:
        """Draw the plan into a PNG (the figure of ``fondue plan --plot``)."""
        from fondue_cli.output.plot import plot_plan

        plot_plan(self.raw, str(path))
        return Path(path)

    def joint_trajectory(self, arm: str, *, knots: bool = False, prefix: str | None = None
                         ) -> JointTrajectoryRecord:
        """Arm ``arm``'s planned joints as a ROS 2 ``trajectory_msgs/JointTrajectory`` record.

        One point per control sample (or per knot with ``knots``), at ``time_from_start`` =
        s · dt exactly in integer nanoseconds; ``positions`` q (rad) and ``velocities`` q̇
        (rad/s) of the plan file's ``joints``; ``accelerations`` and ``effort`` empty (not
        given: the plan holds q and q̇). ``joint_names``: the URDF's ``panda_joint1`` ..
        ``panda_joint7``, each prefixed with ``prefix`` (default ``"ARM_"``, the arm's name:
        names stay unique when several arms share one controller; ``""`` for the bare names).
        ``header.frame_id``: the arm's base frame in the logs (``ARM/panda_link0``).
        """
        from fondue_cli.logs.channels import base_frame

        jt = self.raw.joints[self._name(arm)] if self.raw.joints is not None else None
        if jt is None:
            raise FondueError(f"the plan of '{self.task.name}' has no joint trajectory: it was planned "
                              "with joints=False (plan_task(task) plans the joints)", exit_code=2)
        q, dq = (jt.q_knots, jt.dq_knots) if knots else (jt.q, jt.dq)
        step_ns = round((self.task.knot_dt if knots else self.task.dt) * NANO)
        pre = f"{arm}_" if prefix is None else prefix
        points: list[JointTrajectoryPoint] = [
            {"positions": [float(x) for x in q[s]], "velocities": [float(x) for x in dq[s]],
             "accelerations": [], "effort": [], "time_from_start": duration(s * step_ns)}
            for s in range(len(q))]
        return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": base_frame(arm)},
                "joint_names": [pre + n for n in JOINT_NAMES], "points": points}

    def _name(self, arm: str) -> str:
        if arm not in self.raw.arms:
            raise FondueError(f"the task '{self.task.name}' has no arm '{arm}': its arms are "
                              + ", ".join(self.raw.arms), exit_code=2)
        return arm

    def _arm(self, arm: str) -> _plan.ArmPlan:
        return self.raw.arms[self._name(arm)]


def plan_task(task: Task | TaskSource, *, orientation: str = "sqp", qp_form: str = "sparse",
              joints: bool = True, check: bool = True) -> Plan:
    """Plan every arm of ``task`` (a Task, or what :func:`load_task` reads), as ``fondue plan``.

    ``orientation``: ``sqp`` (the whole motion at once) or the thesis's ``mpc``; ``qp_form``:
    ``sparse`` or the thesis's ``condensed`` (slow, for reference); ``joints``: plan each arm's
    joints too (whole-arm planning, clear of the scene); ``check``: refuse a plan that misses
    a start, goal or constraint (as the command does; False returns it, ``satisfied`` False).

    Raises FondueError with exit code 3 when no plan meets every constraint (its diagnostics
    name a minimal conflicting set at their lines) or the joints cannot follow the hands.
    """
    from fondue_cli.planning.verdict import refuse_unsatisfied

    if orientation not in ("sqp", "mpc"):
        raise FondueError(f"orientation '{orientation}': choose sqp or mpc", exit_code=2)
    if qp_form not in ("sparse", "condensed"):
        raise FondueError(f"qp_form '{qp_form}': choose sparse or condensed", exit_code=2)
    t = task if isinstance(task, Task) else load_task(task)
    raw = _plan.plan_task(t, form=qp_form, orientation=orientation, joints=joints)
    return Plan(refuse_unsatisfied(raw) if check else raw)


# -- running --------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunResult:
    """What a run did. ``ok``: the whole plan was tracked; otherwise ``reason`` says why it was
    stopped and ``exit_code`` is ``fondue run``'s (4, or a fault's own). ``report``: the run
    report (docs/run-report.md); ``log``: the MCAP log's path if one was written; ``raw``: the
    run's own :class:`fondue_cli.run.outcome.RunResult` (its record, per-sample arrays)."""

    ok: bool
    reason: str | None
    exit_code: int
    report: dict[str, Any] = field(repr=False)
    plan: Plan
    log: Path | None
    raw: Any = field(repr=False)

    def summary(self) -> str:
        """The figures ``fondue run`` prints."""
        from fondue_cli.run.report import format_summary

        return format_summary(self.report)


def run_task(task_or_plan: Task | Plan | TaskSource, *, backend: str = "sim", controller: str | None = None,
             model_error: float = 0.0, seed: int = 0, log: str | os.PathLike[str] | None = None,
             robots: Mapping[str, str] | None = None, gui: bool = False) -> RunResult:
    """Run a task (or a plan) as ``fondue run`` does: move the arms to the plan's start on a
    smooth joint path, track the plan at 1 kHz, hold the arms still after a stop.

    ``backend``: ``sim`` (PyBullet, headless unless ``gui``) or ``franka`` (real Pandas or
    ``fondue fci-sim`` through pylibfranka; ``robots`` maps each arm to its FCI address; a
    Task only, planned from where the robots are). ``controller``: ik, osc or mpc (default: the
    task's ``tracking.controller``); ``model_error``, ``seed``: the controller's inertias off
    by that fraction (plus friction and torque noise in the simulator); ``log``: write the
    run's MCAP log (``*.mcap``) or raw arrays (``*.npz``).

    A Task is planned from the arms' current poses (a start it does not give is where the
    arm is); a :class:`Plan` is tracked as it is. Raises FondueError for bad input (2), an
    infeasible task (3), robots that cannot be reached (1) and a robot's fault before the
    motion starts (a BackendFault, 4); a run stopped on the way returns a RunResult with
    ``ok`` False.
    """
    from fondue_cli.run.session import open_sink, run_in_sim
    from fondue_cli.task.model import CONTROLLERS

    if backend not in ("sim", "franka"):
        raise FondueError(f"backend '{backend}': choose sim or franka", exit_code=2)
    if controller is not None and controller not in CONTROLLERS:
        raise FondueError(f"controller '{controller}': choose {', '.join(CONTROLLERS)}", exit_code=2)
    log_file = None if log is None else str(log)
    if log_file and not log_file.endswith((".mcap", ".npz")):
        raise FondueError(f"log {log_file}: name the log *.mcap (or *.npz for raw arrays)", exit_code=2)
    plan: Plan | None = None
    if isinstance(task_or_plan, Plan):
        plan = task_or_plan
        task = plan.task
    elif isinstance(task_or_plan, Task):
        task = task_or_plan
    else:
        task = load_task(task_or_plan)
    info = {"backend": backend, "controller": controller, "model_error": model_error}
    if backend == "franka":
        from fondue_cli.run.robots import parse_robots, run_on_robots

        if plan is not None:
            raise FondueError("a Plan runs in the simulator only: on robots, give the Task (it is planned "
                              "from where the robots are)", exit_code=2)
        addresses = parse_robots([f"{k}={v}" for k, v in (robots or {}).items()], tuple(task.arms),
                                 {n: a.address for n, a in task.arms.items()})
        sink = open_sink(log_file, task, info)
        done = run_on_robots(task, addresses, controller, model_error=model_error, seed=seed, sink=sink,
                             log_file=log_file)
    else:
        if robots:
            raise FondueError("robots are addresses of backend='franka'", exit_code=2)
        sink = open_sink(log_file, task, info)
        if plan is None:
            done = run_in_sim(task, controller, gui=gui, model_error=model_error, seed=seed, sink=sink,
                              log_file=log_file)
        else:
            done = _run_plan_in_sim(plan.raw, controller, gui, model_error, seed, sink, log_file)
    result, report = done.result, done.report
    if log_file and log_file.endswith(".npz"):
        result.record.save_npz(log_file)
    written = Path(log_file) if log_file else None
    if sink is not None:
        written = Path(sink.finish(report))
        report["log"] = str(written)
    return RunResult(result.ok, result.reason, result.outcome.exit_code, report,
                     plan or Plan(result.plan), written, result)


def _run_plan_in_sim(plan: _plan.Plan, controller, gui, model_error, seed, sink, log_file):
    """A plan as it is, on simulated Pandas: :func:`fondue_cli.run.loop.run_plan`."""
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.run.loop import arm_models, run_plan
    from fondue_cli.run.report import FinishedRun, build_report

    task = plan.task
    specs = [ArmSpec(name, arm.base_position, arm.base_orientation) for name, arm in task.arms.items()]
    with SimBackend(specs, dt=task.dt, objects=task.objects.values(), gui=gui,
                    model_error=model_error, seed=seed) as sim:
        if sink is not None:
            sink.begin(plan)
        result = run_plan(plan, sim, controller, models=arm_models(task, model_error, seed),
                          model_error=model_error, sink=sink)
    return FinishedRun(result, build_report(result, log_file))


# -- logs -----------------------------------------------------------------------------------

def read_log(path: str | os.PathLike[str]) -> LogData:
    """A run's (or a plan's) MCAP log as numpy arrays: per arm the joint states, tool poses,
    targets, tracking errors and planned paths; temperatures, events, scene objects; the
    cameras' images, calibrations and poses (``cameras``, the segmentation's ``labels``); what
    a recipe's locate steps found (``located``). A
    truncated or damaged log gives what can be read (``truncated``, ``damaged``)."""
    from fondue_cli.logs.load import load_log

    return load_log(Path(path))


def inspect_log(path: str | os.PathLike[str], verify: bool = True) -> LogInfo:
    """The facts of ``fondue log inspect``: duration, channels, messages, metadata, whether the
    log is complete and intact (``verify``: every byte checked against the CRCs)."""
    from fondue_cli.logs.info import read_info

    return read_info(path, verify=verify)
