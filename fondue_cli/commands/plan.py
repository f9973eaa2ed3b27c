"""`fondue plan TASK`: plan, print the summary, write the plan file and plot."""

from __future__ import annotations

import click

from fondue_cli.errors import Diagnostic, FondueError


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
def plan(task_file: str, output: str | None, knots: bool, plot_file: str | None, qp_form: str,
         orientation_method: str) -> None:
    """Plan the optimal trajectory of TASK and print what it achieves."""
    # lazy, like this module (cli.LazyGroup): numpy, SciPy, Clarabel, Pinocchio, ~0.7 s
    from fondue_cli.output.summary import plan_summary
    from fondue_cli.planning.plan import plan_task
    from fondue_cli.task.load import load_task

    task = load_task(task_file)
    result = plan_task(task, form=qp_form, orientation=orientation_method)
    click.echo(plan_summary(result))
    if output and output.endswith(".mcap"):
        # lazy: the log writer (foxglove, mcap), ~60 ms, for an .mcap only
        from fondue_cli.logs.plan_log import write_plan_log

        n = write_plan_log(result, output, knots=knots)
        click.echo(f"  wrote {output} (MCAP log: the plan's poses at {n} instants per arm; "
                   f"fondue log view {output})")
    elif output:
        # lazy, like this module (cli.LazyGroup): the plan file's module imports the planner, ~0.7 s
        from fondue_cli.output.planfile import write_plan

        write_plan(result, output, knots=knots)
        what = f"{result.timeline.K} knots" if knots else f"{result.timeline.N} samples"
        click.echo(f"  wrote {output} ({what} per arm)")
    if plot_file:
        # lazy: matplotlib, ~0.6 s, for --plot only
        from fondue_cli.output.plot import plot_plan

        plot_plan(result, plot_file)
        click.echo(f"  wrote {plot_file}")
    if not result.satisfied:
        bad = [r for r in result.items if not r.satisfied]
        raise FondueError([Diagnostic(
            f"the solver's answer misses {len(bad)} constraint(s) by more than 1e-6 "
            f"(worst {max(r.residual for r in bad):.2e}): " + ", ".join(r.label for r in bad),
            None, "this is a numerical problem: try a larger planner.knot_dt", task.file)], exit_code=3)
