"""Benchmark of `fondue sweep`: python benchmarks/sweep.py [--rollouts 6] [--fondue 1]

Two tables, each measured in this one run (the load average, from ``uptime``, is printed
before and after: the numbers depend on what else runs on the machine).

1. **Fidelity**: the same rollouts (same recipe, same seeds, same kitchens) serially in this
   process at ``physics`` and at ``kinematic`` fidelity: the wall time per rollout and the
   ratio physics / kinematic; beside it the part of a rollout that the fidelity changes — the
   motions' execution (tracking at 1 kHz, or putting the arms on the planned joints every
   10 ms), the sum of the motion steps' ``RunResult.wall_s`` — and its ratio. The rest of a
   rollout (planning every motion, the grasps' finger physics, the reach check, building the
   world) costs the same in both. For the short recipe (two one-second motions and a short
   wait in the FondueBot's kitchen, ``--rollouts`` seeds at the default perturbations) and
   the FondueBot itself (tasks/fondue.yaml on its kitchen as written, ``--fondue`` seeds;
   0 to skip; minutes each). Where the two fidelities end a rollout differently (one fails
   a step the other passes), a line compares them on the same work: the recipe's wall time up
   to the step where the shorter one ended.
2. **Throughput**: the short recipe's ``--rollouts`` seeds, serial (one after another in this
   process) against Ray with 2 workers (a local instance started for the sweep), per
   fidelity: rollouts per minute, the speed-up, and the overhead per rollout. ``wall`` is from
   the submission of the rollouts to the last result; Ray's start-up (starting the local
   instance, then one throwaway rollout per worker, so that both workers have imported
   fondue and built their first world, as the serial process has) is measured apart
   (``Ray start s``). The overhead per rollout is the worker time not spent inside
   the rollout function: ``(workers × wall − Σ rollout wall) / n`` (scheduling, moving the
   recipe, the workers' first imports); ``rollout s`` is the mean wall time inside the rollout
   function — when it grows from serial to Ray, the two workers did not get two cores. The
   speed-up is ``serial wall / Ray wall``: at most 2 here, less when the rollouts are few or
   unequal (the last one runs alone).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)

SHORT = """fondue: 1
recipe: short
parameters: {{persons: 2}}
scene: {scene}
planner: {{knot_dt: 0.01}}
tracking: {{controller: osc}}
steps:
  - name: above the bottle
    move:
      duration: 1.0
      arms: {{right: {{goal: {{relative_to: wine_bottle, position: [0, 0, 0.25]}}}}}}
  - name: above the cheese
    move:
      duration: 1.0
      arms: {{left: {{goal: {{relative_to: cheese_pack, position: [0, 0, 0.2]}}}}}}
  - name: warm up a little
    wait: {{until: "pot_temperature >= 23", timeout: 60}}
"""


def serial_rows(recipe, fidelity: str, seeds: list[int], space: dict) -> list[dict]:
    """Rollouts one after another, with the motions' execution wall time per rollout."""
    from fondue_cli.sweep.rollout import rollout

    out = []
    for seed in seeds:
        r = rollout(recipe, space, seed, fidelity)
        motions = sum(s.run.wall_s for s in r.result.steps if s.run is not None) if r.result else 0.0
        out.append({**r.row, "motion_wall_s": motions,
                    "ends": [(st.path, st.wall_end_s) for st in r.result.steps if st.kind != "repeat"]
                    if r.result else []})
    return out


def measure(recipe, fidelity: str, seeds: list[int]) -> list[dict]:
    from fondue_cli.sweep.dispatch import run_ray
    from fondue_cli.task.perturbations import space

    sp = space(recipe.sweep, recipe.scene)
    out = []
    t0 = time.perf_counter()
    rows = serial_rows(recipe, fidelity, seeds, sp)
    serial = time.perf_counter() - t0
    out.append({"mode": "serial", "wall": serial, "busy": sum(r["wall_s"] for r in rows), "workers": 1,
                "ok": sum(r["ok"] for r in rows), "start": 0.0})
    rows = []
    t0 = time.perf_counter()
    info = run_ray(recipe, sp, seeds, fidelity, None, rows.append, workers=2, warm_up=True)
    end = time.perf_counter()
    start = info["start_s"] + info["warm_s"]
    wall = end - t0 - start  # from the rollouts' submission to the last result
    out.append({"mode": "ray, 2 workers", "wall": wall, "busy": sum(r["wall_s"] for r in rows), "workers": 2,
                "ok": sum(r["ok"] for r in rows), "start": start})
    return out


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return f"load average {os.getloadavg()[0]:.2f}"


def fidelity_table(cases: list[tuple[str, object, list[int], dict]]) -> None:
    print(f"{'recipe':10} {'seeds':7} {'fidelity':9} {'outcomes':24} {'rollout s':>9} {'ratio':>6} "
          f"{'motions s':>9} {'ratio':>6}")
    for name, recipe, seeds, sp in cases:
        res = {fid: serial_rows(recipe, fid, seeds, sp) for fid in ("physics", "kinematic")}
        per = {fid: sum(r["wall_s"] for r in rows) / len(rows) for fid, rows in res.items()}
        mot = {fid: sum(r["motion_wall_s"] for r in rows) / len(rows) for fid, rows in res.items()}
        for fid, rows in res.items():
            outcomes = ", ".join(f"{r['outcome']}@{r['path']}" if r["path"] else r["outcome"] for r in rows)
            ratio = f"{per['physics'] / per[fid]:6.1f}" if fid == "kinematic" else ""
            mratio = f"{mot['physics'] / mot[fid]:6.1f}" if fid == "kinematic" and mot[fid] > 0 else ""
            seed_text = f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
            print(f"{name:10} {seed_text:7} {fid:9} {outcomes[:24]:24} {per[fid]:9.2f} {ratio:>6} "
                  f"{mot[fid]:9.2f} {mratio:>6}")
        for p_row, k_row in zip(res["physics"], res["kinematic"]):
            # where the fidelities' outcomes differ, the same work: the steps up to where the
            # shorter one ended (the first time the longer one finished that step; a repeat's
            # own result comes after all its rounds, so only the steps inside it count)
            if p_row["outcome"] == k_row["outcome"] and p_row["path"] == k_row["path"]:
                continue
            shorter, longer = (k_row, p_row) if len(k_row["ends"]) < len(p_row["ends"]) else (p_row, k_row)
            if not shorter["ends"]:
                continue
            last, w_short = shorter["ends"][-1]
            w_long = next((w for path, w in longer["ends"] if path == last), None)
            if w_long is None:
                continue
            w_p, w_k = (w_long, w_short) if shorter is k_row else (w_short, w_long)
            print(f"{name:10} {p_row['seed']:<7d} outcomes differ (physics {p_row['outcome']}@{p_row['path']}, "
                  f"kinematic {k_row['outcome']}@{k_row['path']}); the recipe's steps up to {last} "
                  f"({len(shorter['ends'])} step results): physics {w_p:.1f} s, kinematic {w_k:.1f} s, "
                  f"ratio {w_p / w_k:.1f}")


def import_ray_s() -> float:
    code = "import time; t = time.perf_counter(); import ray; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=12, help="seeds of the short recipe (0: only the FondueBot's "
                    "fidelity line)")
    ap.add_argument("--fondue", type=int, default=1, help="seeds of the FondueBot (0: skip it)")
    args = ap.parse_args()
    from fondue_cli.task.perturbations import space
    from fondue_cli.task.recipe import load_recipe

    with tempfile.TemporaryDirectory() as tmp:
        short_file = Path(tmp) / "short.yaml"
        short_file.write_text(SHORT.format(scene=ROOT / "tasks" / "scenes" / "fonduebot.yaml"))
        short = load_recipe(short_file)
        seeds = list(range(args.rollouts))
        print(f"{os.cpu_count()} cores; at the start: {uptime()}")
        print(f"`import ray` takes {import_ray_s():.2f} s in a fresh process")
        print("\n1. fidelity: the same rollouts serially, physics against kinematic")
        cases = [("short", short, seeds, space(short.sweep, short.scene))] if seeds else []
        if args.fondue:
            fondue = load_recipe(ROOT / "tasks" / "fondue.yaml")
            cases.append(("FondueBot", fondue, list(range(args.fondue)), {}))  # the kitchen as written
        fidelity_table(cases)
        print(f"   ({uptime()})")
        if not seeds:
            print(f"at the end: {uptime()}")
            return
        print("\n2. throughput: the short recipe, serial against Ray with 2 workers")
        print(f"{'fidelity':9} {'mode':15} {'n':>3} {'ok':>3} {'wall s':>8} {'per min':>8} "
              f"{'speed-up':>8} {'rollout s':>9} {'overhead/rollout s':>19} {'Ray start s':>11}")
        n = len(seeds)
        for fidelity in ("physics", "kinematic"):
            rows = measure(short, fidelity, seeds)
            serial = rows[0]["wall"]
            for r in rows:
                overhead = (r["workers"] * r["wall"] - r["busy"]) / n
                print(f"{fidelity:9} {r['mode']:15} {n:3d} {r['ok']:3d} {r['wall']:8.1f} "
                      f"{60.0 * n / r['wall']:8.2f} {serial / r['wall']:8.2f} {r['busy'] / n:9.2f} "
                      f"{overhead:19.2f} {r['start']:11.1f}")
        print(f"at the end: {uptime()}")


if __name__ == "__main__":
    main()
