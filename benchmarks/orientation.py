"""Orientation planning: fondue's whole-horizon SQP on S^3 against the thesis's LQT/MPC.

    python benchmarks/orientation.py

A 3 s task at knot_dt = 10 ms (K = 301), double integrator, from the gripper pointing down
to a turned and tilted orientation, at rest at both ends — without and with an orientation
via at 50 %. For each method: planning time (median of 5), cost (sum ||a_k||^2, rad^2/s^4),
how far the path strays from the start-goal geodesic (max rotation angle, rad), and how well
the targets are met. Target (issue 3): < 100 ms for the default method; the ratio to the
thesis's method is printed. On the unconstrained problem the optimum is the geodesic, so a
planner should not stray at all; with the via the geodesic is not the optimum, and the
deviation column only says how far the path goes.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

# isort: split
import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.planning.orientation import OrientationProblem, geodesic_deviation, plan_sqp
from fondue_cli.planning.orientation_mpc import plan_mpc


def timed(fn, p, repeat=5):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(p)
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main() -> None:
    K, h = 301, 0.01
    q0 = quat.from_rpy(np.pi, 0.0, 0.0)
    q1 = quat.from_rpy(np.radians(120), np.radians(35), np.radians(70))
    qv = quat.from_rpy(np.radians(200), np.radians(-30), np.radians(-40))
    cases = {
        "no via": OrientationProblem(2, h, K, q0, np.zeros(3), q1, np.zeros(3)),
        "via at 50 %": OrientationProblem(2, h, K, q0, np.zeros(3), q1, np.zeros(3), ((150, qv),)),
    }
    print(f"orientation planning, 3 s at knot_dt = 10 ms (K = {K}), double integrator, rest to rest")
    print(f"{'case':<12} {'method':<26} {'time ms':>9} {'QP solves':>10} {'cost':>12} "
          f"{'geodesic dev. rad':>18} {'goal err rad':>13} {'via err rad':>12}")
    summary = {}
    for name, p in cases.items():
        rows = {}
        for label, fn in (("fondue SQP (default)", plan_sqp), ("thesis LQT/MPC (3.1.2)", plan_mpc)):
            o, t = timed(fn, p, repeat=5 if fn is plan_sqp else 3)
            cost = float(np.sum(o.a * o.a))
            dev = geodesic_deviation(o.q, q0, q1)
            goal = float(quat.angle_between(o.q[-1], q1))
            via = float(quat.angle_between(o.q[150], qv)) if p.vias else float("nan")
            rows[label] = (t, cost)
            print(f"{name:<12} {label:<26} {t * 1e3:>9.2f} {o.steps:>10} {cost:>12.6f} {dev:>18.2e} "
                  f"{goal:>13.1e} {via:>12.1e}")
        (ts, cs), (tm, cm) = rows["fondue SQP (default)"], rows["thesis LQT/MPC (3.1.2)"]
        summary[name] = (ts, tm, cs, cm)
        print(f"{'':<12} {'ratio thesis / fondue':<26} {tm / ts:>8.0f}x {'':>10} {cm / cs:>11.4f}x")
    print()
    print(f"{'claim':<58} {'target':>9} {'measured':>10}")
    for name, (ts, tm, cs, cm) in summary.items():
        print(f"{'default method, ' + name + ', planning time':<58} {'< 100 ms':>9} {ts * 1e3:>8.1f}ms")
        print(f"{'thesis LQT/MPC / default, ' + name + ', time':<58} {'':>9} {tm / ts:>9.0f}x")
        print(f"{'thesis LQT/MPC / default, ' + name + ', cost':<58} {'>= 1':>9} {cm / cs:>9.4f}x")


if __name__ == "__main__":
    main()
