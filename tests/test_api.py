"""The Python API (fondue_cli/api.py, docs/api.md): the page's examples run as written, the
package exposes the API lazily, and the joint trajectory record is the plan file's joints."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fondue_cli

ROOT = Path(__file__).resolve().parents[1]
API_DOC = ROOT / "docs" / "api.md"


def python_blocks(page: Path) -> list[str]:
    """The ```python blocks of a Markdown page, in order."""
    return re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.S | re.M)


def test_every_example_of_docs_api_md_runs(capsys):
    """The blocks run in one namespace from the repository's root (their paths are tasks/...)."""
    blocks = python_blocks(API_DOC)
    assert len(blocks) >= 6
    here = os.getcwd()
    os.chdir(ROOT)
    namespace: dict = {"__name__": "docs_api"}
    try:
        for i, code in enumerate(blocks):
            exec(compile(code, f"docs/api.md block {i + 1}", "exec"), namespace)
    finally:
        os.chdir(here)
    out = capsys.readouterr().out
    assert "2001 samples, goal [0.55 0.2  0.25] m" in out
    assert "reach: ik on sim" in out
    assert "duration" in out  # the bad task's first diagnostic
    assert "conflict" in out  # the infeasible one names its conflict
    assert namespace["facts"].size_bytes > 10_000  # the log the run wrote, read back
    assert not Path(namespace["out"]).exists() and not list(ROOT.glob("*.mcap"))  # cleaned up


def test_importing_fondue_cli_is_cheap_and_lists_the_api():
    code = ("import sys, fondue_cli\n"
            "print('numpy' in sys.modules, 'fondue_cli.api' in sys.modules)\n"
            "print(' '.join(sorted(set(fondue_cli.__all__) - set(dir(fondue_cli)))))\n"
            "print(fondue_cli.plan_task.__module__, 'numpy' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout.splitlines()
    assert out[0] == "False False"  # the command's start pays for no numpy
    assert out[1] == ""  # dir() lists every name of the API
    assert out[2] == "fondue_cli.api True"


def test_the_api_names_resolve_and_do_not_shadow_subpackages():
    import fondue_cli.run.loop  # the subpackage `run` is imported: fondue_cli.run is it, not the API
    from fondue_cli import api

    assert set(fondue_cli.__all__) == set(api.__all__) | {"__version__"}  # one list, re-exported whole
    for name in fondue_cli.__all__:
        assert getattr(fondue_cli, name) is not None
    assert fondue_cli.run_task.__module__ == "fondue_cli.api"
    with pytest.raises(AttributeError):
        fondue_cli.no_such_name  # noqa: B018
    assert (ROOT / "fondue_cli" / "py.typed").exists()


@pytest.fixture(scope="module")
def two_arm_plan():
    return fondue_cli.plan_task(ROOT / "tasks" / "two-arms-meet.yaml")


def test_the_joint_trajectory_is_the_plan_files_joints(two_arm_plan):
    plan = two_arm_plan
    d = plan.to_dict()
    assert len(plan.arms) == 2
    for arm in plan.arms:
        rec = plan.joint_trajectory(arm)
        joints = d["arms"][arm]["joints"]
        assert rec["joint_names"] == [f"{arm}_{n}" for n in joints["names"]]
        assert rec["header"]["frame_id"] == f"{arm}/panda_link0"  # the logs' base frame of the arm
        q = np.array([p["positions"] for p in rec["points"]])
        dq = np.array([p["velocities"] for p in rec["points"]])
        assert q.shape == (len(d["arms"][arm]["t"]), 7)
        assert np.array_equal(q, np.array(joints["q"]))
        assert np.array_equal(dq, np.array(joints["dq"]))
        t = np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in rec["points"]])
        assert np.abs(t - np.array(d["arms"][arm]["t"])).max() < 1e-9
        assert all(0 <= p["time_from_start"]["nanosec"] < 10**9 for p in rec["points"])
        assert rec["points"][1]["time_from_start"] == {"sec": 0, "nanosec": 1_000_000}  # dt = 1 ms exactly
        assert all(p["accelerations"] == [] and p["effort"] == [] for p in rec["points"][:5])
        # at the knots: the knots' joints, every knot_dt
        k = plan.joint_trajectory(arm, knots=True, prefix="")
        assert k["joint_names"][6] == "panda_joint7"
        dk = plan.to_dict(knots=True)["arms"][arm]["joints"]
        assert np.array_equal(np.array([p["positions"] for p in k["points"]]), np.array(dk["q"]))
        step = plan.task.knot_dt
        assert k["points"][3]["time_from_start"] == {"sec": 0, "nanosec": round(3 * step * 1e9)}


def test_the_api_refuses_with_the_commands_exit_codes(two_arm_plan, tmp_path):
    with pytest.raises(fondue_cli.FondueError) as e:
        two_arm_plan.joint_trajectory("nobody")
    assert e.value.exit_code == 2 and "left" in str(e.value) and "right" in str(e.value)
    with pytest.raises(fondue_cli.FondueError) as e:
        fondue_cli.load_task(ROOT / "tests" / "malformed" / "unknown-arm.yaml")
    assert e.value.exit_code == 2 and e.value.diagnostics[0].mark is not None
    with pytest.raises(fondue_cli.FondueError) as e:
        fondue_cli.plan_task(ROOT / "tests" / "malformed" / "contradiction.yaml")
    assert e.value.exit_code == 3
    assert [d.mark.line for d in e.value.diagnostics if d.mark] == [7, 11]
    with pytest.raises(TypeError):
        fondue_cli.load_task(42)  # type: ignore[arg-type]
    with pytest.raises(fondue_cli.FondueError):
        fondue_cli.run_task(two_arm_plan, backend="nowhere")
    with pytest.raises(fondue_cli.FondueError):
        fondue_cli.run_task(two_arm_plan, log=tmp_path / "run.txt")


def test_a_plan_is_written_as_the_command_writes_it(two_arm_plan, tmp_path):
    import json

    from fondue_cli.cli import main

    p = two_arm_plan.write(tmp_path / "api.json")
    with pytest.raises(SystemExit) as e:
        main(["plan", str(ROOT / "tasks" / "two-arms-meet.yaml"), "-o", str(tmp_path / "cli.json")])
    assert e.value.code == 0
    a, b = json.loads(p.read_text()), json.loads((tmp_path / "cli.json").read_text())
    for key in ("solver", "collision"):
        a.pop(key), b.pop(key)  # wall times and the like
    assert a == b


@pytest.mark.usefixtures("pylibfranka")
def test_run_task_on_the_franka_backend_through_the_emulator(tmp_path):
    """backend='franka' is `fondue run --backend franka`: the real pylibfranka client against
    `fondue fci-sim`; the log it writes reads back."""
    from fondue_cli.backends.fci.testing import Emulator

    path = ROOT / "tasks" / "reach.yaml"
    task = fondue_cli.load_task(path)
    with pytest.raises(fondue_cli.FondueError) as e:  # a Plan is tracked in the simulator only
        fondue_cli.run_task(fondue_cli.plan_task(task), backend="franka", robots={"right": "127.0.0.1"})
    assert e.value.exit_code == 2
    with Emulator(["--task", str(path), "--quiet"], arms=1) as emu:
        result = fondue_cli.run_task(task, backend="franka", robots={"right": emu.addresses[0]},
                                     log=tmp_path / "franka.mcap")
    assert result.ok and result.exit_code == 0, result.reason
    assert result.report["backend"] == "franka" and result.report["realtime"]["missed_cycles"]["right"] == 0
    assert result.report["arms"]["right"]["position_error_m"]["final"] < 1e-6
    log = fondue_cli.read_log(tmp_path / "franka.mcap")
    assert not log.truncated and log.arms["right"].q.shape[1] == 7
    assert fondue_cli.inspect_log(tmp_path / "franka.mcap").intact
