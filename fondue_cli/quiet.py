"""Silence what C libraries print on their own (PyBullet's build banner, BLAS's xerbla), and
Rerun's analytics banner.

Rerun (0.41) prints a "Welcome to Rerun! This open source library collects anonymous usage
data..." banner on stderr the first time one of its programs starts on a computer, and saves
a config (``~/.config/rerun/analytics.json``) with analytics on. Rerun turns its analytics
off — no banner, no config written (tests/test_conventions.py) — when the variable ``CI`` is
set (and ``FORCE_RERUN_ANALYTICS`` is not): :func:`rerun_environment` is the environment
fondue gives the Rerun viewer it starts, :func:`quiet_rerun` sets the same in fondue's own
process before the SDK is imported. (``RERUN_ANALYTICS`` is no variable Rerun reads.)
A user's own ``rerun analytics enable|disable`` stays theirs: fondue writes no config.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Mapping

#: The variables that keep Rerun's analytics off (and its first-run banner unprinted).
RERUN_QUIET = {"CI": "1"}
#: A variable that turns them on whatever else is set: fondue drops it.
RERUN_FORCE = "FORCE_RERUN_ANALYTICS"


def rerun_environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's) for a Rerun program: analytics off (module docstring);
    a ``CI`` already set is kept."""
    out = dict(os.environ if env is None else env)
    out.pop(RERUN_FORCE, None)
    for k, v in RERUN_QUIET.items():
        out.setdefault(k, v)
    return out


def quiet_rerun() -> None:
    """Rerun's analytics off in this process (call it before ``import rerun``)."""
    os.environ.pop(RERUN_FORCE, None)
    for k, v in RERUN_QUIET.items():
        os.environ.setdefault(k, v)


@contextlib.contextmanager
def quiet_c_output():
    """Silence file descriptors 1 and 2 within the block (Python's own writes are flushed first)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    saved = []
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        yield
        return
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(null, fd)
            except OSError:
                pass
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)
