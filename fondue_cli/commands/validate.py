"""`fondue validate TASK...`: report every mistake of every file, with file:line:column."""

from __future__ import annotations

import click

from fondue_cli.errors import Diagnostic, FondueError


@click.command("validate")
@click.argument("tasks", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--no-plan", is_flag=True, help="Skip the feasibility check (solving the position QP).")
def validate(tasks: tuple[str, ...], no_plan: bool) -> None:
    """Check task files: format, times, reach, and that the constraints can all be met."""
    from fondue_cli.planning.plan import feasibility_diagnostics
    from fondue_cli.task.load import load_task

    bad: list[Diagnostic] = []
    for path in tasks:
        try:
            task = load_task(path)
            if not no_plan:
                problems = feasibility_diagnostics(task)
                if problems:
                    raise FondueError(problems, exit_code=3)
        except FondueError as err:
            bad.extend(err.diagnostics)
            n = len(err.diagnostics)
            click.echo(f"FAIL {path}: {n} problem{'s' if n != 1 else ''}", err=True)
            continue
        n_c = len(task.constraints)
        click.echo(f"ok   {path}: {len(task.arms)} arm{'s' if len(task.arms) != 1 else ''}, "
                   f"{n_c} constraint{'s' if n_c != 1 else ''}, {task.K} knots")
    if bad:
        raise FondueError(bad, exit_code=2)
