"""Opening the Rerun viewer for ``fondue log view``: only where it can open, only on the loopback.

Before anything is built, :func:`display_problem` says whether a window can be opened at
all (on Linux, an X11 or Wayland display must be named by ``DISPLAY`` or
``WAYLAND_DISPLAY``): without one, the viewer would wait for a display that never comes
and the recording's flush would time out minutes later. The command then says so at once,
and offers what works without a display (:func:`alternatives`): a recording file
(``--rrd``) and Rerun's web viewer bound to the loopback.

:func:`start_viewer` starts ``rerun`` itself (not through the SDK's ``spawn``, whose viewer
listens on every interface, 0.0.0.0): ``rerun --bind 127.0.0.1 --port PORT``, detached, and
waits until its port accepts connections (its analytics off: no first-run banner,
:func:`fondue_cli.quiet.rerun_environment`) — or until it exits, in which case what it wrote
on stderr is the error. A viewer already listening on the port is reused, as Rerun does.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.quiet import rerun_environment

LOOPBACK = "127.0.0.1"
PORT = 9876  # Rerun's default viewer port
START_TIMEOUT = 10.0  # s for the viewer's port to accept connections


def display_problem(env: Mapping[str, str] | None = None, platform: str | None = None) -> str | None:
    """Why no viewer window can be opened here, or None when one can be tried."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith("linux") and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "there is no display to open the Rerun viewer on (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    return None


def alternatives(log: str) -> str:
    """What works without a display, for a hint."""
    stem = os.path.splitext(os.path.basename(log))[0] or "run"
    return (f"write the recording instead: fondue log view {log} --rrd {stem}.rrd, and open it where "
            f"there is a display (rerun {stem}.rrd) or in a browser: rerun --web-viewer --bind "
            f"{LOOPBACK} {stem}.rrd (then open http://{LOOPBACK}:9090)")


def _listening(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        try:
            s.connect((host, port))
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class Viewer:
    """A running viewer: the gRPC address to send a recording to, and its process id (None
    when it was already running)."""

    url: str
    pid: int | None


def start_viewer(executable: str, log: str, bind: str = LOOPBACK, port: int = PORT,
                 timeout: float = START_TIMEOUT) -> Viewer:
    """Start (or reuse) a Rerun viewer listening on ``bind``:``port``.

    FondueError (exit 1) when the viewer exits before its port opens, or does not open it
    within ``timeout`` seconds; the message has the viewer's last words and the alternatives.
    """
    host = LOOPBACK if bind in ("0.0.0.0", "::", "") else bind
    url = f"rerun+http://{host}:{port}/proxy"
    if _listening(host, port):
        return Viewer(url, None)
    err = tempfile.TemporaryFile()
    try:
        proc = subprocess.Popen([executable, "--bind", bind, "--port", str(port), "--hide-welcome-screen"],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True, env=rerun_environment())
    except OSError as e:
        err.close()
        raise FondueError([Diagnostic(f"cannot start the Rerun viewer ({executable}): {e.strerror or e}",
                                      hint=alternatives(log))], exit_code=1) from None
    deadline = time.monotonic() + timeout
    while True:
        if _listening(host, port):
            err.close()  # the viewer keeps running; its stderr goes nowhere from now on
            return Viewer(url, proc.pid)
        code = proc.poll()
        if code is not None or time.monotonic() > deadline:
            if code is None:
                proc.kill()
                proc.wait()
            err.seek(0)
            words = [ln for ln in err.read().decode("utf-8", "replace").splitlines() if ln.strip()]
            err.close()
            said = f": {words[-1].strip()}" if words else ""
            what = (f"exited with status {code}" if code is not None
                    else f"did not open its port {host}:{port} within {timeout:g} s")
            raise FondueError([Diagnostic(f"the Rerun viewer {what}{said}", hint=alternatives(log))],
                              exit_code=1)
        time.sleep(0.05)
