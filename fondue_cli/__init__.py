"""fondue: tell robot arms *what* to achieve, not how to move.

The data path, one package per stage::

    task file -> task/ (typed, validated Task) -> planning/ (constraint rows, QP, Plan)
              -> run/ -> tracking/ -> backends/ -> logs/

Imports point down the layers (README.md, "How it works"; ``tests/test_layers.py``)::

    cli (and api) -> commands -> recipe -> run -> tracking -> backends -> logs -> output
        -> planning -> lqt -> task -> robot -> geometry -> sensors -> base

One BLAS thread: importing ``fondue_cli`` sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``
and ``MKL_NUM_THREADS`` to 1 (unless they are set already). fondue's matrices are small
(7x7 dynamics, 6x7 Jacobians, KKT solves of a few hundred rows) and a threaded BLAS makes them
8-100x slower. BLAS reads these variables once, when numpy loads it, so they act only when
``fondue_cli`` is imported before numpy: the ``fondue`` command and ``python -m fondue_cli``
always are, child processes started with ``-m fondue_cli...`` too, and scripts and tests
import ``fondue_cli`` first (benchmarks/*.py, tests/conftest.py). This is the only place
fondue sets them.

The Python API (:mod:`fondue_cli.api`, docs/api.md) is re-exported here, imported on first
use of one of its names (PEP 562): ``import fondue_cli`` stays as cheap as the command's
start needs (no numpy, no solver), ``fondue_cli.plan_task`` then loads what planning needs.
"""

import os as _os
from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from fondue_cli.version import __version__

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_variable, "1")

#: The API's names (:mod:`fondue_cli.api`), and the version.
__all__ = ["EXIT_CODES", "Diagnostic", "Duration", "FondueError", "FondueException", "Header",
           "JointTrajectoryPoint", "JointTrajectoryRecord", "LogData", "LogInfo", "Plan", "RunResult",
           "Task", "Time", "Trajectory", "__version__", "inspect_log", "load_task", "plan_task", "read_log",
           "run_task"]

if _TYPE_CHECKING:  # the types, for type checkers; at run time __getattr__ imports them
    from fondue_cli.api import (
        EXIT_CODES,
        Diagnostic,
        Duration,
        FondueError,
        FondueException,
        Header,
        JointTrajectoryPoint,
        JointTrajectoryRecord,
        LogData,
        LogInfo,
        Plan,
        RunResult,
        Task,
        Time,
        Trajectory,
        inspect_log,
        load_task,
        plan_task,
        read_log,
        run_task,
    )


def __getattr__(name: str) -> _Any:
    """The API's names, imported from :mod:`fondue_cli.api` on first use."""
    if name in __all__:
        from fondue_cli import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fondue_cli' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
