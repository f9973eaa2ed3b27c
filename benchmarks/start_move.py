"""The move to the plan's start: ruckig's time-optimal path against the old minimum-jerk path.

    python benchmarks/start_move.py

Both keep within the same limits: 0.3 of the Panda's (and the FR3's) joint velocity,
acceleration and jerk limits (fondue_cli/tracking/joint_path.py). For 200 seeded random
moves between configurations inside the joint ranges (from rest, to rest) it prints the
median and range of the duration ratio T_ruckig / T_minimum_jerk, and the largest use of
each limit over every 1 ms sample of the ruckig moves (1.0 = at the limit used). No wall
clock: durations are the trajectories' own.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

# isort: split
import numpy as np

from fondue_cli.robot.model import FR3_LIMITS, PANDA_LIMITS
from fondue_cli.tracking.joint_path import JointPath, minimum_jerk_duration

FRACTION = 0.3


def main(n: int = 200) -> None:
    rng = np.random.default_rng(0)
    print(f"{'robot':6} {'moves':>5} {'ratio median':>12} {'min':>6} {'max':>6} {'|dq|/lim':>9} "
          f"{'|ddq|/lim':>9} {'|dddq|/lim':>10}")
    for robot, lim in (("panda", PANDA_LIMITS), ("fr3", FR3_LIMITS)):
        ratios, use = [], np.zeros(3)
        for _ in range(n):
            lo, hi = lim.q_min + 0.1, lim.q_max - 0.1
            q0, q1 = rng.uniform(lo, hi), rng.uniform(lo, hi)
            path = JointPath(q0, q1, lim, FRACTION)
            ratios.append(path.duration / minimum_jerk_duration(q0, q1, lim, FRACTION))
            q, dq, ddq = path.table
            dddq = np.diff(ddq, axis=0) / path.dt
            use = np.maximum(use, [np.max(np.abs(dq) / (FRACTION * lim.dq_max)),
                                   np.max(np.abs(ddq) / (FRACTION * lim.ddq_max)),
                                   np.max(np.abs(dddq) / (FRACTION * lim.dddq_max))])
        r = np.array(ratios)
        print(f"{robot:6} {n:5d} {np.median(r):12.3f} {r.min():6.3f} {r.max():6.3f} {use[0]:9.4f} "
              f"{use[1]:9.4f} {use[2]:10.4f}")


if __name__ == "__main__":
    main()
