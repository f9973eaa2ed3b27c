"""`fondue plan TASK`: plan, print the summary, write the plan file and plot.

``--json`` prints the summary as one JSON object on stdout instead (docs/json-output.md); a
task that cannot be planned prints ``{"ok": false, "exit_code", "diagnostics": [...]}``.
"""

from __future__ import annotations

import json

import click

from fondue_cli.errors import FondueError


@click.command("plan")
@click.argument("task_file", metavar="TASK", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Write the plan file (JSON), or an MCAP log of the plan if it ends in .mcap.")
@click.option("--knots", is_flag=True, help="Write the plan at knot resolution instead of every dt.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False), help="Draw the plan into a PNG.")
@click.option("--qp-form", type=click.Choice(["sparse", "condensed"]), default="sparse",
              show_default=True, help="QP formulation: sparse (states and controls) or the "
              "thesis's condensed form (controls only, dense; slow, for reference).")
@click.option("--orientation", "orientation_method", type=click.Choice(["sqp", "mpc"]), default="sqp",
              show_default=True, help="Orientation planner: sqp (whole motion, optimal) or the "
              "thesis's LQT/MPC in the tangent space of each knot (for reference).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the summary as one JSON object on stdout (per arm, per constraint, the "
              "solver, the files written; or the diagnostics: docs/json-output.md) instead of text.")
def plan(task_file: str, output: str | None, knots: bool, plot_file: str | None, qp_form: str,
         orientation_method: str, as_json: bool = False) -> None:
    """Plan the optimal trajectory of TASK and print what it achieves.

    A plan that misses a constraint is refused (exit 3, like `fondue validate`) and no file
    is written; the files are written together, or none of them.
    """
    if not as_json:
        _plan(task_file, output, knots, plot_file, qp_form, orientation_method, click.echo)
        return
    wrote: list[str] = []
    try:
        summary = _plan(task_file, output, knots, plot_file, qp_form, orientation_method, None, wrote)
    except FondueError as err:
        click.echo(json.dumps({"ok": False, "exit_code": err.exit_code,
                               "diagnostics": [d.as_dict() for d in err.diagnostics]}, indent=2))
        raise
    click.echo(json.dumps({**summary, "wrote": wrote}, indent=2))


def _plan(task_file: str, output: str | None, knots: bool, plot_file: str | None, qp_form: str,
          orientation_method: str, echo, wrote_files: list[str] | None = None) -> dict:
    """Plan, refuse, write; print the text summary with ``echo`` (None: print nothing) and
    return the JSON summary; the names of the files written are appended to ``wrote_files``."""
    from fondue_cli.output.atomic import staged
    from fondue_cli.output.summary import plan_summary, summary_json
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.planning.verdict import refuse_unsatisfied
    from fondue_cli.task.load import load_task

    task = load_task(task_file)
    result = plan_task(task, form=qp_form, orientation=orientation_method)
    if echo is not None:
        echo(plan_summary(result))
    refuse_unsatisfied(result)
    wrote: list[str] = []
    with staged() as out:
        if output and output.endswith(".mcap"):
            from fondue_cli.logs.plan_log import write_plan_log

            n = write_plan_log(result, out.path(output), knots=knots)
            wrote.append(f"  wrote {output} (MCAP log: the plan's poses at {n} instants per arm; "
                         f"fondue log view {output})")
        elif output:
            from fondue_cli.output.planfile import write_plan

            write_plan(result, out.path(output), knots=knots)
            what = f"{result.timeline.K} knots" if knots else f"{result.timeline.N} samples"
            wrote.append(f"  wrote {output} ({what} per arm)")
        if plot_file:
            from fondue_cli.output.plot import plot_plan

            plot_plan(result, str(out.path(plot_file)))
            wrote.append(f"  wrote {plot_file}")
    if wrote_files is not None:
        wrote_files += [f for f in (output, plot_file) if f]
    if echo is not None:
        for line in wrote:
            echo(line)
    return summary_json(result)
