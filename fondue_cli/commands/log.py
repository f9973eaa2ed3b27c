"""`fondue log inspect|repair|view|plot LOG`: read the MCAP logs of runs and plans.

``inspect`` reads the summary section only (milliseconds, whatever the size) and imports no
numpy; the other commands import what they need when they run.
"""

from __future__ import annotations

import json
import shutil

import click

from fondue_cli.errors import Diagnostic, FondueError


@click.group("log")
def log() -> None:
    """Inspect, repair, view and plot the MCAP logs of `fondue run` and `fondue plan -o X.mcap`."""


@log.command("inspect")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the facts as JSON.")
def inspect(log_file: str, as_json: bool) -> None:
    """Summarise LOG from its summary: duration, channels, steps, errors, tracking error.

    A truncated log (the run was killed) is reported as such, with what can be recovered;
    the exit code is then 1.
    """
    # lazy, like this module (cli.LazyGroup): the MCAP reader, ~20 ms
    from fondue_cli.logs.info import read_info

    info = read_info(log_file)
    if as_json:
        click.echo(json.dumps(info.as_dict(), indent=2, default=str))
    else:
        from fondue_cli.logs.text import format_info

        click.echo(format_info(info))
    if info.truncated:
        raise FondueError([Diagnostic(f"{log_file} is truncated: {info.problem}",
                                      hint=f"fondue log repair {log_file} -o FIXED.mcap writes a valid copy "
                                      "of what it holds")], exit_code=1)


@log.command("repair")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Where to write the repaired log.")
def repair(log_file: str, output: str) -> None:
    """Rewrite a truncated LOG into a valid, indexed MCAP with everything that can be read."""
    # lazy, like this module (cli.LazyGroup): the MCAP reader and writer, ~0.1 s
    from fondue_cli.logs.repair import repair as do_repair

    r = do_repair(log_file, output)
    what = "truncated log" if r["truncated"] else "complete log (re-indexed)"
    click.echo(f"{log_file}: {what}; wrote {output} with {r['messages']} messages")


@log.command("view")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("--rrd", "rrd_file", type=click.Path(dir_okay=False),
              help="Write the Rerun recording (with its layout) to this .rrd file instead of "
              "opening the viewer (headless).")
def view(log_file: str, rrd_file: str | None) -> None:
    """Open LOG in Rerun: 3-D scene with planned and measured paths, error/torque/temperature plots."""
    # lazy, like this module (cli.LazyGroup): the MCAP reader, ~20 ms
    from fondue_cli.logs.info import check_file

    check_file(log_file)
    try:
        # lazy: Rerun, numpy and Pinocchio, ~1 s
        from fondue_cli.logs.view import build
    except ImportError as err:  # pragma: no cover - rerun-sdk is a dependency
        raise FondueError([Diagnostic(f"fondue log view needs rerun-sdk: {err}",
                                      hint="pip install rerun-sdk")], exit_code=1) from None
    if rrd_file is None:
        if shutil.which("rerun") is None:
            raise FondueError([Diagnostic("the Rerun viewer (`rerun`) is not on PATH",
                                          hint="pip install rerun-sdk, or write a recording with --rrd OUT.rrd")],
                              exit_code=1)
    r = build(log_file, rrd=rrd_file, spawn=rrd_file is None)
    note = " (truncated: showing what could be recovered)" if r["truncated"] else ""
    if rrd_file:
        click.echo(f"wrote {rrd_file}{note}: arms {', '.join(r['arms']) or '-'}, "
                   f"{r['planned_points']} planned and {r['measured_points']} measured path points; "
                   f"open it with: rerun {rrd_file}")
    else:
        click.echo(f"opened {log_file} in Rerun{note}")


@log.command("plot")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="The PNG to write.")
def plot(log_file: str, output: str) -> None:
    """Draw LOG into a PNG: paths in 3-D, tracking error, torques against limits, temperature."""
    # lazy, like this module (cli.LazyGroup): numpy, Pinocchio and the MCAP reader, ~0.6 s
    from fondue_cli.logs.plot import plot_log

    data = plot_log(log_file, output)
    note = " (truncated log: what could be recovered)" if data.truncated else ""
    click.echo(f"wrote {output}{note}")
