"""The quick start works from a wheel installed outside the repository (issue 14).

Once per module: the wheel is built from a copy of the package's sources (``python -m
build --wheel``, so nothing is written into the checkout), installed without its
dependencies into a fresh ``venv --system-site-packages`` (the dependencies already
installed are reused), and its ``fondue`` is run from a folder outside the repository with
no PYTHONPATH: ``fondue examples``, ``fondue validate`` of the recipe with its scene,
``fondue plan`` (the same plan as the checkout's golden file), ``fondue schema``, and
``fondue sensor sim`` / ``sensor read`` building the probe firmware from the installed
sources into a fresh cache directory, writing nothing where the package is installed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fondue_cli.commands.examples import example_files
from fondue_cli.sensors.simprobe import missing_toolchain

ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], cwd: Path, env: dict[str, str], timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _clean_env(**extra: str) -> dict[str, str]:
    """The environment without anything that would put the checkout on sys.path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    return {**env, **extra}


class Installed:
    def __init__(self, base: Path):
        self.base = base
        self.wheel: Path | None = None
        self.venv = base / "venv"
        self.user = base / "user"  # where the user types, outside the repository
        self.cache = base / "xdg-cache"
        self.env = _clean_env(XDG_CACHE_HOME=str(self.cache))

    @property
    def fondue(self) -> str:
        return str(self.venv / "bin" / "fondue")

    @property
    def python(self) -> str:
        return str(self.venv / "bin" / "python")

    def run(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        return _run([self.fondue, *args], self.user, self.env, timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    inst = Installed(tmp_path_factory.mktemp("wheel"))
    src = inst.base / "src"
    shutil.copytree(ROOT / "fondue_cli", src / "fondue_cli",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    dist = inst.base / "dist"
    env = _clean_env()
    built = _run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(src)], inst.base, env, 300)
    assert built.returncode == 0, "building the wheel failed:\n" + (built.stdout + built.stderr)[-3000:]
    (inst.wheel,) = dist.glob("fondue_cli-*.whl")
    made = _run([sys.executable, "-m", "venv", "--system-site-packages", str(inst.venv)], inst.base, env)
    assert made.returncode == 0, made.stderr
    pip = _run([inst.python, "-m", "pip", "install", "--no-deps", "--no-index", "--disable-pip-version-check",
                str(inst.wheel)], inst.base, env, 300)
    assert pip.returncode == 0, pip.stdout + pip.stderr
    inst.user.mkdir()
    return inst


def test_the_wheel_carries_the_examples_the_schemas_and_the_firmware(installed: Installed) -> None:
    assert installed.wheel is not None
    names = set(zipfile.ZipFile(installed.wheel).namelist())
    examples = {f"fondue_cli/examples/{p.relative_to(ROOT / 'tasks')}" for p in (ROOT / "tasks").rglob("*")
                if p.is_file()}
    assert len(examples) >= 15  # 11 tasks and recipes, the scene, 3 schemas
    firmware = {f"fondue_cli/sensors/firmware/{n}" for n in
                ("temp_sensor.ino", "Makefile", "PROTOCOL.md", "README.md", "sim/Makefile", "sim/simprobe.c")}
    assert examples | firmware <= names, sorted((examples | firmware) - names)


def test_the_installed_fondue_is_the_wheel_not_the_checkout(installed: Installed) -> None:
    where = _run([installed.python, "-c", "import fondue_cli; print(fondue_cli.__file__)"],
                 installed.user, installed.env)
    assert where.returncode == 0, where.stderr
    path = Path(where.stdout.strip()).resolve()
    assert path.is_relative_to(installed.venv.resolve()), path
    assert not path.is_relative_to(ROOT.resolve())


def test_the_quick_start_from_the_wheel(installed: Installed) -> None:
    ex = installed.user / "examples"
    copied = installed.run("examples", str(ex))
    assert copied.returncode == 0, copied.stderr
    n = len(example_files())  # the checkout's: the wheel must carry every one
    assert n >= 15 and f"copied {n} of {n} files" in copied.stdout
    assert (ex / "fondue.yaml").is_file() and (ex / "scenes" / "fonduebot.yaml").is_file()
    assert (ex / "schemas" / "task.schema.json").is_file()
    again = installed.run("examples", str(ex))  # the same files again: nothing to do, no error
    assert again.returncode == 0 and f"copied 0 of {n} files" in again.stdout

    # the recipe finds its scene (the first hour's "scenes/fonduebot.yaml does not exist")
    checked = installed.run("validate", "--no-plan", str(ex / "fondue.yaml"))
    assert checked.returncode == 0, checked.stderr
    assert "recipe 'fondue'" in checked.stdout and "scene 'fonduebot'" in checked.stdout

    planned = installed.run("plan", str(ex / "insert-peg.yaml"), "--knots", "-o", "plan.json")
    assert planned.returncode == 0, planned.stderr
    plan = json.loads((installed.user / "plan.json").read_text())
    golden = json.loads((ROOT / "tests" / "golden" / "insert-peg.json").read_text())
    got, want = (np.array(d["arms"]["right"]["position"]) for d in (plan, golden))
    assert got.shape == want.shape and got.shape[0] > 100
    assert np.max(np.abs(got - want)) < 1e-8  # the wheel plans what the checkout plans

    schema = installed.run("schema", "recipe")
    assert schema.returncode == 0
    assert schema.stdout == (ROOT / "tasks" / "schemas" / "recipe.schema.json").read_text()


def test_sensor_sim_builds_the_firmware_from_the_wheel(installed: Installed) -> None:
    missing = missing_toolchain()
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must have the probe toolchain: {missing}")
        pytest.skip(f"probe toolchain missing: {missing}")
    firmware = installed.venv / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / \
        "site-packages" / "fondue_cli" / "sensors" / "firmware"
    before = sorted(p.relative_to(firmware) for p in firmware.rglob("*"))
    assert Path("temp_sensor.ino") in before
    proc = subprocess.Popen([installed.fondue, "sensor", "sim", "--temperature", "73"], cwd=installed.user,
                            env=installed.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()  # the first line: the pty, once built and started
        assert port.startswith("/dev/pts/") or Path(port).exists(), (port, proc.poll())
        read = installed.run("sensor", "read", "--port", port, "--json", timeout=30)
        assert read.returncode == 0, read.stderr
        assert json.loads(read.stdout)["celsius"] == pytest.approx(73.0, abs=0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 0, stderr
    assert "firmware sources are not at" not in stderr and "Traceback" not in stderr
    # built into the fresh cache, nothing written beside the installed sources
    assert list((installed.cache / "fondue" / "temp_sensor").glob("*/temp_sensor.elf"))
    assert sorted(p.relative_to(firmware) for p in firmware.rglob("*")) == before
