"""`fondue log view` without a display says so at once (it blocked 138 s, then "internal error:
Flush timed out"), and the viewer fondue starts listens on the loopback (it was 0.0.0.0:9876).
No real viewer is started: stand-ins for `rerun` show what fondue runs and how it waits."""

from __future__ import annotations

import os
import signal
import socket
import sys

import pytest

from fondue_cli.errors import FondueError
from fondue_cli.logs import viewer

from test_log_helpers import write_run


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("view") / "run.mcap")


def test_no_display_is_said_at_once_with_what_works(log, run_cli, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    started = []
    monkeypatch.setattr(viewer.subprocess, "Popen", lambda *a, **k: started.append(a))
    r = run_cli("log", "view", str(log))
    assert r.code == 1 and "internal error" not in r.err
    assert "no display" in r.err and "DISPLAY" in r.err
    assert "--rrd run.rrd" in r.err and "rerun --web-viewer --bind 127.0.0.1 run.rrd" in r.err
    assert started == []  # nothing was started


@pytest.mark.parametrize("env,platform,ok", [
    ({}, "linux", False), ({"DISPLAY": ":0"}, "linux", True), ({"WAYLAND_DISPLAY": "wayland-0"}, "linux", True),
    ({}, "darwin", True), ({}, "win32", True)])
def test_display_detection(env, platform, ok):
    assert (viewer.display_problem(env, platform) is None) == ok


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fake(tmp_path, body: str):
    exe = tmp_path / "rerun"
    exe.write_text(f"#!{sys.executable}\nimport socket, sys, time\n{body}\n")
    exe.chmod(0o755)
    return str(exe)


def test_a_viewer_that_cannot_start_is_a_clean_error_with_its_words(tmp_path, log):
    exe = _fake(tmp_path, "sys.stderr.write('Error: failed to open a window: no compositor\\n'); sys.exit(3)")
    with pytest.raises(FondueError) as err:
        viewer.start_viewer(exe, str(log), port=_free_port())
    text = str(err.value)  # its exit is seen: not "did not open its port within 10 s"
    assert "exited with status 3: Error: failed to open a window: no compositor" in text
    assert "--rrd" in text and err.value.exit_code == 1


def test_the_viewer_fondue_starts_binds_the_loopback(tmp_path, log):
    args = tmp_path / "args.txt"
    exe = _fake(tmp_path, f"""open({str(args)!r}, "w").write(" ".join(sys.argv[1:]))
bind, port = sys.argv[sys.argv.index("--bind") + 1], int(sys.argv[sys.argv.index("--port") + 1])
s = socket.socket(); s.bind((bind, port)); s.listen(); time.sleep(30)""")
    port = _free_port()
    v = viewer.start_viewer(exe, str(log), port=port)
    try:
        assert v.url == f"rerun+http://127.0.0.1:{port}/proxy" and v.pid is not None
        assert args.read_text().startswith(f"--bind 127.0.0.1 --port {port}")
        again = viewer.start_viewer(exe, str(log), port=port)  # one already listens: reused
        assert again.pid is None and again.url == v.url
    finally:
        os.kill(v.pid, signal.SIGTERM)
