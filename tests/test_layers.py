"""Every import points down the data's path: a module imports only from its own package or
from packages below it in :data:`ORDER` (the same order as README.md's "How it works").

Every import counts: at module level, inside functions, under ``if TYPE_CHECKING:``,
relative or absolute. Read from the source (``ast``), nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "fondue_cli"

#: The layers, top to bottom: a package of ``fondue_cli`` each, and ``base``.
ORDER = ["cli", "commands", "sweep", "recipe", "run", "tracking", "backends", "logs", "output", "planning",
         "lqt", "task", "robot", "geometry", "sensors", "base"]
#: The modules of the package's root and their layer (the root package itself is the base's).
#: The Python API (``api``) is a face of the package like the command line: the top layer.
ROOT_MODULES = {"cli": "cli", "__main__": "cli", "api": "cli", "errors": "base", "exceptions": "base",
                "quiet": "base", "version": "base"}
#: The one upward import allowed: the root package re-exports the API, lazily (PEP 562: in
#: its ``__getattr__`` and under ``if TYPE_CHECKING:``), never when it is imported.
LAZY_RE_EXPORT = ("fondue_cli", "fondue_cli.api")
RANK = {name: rank for rank, name in enumerate(ORDER)}


def rank_of(module: str) -> int | None:
    """The layer of a ``fondue_cli`` module (dotted name), None when it is in no layer."""
    parts = module.split(".")
    if parts[0] != "fondue_cli":
        raise ValueError(module)
    if len(parts) == 1:
        return RANK["base"]
    if parts[1] in ROOT_MODULES:
        return RANK[ROOT_MODULES[parts[1]]]
    return RANK[parts[1]] if known(parts[1]) else None


def known(name: str) -> bool:
    """Whether ``fondue_cli.<name>`` is a module or package with a layer."""
    return name in ROOT_MODULES or (name in RANK and name != "base")


def imported(module: str, tree: ast.AST, is_package: bool = False) -> list[tuple[str, int]]:
    """``(fondue_cli module, line)`` of every import in ``tree`` (of ``module``)."""
    here = module.split(".") if is_package else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "fondue_cli":  # from fondue_cli import x: each name is a module or the root's
                out += [(f"fondue_cli.{a.name}" if known(a.name) else "fondue_cli", node.lineno)
                        for a in node.names]
            else:
                out.append((target, node.lineno))
    return [(t, line) for t, line in out if t == "fondue_cli" or t.startswith("fondue_cli.")]


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """What is wrong with the imports of ``module`` (its ``source``): upward imports, and
    modules in no layer."""
    rank = rank_of(module)
    if rank is None:
        return [f"module {module} is in no layer: add its package to ORDER in tests/test_layers.py "
                "and to README.md's \"How it works\""]
    out = []
    tree = ast.parse(source)
    eager = {line for _, line in imported(module, _run_at_import(tree), is_package)}
    for target, line in imported(module, tree, is_package):
        if (module, target) == LAZY_RE_EXPORT:
            if line in eager:
                out.append(f"module {module} (line {line}) imports {target} when it is imported: "
                           "re-export the API lazily (in __getattr__ or under TYPE_CHECKING)")
            continue
        other = rank_of(target)
        if other is None:
            out.append(f"module {module} (line {line}) imports {target}, which is in no layer")
        elif other < rank:
            out.append(f"module {module} (layer {ORDER[rank]}) imports {target} "
                       f"(layer {ORDER[other]}, above it), line {line}")
    return out


def _run_at_import(tree: ast.Module) -> ast.Module:
    """The statements of ``tree`` that run when the module is imported: without function
    bodies and ``if TYPE_CHECKING:`` blocks."""
    def keep(body: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                out += keep(node.orelse)
                continue
            if isinstance(node, (ast.If, ast.Try, ast.With, ast.For, ast.While)):
                for field in ("body", "orelse", "finalbody", "handlers"):
                    if hasattr(node, field):
                        setattr(node, field, keep(getattr(node, field)))
            out.append(node)
        return out

    import copy

    tree = copy.deepcopy(tree)
    tree.body = keep(tree.body)
    return tree


def modules() -> list[tuple[str, Path, bool]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out.append((".".join(parts), path, is_package))
    return out


def test_every_import_points_down_the_layers():
    found = []
    for module, path, is_package in modules():
        found += violations(module, path.read_text(), is_package)
    assert not found, "\n".join(found)


def test_every_package_has_a_layer():
    names = {p.name.removesuffix(".py") for p in PACKAGE.iterdir()
             if (p / "__init__.py").exists() or p.suffix == ".py"} - {"__init__"}
    assert all(known(n) for n in names), sorted(n for n in names if not known(n))


def test_the_checker_catches_an_upward_import():
    """A synthetic module of each kind: the import inside a function, under TYPE_CHECKING and
    relative are all found; downward and same-package imports are not."""
    source = (
        "from typing import TYPE_CHECKING\n"
        "from fondue_cli.robot.model import PandaModel\n"  # down: fine
        "from .safety import Guard\n"  # same package: fine
        "if TYPE_CHECKING:\n"
        "    from fondue_cli.run.outcome import RunResult\n"
        "def f():\n"
        "    import fondue_cli.commands.run\n"
        "    from ..recipe import runner\n"
        "    from fondue_cli import cli\n"
    )
    found = violations("fondue_cli.tracking.base", source)
    assert len(found) == 4, found
    assert found[0] == ("module fondue_cli.tracking.base (layer tracking) imports fondue_cli.run.outcome "
                        "(layer run, above it), line 5")
    assert "fondue_cli.commands.run (layer commands" in found[1]
    assert "fondue_cli.recipe (layer recipe" in found[2]
    assert "fondue_cli.cli (layer cli" in found[3]
    assert violations("fondue_cli.errors", "import fondue_cli\nfrom fondue_cli import __version__\n") == []
    assert "in no layer" in violations("fondue_cli.somewhere.x", "")[0]
    # a package's own relative import resolves inside it
    assert violations("fondue_cli.backends", "from .base import Stop\n", is_package=True) == []


def test_the_api_is_re_exported_lazily_and_only_so():
    """The root package may import the API only in a function or for type checkers: an
    eager import, or any other upward import, is found."""
    lazy = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from fondue_cli.api import plan_task\n" \
        "def __getattr__(name):\n    from fondue_cli import api\n    return getattr(api, name)\n"
    assert violations("fondue_cli", lazy, is_package=True) == []
    eager = violations("fondue_cli", "from fondue_cli.api import plan_task\n", is_package=True)
    assert len(eager) == 1 and "when it is imported" in eager[0]
    assert "above it" in violations("fondue_cli", "def f():\n    from fondue_cli.cli import main\n",
                                    is_package=True)[0]
    assert violations("fondue_cli", (ROOT / "fondue_cli" / "__init__.py").read_text(), is_package=True) == []


def test_the_readme_states_the_same_order():
    readme = (ROOT / "README.md").read_text()
    how = readme.split("## How it works", 1)[1].split("\n## ", 1)[0]
    stated = " → ".join(ORDER)
    assert stated in " ".join(how.split()), f"README.md's \"How it works\" should state: {stated}"
