"""Shared helpers of the log tests (no tests here): a synthetic two-arm run, outside readers."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
JS_DIR = ROOT / "tests" / "js"
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}


def rerun_exe() -> str:
    exe = shutil.which("rerun")
    if exe is None:
        pytest.fail("the `rerun` CLI (pip install rerun-sdk) is needed by the log tests")
    return exe


def rerun_check(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_exe(), "mcap", "check", str(path)], capture_output=True, text=True,
                          env=ENV, timeout=120)


def rerun_entities(rrd: Path) -> dict[str, set[str]]:
    """`rerun rrd print -v`: entity path -> the archetype:component columns it has."""
    out = subprocess.run([rerun_exe(), "rrd", "print", "-v", str(rrd)], capture_output=True, text=True,
                         env=ENV, timeout=120)
    assert out.returncode == 0, out.stderr
    found: dict[str, set[str]] = {}
    for m in re.finditer(r" - (/\S*) - data columns: \[([^\]]*)\]", out.stdout):
        cols = {c.split("@", 1)[-1] for c in m.group(2).split()}
        found.setdefault(m.group(1), set()).update(cols)
    return found


def rerun_convert(path: Path, rrd: Path, recover: bool = False) -> subprocess.CompletedProcess:
    cmd = [rerun_exe(), "mcap", "convert", str(path), "-o", str(rrd)] + (["--recover"] if recover else [])
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=120)


def node_read(path: Path) -> dict:
    """Read the log with @mcap/core (tests/js, installed by `npm ci` there)."""
    node = shutil.which("node")
    if node is None or not (JS_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.fail("node and tests/js/node_modules are needed: (cd tests/js && npm ci)")
    out = subprocess.run([node, str(JS_DIR / "read_log.mjs"), str(path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def python_read(path: Path) -> dict[str, list]:
    """Every message, read by the MCAP project's Python reader with CRC validation."""
    from mcap.reader import make_reader

    msgs: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            msgs.setdefault(channel.topic, []).append((schema, channel, message))
    return msgs


_RUN = {}


def two_arm_run():
    """(task, plan, synthetic run) of tasks/two-arms-meet.yaml, computed once per session."""
    if not _RUN:
        from fondue_cli.planning.plan import plan_task
        from fondue_cli.run.synthetic import synthetic_run
        from fondue_cli.task.load import load_task

        task = load_task(ROOT / "tasks" / "two-arms-meet.yaml")
        plan = plan_task(task)
        _RUN["v"] = (task, plan, synthetic_run(plan))
    return _RUN["v"]


def write_run(path: Path, writer_cls=None, every: int = 100, temperatures: bool = True) -> Path:
    """Log the synthetic run in chunks of ``every`` samples, as `fondue run` does."""
    from fondue_cli.logs.writer import RunLogWriter

    task, plan, run = two_arm_run()
    cls = writer_cls or RunLogWriter
    w = cls(path, task, plan, info={"backend": "synthetic"}, start_ns=1_765_000_000_000_000_000)
    w.step_started(0.0, "track")
    for i in range(0, len(run), every):
        w.write_samples(run.chunk(i, min(i + every, len(run))))
    if temperatures:
        t = np.arange(0.0, 4.0, 0.1)
        w.write_temperatures("pot", t, 60.0 + 2.0 * t)
    w.event(2.0, "note", "half way", level="warning")
    w.step_finished(4.0, "track", True)
    return w.close()
