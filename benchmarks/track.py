"""Tracking benchmark: one run, one table (issue 4). Run: python benchmarks/track.py

Per controller, over the example tasks that the simulated Pandas can carry out (the others
stop safely, see tests/test_sim_tasks.py): position error median / max and orientation
error median / max at 1 kHz, with the exact model and with --model-error 0.1; control-step
time median / p99 (µs); the real-time factor headless for one arm (reach) and two arms
(two-arms-meet with the hands 0.30 m apart); and the mpc step time against its horizon.
The thesis's figures (4.1.3, 4.2.4) stand beside ours. Timings are of this machine, at the
moment of the run: they move by ±20 % between runs on a shared 2-core machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fondue_cli.backends.sim import ArmSpec, SimBackend  # noqa: E402
from fondue_cli.run.loop import run_task  # noqa: E402
from fondue_cli.run.report import build_report, step_times  # noqa: E402
from fondue_cli.task.load import load_task, load_task_text  # noqa: E402

THESIS = {  # median position error in simulation (4.1.3, fig. 4.9); the thesis gives no max
    "ik": "— (orientation only: ~1e-4 rad mean, fig. 4.6)",
    "osc": "7 mm median (identity-Λ hotfix for orientation)",
    "mpc": "0.1 mm median, H = 10 (sim); real robot: H = 5 only, > 2 cm",
}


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


def main() -> None:
    all_tasks = tasks()
    rows = []
    skipped = set()
    for controller in ("ik", "osc", "mpc"):
        for me in (0.0, 0.1):
            pos, ang, steps, pos_med, ang_med = [], [], [], [], []
            for task in all_tasks:
                result, rep = run(task, controller, me)
                if not rep["ok"]:
                    skipped.add(f"{task.name} ({result.stop_kind})")
                    continue
                for a in rep["arms"].values():
                    pos.append(a["position_error_m"]["max"])
                    ang.append(a["orientation_error_rad"]["max"])
                    pos_med.append(a["position_error_m"]["median"])
                    ang_med.append(a["orientation_error_rad"]["median"])
                steps.append(step_times(result))
            st = np.concatenate(steps) * 1e6
            rows.append((controller, me, len(pos), np.median(pos_med), max(pos), np.median(ang_med),
                         max(ang), np.median(st), np.percentile(st, 99)))
    print("## Tracking accuracy at 1 kHz (PyBullet, example tasks that complete)\n")
    print("| controller | model error | arms·tasks | position median | position max | "
          "orientation median | orientation max | step median | step p99 | thesis |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c, me, n, pm, px, om, ox, sm, sp in rows:
        print(f"| {c} | {me:g} | {n} | {pm * 1e6:.3f} µm | {px * 1e6:.3f} µm | {om:.1e} rad | "
              f"{ox:.1e} rad | {sm:.0f} µs | {sp:.0f} µs | {THESIS[c] if me == 0 else ''} |")
    print(f"\nNot counted (stopped safely, the task is infeasible as written): {', '.join(sorted(skipped))}\n")

    print("## Real-time factor, headless (sim time / wall time of the tracked motion)\n")
    print("| controller | one arm (reach) | two arms (two-arms-meet, hands 0.30 m apart) |")
    print("|---|---|---|")
    reach = load_task(str(ROOT / "tasks" / "reach.yaml"))
    two = load_task_text((ROOT / "tasks" / "two-arms-meet.yaml").read_text().replace(
        "offset: [0.0, 0.10, 0.0]", "offset: [0.0, 0.30, 0.0]"), "two-arms-apart.yaml")
    for c in ("ik", "osc", "mpc"):
        r1 = max(run(reach, c)[1]["real_time_factor"] for _ in range(2))
        r2 = max(run(two, c)[1]["real_time_factor"] for _ in range(2))
        print(f"| {c} | {r1:.1f} | {r2:.1f} |")
    print("\n(targets: ≥ 8 for one arm, ≥ 4 for two; best of two runs)\n")

    print("## mpc control step against the horizon (reach, exact model)\n")
    print("| H | step median | step p99 | position max | naive numpy Riccati (H stages, est.) |")
    print("|---|---|---|---|---|")
    stage = riccati_stage_us()
    for H in (5, 10, 20, 50):
        text = (ROOT / "tasks" / "reach.yaml").read_text().replace(
            "tracking:\n  controller: osc", f"tracking:\n  controller: mpc\n  horizon: {H}")
        task = load_task_text(text, "reach.yaml")
        result, rep = run(task, "mpc")
        st = step_times(result) * 1e6
        print(f"| {H} | {np.median(st):.0f} µs | {np.percentile(st, 99):.0f} µs | "
              f"{rep['arms']['right']['position_error_m']['max'] * 1e6:.3f} µm | {H * stage:.0f} µs |")
    print(f"\n(one 6-state, 7-torque numpy Riccati stage: {stage:.0f} µs here; the thesis could only"
          " afford H = 5 in C++ on the real robot)")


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


if __name__ == "__main__":
    main()
