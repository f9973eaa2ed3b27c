"""`fondue run TASK` on any backend: load the task, open the log, run, finish.

:func:`run_file` is the one path of both backends: ``sim`` (PyBullet, :func:`run_in_sim`)
and ``franka`` (real Pandas, :func:`~.robots.run_on_robots`) differ only in where the arms
are; :func:`finish` then writes what the options ask for (the ``.npz`` arrays, the MCAP log
closed with the report, the plot, the report JSON), prints the summary and sets the exit
code: 4 for a stopped run, a fault's own (130 for Ctrl-C on the robots).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable

from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.errors import FondueError
from fondue_cli.geometry.pinhole import Frame, Labels
from fondue_cli.logs.run_sink import McapSink
from fondue_cli.output.atomic import write_text
from fondue_cli.task import model as tm
from fondue_cli.task.load import load_task

from .loop import run_task
from .report import FinishedRun, build_report, format_summary


def run_file(task_file: str, *, backend: str = "sim", controller: str | None = None,
             model_error: float = 0.0, seed: int = 0, log_file: str | None = None,
             plot_file: str | None = None, report_file: str | None = None, gui: bool = False,
             robots: tuple[str, ...] = (), realtime: str = "auto", recover: bool = False,
             cameras: bool = True, echo: Callable[[str], None] = print) -> None:
    """Run the task in ``task_file`` on ``backend`` (sim | franka) and finish (see the module
    docstring); raises :class:`~fondue_cli.errors.FondueError` with the exit code.

    The task's cameras (``cameras``: on) are rendered in the simulator only: on the robots
    they are skipped with a warning (docs/run-report.md, "Cameras")."""
    if log_file and not log_file.endswith((".mcap", ".npz")):
        raise FondueError(f"--log {log_file}: name the log *.mcap (or *.npz for raw arrays)", exit_code=2)
    task = load_task(task_file)
    info = {"backend": backend, "controller": controller, "model_error": model_error}
    if backend == "franka" and task.cameras:
        echo(f"warning: the task's cameras ({', '.join(task.cameras)}) are rendered by the simulator: "
             "a run on the robots takes no images")
    if backend == "franka":
        from .robots import parse_robots, run_on_robots  # lazy: the franka backend, ~25 ms, for --robot only

        addresses = parse_robots(robots, tuple(task.arms), {n: a.address for n, a in task.arms.items()})
        info["robots"] = ", ".join(f"{k}={v}" for k, v in addresses.items())
        sink = open_sink(log_file, task, info)
        done = run_on_robots(task, addresses, controller, realtime=realtime, recover=recover,
                             model_error=model_error, seed=seed, sink=sink, log_file=log_file,
                             log=echo)
    else:
        sink = open_sink(log_file, task, info)
        frame_sink: Callable[[Frame], None] | None = None
        labels_sink: Callable[[Labels], None] | None = None
        if sink is not None:  # the rig's frames are fresh copies: the log keeps them as they are
            frame_sink = functools.partial(sink.write_frame, copy=False)
            labels_sink = sink.set_labels
        done = run_in_sim(task, controller, gui=gui, model_error=model_error, seed=seed, sink=sink,
                          log_file=log_file, cameras=cameras, frame_sink=frame_sink, labels_sink=labels_sink,
                          warn=echo)
    finish(done, sink, log_file=log_file, plot_file=plot_file, report_file=report_file, echo=echo)


def open_sink(log_file: str | None, task: tm.Task, info: dict) -> McapSink | None:
    """The MCAP log the run streams into, for ``--log X.mcap`` (None otherwise)."""
    if log_file and log_file.endswith(".mcap"):
        return McapSink(log_file, task, info=info)
    return None


def run_in_sim(task: tm.Task, controller: str | None = None, *, gui: bool = False,
               model_error: float = 0.0, seed: int = 0, sink: McapSink | None = None,
               log_file: str | None = None, cameras: bool = True,
               frame_sink: Callable[[Frame], None] | None = None,
               labels_sink: Callable[[Labels], None] | None = None,
               warn: Callable[[str], None] = print) -> FinishedRun:
    """The task on simulated Pandas (the task's objects in the world); the result and report.

    The task's cameras are rendered at their rates (``cameras``; else none) by another
    process, every frame handed to ``frame_sink`` (the labels of their segmentation to
    ``labels_sink``, once, just before the first frame; both on the loop's thread, see
    :meth:`~fondue_cli.backends.sim.SimBackend.attach_cameras`); the report's ``cameras``
    counts them."""
    specs = [ArmSpec(name, arm.base_position, arm.base_orientation, robot=arm.robot) for name, arm in task.arms.items()]
    rig = None
    with SimBackend(specs, dt=task.dt, objects=task.objects.values(), gui=gui,
                    model_error=model_error, seed=seed) as sim:
        if task.cameras and cameras:
            rig = sim.attach_cameras(task.cameras, frame_sink, labels_sink=labels_sink, warn=warn)
        result = run_task(task, sim, controller, model_error=model_error, seed=seed, sink=sink)
        if rig is not None:
            rig.close()  # the frames still in flight go to the sink now
    report = build_report(result, log_file)
    if rig is not None:
        report["cameras"] = rig.figures()
    return FinishedRun(result, report)


def finish(done: FinishedRun, sink: McapSink | None, *, log_file: str | None = None,
           plot_file: str | None = None, report_file: str | None = None,
           echo: Callable[[str], None] = print) -> None:
    """After a run on any backend: the ``.npz`` arrays, the MCAP log closed with the report
    (its final path in the report), the plot, the summary, the report JSON; then the exit
    code of a run that did not go through (:attr:`~.outcome.Outcome.exit_code`)."""
    result, report = done.result, done.report
    if log_file and log_file.endswith(".npz"):
        result.record.save_npz(log_file)
    if sink is not None:
        report["log"] = str(sink.finish(report))
    if plot_file:
        from fondue_cli.logs.plot import plot_run  # lazy: the log readers (mcap, protobuf), ~60 ms, for --plot only

        plot_run(result.record, result.plan, plot_file, seen=result.clearance_seen)
    echo(format_summary(report))
    if report_file:
        write_text(report_file, json.dumps(report, indent=2) + "\n")
    if not result.ok:
        raise FondueError(f"run stopped: {result.reason}", exit_code=result.outcome.exit_code)
