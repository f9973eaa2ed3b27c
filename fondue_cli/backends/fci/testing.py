"""Run ``fondue fci-sim`` as a child process for a while (tests, benchmarks, scripts).

::

    with Emulator(["--arms", "2"]) as emu:        # two arms at free loopback addresses
        run_on_robots(task, {"left": emu.addresses[0], "right": emu.addresses[1]})
    print(emu.log)                                 # what the emulator said (its stderr)

The emulator is a separate process because pylibfranka keeps the GIL while it waits for the
robot. :class:`Emulator` waits for its ``ready`` line, and on exit stops it (SIGTERM, then
SIGKILL) by its own process id and waits for it.
"""

from __future__ import annotations

import itertools
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import IO

from fondue_cli.exceptions import EmulatorError

_blocks = itertools.count()


def free_loopback(n: int) -> list[str]:
    """``n`` loopback addresses ``127.A.B.1`` … ``127.A.B.n`` whose port 1337 is free, in a block
    chosen from this process's id, so that test runs on one machine do not meet each other's
    emulators (libfranka always uses port 1337: an address is a robot)."""
    pid = os.getpid()
    for k in _blocks:
        if k > 4096:
            break
        x = (pid * 131 + k * 7919) % (250 * 250)
        addrs = [f"127.{1 + x // 250}.{x % 250}.{i + 1}" for i in range(n)]
        if all(_free(a) for a in addrs):
            return addrs
    raise RuntimeError("no free loopback address for an emulator")


def _free(address: str) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind((address, 1337))
        return True
    except OSError:
        return False
    finally:
        s.close()


class Emulator:
    """``fondue fci-sim ARGS`` in a child process (see the module docstring).

    ``addresses``: the arms' addresses (passed as ``--address``); default: a free block of
    :func:`free_loopback` for the number of arms the arguments give (one without ``--arms``),
    or 127.0.0.1, 127.0.0.2, ... with ``standard=True`` (``fondue fci-sim``'s own default).
    """

    def __init__(self, args: Sequence[str] = (), addresses: list[str] | None = None,
                 arms: int | None = None, startup_timeout: float = 60.0, standard: bool = False) -> None:
        self.args = list(args)
        n = arms or (len(addresses) if addresses else None)
        if n is None:
            n = int(self.args[self.args.index("--arms") + 1]) if "--arms" in self.args else 1
        if addresses:
            self.addresses = list(addresses)
        elif standard:
            self.addresses = [f"127.0.0.{i + 1}" for i in range(n)]
        else:
            self.addresses = free_loopback(n)
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen | None = None
        self._err: IO[str] | None = None
        self.log = ""

    def __enter__(self) -> Emulator:
        cmd = [sys.executable, "-m", "fondue_cli", "fci-sim", *self.args]
        for a in self.addresses:
            cmd += ["--address", a]
        self._err = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._err, stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + self.startup_timeout
        buf = b""
        assert self.proc.stdout is not None  # a pipe
        fd = self.proc.stdout.fileno()
        while b"fci-sim: ready" not in buf:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                self.__exit__(None, None, None)
                raise EmulatorError(f"fci-sim did not start: {self.log.strip()[-2000:]}")
            r, _, _ = select.select([fd], [], [], min(left, 0.2))
            if r:
                chunk = os.read(fd, 4096)
                if not chunk:
                    continue
                buf += chunk
        return self

    def __exit__(self, *exc) -> None:
        p = self.proc
        if p is not None:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            if p.stdout is not None:
                p.stdout.close()
            self.proc = None
        if self._err is not None:
            self._err.seek(0)
            self.log = self._err.read()
            self._err.close()
            self._err = None
