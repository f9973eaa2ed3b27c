"""Shared test helpers: run the CLI in-process and capture what a user would see."""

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
