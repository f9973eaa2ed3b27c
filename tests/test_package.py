"""Package-wide rules: one exception root, one list of controllers, one BLAS thread setting,
no module over 700 lines."""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import fondue_cli
from fondue_cli.exceptions import FondueException

ROOT = Path(__file__).resolve().parents[1]
BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: The longest a module of fondue_cli may be (issue 13): a longer one holds more than one idea.
MAX_MODULE_LINES = 700


def _modules():
    for info in pkgutil.walk_packages(fondue_cli.__path__, "fondue_cli."):
        if info.name != "fondue_cli.__main__":  # runs the CLI when imported
            yield importlib.import_module(info.name)


def test_every_exception_fondue_defines_derives_from_the_root():
    classes = {}
    for module in _modules():
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == module.__name__:
                classes[f"{module.__name__}.{name}"] = obj
    assert len(classes) >= 15  # the exceptions module, errors, probes, the robot fault, ...
    stray = sorted(n for n, c in classes.items()
                   if not issubclass(c, FondueException) and not n.rpartition(".")[2].startswith("_"))
    assert not stray, f"exceptions outside the FondueException hierarchy: {stray}"


def test_user_errors_are_fondue_errors_and_internal_ones_are_not():
    from fondue_cli.backends.franka_fault import RobotFault
    from fondue_cli.errors import FondueError
    from fondue_cli.exceptions import EmulatorError, HandshakeError, PlanFailed, PlanInfeasible
    from fondue_cli.sensors.probe import ProbeError, ProbeTimeout

    for cls in (RobotFault, ProbeError, ProbeTimeout):
        assert issubclass(cls, FondueError)
    for cls in (PlanInfeasible, PlanFailed, HandshakeError, EmulatorError):
        assert issubclass(cls, FondueException) and not issubclass(cls, FondueError)


def test_the_controller_names_are_defined_once():
    from fondue_cli.commands.run import run
    from fondue_cli.commands.sweep import sweep
    from fondue_cli.task.model import CONTROLLERS
    from fondue_cli.tracking.factory import TRACKERS

    assert tuple(TRACKERS) == CONTROLLERS
    for command in (run, sweep):
        option = next(p for p in command.params if p.name == "controller")
        assert tuple(option.type.choices) == CONTROLLERS


def _blas_env(**preset: str) -> dict[str, str]:
    code = ("import os, fondue_cli, numpy\n"
            f"print(' '.join(os.environ.get(v, '-') for v in {BLAS_VARIABLES!r}))")
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARIABLES}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**env, **preset},
                         capture_output=True, text=True, check=True).stdout.split()
    return dict(zip(BLAS_VARIABLES, out, strict=True))


def test_importing_fondue_cli_sets_one_blas_thread_unless_set():
    assert _blas_env() == dict.fromkeys(BLAS_VARIABLES, "1")
    assert _blas_env(OPENBLAS_NUM_THREADS="2")["OPENBLAS_NUM_THREADS"] == "2"


@pytest.mark.parametrize("folder", ["fondue_cli", "benchmarks", "tests"])
def test_the_blas_threads_are_set_in_one_place(folder):
    setting = re.compile(r"(OPENBLAS|OMP|MKL)_NUM_THREADS['\"]\s*[,:\]]")  # setdefault(X, ..) / {X: ..}
    allowed = (Path(__file__).resolve(), ROOT / "fondue_cli" / "__init__.py")
    found = [f"{p.relative_to(ROOT)}:{i}" for p in sorted((ROOT / folder).rglob("*.py")) if p not in allowed
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if setting.search(line)]
    assert found == [], f"set the BLAS threads only in fondue_cli/__init__.py, not in {found}"


def _long_modules(folder: Path, limit: int = MAX_MODULE_LINES) -> list[str]:
    """``"path: N lines"`` of every module under ``folder`` longer than ``limit`` lines."""
    lengths = {p: len(p.read_text(encoding="utf-8").splitlines()) for p in sorted(folder.rglob("*.py"))}
    return [f"{p.relative_to(folder.parent)}: {n} lines" for p, n in lengths.items() if n > limit]


def test_no_module_is_longer_than_700_lines():
    long = _long_modules(ROOT / "fondue_cli")
    assert long == [], (f"split these modules by idea, {MAX_MODULE_LINES} lines at most (issue 13): "
                        + "; ".join(long))


def test_the_length_check_names_a_long_module_and_its_length(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "short.py").write_text("x = 1\n" * MAX_MODULE_LINES, encoding="utf-8")
    (package / "sub" / "long.py").write_text("x = 1\n" * (MAX_MODULE_LINES + 1), encoding="utf-8")
    assert _long_modules(package) == [f"pkg/sub/long.py: {MAX_MODULE_LINES + 1} lines"]
