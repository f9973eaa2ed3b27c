"""Benchmark of a recipe's `locate` step: python benchmarks/locate.py [--draws 50] [--rollouts 0]

One table, measured in this one run.

1. **Accuracy** (kinematic only: no rollout): ``--draws`` seeded draws of the sweep's default
   ranges of what places and sizes things (positions ±10 cm, yaws ±30°, the pot's diameter
   ±20 %, the bottle's height ±30 %; tasks/fondue.yaml's `sweep:` over the defaults), each
   kitchen built in PyBullet as the simulator's truth while the recipe's scene stays nominal
   (``--hidden``), the FondueBot's scene camera rendered, the shapes fitted
   (fondue_cli/recipe/locate.py). Per object: the largest and the 95th-percentile position
   error (m → mm), the largest yaw error (modulo the shape's symmetry; the bottle's yaw is not
   observable), the largest size error (the pot's radius, the bottle's height, the boxes'
   height), the largest residual and the fewest pixels; and the wall time per step (render +
   fits of the four objects: the pot, the bottle, the cheese pack and the spatula).
2. **Told against hidden** (``--rollouts N``, 0 to skip; ~2 minutes per kinematic FondueBot
   rollout on a loaded machine): the same N seeds of ``fondue sweep tasks/fondue.yaml
   --fidelity kinematic``, told and ``--hidden``, serially: the success of each, seed by seed.

Measured on this 2-core machine (Dec 2026): 1. over 50 draws the largest errors were the pot
1.35 mm / 1.14°, the bottle 0.79 mm (yaw not observable), the cheese pack 0.85 mm / 0.01°, the
spatula 0.30 mm / 0.01° (the pot's radius and the bottle's height within 0.9 mm), ~55 ms per
step. 2. with ``fondue sweep tasks/fondue.yaml --fidelity kinematic --serial [--hidden]``:
default ranges, seeds 0-19: told 1 of 20, hidden 1 of 20 (seed 4 both; 18 of the 19 failures
motions that cannot be planned, both ways); milder placing (positions ±3 cm, yaws ±10°, the
pot's diameter ±10 %, the bottle's height ±15 %), seeds 0-11: told 2 of 12, hidden 2 of 12
(seeds 7 and 9 both, every other seed failing at the same step both ways).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fondue_cli.recipe import locate as loc
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.sweep.draw import draw
from fondue_cli.sweep.rollout import rollout
from fondue_cli.task.perturbations import space
from fondue_cli.task.recipe import load_recipe

OBJECTS = ("caquelon", "wine_bottle", "cheese_pack", "spatula")  # tasks/fondue.yaml's locate step
PLACING = ("position_x", "position_y", "yaw", "diameter", "height")


def _load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def accuracy(draws: int) -> None:
    recipe = load_recipe(ROOT / "tasks" / "fondue.yaml", check_reach=False)
    sp = {n: d for n, d in space(dict(recipe.sweep), recipe.scene).items() if n.split(".")[-1] in PLACING}
    spec = recipe.scene.cameras["scene"]
    rows: dict[str, list[tuple[float, float | None, float, float, int]]] = {n: [] for n in OBJECTS}
    fit_s = []
    for seed in range(draws):
        d = draw(recipe.scene, sp, seed)
        with RecipeWorld(d.world_scene, recipe.env()) as world:
            known = {n: (o.position, o.orientation) for n, o in recipe.scene.objects.items()}
            t0 = time.perf_counter()
            found, _, _, why = loc.locate(world, recipe.scene, spec, OBJECTS, known)
            fit_s.append(time.perf_counter() - t0)
        if why:
            print(f"seed {seed}: {why}")
        for e in found:
            true = d.world_scene.objects[e.name].shape or {}
            size_err = abs(e.size["radius"] - true["radius"]) if e.name == "caquelon" else (
                abs(e.size["height"] - true["height"]) if e.name == "wine_bottle" else
                abs(e.size["height"] - true["size"][2]))
            assert e.position_error_m is not None
            rows[e.name].append((e.position_error_m, e.yaw_error_deg, size_err, e.residual_m, e.pixels))
    print(f"\n{draws} draws of {', '.join(sorted(sp))}; camera 'scene' "
          f"({spec.intrinsics.width}x{spec.intrinsics.height}, fy {spec.intrinsics.fy:.0f} px)")
    print(f"{'object':<12} {'found':>5} {'pos max mm':>10} {'pos p95 mm':>10} {'yaw max deg':>11} "
          f"{'size max mm':>11} {'resid max mm':>12} {'min px':>6}")
    for name, r in rows.items():
        a = np.array([x[0] for x in r])
        yaws = [abs(x[1]) for x in r if x[1] is not None]
        yaw = f"{max(yaws):11.2f}" if yaws else f"{'n/a':>11}"
        print(f"{name:<12} {len(r):5d} {a.max() * 1e3:10.2f} {np.percentile(a, 95) * 1e3:10.2f} {yaw} "
              f"{max(x[2] for x in r) * 1e3:11.2f} {max(x[3] for x in r) * 1e3:12.2f} {min(x[4] for x in r):6d}")
    print(f"render + {len(OBJECTS)} fits: median {np.median(fit_s) * 1e3:.0f} ms, "
          f"max {max(fit_s) * 1e3:.0f} ms per step")


def told_and_hidden(n: int) -> None:
    recipe = load_recipe(ROOT / "tasks" / "fondue.yaml")
    sp = space(dict(recipe.sweep), recipe.scene)
    told, hidden = [], []
    for seed in range(n):
        for out, flag in ((told, False), (hidden, True)):
            t0 = time.perf_counter()
            r = rollout(recipe, sp, seed, "kinematic", hidden=flag)
            row = r.row
            out.append(row)
            loc_err = ""
            if r.report and r.report.get("locate"):
                loc_err = ", located " + ", ".join(
                    f"{k} {v['position_error_m'] * 1e3:.1f} mm" for k, v in r.report["locate"].items())
            print(f"seed {seed} {'hidden' if flag else 'told  '}: {row['outcome']:<11} "
                  f"{(row['step'] or ''):<30} {time.perf_counter() - t0:6.0f} s{loc_err}"
                  + (f"\n      {row['reason']}" if row["outcome"] != "ok" else ""), flush=True)

    def rate(rows: list[dict]) -> str:
        ran = [r for r in rows if r["reachable"]]
        ok = sum(r["ok"] for r in ran)
        return f"{ok} of {len(ran)} reachable ({len(rows) - len(ran)} out of reach or rejected)"

    print(f"\nkinematic FondueBot, seeds 0-{n - 1}: told {rate(told)}; hidden {rate(hidden)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--rollouts", type=int, default=0)
    args = ap.parse_args()
    print(f"load: {_load()}")
    if args.draws:
        accuracy(args.draws)
    if args.rollouts:
        told_and_hidden(args.rollouts)
    print(f"load: {_load()}")


if __name__ == "__main__":
    main()
