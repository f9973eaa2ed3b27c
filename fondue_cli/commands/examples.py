"""`fondue examples [DIR]`: copy the example tasks, the FondueBot recipe, its scene and the
JSON Schemas into a folder, so that the quick start works from an installed wheel.

The examples are package data (``fondue_cli/examples``; the checkout's ``tasks/`` is a
symlink to it). The copy keeps their layout — the recipe names its scene as
``scenes/fonduebot.yaml``, relative to itself, and every file's
``# yaml-language-server: $schema=...`` line names ``schemas/`` beside it — so the copied
folder runs and validates in an editor as the original does. All files are written under
temporary names and renamed together at the end (:mod:`fondue_cli.output.atomic`); a file
already there with other content is not replaced unless ``--force``.
"""

from __future__ import annotations

from pathlib import Path

import click

from fondue_cli.errors import Diagnostic, FondueError

#: The examples in the installed package (``tasks/`` in the checkout).
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: What is copied, relative to :data:`EXAMPLES`.
PATTERNS = ("*.yaml", "scenes/*.yaml", "schemas/*.json")


def example_files() -> list[Path]:
    """Every file :func:`examples` copies, relative to :data:`EXAMPLES`, sorted."""
    return sorted(p.relative_to(EXAMPLES) for pattern in PATTERNS for p in EXAMPLES.glob(pattern))


@click.command("examples")
@click.argument("directory", metavar="[DIR]", default="fondue-examples",
                type=click.Path(file_okay=False))
@click.option("--force", is_flag=True, help="Replace files in DIR that differ from the examples.")
def examples(directory: str, force: bool) -> None:
    """Copy the example tasks, the FondueBot recipe with its scene, and the JSON Schemas
    into DIR (default: ./fondue-examples).

    Then: `fondue plan DIR/insert-peg.yaml`, `fondue run DIR/fondue.yaml`.
    """
    from fondue_cli.output.atomic import staged

    files = example_files()
    if not files:  # a broken install: the wheel was built without its package data
        raise FondueError([Diagnostic(f"the examples are missing from this installation ({EXAMPLES})",
                                      hint="reinstall fondue-cli")], exit_code=1)
    out = Path(directory)  # click refuses a file
    texts = {rel: (EXAMPLES / rel).read_bytes() for rel in files}
    differ = [rel for rel in files if (out / rel).is_file() and (out / rel).read_bytes() != texts[rel]]
    if differ and not force:
        raise FondueError(
            [Diagnostic(f"{out / rel} exists and differs from the example", None,
                        None if i + 1 < len(differ) else "copy into another folder, or add --force to replace them")
             for i, rel in enumerate(differ)], exit_code=1)
    todo = [rel for rel in files if not ((out / rel).is_file() and (out / rel).read_bytes() == texts[rel])]
    try:
        for folder in sorted({(out / rel).parent for rel in todo}):
            folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise FondueError([Diagnostic(f"cannot create {err.filename or out}: {err.strerror or err}",
                                      hint="check that the folder can be written")], exit_code=1) from None
    with staged() as s:
        for rel in todo:
            s.path(out / rel).write_bytes(texts[rel])
    tasks = [rel for rel in files if rel.parent == Path(".") and rel.suffix == ".yaml"]
    click.echo(f"copied {len(todo)} of {len(files)} files into {out} "
               f"({len(tasks)} tasks and recipes, {len(files) - len(tasks)} scenes and schemas; "
               f"{len(files) - len(todo)} were already there)")
    for rel in tasks:
        click.echo(f"    {out / rel}")
    click.echo("next:\n"
               f"    fondue plan {out / 'insert-peg.yaml'} --plot insert-peg.png\n"
               f"    fondue run {out / 'fondue.yaml'}")
