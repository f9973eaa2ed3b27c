"""`fondue validate FILE...`: report every mistake of every task or recipe, with file:line:column.

``--json`` prints one JSON object on stdout instead of the lines (docs/json-output.md):
``{"ok", "exit_code", "files": [{"file", "kind", "ok", "summary", "diagnostics"}]}``.
"""

from __future__ import annotations

import json

import click

from fondue_cli.errors import Diagnostic, FondueError


@click.command("validate")
@click.argument("files", metavar="FILE...", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--no-plan", is_flag=True, help="Skip the feasibility check (solving every motion's QP).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object on stdout (each file's verdict, summary and diagnostics "
              "with file, line, column, message, hint: docs/json-output.md) instead of lines.")
def validate(files: tuple[str, ...], no_plan: bool, as_json: bool) -> None:
    """Check task files and recipes: format, times, reach, and that constraints can all be met.

    A recipe's motions are checked where the arms will be after the steps before them.
    """
    from fondue_cli.task.recipe import is_recipe

    bad: list[Diagnostic] = []
    codes: set[int] = set()
    verdicts: list[dict] = []
    for path in files:
        recipe = is_recipe(path)
        kind = "recipe" if recipe else "task"
        try:
            summary = _recipe(path, no_plan) if recipe else _task(path, no_plan)
        except FondueError as err:
            bad.extend(err.diagnostics)
            codes.add(err.exit_code)
            n = len(err.diagnostics)
            verdicts.append({"file": path, "kind": kind, "ok": False, "exit_code": err.exit_code,
                             "summary": None, "diagnostics": [d.as_dict() for d in err.diagnostics]})
            if not as_json:
                click.echo(f"FAIL {path}: {n} problem{'s' if n != 1 else ''}", err=True)
            continue
        verdicts.append({"file": path, "kind": kind, "ok": True, "exit_code": 0, "summary": summary,
                         "diagnostics": []})
        if not as_json:
            click.echo(f"ok   {path}: {_text(summary)}")
    # 2 for a malformed file, 3 when every file is well formed but one is infeasible
    code = (2 if 2 in codes else max(codes)) if bad else 0
    if as_json:
        click.echo(json.dumps({"ok": not bad, "exit_code": code, "files": verdicts}, indent=2))
    if bad:
        raise FondueError(bad, exit_code=code)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' if n != 1 else ''}"


def _text(summary: dict) -> str:
    """A file's summary line (the facts of :func:`_task` or :func:`_recipe`)."""
    if "recipe" in summary:
        return (f"recipe '{summary['recipe']}', {_plural(summary['steps'], 'step')}, "
                f"{_plural(summary['motions_planned'], 'motion')} planned, scene '{summary['scene']}'")
    return (f"{_plural(len(summary['arms']), 'arm')}, {_plural(summary['constraints'], 'constraint')}, "
            f"{summary['knots']} knots")


def _task(path: str, no_plan: bool) -> dict:
    from fondue_cli.planning.verdict import feasible_plan
    from fondue_cli.task.load import load_task

    task = load_task(path)
    if not no_plan:
        feasible_plan(task)  # the verdict of `fondue plan` and `fondue run`: exit 3 if refused
    return {"task": task.name, "arms": list(task.arms), "constraints": len(task.constraints), "knots": task.K,
            "planned": not no_plan}


def _recipe(path: str, no_plan: bool) -> dict:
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

    return {"recipe": recipe.name, "steps": count(recipe.steps),
            "motions_planned": 0 if no_plan else len(recipe.previews), "scene": recipe.scene.name}
