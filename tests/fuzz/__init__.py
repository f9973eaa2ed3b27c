"""A mutation fuzzer of fondue's inputs (issue 15): every example task, the FondueBot recipe and
its scene, mutated (:mod:`.mutants`), and a real log, damaged (:mod:`.damage`), run through
the real CLI and held to one contract (:mod:`.engine`): a clean error with a location or a
valid plan; never "internal error"; nothing slower than 5 s; no output file for a failed
command; a damaged log said to be damaged and repaired without losing an intact chunk.

``tests/test_fuzz.py`` runs the fast subset (:data:`FAST`, 300 task mutants and more) in the
normal suite; ``python -m tests.fuzz --all`` the full set (:data:`FULL`) and prints the
figures of the README's reliability section. Seeded: the same mutants everywhere.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

SEED = 15  # the number


@dataclass(frozen=True)
class Plan:
    """How many mutants of each kind a run makes."""

    per_task: int  # mutants of each example task (tasks/*.yaml but the recipe)
    recipe: int  # of tasks/fondue.yaml
    scene: int  # of tasks/scenes/fonduebot.yaml
    logs: int  # damaged copies of a real log
    plot_every: int  # `log plot` for every n-th damaged log (0: never)
    view_every: int  # `log view --rrd` for every n-th (0: never)


FAST = Plan(per_task=30, recipe=16, scene=6, logs=9, plot_every=9, view_every=0)
FULL = Plan(per_task=80, recipe=120, scene=40, logs=45, plot_every=3, view_every=9)


def example_tasks() -> list[Path]:
    from tests.fuzz.engine import TASKS

    return sorted(p for p in TASKS.glob("*.yaml") if p.name != "fondue.yaml")


def run(plan: Plan, seed: int = SEED, on: Callable | None = None, work: Path | None = None):
    """Make and run every mutant of ``plan``; ``on(outcome)`` after each. Returns the Tally."""
    from tests.fuzz import damage, engine
    from tests.fuzz.mutants import mutants

    tally = engine.Tally()
    with tempfile.TemporaryDirectory(prefix="fondue-fuzz-") as tmp:
        work = work or Path(tmp)
        for o in _all(plan, seed, work, damage, engine, mutants):
            tally.add(o)
            if on is not None:
                on(o)
    return tally


def _all(plan: Plan, seed: int, work: Path, damage, engine, mutants) -> Iterator:
    for task in example_tasks():
        for m in mutants(task.name, task.read_bytes(), plan.per_task, seed):
            yield engine.run_task_mutant(m, work)
    recipe = engine.TASKS / "fondue.yaml"
    for m in mutants("fondue.yaml", recipe.read_bytes(), plan.recipe, seed, recipe=True):
        yield engine.run_recipe_mutant(m, work)
    scene = engine.TASKS / "scenes" / "fonduebot.yaml"
    for m in mutants("scenes/fonduebot.yaml", scene.read_bytes(), plan.scene, seed, recipe=True):
        yield engine.run_recipe_mutant(m, work, scene=True)
    if plan.logs:
        log = _real_log(work)
        lay = damage.layout(log)
        original = log.read_bytes()
        for i, d in enumerate(damage.damaged_logs(original, lay, plan.logs, seed)):
            yield engine.run_damaged_log(d, work, plot=bool(plan.plot_every) and i % plan.plot_every == 0,
                                         view=bool(plan.view_every) and i % plan.view_every == 0)


def _real_log(work: Path) -> Path:
    """A real two-arm run's log: the plan of tasks/two-arms-meet.yaml tracked kinematically
    (fondue_cli.run.synthetic), written by the real writer in chunks of 100 samples."""
    from fondue_cli.logs.writer import RunLogWriter
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.run.synthetic import synthetic_run
    from fondue_cli.task.load import load_task
    from tests.fuzz.engine import TASKS

    task = load_task(TASKS / "two-arms-meet.yaml")
    plan = plan_task(task)
    run = synthetic_run(plan)
    path = work / "original.mcap"
    w = RunLogWriter(path, task, plan, info={"backend": "synthetic"}, start_ns=1_765_000_000_000_000_000)
    w.step_started(0.0, "track")
    for i in range(0, len(run), 100):
        w.write_samples(run.chunk(i, min(i + 100, len(run))))
    w.step_finished(float(run.t[-1]), "track", True)
    return w.close()
