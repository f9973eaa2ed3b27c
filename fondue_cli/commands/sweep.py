"""`fondue sweep RECIPE --perturb N`: the same recipe on N perturbed kitchens, and its success rate."""

from __future__ import annotations

import json

import click

from fondue_cli.output.atomic import write_text
from fondue_cli.task.model import CONTROLLERS


@click.command("sweep")
@click.argument("recipe_file", metavar="RECIPE", type=click.Path(dir_okay=False))
@click.option("--perturb", "n", type=click.IntRange(1, 1000), default=5, show_default=True,
              help="How many perturbed scenes to run.")
@click.option("--seed", type=int, default=0, show_default=True, help="The first perturbation's seed.")
@click.option("--controller", type=click.Choice(CONTROLLERS), default=None,
              help="Tracker of every motion (default: each motion's tracking.controller): "
              "ik joint velocities, osc operational-space torques, mpc LQT/MPC torques.")
@click.option("--report", "report_file", type=click.Path(dir_okay=False), help="Write the sweep report (JSON).")
def sweep(recipe_file: str, n: int, seed: int, controller: str | None, report_file: str | None) -> None:
    """Run RECIPE, unedited, on N seeded perturbations of its scene: objects moved on the
    table, a bigger pot, a taller bottle. Prints each outcome and the success rate; on a
    terminal a bar with the runs done, the successes so far and the time left."""
    # lazy, like this module (cli.LazyGroup): the recipe runner and PyBullet world, ~1 s
    from fondue_cli.commands.progress import SweepProgress
    from fondue_cli.recipe.sweep import sweep as run_sweep
    from fondue_cli.task.recipe import load_recipe

    recipe = load_recipe(recipe_file)
    with SweepProgress(n) as shown:
        report = run_sweep(recipe, n, seed, controller, lambda i, run: shown.run_finished(run),
                           started=shown.run_started, steps=shown.step)
    click.echo(f"success rate {report['success_rate'] * 100:.0f} % ({report['succeeded']} of {n})")
    for reason, count in report["failures"].items():
        click.echo(f"  {count} failed at {reason}")
    if report_file:
        write_text(report_file, json.dumps(report, indent=2) + "\n")
