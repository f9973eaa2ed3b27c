"""Tracking benchmark: one run, one table per question (issue 4). Run: python benchmarks/track.py

Per controller, over the example tasks (tasks/*.yaml but the recipe): position error
median / max and orientation error median / max at 1 kHz, with the exact model and with
--model-error 0.1; control-step time median / p99 (µs: tracker step, checks and
saturation); the real-time factor headless for one arm (reach) and two arms (two-arms-meet
with the hands 0.30 m apart); the mpc step time against its horizon; and where the time of
one control cycle goes. Every figure stands beside the issue's target and its ratio to it
(≤ 1 meets the target); the thesis's figures (4.1.3, 4.2.4) beside ours. Timings are of
this machine, at the moment of the run: they move by ±20 % between runs on a shared 2-core
machine.

``--root PATH`` benchmarks the fondue_cli of another checkout (e.g. ``git archive HEAD``
unpacked somewhere) on this checkout's tasks: the same script gives the before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _root_arg(argv: list[str]) -> str | None:
    """``--root PATH`` or ``--root=PATH`` in argv (main parses it again, for --help)."""
    for i, a in enumerate(argv):
        if a == "--root" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--root="):
            return a.split("=", 1)[1]
    return None


# the checkout benchmarked comes first on the path, and its fondue_cli is imported before
# numpy: importing fondue_cli sets one BLAS thread (fondue_cli/__init__.py)
CODE_ROOT = Path(_root_arg(sys.argv[1:]) or ROOT).resolve()
sys.path.insert(0, str(CODE_ROOT))

import fondue_cli  # noqa: F401

# isort: split
import numpy as np
import yaml

THESIS = {  # median position error in simulation (4.1.3, fig. 4.9); the thesis gives no max
    "ik": "— (orientation only: ~1e-4 rad mean, fig. 4.6)",
    "osc": "7 mm median (identity-Λ hotfix for orientation)",
    "mpc": "0.1 mm median, H = 10 (sim); real robot: H = 5 only, > 2 cm",
}

# the targets
POS_MAX = {0.0: 10e-6, 0.1: 1e-3}  # m, every controller
ORI_MAX = {0.0: 5e-5}  # rad, exact model
OSC_STEP = (60.0, 200.0)  # µs, median / p99
MPC_P99 = {20: 600.0, 50: 500.0}  # µs
RTF = (8.0, 4.0)  # one arm, two arms


def ratio(value: float, target: float | None) -> str:
    return "" if target is None else f" ({value / target:.2f}×)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", help="the checkout whose fondue_cli is benchmarked (default: this one)")
    ap.parse_args()
    if os.environ.get("OPENBLAS_NUM_THREADS") != "1":  # an older checkout's fondue_cli does not set it
        print("warning: OPENBLAS_NUM_THREADS is not 1: BLAS may thread and slow every small solve\n")
    global SimBackend, ArmSpec, run_task, build_report, step_times, load_task, load_task_text
    from fondue_cli.backends.sim import ArmSpec, SimBackend
    from fondue_cli.run.loop import run_task
    from fondue_cli.run.report import build_report, step_times
    from fondue_cli.task.load import load_task, load_task_text

    print(f"fondue_cli from {CODE_ROOT}\n")
    accuracy()
    real_time()
    mpc_horizon()
    cycle_breakdown()


def run(task, controller, model_error=0.0):
    specs = [ArmSpec(n, a.base_position, a.base_orientation) for n, a in task.arms.items()]
    with SimBackend(specs, dt=task.dt, objects=task.objects.values(), model_error=model_error) as sim:
        result = run_task(task, sim, controller, model_error=model_error)
    return result, build_report(result)


def tasks():
    out = []
    for p in sorted((ROOT / "tasks").glob("*.yaml")):
        if "recipe" in (yaml.safe_load(p.read_text()) or {}):
            continue
        out.append(load_task(str(p)))
    return out


def accuracy() -> None:
    all_tasks = tasks()
    rows = []
    skipped = set()
    for controller in ("ik", "osc", "mpc"):
        for me in (0.0, 0.1):
            pos, ang, steps, pos_med, ang_med = [], [], [], [], []
            worst = ("", 0.0)
            for task in all_tasks:
                result, rep = run(task, controller, me)
                if not rep["ok"]:
                    skipped.add(f"{task.name} ({controller}, {me:g}: {result.stop_kind})")
                    continue
                for a in rep["arms"].values():
                    pos.append(a["position_error_m"]["max"])
                    ang.append(a["orientation_error_rad"]["max"])
                    pos_med.append(a["position_error_m"]["median"])
                    ang_med.append(a["orientation_error_rad"]["median"])
                    if pos[-1] > worst[1]:
                        worst = (task.name, pos[-1])
                steps.append(step_times(result))
            st = np.concatenate(steps) * 1e6
            rows.append((controller, me, len(pos), np.median(pos_med), max(pos), np.median(ang_med),
                         max(ang), np.median(st), np.percentile(st, 99), worst[0]))
    print("## Tracking accuracy at 1 kHz (PyBullet, example tasks)\n")
    print("Targets: max position error ≤ 10 µm (exact model) / ≤ 1 mm (model error 0.1), max "
          "orientation error ≤ 5e-5 rad (exact model), osc step median ≤ 60 µs and p99 ≤ 200 µs; "
          "(ratio to the target, ≤ 1 meets it).\n")
    print("| controller | model error | arms·tasks | position median | position max (worst task) | "
          "orientation median | orientation max | step median | step p99 | thesis |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c, me, n, pm, px, om, ox, sm, sp, wt in rows:
        smed = f"{sm:.0f} µs" + (ratio(sm, OSC_STEP[0]) if c == "osc" else "")
        sp99 = f"{sp:.0f} µs" + (ratio(sp, OSC_STEP[1]) if c == "osc" else "")
        print(f"| {c} | {me:g} | {n} | {pm * 1e6:.3f} µm | {px * 1e6:.3f} µm{ratio(px, POS_MAX[me])} ({wt}) | "
              f"{om:.1e} rad | {ox:.1e} rad{ratio(ox, ORI_MAX.get(me))} | {smed} | {sp99} | "
              f"{THESIS[c] if me == 0 else ''} |")
    if skipped:
        print(f"\nNot counted (stopped safely): {', '.join(sorted(skipped))}")
    print()


def real_time() -> None:
    print("## Real-time factor, headless (sim time / wall time of the tracked motion, best of two)\n")
    print(f"| controller | one arm (reach), target ≥ {RTF[0]:g} | two arms (two-arms-meet, hands 0.30 m apart), "
          f"target ≥ {RTF[1]:g} |")
    print("|---|---|---|")
    reach = load_task(str(ROOT / "tasks" / "reach.yaml"))
    two = load_task_text((ROOT / "tasks" / "two-arms-meet.yaml").read_text().replace(
        "offset: [0.0, 0.10, 0.0]", "offset: [0.0, 0.30, 0.0]"), "two-arms-apart.yaml")
    for c in ("ik", "osc", "mpc"):
        r1 = max(run(reach, c)[1]["real_time_factor"] for _ in range(2))
        r2 = max(run(two, c)[1]["real_time_factor"] for _ in range(2))
        print(f"| {c} | {r1:.1f} ({RTF[0] / r1:.2f}×) | {r2:.1f} ({RTF[1] / r2:.2f}×) |")
    print("\n(ratio = target / figure, ≤ 1 meets the target)\n")


def mpc_horizon() -> None:
    print("## mpc control step against the horizon (reach, exact model)\n")
    print("| H | step median | step p99 (target) | position max | naive numpy Riccati (H stages, est.) |")
    print("|---|---|---|---|---|")
    stage = riccati_stage_us()
    for H in (5, 10, 20, 50):
        text = (ROOT / "tasks" / "reach.yaml").read_text().replace(
            "tracking:\n  controller: osc", f"tracking:\n  controller: mpc\n  horizon: {H}")
        task = load_task_text(text, "reach.yaml")
        result, rep = run(task, "mpc")
        st = step_times(result) * 1e6
        p99 = np.percentile(st, 99)
        target = f" (≤ {MPC_P99[H]:.0f} µs, {p99 / MPC_P99[H]:.2f}×)" if H in MPC_P99 else ""
        print(f"| {H} | {np.median(st):.0f} µs | {p99:.0f} µs{target} | "
              f"{rep['arms']['right']['position_error_m']['max'] * 1e6:.3f} µm | {H * stage:.0f} µs |")
    print(f"\n(one 6-state, 7-torque numpy Riccati stage: {stage:.0f} µs here; the thesis could only"
          " afford H = 5 in C++ on the real robot)\n")


def riccati_stage_us() -> float:
    rng = np.random.default_rng(0)
    A, B = np.eye(6), rng.normal(size=(6, 7)) * 1e-3
    Q, R, P = np.eye(6), 1e-6 * np.eye(7), np.eye(6)
    t0 = time.perf_counter()
    n = 2000
    for _ in range(n):
        BtP = B.T @ P
        G = np.linalg.inv(BtP @ B + R)
        K = G @ (BtP @ A)
        P = Q + A.T @ P @ A - (BtP @ A).T @ K
        P = 0.5 * (P + P.T)
    return (time.perf_counter() - t0) / n * 1e6


def cycle_breakdown() -> None:
    """The run loop's cycle for one arm, piece by piece (reach from its start, no approach)."""
    from fondue_cli.backends.base import TORQUE, RobotState
    from fondue_cli.geometry import quaternion as quat
    from fondue_cli.logs.record import TRACK, ArmRecord
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.robot.model import PandaModel
    from fondue_cli.run.start import with_current_starts
    from fondue_cli.tracking import safety
    from fondue_cli.tracking.factory import make_tracker
    from fondue_cli.tracking.joint_path import start_configuration
    from fondue_cli.tracking.reference import Reference

    clock = time.perf_counter
    parts = ("read", "tracker step", "guard", "write", "record", "sim step", "contact")
    table = {}
    for controller in ("ik", "osc", "mpc"):
        task = load_task(str(ROOT / "tasks" / "reach.yaml"))
        name, arm = next(iter(task.arms.items()))
        with SimBackend([ArmSpec(name, arm.base_position, arm.base_orientation)], dt=task.dt) as sim:
            model = PandaModel(base=(arm.base_position, quat.to_matrix(arm.base_orientation)))
            st = RobotState()
            sim.read(0, st)
            task = with_current_starts(task, {name: model.tool_pose(st.q)})
            s = plan_task(task).arms[name].samples
            q0, _, _ = start_configuration(model, s.position[0], quat.to_matrix(s.orientation[0]), st.q)
            sim.reset(0, q0)
            ref = Reference.from_trajectory(s, sim.discretization, pad=max(64, task.tracking.horizon + 2))
            tr = make_tracker(controller, model, ref, task.tracking, q_start=q0)
            guard = safety.Guard(model.limits, tr.mode, sim.dt, task.tracking.max_position_error,
                                 task.tracking.max_orientation_error)
            rec = ArmRecord(name, s.t.size, tr.mode)
            tr.start(sim.time)
            total = np.zeros(len(parts))
            update = 0.0
            for _ in range(s.t.size):
                c0 = clock()
                sim.read(0, st)
                c1 = clock()
                cmd = tr.step(st)
                c2 = clock()
                guard.check(st, cmd, tr.position_error, tr.orientation_error)
                c3 = clock()
                sim.write(0, cmd)
                c4 = clock()
                j = rec.n  # the rows the run loop writes
                rec.t[j], rec.phase[j], rec.k[j] = st.t, TRACK, tr.k
                rec.q[j], rec.dq[j], rec.tau[j] = st.q, st.dq, st.tau
                rec.command[j] = cmd.tau if cmd.mode == TORQUE else cmd.dq
                rec.step_time[j] = c3 - c1
                p, R = tr.model.pose()
                rec.p[j], rec.R[j], rec.p_ref[j], rec.R_ref[j] = p, R, tr.ref.p[tr.k], tr.ref.R[tr.k]
                rec.position_error[j], rec.orientation_error[j] = tr.position_error, tr.orientation_error
                rec.n = j + 1
                c5 = clock()
                sim.step()
                c6 = clock()
                sim.contact()
                c7 = clock()
                total += np.diff([c0, c1, c2, c3, c4, c5, c6, c7])
                u0 = clock()
                model.update(st.q, st.dq)  # what the tracker step spent on it, measured apart
                update += clock() - u0
            n = s.t.size
            table[controller] = (total / n * 1e6, update / n * 1e6)
    print("## Where one control cycle goes (one arm, reach, µs per cycle, mean)\n")
    print("| controller | " + " | ".join(parts) + " | of the step: PandaModel.update | cycle | "
          "real-time factor of the cycle |")
    print("|---" * (len(parts) + 4) + "|")
    for c, (t, u) in table.items():
        cyc = t.sum()
        print(f"| {c} | " + " | ".join(f"{x:.1f}" for x in t) + f" | {u:.1f} | {cyc:.1f} | {1e3 / cyc:.1f} |")
    print("\n(the run loop adds its own Python around this: the run's real-time factor is lower)")


if __name__ == "__main__":
    main()
