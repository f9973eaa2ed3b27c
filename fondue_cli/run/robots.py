"""A run on real Pandas (or `fondue fci-sim`'s) through the Franka backend.

:func:`run_on_robots` connects to the robots (:class:`~fondue_cli.backends.franka.FrankaBackend`),
runs the task with :func:`~.loop.run_task` like any backend, then closes the connection (the
arms that still move are wound down and their motions finished) and reports. A
:class:`~fondue_cli.backends.franka_fault.RobotFault` during the run (a reflex, a lost connection,
a silent robot) or Ctrl-C ends it as its :class:`~.outcome.Outcome`: the record up to then is
kept, logged and reported, and with ``recover`` the faulted arm's reflex is cleared
afterwards. A fault before the motion (reaching the robots, reading them, planning) has
nothing to report and is raised.

The report is the run report plus ``robots`` (address, FCI protocol, mode at the start,
recovery, gravity model difference), ``realtime`` (the 1 kHz loop over the tracked motion:
cycle and work times, missed cycles, the robots' command success rate; ``whole_run`` over
everything) and ``fault``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fondue_cli.backends.base import BackendFault
from fondue_cli.backends.franka import FrankaBackend
from fondue_cli.errors import FondueError
from fondue_cli.logs.record import TRACK, RunRecord, Sink
from fondue_cli.task import model as tm

from .loop import arm_models, run_task
from .outcome import Outcome, RunResult, interrupted
from .report import FinishedRun, build_report


def parse_robots(specs: tuple[str, ...] | list[str], arm_names: tuple[str, ...],
                 defaults: dict[str, str | None] | None = None) -> dict[str, str]:
    """``--robot NAME=ADDRESS`` options → {arm: address}, every arm of the task given once;
    an arm without one takes the task's ``address:`` (``defaults``)."""
    out: dict[str, str] = {}
    for spec in specs:
        name, sep, addr = spec.partition("=")
        name, addr = name.strip(), addr.strip()
        if not sep or not name or not addr:
            raise FondueError(f"--robot {spec}: write NAME=ADDRESS, e.g. --robot {arm_names[0]}=172.16.0.2",
                              exit_code=2)
        if name not in arm_names:
            raise FondueError(f"--robot {spec}: the task has no arm {name!r} (its arms: "
                              f"{', '.join(arm_names)})", exit_code=2)
        if name in out:
            raise FondueError(f"--robot {name} is given twice", exit_code=2)
        out[name] = addr
    for n, default in (defaults or {}).items():
        if n not in out and default:
            out[n] = default
    missing = [n for n in arm_names if n not in out]
    if missing:
        example = " ".join(f"--robot {n}=ADDRESS" for n in missing)
        raise FondueError(f"no robot address for arm{'s' if len(missing) > 1 else ''} "
                          f"{', '.join(repr(n) for n in missing)}: give {example} or `address:` "
                          "under the arm in the task (the FCI address of each arm's control box; "
                          "`fondue fci-sim` prints the emulator's)", exit_code=2)
    if len(set(out.values())) != len(out):
        raise FondueError("two arms have the same robot address: each Panda has its own control box "
                          "and address", exit_code=2)
    return out



def run_on_robots(task: tm.Task, robots: dict[str, str], controller: str | None = None, *,
                  realtime: str = "auto", recover: bool = False, model_error: float = 0.0,
                  seed: int = 0, sink: Sink | None = None, log_file: str | None = None, log=None,
                  on_cycle=None) -> FinishedRun:
    """Plan ``task`` from where the robots are, move them to its start, track it, stop
    cleanly; -> the result and its report. ``robots`` maps each of the task's arms to its address
    (:func:`parse_robots`); ``log(line)`` hears what happens once (connections, recoveries)."""
    backend = FrankaBackend(robots, arm_models(task, 0.0), dt=task.dt, realtime=realtime,
                            recover=recover, log=log)
    result = None
    fault: BackendFault | None = None
    try:
        result = run_task(task, backend, controller, model_error=model_error, seed=seed, sink=sink,
                          on_cycle=on_cycle, interruptible=True)
        fault = result.outcome.fault
    except BackendFault as f:
        fault = f
    except KeyboardInterrupt:
        fault = interrupted(backend.time)
    finally:
        backend.close(recover=recover and fault is not None)
    if result is None:  # before the motion: nothing to report
        assert fault is not None
        raise fault
    if fault is not None:  # the robot's cycles up to the fault (not the wait for it)
        result.wall_s = _tracked_cycles(backend.cycle_times, result.record)
    elif backend.fault is not None:  # the run went through, then finishing the motions failed
        result.outcome = Outcome.of_fault(backend.fault, stopped=result.stopped)
    return FinishedRun(result, robots_report(result, backend, log_file))


def robots_report(result: RunResult, backend: FrankaBackend, log_file: str | None = None) -> dict[str, Any]:
    """The run report with the robots' figures (see the module docstring)."""
    report = build_report(result, log_file)
    arm0 = next(iter(result.record.arms.values()))
    track = np.flatnonzero(arm0.phase[: arm0.n] == TRACK)
    steps = slice(int(track[0]), int(track[-1]) + 1) if track.size else slice(0, 0)
    report["robots"] = backend.robots_figures()
    report["realtime"] = backend.realtime_figures(steps)
    report["realtime"]["whole_run"] = {k: v for k, v in backend.realtime_figures().items()
                                       if k in ("cycles", "cycle_us", "compute_us", "missed_cycles")}
    fault = result.outcome.fault
    if fault is not None:
        report["fault"] = {"arm": fault.arm, "address": fault.address, "kind": fault.kind,
                           "errors": fault.errors, "robot_message": fault.robot_message, "t": fault.t}
    return report


def _tracked_cycles(cycle_times: np.ndarray, record: RunRecord) -> float:
    """The robot's cycle times (s) summed over the first arm's tracked rows."""
    arm0 = next(iter(record.arms.values()))
    phase = arm0.phase[: arm0.n]
    cyc = cycle_times[: len(phase)]
    return float(cyc[phase[: len(cyc)] == TRACK].sum()) if len(cyc) else 0.0
