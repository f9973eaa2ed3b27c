"""`fondue sweep RECIPE --perturb N`: the same recipe on N perturbed kitchens, its success rate
with a 95 % interval, and its failures explained; `fondue run RECIPE --perturb-seed S` replays one.

Ray is imported only when the sweep starts (:mod:`fondue_cli.sweep.dispatch`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import click

from fondue_cli.errors import FondueError
from fondue_cli.sweep import FIDELITIES
from fondue_cli.task.model import CONTROLLERS


def perturbation_space(recipe, vary: tuple[str, ...]) -> dict:
    """The recipe's ``sweep:`` section with the ``--vary NAME=DISTRIBUTION`` options over it
    (each checked as a recipe entry is), expanded for the recipe's scene."""
    from fondue_cli.errors import Diagnostics
    from fondue_cli.task.perturbations import read_entry, space
    from fondue_cli.task.reader import Reader
    from fondue_cli.task.yamlnodes import parse_yaml

    declared = dict(recipe.sweep)
    diags = Diagnostics("--vary")
    for option in vary:
        name, eq, text = option.partition("=")
        name = name.strip()
        if not eq or not name or not text.strip():
            diags.error(f"--vary {option!r}: write NAME=DISTRIBUTION",
                        hint="e.g. --vary 'position={uniform: [-0.05, 0.05]}' or --vary yaw=off")
            continue
        where = f"--vary {name}"
        node = parse_yaml(text, where)
        d = read_entry(Reader(diags), name, node, node, where, recipe.scene)
        if d is not None:
            declared[name] = d
    diags.raise_if_any()
    return space(declared, recipe.scene)


@click.command("sweep")
@click.argument("recipe_file", metavar="RECIPE", type=click.Path(dir_okay=False))
@click.option("--perturb", "n", type=click.IntRange(1, 1_000_000), default=5, show_default=True,
              help="How many perturbed kitchens (rollouts): seeds SEED to SEED+N-1.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="The first rollout's seed.")
@click.option("--vary", multiple=True, metavar="NAME=DISTRIBUTION",
              help="A perturbation over the recipe's `sweep:` and the defaults, as in a recipe: "
              "'position={uniform: [-0.05, 0.05]}', 'caquelon.yaw={uniform: [-90, 90]}', yaw=off "
              "(docs/recipe-format.md, Sweeps). Repeat for several.")
@click.option("--fidelity", type=click.Choice(FIDELITIES), default="physics", show_default=True,
              help="physics: PyBullet at 1 kHz; kinematic: the arms follow their planned joint paths exactly.")
@click.option("--controller", type=click.Choice(CONTROLLERS), default=None,
              help="Tracker of every motion (default: each motion's tracking.controller): "
              "ik joint velocities, osc operational-space torques, mpc LQT/MPC torques.")
@click.option("--ray", "address", metavar="ADDRESS", envvar="RAY_ADDRESS", default=None,
              help="Run the rollouts on this running Ray cluster (default: RAY_ADDRESS, else a local "
              "Ray instance started for the sweep on every core).")
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Cores of the local Ray instance (default: all).")
@click.option("--serial", is_flag=True, help="No Ray: the rollouts one after another in this process.")
@click.option("--report", "report_file", type=click.Path(dir_okay=False),
              help="The sweep report (JSON, docs/run-report.md), rewritten after every finished rollout.")
@click.option("--resume", "resume_file", type=click.Path(dir_okay=False, exists=True),
              help="Resume the sweep of this report: its finished rollouts are kept, only the missing "
              "seeds run (the report is written there unless --report says elsewhere).")
@click.option("--fresh", is_flag=True, help="Start over: overwrite an existing --report.")
@click.option("--csv", "csv_file", type=click.Path(dir_okay=False),
              help="One line per rollout (default: beside --report, with .csv).")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False),
              help="Success against each perturbation (PNG).")
@click.option("--hidden", is_flag=True,
              help="Perturb the true kitchen but not the recipe's scene: only its `locate` steps "
              "can find where the objects are.")
def sweep(recipe_file: str, n: int, seed: int, vary: tuple[str, ...], fidelity: str, controller: str | None,
          address: str | None, workers: int | None, serial: bool, report_file: str | None,
          resume_file: str | None, fresh: bool, csv_file: str | None, plot_file: str | None,
          hidden: bool = False) -> None:
    """Run RECIPE, unedited, on N seeded perturbations of its kitchen — objects moved, turned
    and resized, masses, friction, the burner, the thermometer, the arms' model and bases off
    (docs/recipe-format.md, Sweeps) — as Ray tasks, and report the success rate over the
    reachable draws with its 95 % interval, and the failures grouped by step and reason,
    each with the command that replays one."""
    # lazy, like this module (cli.LazyGroup): rich, the recipe loader
    from fondue_cli.commands.progress import SweepProgress
    from fondue_cli.sweep import report as rp
    from fondue_cli.task.recipe import load_recipe

    if serial:
        given = click.get_current_context().get_parameter_source("address")
        if workers or given == click.core.ParameterSource.COMMANDLINE:
            raise FondueError("--serial runs without Ray: it takes neither --ray nor --workers", exit_code=2)
        address = None
    recipe = load_recipe(recipe_file)
    space = perturbation_space(recipe, vary)
    defn = rp.definition(recipe, space, fidelity, controller, seed, vary, hidden)
    if resume_file and fresh:
        raise FondueError("--resume keeps a report's rollouts and --fresh drops them: give one of them",
                          exit_code=2)
    report_file = report_file or resume_file
    if report_file and not resume_file and not fresh and Path(report_file).exists():
        raise FondueError(f"--report {report_file} exists: --resume {report_file} to go on with its sweep, "
                          "--fresh to start over, or choose another file", exit_code=2)
    rows: dict[int, dict] = {}
    if resume_file:
        rows = {r["seed"]: r for r in rp.previous_rows(resume_file, defn)}  # all kept, even beyond N
    seeds = [s for s in range(seed, seed + n) if s not in rows]
    if csv_file is None and report_file:
        csv_file = str(rp.csv_path_for(report_file))
    if rows:
        click.echo(f"resuming {resume_file}: {n - len(seeds)} of {n} rollouts done, {len(seeds)} to run")
    if seeds:
        where = "in this process" if serial else (f"on the Ray cluster at {address}" if address else
                                                  "on a local Ray instance (starting it)")
        click.echo(f"{len(seeds)} rollouts of '{recipe.name}' ({fidelity}{', hidden' if hidden else ''}) {where}")
    session: dict[str, Any] = {
        "mode": "serial" if serial else "ray", "address": None if serial else (address or "local"),
        "max_retries": 0, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "wall_s": 0.0,
        "rollouts": 0, "rollouts_per_minute": None}
    t0 = time.perf_counter()

    def save() -> dict:
        session["wall_s"] = time.perf_counter() - t0
        if session["rollouts"] and session["wall_s"] > 0:
            session["rollouts_per_minute"] = 60.0 * session["rollouts"] / session["wall_s"]
        report = rp.build(defn, list(rows.values()), n, session)
        report["csv"], report["plot"] = csv_file, plot_file
        rp.write(report, report_file, csv_file)
        return report

    ok = sum(bool(r["ok"]) for r in rows.values() if seed <= r["seed"] < seed + n)
    with SweepProgress(n, done=n - len(seeds), ok=ok) as progress:
        def on_row(row: dict) -> None:
            rows[row["seed"]] = row
            session["rollouts"] += 1
            save()
            progress.run_finished(progress_run(row))

        try:
            if seeds and serial:
                from fondue_cli.sweep.dispatch import run_serial

                session.update(run_serial(recipe, space, seeds, fidelity, controller, on_row, hidden))
            elif seeds:
                from fondue_cli.sweep.dispatch import run_ray

                session.update(mode="ray", max_retries=None)
                session.update(run_ray(recipe, space, seeds, fidelity, controller, on_row, address, workers,
                                       hidden=hidden))
        except KeyboardInterrupt:
            save()
            done = sum(seed <= s < seed + n and r["outcome"] != "lost" for s, r in rows.items())
            raise FondueError(f"interrupted: {done} of {n} rollouts done"
                              + (f"; add --resume {report_file} to the same command to go on" if report_file else ""),
                              exit_code=130) from None
    report = save()
    if plot_file:
        from fondue_cli.sweep.plot import plot_sweep

        plot_sweep(report, plot_file)
    click.echo(format_sweep(report))


def progress_run(row: dict[str, Any]) -> dict[str, Any]:
    """A rollout's row as the sweep's progress display shows a run
    (:class:`fondue_cli.commands.progress.SweepProgress`): ok, seed, what happened, why."""
    where = f" at '{row['step']}'" if row.get("step") else ""
    what = {"ok": "ok", "failed": f"failed{where}", "unreachable": f"out of reach{where} (not counted)",
            "rejected": "no sensible kitchen (not rolled out)", "error": f"error{where}",
            "lost": "lost with its worker (resume to run it again)"}[row["outcome"]]
    return {"ok": bool(row["ok"]), "seed": row["seed"], "perturbation": f"{what}, {row['wall_s']:.1f} s",
            "reason": row.get("reason")}


def format_sweep(report: dict) -> str:
    """The sweep's result for people: the rate, its interval, the counts, the failure groups."""
    lines = []
    rate, (lo, hi) = report["success_rate"], report["success_interval"]
    if rate is None:
        lines.append(f"no reachable rollout among {report['done']}")
    else:
        lines.append(f"success rate {rate * 100:.1f} % ({report['succeeded']} of {report['reachable']} "
                     f"reachable rollouts; 95 % interval {lo * 100:.1f}-{hi * 100:.1f} %)")
    drawn = report["reachable"] + report["unreachable"]
    if report["unreachable"]:
        alo, ahi = report["success_interval_all"]
        lines.append(f"  {report['unreachable']} of {drawn} draws out of reach (not the recipe's failures); "
                     f"counted as failures: {report['success_rate_all'] * 100:.1f} % ({alo * 100:.1f}-"
                     f"{ahi * 100:.1f} %)")
    for key, words in (("rejected", "without a sensible layout (not rolled out)"),
                       ("errors", "raised an error (a bug: counted as failures)"),
                       ("lost", "lost with their workers (--resume the report to run them again)")):
        if report[key]:
            lines.append(f"  {report[key]} {words}")
    for title, groups in (("failures", report["failures"]), ("out of reach", report["unreachable_groups"])):
        if groups:
            lines.append(f"{title}:")
            for g in groups:
                lines.append(f"  {g['count']:4d}  {g['step'] or '(no step)'}: {g['example']['reason']}")
                lines.append(f"        seeds {', '.join(map(str, g['seeds'][:10]))}"
                             f"{' ...' if len(g['seeds']) > 10 else ''}; replay: {g['replay']}")
    s = report["session"]
    if s.get("rollouts"):
        cores = f" on {s['cpus']} core{'s' if s['cpus'] != 1 else ''}" if s.get("cpus") else ""
        lines.append(f"{s['rollouts']} rollouts in {s['wall_s']:.0f} s ({s['rollouts_per_minute']:.1f} per "
                     f"minute, {s['mode']}{cores})")
    return "\n".join(lines)


def format_values(values: dict[str, float]) -> str:
    """The drawn values, a line per target: ``caquelon: position_x +0.057 m, yaw -8.4 deg, ...``."""
    from fondue_cli.task.perturbations import split, unit_of

    by: dict[str, list[str]] = {}
    for name, v in values.items():
        target, kind = split(name)
        unit = unit_of(name)
        text = f"{v:.3g}" if unit == "scale" else f"{v:+.3g}" + (f" {unit}" if unit else "")
        by.setdefault(target or "kitchen", []).append(f"{kind} {text}")
    return "\n".join(f"  {t}: {', '.join(items)}" for t, items in by.items())


def replay(path: str, seed: int, *, fidelity: str, vary: tuple[str, ...], controller: str | None,
           log_file: str | None, plot_file: str | None, report_file: str | None, hidden: bool = False) -> None:
    """`fondue run RECIPE --perturb-seed S`: rollout S of a sweep, exactly, with its report."""
    from fondue_cli.commands.progress import RecipeProgress
    from fondue_cli.recipe.report import format_recipe_summary
    from fondue_cli.sweep.rollout import rollout
    from fondue_cli.task.recipe import load_recipe

    if log_file and not log_file.endswith(".mcap"):
        raise FondueError(f"--log {log_file}: a recipe's log is an MCAP file: name it *.mcap", exit_code=2)
    recipe = load_recipe(path)
    space = perturbation_space(recipe, vary)

    click.echo(f"rollout {seed} of a sweep of '{recipe.name}' ({fidelity}{', hidden' if hidden else ''}):")
    with RecipeProgress() as shown:  # as `fondue run RECIPE` shows a run
        out = rollout(recipe, space, seed, fidelity, controller, log_file=log_file, progress=shown, hidden=hidden)
    row = out.row
    click.echo(format_values(row["values"]))
    if out.report is not None:
        click.echo(format_recipe_summary(out.report))
    if plot_file and out.result is not None:
        from fondue_cli.recipe.plot import plot_recipe

        plot_recipe(out.result, out.report or {}, plot_file)
    if report_file:
        Path(report_file).write_text(json.dumps({**(out.report or {}), "rollout": row}, indent=2) + "\n")
    if row["outcome"] != "ok":
        raise FondueError(f"rollout {seed}: {row['outcome']}"
                          + (f" at step {row['path']} '{row['step']}'" if row["step"] else "")
                          + f": {row['reason']}", exit_code=4)
    click.echo(f"rollout {seed}: ok ({row['wall_s']:.1f} s)")

