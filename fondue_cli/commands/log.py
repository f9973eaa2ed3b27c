"""`fondue log inspect|repair|view|plot LOG`: read the MCAP logs of runs and plans.

``inspect`` reads the summary section only (milliseconds, whatever the size) and imports no
numpy; the other commands import what they need when they run.
"""

from __future__ import annotations

import json

import click

from fondue_cli.commands.suggest import SuggestingGroup
from fondue_cli.errors import Diagnostic, FondueError


@click.group("log", cls=SuggestingGroup)
def log() -> None:
    """Inspect, repair, view and plot the MCAP logs of `fondue run` and `fondue plan -o X.mcap`."""


@log.command("inspect")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the facts as JSON.")
@click.option("--quick", is_flag=True, help="Read the summary only (milliseconds, whatever the size); "
              "by default every byte of the data is also checked against its CRC.")
def inspect(log_file: str, as_json: bool, quick: bool) -> None:
    """Summarise LOG from its summary: duration, channels, steps, errors, tracking error.

    The summary's CRC is checked, and (unless --quick) the data section's: a damaged chunk
    is named with its time range and message count. A truncated log (the run was killed)
    or a damaged one is reported as such, with what can be recovered; the exit code is then 1.
    """
    from fondue_cli.logs.info import read_info

    info = read_info(log_file, verify=not quick)
    if as_json:
        click.echo(json.dumps(info.as_dict(), indent=2, default=str))
    else:
        from fondue_cli.logs.text import format_info

        click.echo(format_info(info))
    if info.truncated or info.damaged:
        state = "truncated" if info.truncated else "damaged"
        raise FondueError([Diagnostic(f"{log_file} is {state}: {info.problem}",
                                      hint=f"fondue log repair {log_file} -o FIXED.mcap writes a valid copy "
                                      "of what it holds")], exit_code=1)


@log.command("repair")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Where to write the repaired log.")
def repair(log_file: str, output: str) -> None:
    """Rewrite a truncated or damaged LOG into a valid, indexed MCAP with everything that can
    be read: a damaged chunk is skipped, every intact one after it kept."""
    from fondue_cli.logs.repair import repair as do_repair

    r = do_repair(log_file, output)
    chunks = [d for d in r["damaged"] if d["what"] == "chunk"]
    if r["damaged"]:
        parts = []
        if chunks:
            why = sorted({d["why"].split(" (")[0] for d in chunks})
            parts.append(f"{len(chunks)} damaged chunk{'s' if len(chunks) != 1 else ''} skipped, "
                         f"{r['dropped']} messages dropped ({'; '.join(why)}), every intact chunk kept")
        for d in r["damaged"]:
            if d["what"] == "summary":
                parts.append(f"its summary section was damaged ({d['why']}): rebuilt from the data")
            elif d["what"] == "header":
                parts.append(f"a damaged chunk length at byte {d['offset']} read around: nothing lost")
            elif d["what"] != "chunk":
                parts.append(f"{d['what']} at byte {d['offset']} left out: {d['why']}")
        if r["orphans"]:
            parts.append(f"{r['orphans']} intact messages of channels defined only in a damaged chunk "
                         "left out")
        what = ("truncated and damaged log" if r["truncated"] else "damaged log") + ": " + "; ".join(parts)
    else:
        what = "truncated log" if r["truncated"] else "complete log (re-indexed)"
    click.echo(f"{log_file}: {what}; wrote {output} with {r['messages']} messages")


@log.command("view")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("--rrd", "rrd_file", type=click.Path(dir_okay=False),
              help="Write the Rerun recording (with its layout) to this .rrd file instead of "
              "opening the viewer (headless).")
@click.option("--bind", default="127.0.0.1", show_default=True, metavar="ADDRESS",
              help="The address the viewer fondue starts listens on (the loopback: only this "
              "computer can send it data).")
def view(log_file: str, rrd_file: str | None, bind: str) -> None:
    """Open LOG in Rerun: 3-D scene with the arms, planned and measured paths and the cameras;
    each camera's images beside it; error/torque/temperature plots.

    Without a display (no DISPLAY or WAYLAND_DISPLAY), says so at once and how to look at the
    log anyway: --rrd writes a recording, which Rerun's web viewer can serve on the loopback.
    """
    from fondue_cli.logs.info import check_file

    check_file(log_file)
    viewer = None
    if rrd_file is None:
        import shutil

        from fondue_cli.logs.viewer import alternatives, display_problem, start_viewer

        problem = display_problem()
        if problem is not None:
            raise FondueError([Diagnostic(problem, hint=alternatives(log_file))], exit_code=1)
        exe = shutil.which("rerun")
        if exe is None:
            raise FondueError([Diagnostic("the Rerun viewer (`rerun`) is not on PATH",
                                          hint="pip install rerun-sdk, or write a recording with --rrd OUT.rrd")],
                              exit_code=1)
        viewer = start_viewer(exe, log_file, bind=bind).url
    try:
        from fondue_cli.logs.view import build
    except ImportError as err:  # pragma: no cover - rerun-sdk is a dependency
        raise FondueError([Diagnostic(f"fondue log view needs rerun-sdk: {err}",
                                      hint="pip install rerun-sdk")], exit_code=1) from None
    r = build(log_file, rrd=rrd_file, viewer=viewer)
    note = " (truncated or damaged: showing what could be recovered)" if r["truncated"] else ""
    if rrd_file:
        cams = ", ".join(f"{n} ({k} frames)" for n, k in r["cameras"].items())
        click.echo(f"wrote {rrd_file}{note}: arms {', '.join(r['arms']) or '-'}, "
                   f"{r['planned_points']} planned and {r['measured_points']} measured path points"
                   + (f", cameras {cams}" if cams else "") + f"; open it with: rerun {rrd_file}")
    else:
        click.echo(f"opened {log_file} in Rerun{note}")


@log.command("plot")
@click.argument("log_file", metavar="LOG", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="The PNG to write.")
def plot(log_file: str, output: str) -> None:
    """Draw LOG into a PNG: paths in 3-D, tracking error, torques against limits, temperature."""
    from fondue_cli.logs.plot import plot_log

    data = plot_log(log_file, output)
    note = " (truncated or damaged log: what could be recovered)" if data.truncated else ""
    click.echo(f"wrote {output}{note}")
