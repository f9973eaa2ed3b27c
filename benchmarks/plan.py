"""Planning speed: the sparse QP against the thesis's condensed QP, and `fondue plan` end to end.

    python benchmarks/plan.py            # about a minute on 2 cores (the condensed form is slow)
    python benchmarks/plan.py --quick    # skips the condensed form at 10 ms
    python benchmarks/plan.py --quick --recipe [REV]   # and the FondueBot recipe against REV
                                                       # (~10 min: each rollout takes 2-3)

One run prints one table. The task is benchmarks/bimanual.yaml: two arms, 5 s, a meet, a
halfspace (at every 1 ms sample) and a via, planned at knot_dt = 50, 20, 10 ms in both QP
forms, and in the sparse form at full resolution (knot_dt = dt = 1 ms, K = 5001). Build =
constraint rows and QP matrices; solve = Clarabel plus the polish. Then `fondue plan` of
every example task, process start to exit (median of 3 after one that compiles the bytecode;
wall and CPU time: on a loaded machine the wall time grows with the load).

Targets (issue 2): sparse >= 50x faster than condensed at 10 ms; the full-resolution
bimanual plan < 1 s; `fondue plan` of any example < 2 s. The thesis (3.1): a QP with more
than a thousand time steps "could literally take an eternity". Whole-arm planning (issue 12):
the collision check of the 5 s two-arm plan at every 1 ms sample < 0.3 s; `fondue plan` of
every example < 2 s with it; with `--recipe`, the FondueBot recipe's wall time (`fondue run
tasks/fondue.yaml`, each version its own recipe, run alternately in this process's machine
state) at most 20 % longer than before whole-arm planning (REV, default BASELINE: the last
commit of main before it was merged).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fondue_cli  # noqa: F401  before numpy: one BLAS thread (fondue_cli/__init__.py)
from fondue_cli.planning.plan import plan_task
from fondue_cli.task.load import load_task_text
from fondue_cli.task.recipe import is_recipe


def plan_once(knot_dt: float, form: str) -> dict:
    text = (ROOT / "benchmarks" / "bimanual.yaml").read_text().replace("knot_dt: 0.01", f"knot_dt: {knot_dt}")
    task = load_task_text(text, f"bimanual@{knot_dt * 1e3:g}ms.yaml")
    t0 = time.perf_counter()
    plan = plan_task(task, form=form, joints=False)  # the position QP's two forms
    wall = time.perf_counter() - t0
    s = plan.solver
    assert plan.satisfied, f"{form} at {knot_dt}: constraints missed"
    return {"K": task.K, "build": s.build_seconds, "solve": s.seconds, "wall": wall,
            "status": s.status, "polished": s.polished, "solves": s.solves, "vars": s.variables,
            "rows": s.equalities + s.inequalities, "plan": plan}


def cli_seconds(task: Path, repeat: int = 3) -> tuple[float, float]:
    """`fondue plan TASK`, process start to exit: the median wall time and the median CPU time
    (user + system) of ``repeat`` runs, after one untimed run that compiles the bytecode, as a
    user's Python does on its first run (``PYTHONDONTWRITEBYTECODE`` is dropped for the child).
    The CPU time is what a quiet machine's wall time would be; on a loaded one the wall time
    grows with the load, the CPU time much less."""
    import resource

    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    cmd = [sys.executable, "-m", "fondue_cli", "plan", str(task)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT, env=env)
    walls, cpus = [], []
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT, env=env)
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


#: main before whole-arm planning was merged (7fc894d^1): point-only plans, the recipe's
#: hand-placed keep-outs
BASELINE = "aa519e8"


def recipe_wall(rev: str, runs: int = 1) -> None:
    """`fondue run tasks/fondue.yaml` of this checkout and of ``rev`` (a git worktree of it in
    a temporary folder), alternately ``runs`` times each: the recipe's own wall time from its
    report (process start excluded) and the simulated time."""
    import json
    import shutil
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="fondue-bench-"))
    old = tmp / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), rev], check=True)
    walls: dict[str, list[float]] = {"now": [], rev: []}
    sims: dict[str, float] = {}
    try:
        for _ in range(runs):
            for name, tree in (("now", ROOT), (rev, old)):
                report = tmp / f"{name}.json"
                env = {**os.environ, "PYTHONPATH": str(tree)}  # fondue_cli sets its BLAS threads itself
                subprocess.run([sys.executable, "-m", "fondue_cli", "run", "tasks/fondue.yaml", "--report",
                                str(report)], check=True, cwd=tree, env=env, stdout=subprocess.DEVNULL)
                rep = json.loads(report.read_text())
                assert rep["ok"], f"{name}: {rep['reason']}"
                walls[name].append(rep["wall_s"])
                sims[name] = rep["duration_s"]
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
        shutil.rmtree(tmp, ignore_errors=True)
    now, before = statistics.median(walls["now"]), statistics.median(walls[rev])
    label = f"FondueBot recipe, before {rev} {before:.1f} s ({sims[rev]:.1f} s simulated)"
    print(f"{label:<60} {'':>8} {now:>9.1f}s ({sims['now']:.1f} s simulated)")
    print(f"{'FondueBot recipe wall time against before whole-arm planning':<60} {'<= +20 %':>8} "
          f"{(now / before - 1) * 100:>+9.1f}%")


def whole_arm() -> None:
    """The whole-arm stage of the 5 s bimanual plan (10 ms knots, the hands 30 cm apart at the
    meet): the joints (roll-out, SQP, every sample), the collision check of its 5,001 samples,
    against the hands' QP alone."""
    from fondue_cli.planning.clearance import SceneClearance, scene_model

    # the hands 30 cm apart at the meet instead of 10: the Panda hand is 20 cm wide across its
    # fingers, and with its own bodies planned two hands 10 cm apart would touch (refused)
    text = (ROOT / "benchmarks" / "bimanual.yaml").read_text().replace("offset: [0.0, 0.10, 0.0]",
                                                                        "offset: [0.0, 0.30, 0.0]")
    task = load_task_text(text, "bimanual.yaml")
    plan_task(task)  # warm up
    t0 = time.perf_counter()
    hands = plan_task(task, joints=False)
    t_hands = time.perf_counter() - t0
    t0 = time.perf_counter()
    plan = plan_task(task)
    t_whole = time.perf_counter() - t0
    scene = SceneClearance(scene_model(task))
    q = {a: jt.q for a, jt in plan.joints.items()}
    checks = []
    for _ in range(5):
        t0 = time.perf_counter()
        scene.model.sweep(q, threshold=scene.largest + scene.threshold)
        checks.append(time.perf_counter() - t0)
    n = len(next(iter(q.values())))
    print(f"{'whole-arm bimanual plan (plan_task), hands QP alone ' + format(t_hands, '.3f') + ' s':<60} "
          f"{'':>8} {t_whole:>9.3f}s ({t_whole / t_hands:.1f}x)")
    print(f"{f'collision check of the 5 s two-arm plan, {n} samples, {len(scene.model.pairs)} pairs':<60} "
          f"{'< 0.3 s':>8} {statistics.median(checks):>9.3f}s")
    del hands


def main() -> None:
    quick = "--quick" in sys.argv
    print("fondue plan benchmark — two arms, 5 s, meet + halfspace + via (benchmarks/bimanual.yaml)")
    print(f"{'knot_dt':>8} {'K':>5} {'form':>10} {'vars':>7} {'rows':>7} {'build s':>9} "
          f"{'solve s':>9} {'total s':>9}  {'status':<8} {'sparse speed-up (total / solve)':>32}")
    results = {}
    for knot_dt in (0.05, 0.02, 0.01):
        sp_ = plan_once(knot_dt, "sparse")
        de = None if (quick and knot_dt == 0.01) else plan_once(knot_dt, "condensed")
        results[knot_dt] = (sp_, de)
        for name, r in (("sparse", sp_), ("condensed", de)):
            if r is None:
                continue
            ratio = ""
            if name == "condensed":
                ratio = (f"{(r['build'] + r['solve']) / (sp_['build'] + sp_['solve']):.0f}x / "
                         f"{r['solve'] / sp_['solve']:.0f}x")
            print(f"{knot_dt * 1e3:>6g}ms {r['K']:>5} {name:>10} {r['vars']:>7} {r['rows']:>7} "
                  f"{r['build']:>9.4f} {r['solve']:>9.4f} {r['build'] + r['solve']:>9.4f}  "
                  f"{r['status']:<8} {ratio:>32}")
        if de is not None:
            d = max(abs(de["plan"].arms[a].knots.position - sp_["plan"].arms[a].knots.position).max()
                    for a in sp_["plan"].arms)
            print(f"{'':>8} {'':>5} {'':>10} the two forms' plans differ by at most {d:.1e} m")
    full = plan_once(0.001, "sparse")
    print(f"{1:>6g}ms {full['K']:>5} {'sparse':>10} {full['vars']:>7} {full['rows']:>7} "
          f"{full['build']:>9.4f} {full['solve']:>9.4f} {full['build'] + full['solve']:>9.4f}  "
          f"{full['status']:<8} {'(full resolution, ' + format(full['wall'], '.3f') + ' s plan_task)':>32}")

    print()
    print(f"{'claim':<60} {'target':>8} {'measured':>10}")
    sp10, de10 = results[0.01]
    if de10 is not None:
        ratio = (de10["build"] + de10["solve"]) / (sp10["build"] + sp10["solve"])
        print(f"{'sparse vs condensed at knot_dt = 10 ms (total)':<60} {'>= 50x':>8} {ratio:>9.0f}x")
    print(f"{'full-resolution bimanual plan (plan_task)':<60} {'< 1 s':>8} {full['wall']:>9.3f}s")
    whole_arm()
    worst, worst_cpu = 0.0, 0.0
    for task in sorted(p for p in (ROOT / "tasks").glob("*.yaml") if not is_recipe(p)):
        try:
            s, cpu = cli_seconds(task)
        except subprocess.CalledProcessError:
            continue  # a task this version cannot plan
        worst, worst_cpu = max(worst, s), max(worst_cpu, cpu)
        print(f"{'fondue plan ' + task.name + ' (process start to exit)':<60} {'< 2 s':>8} {s:>9.3f}s"
              f"  ({cpu:.3f} s CPU)")
    print(f"{'fondue plan, slowest example':<60} {'< 2 s':>8} {worst:>9.3f}s  ({worst_cpu:.3f} s CPU)")
    if "--recipe" in sys.argv:
        i = sys.argv.index("--recipe")
        rev = sys.argv[i + 1] if i + 1 < len(sys.argv) and not sys.argv[i + 1].startswith("-") else BASELINE
        recipe_wall(rev)


if __name__ == "__main__":
    main()
