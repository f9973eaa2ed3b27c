"""One rollout of a sweep, from its seed alone: draw the kitchen, check reach, run, judge.

:func:`rollout` is what a Ray task runs and what ``fondue run RECIPE --perturb-seed S``
replays: the same recipe, perturbations and seed give the same kitchen
(:func:`fondue_cli.sweep.draw.draw`), the same world and the same run, so a failure seen in
a sweep can be watched again (and logged) on its own.

Its outcome is one of

* ``ok`` — the recipe ran to its end;
* ``failed`` — a step failed (``step``, ``path`` and ``reason`` say which and why);
* ``unreachable`` — a pose of the recipe is out of the arms' reach in that kitchen
  (:mod:`fondue_cli.sweep.reach`): not rolled out, and not the recipe's failure;
* ``rejected`` — no physically sensible kitchen in :data:`~fondue_cli.sweep.draw.MAX_ATTEMPTS`
  draws (the ranges are too wide for the table): not rolled out;
* ``error`` — the rollout raised (a bug of fondue, with its words): counted as a failure.

:func:`build_world` is the one place that makes the world a rollout runs in, for a fidelity:
``physics`` (PyBullet at 1 kHz, the default and what the headline success rate uses) or
``kinematic``.

``hidden``: the world is the perturbed kitchen but the recipe is not told — it runs with
its nominal scene, and only its ``locate`` steps can find where the objects really are
(:mod:`fondue_cli.recipe.locate`). Which draws are out of reach is decided on the kitchen as
it is, told or not, so that the same seeds are rolled out either way.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fondue_cli.backends.sim import pb  # PyBullet, imported without its banner
from fondue_cli.errors import FondueError
from fondue_cli.recipe.progress import Progress
from fondue_cli.recipe.runner import RecipeResult, RecipeRunner
from fondue_cli.recipe.thermometer import ModelThermometer, OffThermometer
from fondue_cli.recipe.world import RecipeWorld
from fondue_cli.sweep import FIDELITIES
from fondue_cli.sweep.draw import Draw, draw
from fondue_cli.sweep.reach import out_of_reach
from fondue_cli.task.perturbations import Distribution
from fondue_cli.task.recipe import Recipe

OUTCOMES = ("ok", "failed", "unreachable", "rejected", "error")
#: the outcomes of rollouts that ran: the success rate is over them
REACHABLE = ("ok", "failed", "error")


@dataclass
class Rollout:
    row: dict[str, Any]  # the report's row (JSON-able)
    draw: Draw
    result: RecipeResult | None = None  # None when not rolled out
    report: dict[str, Any] | None = None  # the recipe's run report (docs/run-report.md, "A recipe")


def build_world(d: Draw, env: dict[str, float], fidelity: str = "physics") -> RecipeWorld:
    """The world of a rollout: the draw's kitchen (its true arm bases), friction, thermometers
    and model error applied. Both fidelities run in this PyBullet world: ``kinematic`` only
    changes how the runner moves the arms (:func:`fondue_cli.run.kinematic.follow_plan`)."""
    if fidelity not in FIDELITIES:
        raise FondueError(f"unknown fidelity '{fidelity}': use one of {', '.join(FIDELITIES)}", exit_code=2)
    world = RecipeWorld(d.world_scene, env, dt=0.001, model_error=d.model_error, seed=d.seed)
    try:
        for name, mu in d.friction.items():
            body = world.bodies.get(name)
            if body is not None:
                pb.changeDynamics(body, -1, lateralFriction=float(mu), physicsClientId=world.cid)
        for sname, (offset, std) in d.thermometers.items():
            pot = world.state.pots.get(sname)
            if pot is not None:
                world.thermometers[sname] = OffThermometer(ModelThermometer(pot), offset, std, d.seed)
    except BaseException:
        world.close()
        raise
    return world


def _failed_step(result: RecipeResult):
    """The step that ended the recipe: the last one, or inside a repeat the one that failed."""
    if not result.steps:
        return None
    last = result.steps[-1]
    if last.kind == "repeat" and (last.reason or "").startswith("step "):
        inner = [s for s in result.steps[:-1] if not s.ok and s.kind != "repeat"]
        if inner:
            return inner[-1]
    return last


def rollout(recipe: Recipe, space: dict[str, Distribution], seed: int, fidelity: str = "physics",
            controller: str | None = None, *, log_file: str | None = None,
            progress: Callable[[Progress], None] | None = None, hidden: bool = False) -> Rollout:
    """Rollout ``seed`` of ``recipe`` under the perturbations ``space``; never raises for a
    failing recipe (FondueError only when the world cannot be built, e.g. the fidelity)."""
    w0 = time.perf_counter()
    d = draw(recipe.scene, space, seed)
    row: dict[str, Any] = {"seed": seed, "outcome": "ok", "ok": False, "unreachable": False, "step": None,
                           "path": None, "reason": None, "values": d.values, "wall_s": 0.0, "sim_s": None,
                           "layout_attempts": d.layout_attempts, "fidelity": fidelity, "hidden": hidden,
                           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    out = Rollout(row, d)

    def done() -> Rollout:
        row["reachable"] = row["outcome"] in REACHABLE
        row["wall_s"] = time.perf_counter() - w0
        return out

    if d.rejected:
        row.update(outcome="rejected", reason="no sensible kitchen in "
                   f"{d.layout_attempts} draws: " + "; ".join(d.rejected))
        return done()
    variant = dataclasses.replace(recipe, scene=d.scene)
    far = out_of_reach(variant, d.scene)
    if far is not None:
        row.update(outcome="unreachable", unreachable=True, step=far.step, path=far.path, reason=far.reason)
        return done()
    world = build_world(d, recipe.env(), fidelity)
    known = None
    if hidden:  # the recipe runs with its own scene, not told where things are
        variant = recipe
        known = {n: (o.position.copy(), o.orientation.copy()) for n, o in recipe.scene.objects.items()
                 if n in world.poses}
    try:
        log = None
        if log_file:
            log = _log(variant, log_file, controller, d)
        runner = RecipeRunner(variant, world, controller, d.model_error, seed, progress=progress, log=log,
                              fidelity=fidelity, known=known)
        result = runner.run()
        from fondue_cli.recipe.report import build_recipe_report

        report = build_recipe_report(result, world, controller or "osc", "sim", d.model_error, log_file,
                                     hidden=hidden)
        if log is not None:
            report["log"] = str(log.close(report))
        out.result, out.report = result, report
        row["sim_s"] = float(result.sim_s)
        row["ok"] = bool(result.ok)
        if not result.ok:
            failed = _failed_step(result)
            row.update(outcome="failed", step=failed.name if failed else None,
                       path=failed.path if failed else None,
                       reason=(failed.reason if failed else None) or result.reason)
    except Exception as err:  # a bug: reported with the rollout, the sweep goes on
        row.update(outcome="error", ok=False, reason=f"{type(err).__name__}: {err}")
    finally:
        world.close()
    return done()


def _log(recipe: Recipe, log_file: str, controller: str | None, d: Draw):
    from fondue_cli.recipe.log import RecipeLog
    from fondue_cli.recipe.runner import _placeholder_task
    from fondue_cli.task.scene import world_objects

    task = dataclasses.replace(_placeholder_task(recipe), objects=world_objects(recipe.scene),
                               text=recipe.text, file=recipe.file)
    return RecipeLog(log_file, recipe, task, info={"backend": "sim", "controller": controller,
                                                   "model_error": d.model_error, "recipe": recipe.name,
                                                   "perturb_seed": d.seed})
