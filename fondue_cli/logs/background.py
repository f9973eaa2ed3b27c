"""The log writer in its own process, so that logging costs the control loop almost nothing.

:class:`BackgroundLogWriter` has the methods of :class:`~fondue_cli.logs.writer.RunLogWriter`;
each call is put on an in-memory queue (O(1), no pickling in the caller's thread; a camera
frame is copied first, :func:`fondue_cli.logs.frames.owned`) and a feeder thread sends it,
pickled, through a pipe to a writer process
(``python -m fondue_cli.logs.background``) that runs a real ``RunLogWriter``. Encoding and zstd
compression thus happen on another core and never hold the control loop's GIL. Large arrays
(a camera's images) go through the pipe out of band (pickle protocol 5: the pickle holds
only their shape and type, their bytes are written after it as they are), so that sending an
image holds the GIL for microseconds, not for a copy of its bytes; small ones (the samples)
stay in the pickle, one write per call.

* The writer process ignores SIGINT (Ctrl-C stops the run, which then closes the log).
* If the run's process dies without closing the log (SIGKILL, a crash), the writer
  process sees its pipe close, writes everything it received, ends the log with
  ``ended: aborted`` and leaves it under the partial name: a valid MCAP that says the run
  did not finish. Killing both processes (a power cut, ``kill -9`` of the process group)
  leaves a truncated log that loses at most the last second.
* :meth:`BackgroundLogWriter.close` waits for the writer to drain and returns the path;
  an error in the writer process is raised there as a :class:`FondueError`.
"""

from __future__ import annotations

import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from fondue_cli.errors import FondueError
from fondue_cli.geometry.pinhole import Frame, Intrinsics, Labels
from fondue_cli.logs.frames import owned, same_intrinsics
from fondue_cli.logs.meta import command_line

_STOP = None
#: Arrays of at least this many bytes (a camera's images) go through the pipe out of band;
#: smaller ones (a chunk of samples: 100 × 7 float64 = 5.6 KB) inside the pickle, one write.
OUT_OF_BAND_BYTES = 1 << 16
_READY = b"R"


class BackgroundLogWriter:
    """A :class:`RunLogWriter` in a child process; same constructor arguments and methods."""

    def __init__(self, path: str | os.PathLike, task, plan=None, **kwargs):
        from fondue_cli.logs.writer import partial_path  # lazy: the writer (foxglove, ~60 ms) runs in the child

        kwargs.setdefault("command_line", command_line())
        self.path = Path(path)
        self.partial = partial_path(self.path)
        # A program of its own (not multiprocessing): no re-import of the caller's __main__.
        self._proc = subprocess.Popen([sys.executable, "-m", "fondue_cli.logs.background"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        assert self._proc.stdin is not None and self._proc.stdout is not None  # both piped
        _widen(self._proc.stdin)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: str | None = None
        # the cameras' intrinsics (those of each one's first frame), checked here: a mistake
        # raises in the caller, not in the writer process, where it would end the log
        self._intrinsics: dict[str, Intrinsics] = {}
        #: samples whose write_samples call is wholly in the pipe: the writer process receives
        #: them even if this process dies now (a pipe's buffer outlives its writer)
        self.sent_samples = 0
        # Open synchronously: the log exists (with the run's inputs) before the run moves, and
        # a bad path fails here. Takes the writer's start-up time (~0.5 s), before any motion.
        try:
            _send(self._proc.stdin, ("open", (str(path), task, plan), kwargs))
        except OSError:
            pass
        first = self._proc.stdout.read(1)
        if first != _READY:
            self._proc.stdin.close()
            out = first + self._proc.stdout.read()
            self._proc.wait()
            why = pickle.loads(out)[1] if out else f"it exited with {self._proc.returncode}"
            raise FondueError(f"the log {self.path} could not be opened: {why}", exit_code=1)
        self._feeder = threading.Thread(target=self._feed, name="fondue-log-feeder", daemon=True)
        self._feeder.start()
        self._closed = False

    @property
    def pid(self) -> int:
        """The writer process's id."""
        return self._proc.pid

    def _feed(self) -> None:
        while True:
            item = self._queue.get()
            assert self._proc.stdin is not None
            if item is _STOP:
                try:
                    self._proc.stdin.close()
                except OSError:
                    pass
                return
            try:
                _send(self._proc.stdin, item)
            except (OSError, ValueError, pickle.PicklingError) as err:  # the writer died
                self._error = self._error or f"the log writer process stopped: {err}"
            else:
                if item[0] == "write_samples":
                    self.sent_samples += len(item[1][0].t)

    def _call(self, name: str, *args, **kwargs) -> None:
        if self._closed:
            raise RuntimeError("the log is closed")
        self._queue.put((name, args, kwargs))

    # The RunLogWriter API, forwarded.
    def write_samples(self, chunk) -> None:
        self._call("write_samples", chunk)

    def write_plan(self, plan, t: float, step: str | None = None) -> None:
        self._call("write_plan", plan, t, step)

    def write_targets(self, t, targets) -> None:
        self._call("write_targets", t, targets)

    def write_temperatures(self, sensor: str, t, celsius, variance=None) -> None:
        self._call("write_temperatures", sensor, t, celsius, variance)

    def write_frame(self, frame: Frame, *, copy: bool = True) -> None:
        """A camera's frame: checked here (and copied unless ``copy`` is False: the caller
        hands its arrays over), encoded in the writer process."""
        f = owned(frame, copy)
        same_intrinsics(self._intrinsics, f.camera, f.intrinsics)
        self._call("write_frame", f, copy=False)  # the writer process's arrays are its own

    def set_labels(self, labels: Labels) -> None:
        self._call("set_labels", Labels(list(labels.names)))

    def write_located(self, t: float, name: str, points, position, orientation) -> None:
        self._call("write_located", t, name, np.array(points, dtype=np.float32), np.array(position, float),
                   np.array(orientation, float))

    def event(self, t: float, kind: str, message: str = "", *, level: str = "info", step: str | None = None) -> None:
        self._call("event", t, kind, message, level=level, step=step)

    def step_started(self, t: float, name: str) -> None:
        self._call("step_started", t, name)

    def step_finished(self, t: float, name: str, ok: bool = True, reason: str | None = None) -> None:
        self._call("step_finished", t, name, ok, reason)

    def flush(self) -> None:
        self._call("flush")

    def close(self, report: dict | None = None, *, ended: str = "closed", rename: bool = True,
              timeout: float = 600.0) -> Path:
        """Send the close, wait for the writer to drain and finish; -> the log's path."""
        if self._closed:
            return self.path
        self._queue.put(("close", (), {"report": report, "ended": ended, "rename": rename}))
        self._closed = True
        self._queue.put(_STOP)
        self._feeder.join(timeout)
        result = None
        assert self._proc.stdout is not None
        try:
            out = self._proc.stdout.read()
            self._proc.wait(timeout)
            result = pickle.loads(out) if out else None
        except subprocess.TimeoutExpired:  # pragma: no cover - a writer stuck for 10 minutes
            self._proc.kill()
            self._proc.wait()
        except (pickle.UnpicklingError, EOFError):
            result = None
        if result is None or result[0] != "ok":
            why = result[1] if result else (self._error or f"the log writer exited with {self._proc.returncode}")
            raise FondueError(f"the log {self.path} could not be written: {why}", exit_code=1)
        return Path(result[1])

    def __enter__(self) -> BackgroundLogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._closed:
            if exc is not None:
                self.event(0.0, "error", f"{type(exc).__name__}: {exc}", level="error")
            self.close()


#: The pipe's capacity asked for (Linux: F_SETPIPE_SZ, at most /proc/sys/fs/pipe-max-size,
#: 1 MiB by default): a camera frame (~0.7 MB at 320×240) passes in one write instead of
#: eleven of the default 64 KiB, each a handover of the GIL between the feeder thread and the
#: control loop's.
PIPE_BYTES = 1 << 20


def _widen(stream) -> None:
    """Ask for a pipe of :data:`PIPE_BYTES` (where the system allows it; else as it is)."""
    import fcntl

    try:
        fcntl.fcntl(stream.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
    except OSError:
        pass  # a smaller limit, or not Linux: more writes per frame, nothing else


def _send(stream, item) -> None:
    """One call: ``<Q pickle length> <I buffers> <Q length>*buffers``, the pickle, the buffers."""
    buffers: list[pickle.PickleBuffer] = []

    def out_of_band(b: pickle.PickleBuffer) -> bool:  # False: out of band (a camera's images)
        if b.raw().nbytes < OUT_OF_BAND_BYTES:
            return True
        buffers.append(b)
        return False

    data = pickle.dumps(item, protocol=5, buffer_callback=out_of_band)
    views = [b.raw() for b in buffers]
    head = struct.pack(f"<QI{len(views)}Q", len(data), len(views), *(v.nbytes for v in views))
    _write_all(stream, head + data)
    for v in views:
        _write_all(stream, v)


def _write_all(stream, data) -> None:
    view = memoryview(data).cast("B")
    while view.nbytes:
        n = stream.write(view)
        view = view[n:]


def _recv(stream):
    """The next call, or None at the end of the pipe (a cut-off message counts as the end)."""
    head = stream.read(12)
    if len(head) < 12:
        return None
    n, count = struct.unpack("<QI", head)
    sizes = stream.read(8 * count)
    if len(sizes) < 8 * count:
        return None
    data = stream.read(n)
    if len(data) < n:
        return None
    buffers = []
    for size in struct.unpack(f"<{count}Q", sizes):
        buf = bytearray(size)
        view, got = memoryview(buf), 0
        while got < size:
            k = stream.readinto(view[got:])
            if not k:
                return None
            got += k
        buffers.append(buf)
    return pickle.loads(data, buffers=buffers)


def _serve(inp, out) -> int:
    """The writer process: apply every call to a RunLogWriter until close or the pipe's end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from fondue_cli.logs.writer import RunLogWriter  # lazy: in the writer process only (~60 ms)

    writer: RunLogWriter | None = None
    result = ("error", "no log was opened")
    try:
        while True:
            item = _recv(inp)
            if item is None:  # the run's process is gone without closing the log
                if writer is not None:
                    path = writer.close(ended="aborted: the run's process stopped without closing the log "
                                              "(killed or crashed)", rename=False)
                    result = ("ok", str(path))
                break
            name, args, kw = item
            if name == "open":
                writer = RunLogWriter(*args, **kw)
                out.write(_READY)
                out.flush()
            elif name == "close" and writer is not None:
                result = ("ok", str(writer.close(**kw)))
                break
            else:
                getattr(writer, name)(*args, **kw)
    except Exception as err:  # report to the parent, which raises it at close
        result = ("error", f"{type(err).__name__}: {err}")
        if writer is not None:
            try:
                writer.close(ended=f"aborted: {type(err).__name__}: {err}", rename=False)
            except Exception:
                pass
    try:
        out.write(pickle.dumps(result))
        out.flush()
    except OSError:
        pass
    return 0 if result[0] == "ok" else 1


if __name__ == "__main__":
    sys.exit(_serve(sys.stdin.buffer, sys.stdout.buffer))
