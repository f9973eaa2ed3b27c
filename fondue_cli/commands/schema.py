"""`fondue schema [task|recipe|scene]`: print the JSON Schema of a file format, for editors.

The schemas are generated from the loader's tables (:mod:`fondue_cli.task.schema`) and
shipped in the package beside the examples; this prints the shipped file, so it costs no
import of the loader. With the schema an editor (yaml-language-server in VS Code, Neovim,
JetBrains) completes keys and marks unknown keys, wrong types and missing required keys
while one types; ``fondue validate`` checks the rest (README.md, "Editors").
"""

from __future__ import annotations

from pathlib import Path

import click

from fondue_cli.errors import Diagnostic, FondueError

KINDS = ("task", "recipe", "scene")
#: Where the package keeps them (fondue_cli.task.schema.SCHEMA_DIR, without importing it).
SCHEMA_DIR = Path(__file__).resolve().parents[1] / "examples" / "schemas"


@click.command("schema")
@click.argument("kind", metavar="[task|recipe|scene]", default="task", type=click.Choice(KINDS))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write the schema to this file instead of printing it.")
def schema(kind: str, output: str | None) -> None:
    """Print the JSON Schema (draft-07) of a task file (default), a recipe or a scene.

    Save it and name it on a file's first line for yaml-language-server:
    `fondue schema task -o fondue-task.schema.json`, then
    `# yaml-language-server: $schema=fondue-task.schema.json`.
    """
    path = SCHEMA_DIR / f"{kind}.schema.json"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise FondueError([Diagnostic(f"the {kind} schema is missing from this installation ({path}): "
                                      f"{err.strerror or err}", hint="reinstall fondue-cli")], exit_code=1) from None
    if output is None:
        click.echo(text, nl=False)
        return
    from fondue_cli.output.atomic import write_text

    write_text(output, text)
    click.echo(f"wrote {output} (the {kind} schema)", err=True)
