"""``fondue plan TASK -o plan.mcap``: the plan as an MCAP log (no run: no joints, no errors).

The same channels as a run's log where they apply: the arm bases (/tf_static), the scene
and the planned paths (/scene, /arms/ARM/plan), the plan's tool pose at every control
sample (or knot, with ``--knots``) on /arms/ARM/target and as the ``ARM/target`` frame on /tf,
and the inputs (task file, plan summary, versions) as metadata.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np

from fondue_cli.logs.writer import RunLogWriter


def write_plan_log(plan, path: str | os.PathLike, knots: bool = False) -> int:
    """Write the log; returns the number of instants per arm."""
    task = plan.task
    w = RunLogWriter(path, task, plan, info={"kind": "plan", "orientation_method": plan.orientation_method,
                                             "qp_form": plan.solver.form})
    try:
        w.step_started(0.0, "plan")
        trs = {name: (ap.knots if knots else ap.samples) for name, ap in plan.arms.items()}
        t = next(iter(trs.values())).t
        for i in range(0, len(t), 1000):
            sl = slice(i, i + 1000)
            w.write_targets(t[sl], {name: (tr.position[sl], tr.orientation[sl]) for name, tr in trs.items()})
        w.step_finished(float(t[-1]) if len(t) else 0.0, "plan", bool(plan.satisfied),
                        None if plan.satisfied else "the solver's answer misses constraints")
    except BaseException:  # no log of a plan that was not written whole: not even a partial one
        with contextlib.suppress(Exception):
            w.close(ended="aborted", rename=False)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(w.partial)
        raise
    w.close()
    return int(np.size(t))
