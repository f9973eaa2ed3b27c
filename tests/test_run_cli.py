"""`fondue run`: the terminal summary, the JSON report (docs/run-report.md), exit codes, the log."""

from __future__ import annotations

import json

import numpy as np

from conftest import TASKS

SPEC_KEYS = {"fondue", "task", "backend", "controller", "model_error", "ok", "stopped", "reason",
             "duration_s", "wall_s", "real_time_factor", "control_step_us", "arms", "log"}


def test_run_prints_the_figures_and_writes_the_report(run_cli, tmp_path):
    report_file, log_file = tmp_path / "run.json", tmp_path / "run.npz"
    r = run_cli("run", str(TASKS / "reach.yaml"), "--backend", "sim", "--controller", "ik",
                "--report", str(report_file), "--log", str(log_file))
    assert r.code == 0, r.err
    assert "position error median" in r.out and "real-time factor" in r.out
    rep = json.loads(report_file.read_text())
    assert SPEC_KEYS <= set(rep)
    assert rep["fondue"] == 1 and rep["task"] == "reach" and rep["backend"] == "sim"
    assert rep["controller"] == "ik" and rep["ok"] is True and rep["stopped"] is False
    assert rep["reason"] is None and rep["duration_s"] == 2.0 and rep["log"] == str(log_file)
    assert set(rep["control_step_us"]) == {"median", "p99", "max"}
    arm = rep["arms"]["right"]
    assert set(arm["position_error_m"]) == {"median", "p95", "max", "final"}
    assert set(arm["orientation_error_rad"]) == {"median", "max", "final"}
    assert arm["position_error_m"]["max"] < 1e-5
    assert 0 < arm["peak_torque_fraction"] < 1 and 0 < arm["peak_joint_velocity_fraction"] < 1
    assert rep["real_time_factor"] == rep["duration_s"] / rep["wall_s"]
    log = np.load(log_file)
    assert log["right/q"].shape[1] == 7 and len(log["right/t"]) == len(log["right/position_error"])
    assert json.loads(str(log["meta"]))["controller"] == "ik"


def test_a_stopped_run_exits_4_with_the_reason(run_cli, tmp_path):
    # a wall in the path no longer stops a run: the whole-arm plan refuses it (exit 3) or goes
    # around it (tests/test_whole_arm.py); a tracking-error bound tighter than 10 % model error
    # allows still does
    text = (TASKS / "reach.yaml").read_text().replace(
        "  controller: osc", "  controller: osc\n  max_position_error: 1.0e-6")
    task = tmp_path / "tight.yaml"
    task.write_text(text)
    report_file = tmp_path / "run.json"
    r = run_cli("run", str(task), "--model-error", "0.1", "--report", str(report_file))
    assert r.code == 4
    assert "run stopped" in r.err and "tracking error" in r.err and "Traceback" not in r.err
    rep = json.loads(report_file.read_text())
    assert rep["ok"] is False and rep["stopped"] is True and "max_position_error" in rep["reason"]
    assert "max_position_error = 0.001 mm" in rep["reason"]  # 1 um, not "0.00 mm"
    if rep["duration_s"] == 0.0:  # stopped while settling at the start: said so, not only "0.000 s tracked"
        assert "stopped before the plan's first sample" in r.out + r.err


def test_bad_options_are_user_errors(run_cli, tmp_path):
    r = run_cli("run", str(TASKS / "reach.yaml"), "--log", str(tmp_path / "x.txt"))
    assert r.code == 2 and ".mcap" in r.err and ".npz" in r.err and "Traceback" not in r.err
    r = run_cli("run", str(tmp_path / "missing.yaml"))
    assert r.code != 0 and "Traceback" not in r.err
    r = run_cli("run", str(TASKS / "reach.yaml"), "--model-error", "2")
    assert r.code == 2


def test_no_pybullet_banner_whatever_imports_it_first():
    """PyBullet prints its build time on stdout at its first import; fondue's output (and
    a JSON report on stdout) must not start with it, whichever module imports it first."""
    import subprocess
    import sys

    for module in ("fondue_cli.recipe.world", "fondue_cli.sweep.rollout", "fondue_cli.sweep.narrow",
                   "fondue_cli.backends.sim", "fondue_cli.backends.fci.bridge"):
        code = f"import {module}; import fondue_cli.recipe.world; import fondue_cli.backends.sim"
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert "pybullet build time" not in res.stdout + res.stderr, module
