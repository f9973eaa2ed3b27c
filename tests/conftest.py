"""Shared test helpers: run the CLI in-process and capture what a user would see; and how the
suite is spread over pytest-xdist's two workers (pyproject's ``addopts = "-n 2 --dist
loadfile"``): the slowest files first, so that the longest file does not start last."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest

import fondue_cli  # noqa: F401  before any test imports numpy: one BLAS thread (fondue_cli/__init__.py)

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "tasks"


@dataclass
class CliResult:
    code: int
    out: str
    err: str


def need_pylibfranka() -> None:
    """Skip the calling test without pylibfranka (the `franka` extra); fail instead in CI,
    which must install it."""
    try:
        import pylibfranka  # noqa: F401
    except ImportError as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must install the franka extra (pylibfranka): {err}")
        pytest.skip("pylibfranka is not installed (pip install -e '.[franka]')")


@pytest.fixture
def pylibfranka():
    """:func:`need_pylibfranka` as a fixture (``pytest.mark.usefixtures("pylibfranka")``)."""
    need_pylibfranka()


@pytest.fixture
def run_cli(capsys):
    """Run `fondue ARGS...` through the real entry point; returns exit code, stdout, stderr."""
    from fondue_cli.cli import main

    def run(*args: str) -> CliResult:
        capsys.readouterr()
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


#: The files that take longest (``python -m pytest -q -n 0 --durations=0``, their tests'
#: setup + call summed; the README's Development section has the numbers), slowest first.
#: ``--dist loadfile`` hands whole files to the two workers in collection order; with these
#: first (longest processing time first), the rest fills in around them and the workers
#: finish close together, instead of one worker starting the recipe's ~150 s file last.
SLOWEST_FILES = ("test_recipe_run.py", "test_franka_backend.py", "test_sim_tasks.py",
                 "test_fuzz.py", "test_probe_firmware.py", "test_log_crash.py",
                 "test_log_damage.py", "test_franka_faults.py", "test_whole_arm.py")


def pytest_addoption(parser: pytest.Parser, pluginmanager: pytest.PytestPluginManager) -> None:
    """Without pytest-xdist (``-p no:xdist``, or not installed) pyproject's ``--numprocesses=2
    --dist=loadfile --no-loadscope-reorder`` are accepted and the suite runs in this one
    process (pytest reserves ``-n`` for plugins: the addopts use the long names)."""
    if pluginmanager.has_plugin("xdist"):
        return
    group = parser.getgroup("xdist", "without pytest-xdist: the suite runs in one process")
    group.addoption("--numprocesses", dest="numprocesses", default=None,
                    help="ignored without pytest-xdist (serial run)")
    group.addoption("--dist", dest="dist", default="no",
                    help="ignored without pytest-xdist (serial run)")
    group.addoption("--no-loadscope-reorder", dest="loadscopereorder", action="store_false",
                    help="ignored without pytest-xdist (serial run)")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The :data:`SLOWEST_FILES` first, in that order; every other test keeps its place."""
    rank = {name: i for i, name in enumerate(SLOWEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable
