"""`fondue validate FILE...`: report every mistake of every task or recipe, with file:line:column."""

from __future__ import annotations

import click

from fondue_cli.errors import Diagnostic, FondueError


@click.command("validate")
@click.argument("files", metavar="FILE...", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--no-plan", is_flag=True, help="Skip the feasibility check (solving every motion's QP).")
def validate(files: tuple[str, ...], no_plan: bool) -> None:
    """Check task files and recipes: format, times, reach, and that constraints can all be met.

    A recipe's motions are checked where the arms will be after the steps before them.
    """
    from fondue_cli.task.recipe import is_recipe

    bad: list[Diagnostic] = []
    codes: set[int] = set()
    for path in files:
        try:
            summary = _recipe(path, no_plan) if is_recipe(path) else _task(path, no_plan)
        except FondueError as err:
            bad.extend(err.diagnostics)
            codes.add(err.exit_code)
            n = len(err.diagnostics)
            click.echo(f"FAIL {path}: {n} problem{'s' if n != 1 else ''}", err=True)
            continue
        click.echo(f"ok   {path}: {summary}")
    if bad:  # 2 for a malformed file, 3 when every file is well formed but one is infeasible
        raise FondueError(bad, exit_code=2 if 2 in codes else max(codes))


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' if n != 1 else ''}"


def _task(path: str, no_plan: bool) -> str:
    from fondue_cli.planning.verdict import feasible_plan
    from fondue_cli.task.load import load_task

    task = load_task(path)
    if not no_plan:
        feasible_plan(task)  # the verdict of `fondue plan` and `fondue run`: exit 3 if refused
    return f"{_plural(len(task.arms), 'arm')}, {_plural(len(task.constraints), 'constraint')}, {task.K} knots"


def _recipe(path: str, no_plan: bool) -> str:
    from fondue_cli.planning.verdict import feasible_plan
    from fondue_cli.task.recipe import load_recipe

    recipe = load_recipe(path)
    problems: list[Diagnostic] = []
    if not no_plan:
        for step_path, task in recipe.previews:
            try:
                # the hands' paths: the whole-arm check of a motion needs the kitchen as it is when
                # the step starts (what the hands hold, where things were put), which the run has
                feasible_plan(task, joints=False)
            except FondueError as err:
                problems.append(Diagnostic(f"step {step_path} ('{task.name}') cannot be planned:",
                                           None, None, path))
                problems.extend(err.diagnostics)
    if problems:
        raise FondueError(problems, exit_code=3)

    def count(steps) -> int:
        return sum(1 + count(getattr(s, "steps", ())) for s in steps)

    return (f"recipe '{recipe.name}', {_plural(count(recipe.steps), 'step')}, "
            f"{_plural(len(recipe.previews), 'motion')} planned, scene '{recipe.scene.name}'")
