"""A run killed with SIGKILL mid-motion: what its log still holds, for outside readers too.

The run is a real process (``python -m fondue_cli.run.synthetic``) feeding a real writer
process at 8x real time; the test kills it with SIGKILL after it reports enough samples.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fondue_cli.logs import channels as ch

from test_log_helpers import ENV, ROOT, python_read, rerun_check, rerun_convert, rerun_entities

PER_SAMPLE = 10  # messages per sample of the two-arm run (test_log_writer.PER_SAMPLE)
KILL_AFTER = 12_000  # samples fed before the kill (12 s of the run, 1.5 s of wall time)


def _start(log: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fondue_cli.run.synthetic", str(log), "--pace", "8",
                             "--repeat", "10", *extra], stdout=subprocess.PIPE, text=True, cwd=ROOT, env=ENV,
                            start_new_session=True)


def _fed_until(proc: subprocess.Popen, n: int, sent: bool = False) -> tuple[int, int | None]:
    """Read the run's progress until it has fed n samples; -> (fed, writer pid), or with
    ``sent`` (sent, writer pid): the samples already wholly in the writer's pipe then."""
    writer = None
    for line in proc.stdout:
        if line.startswith("writer "):
            writer = int(line.split()[1])
        if line.startswith("fed ") and int(line.split()[1]) >= n:
            return int(line.split()[3 if sent else 1]), writer
    pytest.fail(f"the run ended before feeding {n} samples (exit {proc.wait()})")


def _wait_gone(pid: int, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while Path(f"/proc/{pid}").exists() and time.monotonic() < end:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            pass
        time.sleep(0.05)
    assert not Path(f"/proc/{pid}").exists(), f"process {pid} still runs"


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """Run and writer killed together (SIGKILL to the process group): a truncated log."""
    d = tmp_path_factory.mktemp("crash")
    proc = _start(d / "run.mcap", "--background")
    fed, writer = _fed_until(proc, KILL_AFTER)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    if writer:
        _wait_gone(writer)
    return d, fed


def test_killed_log_is_left_under_the_partial_name(killed):
    d, _ = killed
    assert not (d / "run.mcap").exists()
    assert (d / "run.partial.mcap").stat().st_size > 1_000_000


def test_inspect_reports_truncated_with_most_messages(killed, run_cli):
    d, fed = killed
    r = run_cli("log", "inspect", str(d / "run.partial.mcap"))
    assert r.code == 1
    assert "Traceback" not in r.err and "TRUNCATED" in r.out
    assert "is truncated" in r.err and "fondue log repair" in r.err
    from fondue_cli.logs.info import read_info

    info = read_info(d / "run.partial.mcap")
    assert info.truncated and not info.complete
    expected = fed * PER_SAMPLE
    assert info.messages >= 0.9 * expected, (info.messages, expected)
    assert info.recovered["steps"][0] == {"name": "motion0", "ok": True, "t_start_s": 0.0,
                                          "duration_s": pytest.approx(4.0), "reason": None}
    assert info.recovered["arms"]["left"]["samples"] >= 0.9 * fed
    assert info.metadata[ch.META_RUN]["task"] == "two-arms-meet"  # written and flushed at the start


def test_python_reader_cannot_read_the_summary_but_recovers_chunks(killed):
    from mcap.reader import NonSeekingReader, make_reader

    d, fed = killed
    with open(d / "run.partial.mcap", "rb") as f:
        with pytest.raises(Exception):  # noqa: B017 - whichever error: the summary is not there to read
            make_reader(f).get_summary()
    n = 0
    with open(d / "run.partial.mcap", "rb") as f:
        try:
            for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                n += 1
        except Exception:
            pass
    assert n >= 0.9 * fed * PER_SAMPLE


def test_repair_makes_it_valid_for_every_reader(killed, run_cli, tmp_path):
    d, fed = killed
    fixed = tmp_path / "fixed.mcap"
    r = run_cli("log", "repair", str(d / "run.partial.mcap"), "-o", str(fixed))
    assert r.code == 0, r.err
    msgs = python_read(fixed)  # CRCs validated, summary present
    total = sum(len(v) for v in msgs.values())
    assert total >= 0.9 * fed * PER_SAMPLE
    assert rerun_check(fixed).returncode == 0
    r = run_cli("log", "inspect", str(fixed))
    assert r.code == 0 and "complete" in r.out and "truncated" in r.out  # says where it came from


def test_rerun_needs_recover_and_view_rrd_recovers(killed, run_cli, tmp_path):
    d, _ = killed
    src = d / "run.partial.mcap"
    plain = tmp_path / "plain.rrd"
    assert rerun_convert(src, plain).returncode == 0
    assert not any(p.startswith("/arms/") for p in rerun_entities(plain))  # empty without --recover
    out = tmp_path / "view.rrd"
    r = run_cli("log", "view", str(src), "--rrd", str(out))
    assert r.code == 0, r.err
    assert "truncated" in r.out
    e = rerun_entities(out)
    assert "Scalars:scalars" in e["/arms/left/joint_states/effort"]
    assert "LineStrips3D:strips" in e["/fondue/right/planned_path"]
    assert "Transform3D:translation" in e["/tf"]


def test_killing_only_the_run_lets_the_writer_close_the_log(tmp_path, run_cli):
    proc = _start(tmp_path / "run.mcap", "--background")
    sent, writer = _fed_until(proc, 3000, sent=True)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(30)
    _wait_gone(writer)
    part = tmp_path / "run.partial.mcap"
    assert rerun_check(part).returncode == 0
    from fondue_cli.logs.info import read_info

    info = read_info(part)
    assert info.complete and not info.truncated
    assert info.metadata[ch.META_SUMMARY]["ended"].startswith("aborted")
    # everything that reached the pipe is written (what was still queued in the killed process
    # is lost: how much depends on the machine's load, not on the writer)
    assert info.metadata[ch.META_SUMMARY]["samples"] >= sent > 0
    r = run_cli("log", "inspect", str(part))
    assert r.code == 0 and "ended: aborted" in r.out
