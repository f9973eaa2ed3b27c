"""No import cycles in fondue_cli: imports point down the data's path (docs in README.md).

The graph is built from the source (the AST), not by importing it, and counts every import
statement, also those inside functions (a function-local import hides a cycle from Python
but not from a reader). Edges of a module M:

* ``import a.b.c``: to ``a.b.c`` and to each enclosing package (``a``, ``a.b``) that does
  not enclose M: importing ``a.b.c`` runs those packages' ``__init__`` first, while the
  ``__init__`` of M's own packages is already running when M is imported;
* ``from P import n``: to the module ``P.n`` if there is one (then also to ``P`` unless it
  encloses M), else to ``P`` itself (a name of its ``__init__``); relative forms
  (``from . import x``, ``from ..p import y``) are resolved against M's package first.

A cycle is a strongly connected component of more than one module (Tarjan's algorithm),
or a module that imports itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def modules(package_dir: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the package at ``package_dir``."""
    base = package_dir.parent
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(base).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _encloses(package: str, module: str) -> bool:
    return module == package or module.startswith(package + ".")


def import_graph(package_dir: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (rules in the module docstring)."""
    mods = modules(package_dir)
    graph: dict[str, set[str]] = {name: set() for name in mods}
    for name, path in mods.items():
        is_package = path.name == "__init__.py"
        here = name if is_package else name.rpartition(".")[0]  # the package M is in
        edges = graph[name]

        def add(target: str, name: str = name, edges: set[str] = edges) -> None:
            if target in mods and target != name:
                edges.add(target)

        def add_enclosing(target: str, name: str = name) -> None:
            parts = target.split(".")
            for i in range(1, len(parts)):
                package = ".".join(parts[:i])
                if not _encloses(package, name):
                    add(package)

        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    add_enclosing(alias.name)
                    add(alias.name)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = here.split(".")
                    if node.level - 1 > len(parts) - 1:
                        raise ValueError(f"{path}:{node.lineno}: relative import beyond the top package")
                    parts = parts[:len(parts) - (node.level - 1)]
                    source = ".".join(parts + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                add_enclosing(source)
                for alias in node.names:
                    sub = f"{source}.{alias.name}"
                    if sub in mods:
                        add(sub)
                        if not _encloses(source, name):
                            add(source)
                    else:
                        add(source)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``: its strongly connected components of two or more
    modules, each sorted (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(sorted(graph[root])))]
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return sorted(found)


def test_fondue_cli_has_no_import_cycle():
    graph = import_graph(ROOT / "fondue_cli")
    assert len(graph) > 100  # the whole package was read
    assert sum(map(len, graph.values())) > 300
    found = cycles(graph)
    assert not found, "import cycles (break each at its root, e.g. the shared part in a module of its own):\n" + \
        "\n".join("  " + " <-> ".join(c) for c in found)


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return tmp_path / "pkg"


def test_a_cycle_through_relative_and_function_local_imports_is_found(tmp_path):
    pkg = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "from . import b\n",
        "pkg/b.py": "from .sub.c import thing\n",
        "pkg/sub/__init__.py": "",
        "pkg/sub/c.py": "def f():\n    from ..a import g\n    return g\n",
        "pkg/d.py": "import pkg.a\n",  # imports into the cycle, is not in it
    })
    graph = import_graph(pkg)
    assert graph["pkg.a"] == {"pkg.b"}
    assert graph["pkg.b"] == {"pkg.sub", "pkg.sub.c"}  # pkg.sub's __init__ runs first
    assert graph["pkg.sub.c"] == {"pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]


def test_importing_a_package_is_importing_its_init(tmp_path):
    pkg = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/x.py": "from pkg.sub.y import Y\n",
        "pkg/sub/__init__.py": "from pkg.x import X\n",
        "pkg/sub/y.py": "Y = 1\n",
    })
    assert cycles(import_graph(pkg)) == [["pkg.sub", "pkg.x"]]


def test_a_package_that_imports_its_own_submodules_is_no_cycle(tmp_path):
    pkg = _package(tmp_path, {
        "pkg/__init__.py": "from . import a\nfrom .b import B\n",
        "pkg/a.py": "from pkg.b import B\nfrom . import c\n",
        "pkg/b.py": "B = 1\n",
        "pkg/c.py": "import pkg.b\n",
    })
    graph = import_graph(pkg)
    assert graph["pkg"] == {"pkg.a", "pkg.b"}
    assert graph["pkg.a"] == {"pkg.b", "pkg.c"}
    assert cycles(graph) == []
    # ... but a submodule that takes a name from its package's __init__ is one
    (pkg / "b.py").write_text("from . import C\n", encoding="utf-8")
    assert import_graph(pkg)["pkg.b"] == {"pkg"}
    assert cycles(import_graph(pkg)) == [["pkg", "pkg.a", "pkg.b", "pkg.c"]]


@pytest.mark.parametrize("n", [2, 3, 50])
def test_long_and_short_cycles_are_found_whole(n):
    ring = {f"m{i}": {f"m{(i + 1) % n}"} for i in range(n)}
    ring["tail"] = {"m0"}
    assert cycles(ring) == [sorted(f"m{i}" for i in range(n))]
    del ring["m0"]
    ring["tail"] = set()
    ring = {k: {t for t in v if t in ring} for k, v in ring.items()}
    assert cycles(ring) == []
