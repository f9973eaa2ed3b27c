"""`fondue run RECIPE --backend sim`: the recipe's state machine in the simulated kitchen."""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import click

from fondue_cli.errors import FondueError
from fondue_cli.output.atomic import write_text

if TYPE_CHECKING:
    from fondue_cli.geometry.pinhole import Frame, Labels


def run_recipe(path: str, *, controller: str | None, gui: bool, model_error: float, seed: int,
               log_file: str | None, plot_file: str | None, report_file: str | None,
               from_step: int, resume: str | None, thermometer: str = "model", cameras: bool = True) -> None:
    """Run a recipe; exit code 4 when a step failed (the arms are then held still). The
    scene's cameras are rendered at their rates (``cameras``; else only when a step asks for
    an image)."""
    # lazy, like this module (cli.LazyGroup): the recipe runner and PyBullet world, ~1 s
    from fondue_cli.commands.progress import RecipeProgress
    from fondue_cli.recipe.log import RecipeLog
    from fondue_cli.recipe.report import build_recipe_report, format_recipe_summary
    from fondue_cli.recipe.runner import RecipeRunner, _placeholder_task
    from fondue_cli.recipe.world import RecipeWorld, restore, snapshot
    from fondue_cli.run.report import camera_lines
    from fondue_cli.task.recipe import load_recipe
    from fondue_cli.task.scene import world_objects

    recipe = load_recipe(path)
    if not 0 <= from_step < len(recipe.steps):
        raise FondueError(f"--from-step {from_step}: the recipe has steps 0 to {len(recipe.steps) - 1}",
                          exit_code=2)
    if log_file and not log_file.endswith(".mcap"):
        raise FondueError(f"--log {log_file}: a recipe's log is an MCAP file: name it *.mcap", exit_code=2)
    with RecipeWorld(recipe.scene, recipe.env(), dt=0.001, gui=gui, model_error=model_error, seed=seed) as world:
        world.use_thermometers(thermometer)
        if resume:
            try:
                restore(world, json.loads(Path(resume).read_text()))
            except (OSError, ValueError, KeyError) as err:
                raise FondueError(f"--resume {resume}: cannot read the saved state ({err})", exit_code=2) from None
        log = None
        if log_file:
            task = _placeholder_task(recipe)
            task = dataclasses.replace(task, objects=world_objects(recipe.scene), text=recipe.text, file=recipe.file)
            log = RecipeLog(log_file, recipe, task, info={"backend": "sim", "controller": controller,
                                                          "model_error": model_error, "recipe": recipe.name})
        rig = None
        if recipe.scene.cameras:
            frame_sink: Callable[[Frame], None] | None = None
            labels_sink: Callable[[Labels], None] | None = None
            if log is not None:  # the rig's frames are fresh copies: the log keeps them as they are
                frame_sink = functools.partial(log.writer.write_frame, copy=False)
                labels_sink = log.writer.set_labels
            rig = world.attach_cameras(recipe.scene.cameras, frame_sink, labels_sink=labels_sink, periodic=cameras,
                                       warn=click.echo)
        with RecipeProgress() as progress:
            runner = RecipeRunner(recipe, world, controller, model_error, seed, progress=progress, log=log)
            result = runner.run(from_step)
        ctrl = controller or "osc"
        if rig is not None:
            rig.close()  # the frames still in flight go to the sink now
        report = build_recipe_report(result, world, ctrl, "sim", model_error, log_file)
        if rig is not None and (cameras or any(rig.frames)):
            report["cameras"] = rig.figures()
        if log is not None:
            report["log"] = str(log.close(report))
        state_file = None
        if not result.ok:
            state_file = Path(f"{recipe.name}.resume.json")
            write_text(state_file, json.dumps(snapshot(world)))
    click.echo("\n".join([format_recipe_summary(report)] + camera_lines(report.get("cameras"))))
    if plot_file:
        # lazy: matplotlib, ~0.6 s, for --plot only
        from fondue_cli.recipe.plot import plot_recipe

        plot_recipe(result, report, plot_file)
        click.echo(f"  wrote {plot_file}")
    if report_file:
        write_text(report_file, json.dumps(report, indent=2) + "\n")
    if not result.ok:
        failed = next((s for s in reversed(result.steps) if not s.ok), None)
        idx = next((i for i, s in enumerate(recipe.steps) if failed and s.path == failed.path.split(".")[0]), 0)
        raise FondueError(f"recipe stopped: {result.reason}\n    the arms were held still; to go on from "
                          f"there: fondue run {path} --from-step {idx} --resume {state_file}", exit_code=4)
