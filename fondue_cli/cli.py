"""The `fondue` command line: parse options, call the stages, print, set exit codes.

Commands live in the modules of their stage and are imported only when used, so that
`fondue validate` does not pay for PyBullet or matplotlib.
"""

from __future__ import annotations

import importlib
import os
import sys

import click

from fondue_cli import __version__  # fondue_cli/__init__.py: one BLAS thread
from fondue_cli.commands.suggest import SuggestingGroup
from fondue_cli.errors import EXIT_CODES, FondueError

# name -> ("module", "attribute", "one-line help")
COMMANDS: dict[str, tuple[str, str, str]] = {
    "validate": ("fondue_cli.commands.validate", "validate", "Check task files and report every mistake."),
    "plan": ("fondue_cli.commands.plan", "plan", "Plan the optimal trajectory of a task."),
    "sensor": ("fondue_cli.commands.sensor", "sensor", "Read the fondue's PT1000 thermometer, or simulate one."),
    "log": ("fondue_cli.commands.log", "log", "Inspect, repair, view and plot the MCAP logs of runs and plans."),
    "sweep": ("fondue_cli.commands.sweep", "sweep", "Run a recipe on perturbed scenes: its success rate."),
    "run": ("fondue_cli.commands.run", "run",
            "Plan and track a task or run a recipe: simulated Pandas (PyBullet) or real ones (franka)."),
    "fci-sim": ("fondue_cli.commands.fci_sim", "fci_sim", "Emulate Franka Pandas (FCI) for the real libfranka client."),
    "check": ("fondue_cli.commands.check", "check",
              "Self-check of a robot connection: a report to attach to a bug report."),
    "examples": ("fondue_cli.commands.examples", "examples",
                 "Copy the example tasks, the FondueBot recipe and its scene into a folder."),
    "schema": ("fondue_cli.commands.schema", "schema",
               "Print the JSON Schema of task files, recipes or scenes (for editors)."),
}


#: How to turn on shell completion, shown by `fondue --help` (README.md, "Shell completion").
COMPLETION = {
    "bash": ('eval "$(_FONDUE_COMPLETE=bash_source fondue)"', "~/.bashrc"),
    "zsh": ('eval "$(_FONDUE_COMPLETE=zsh_source fondue)"', "~/.zshrc"),
    "fish": ("_FONDUE_COMPLETE=fish_source fondue | source", "~/.config/fish/completions/fondue.fish"),
}


class LazyGroup(SuggestingGroup):
    """A click group whose subcommands are imported on first use; a mistyped command gets
    the closest names (:class:`~fondue_cli.commands.suggest.SuggestingGroup`), the help ends
    with the exit codes (:data:`~fondue_cli.errors.EXIT_CODES`) and shell completion."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def format_epilog(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Exit codes"):
            formatter.write_dl([(str(code), meaning) for code, meaning in EXIT_CODES.items()])
        with formatter.section("Shell completion (add the line to the file)"):
            for shell, (line, rc) in COMPLETION.items():  # not rewrapped: lines to copy
                formatter.write(f"{'':{formatter.current_indent}}{shell}: {line}\n"
                                f"{'':{formatter.current_indent}}      in {rc}\n")


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fondue")
def cli() -> None:
    """fondue: tell robot arms what to achieve, not how to move."""


def main(argv: list[str] | None = None) -> None:
    """Entry point: user errors become messages and exit codes, never tracebacks."""
    try:
        cli.main(args=argv, prog_name="fondue", standalone_mode=False)
    except FondueError as err:
        for diagnostic in err.diagnostics:
            click.echo(str(diagnostic), err=True)
        sys.exit(err.exit_code)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)
    except Exception as err:  # a bug in fondue, not in the user's input
        if os.environ.get("FONDUE_DEBUG"):
            raise
        click.echo(
            f"internal error: {type(err).__name__}: {err}\n"
            "    this is a bug in fondue; run again with FONDUE_DEBUG=1 for the traceback "
            "and report it",
            err=True,
        )
        sys.exit(70)
    sys.exit(0)
