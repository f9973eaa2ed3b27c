"""The run's :class:`~fondue_cli.logs.record.Sink`, writing the MCAP log as the run goes.

The loop calls ``write(record, start, stop)`` every :attr:`McapSink.every` samples (100 =
0.1 s at 1 kHz), ``event`` per event and ``close`` once; this adapter turns the rows into a
:class:`~fondue_cli.logs.samples.SampleChunk` (rotation matrices → quaternions, the
approach's empty task-space rows → NaN, the controller's seconds → µs) and hands it to a
:class:`~fondue_cli.logs.background.BackgroundLogWriter` (another process: the loop's cost
is the slicing and one queue put per chunk). Phase events become the log's steps
(approach, settle, track), a stop or collision fails the step it happens in.

Wiring in ``fondue run --log run.mcap`` (see the report of issue 5)::

    sink = McapSink(log_file, task, info={"backend": "sim"})
    result = run_task(task, sim, controller, sink=sink, ...)   # run_task calls sink.begin(plan)
    report = build_report(result, log_file)
    sink.finish(report)                                        # adds the run report, renames

(:func:`fondue_cli.run.session.run_file` does exactly this for `fondue run`.)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs.record import APPROACH, TRACK
from fondue_cli.logs.samples import ArmSamples, SampleChunk

if TYPE_CHECKING:
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.writer import RunLogWriter


class McapSink:
    """Streams a run into an MCAP log; implements the run loop's Sink protocol.

    ``task``: the task being run (its plan's task is used once :meth:`begin` gives the plan).
    ``info``: more ``fondue.run`` metadata (backend, ...). ``keep_open``: True (default)
    leaves the log open after the loop's ``close`` so that :meth:`finish` can add the run
    report; False closes it there. ``background``: False writes in this process (tests).
    """

    def __init__(self, path: str | os.PathLike, task, *, info: dict | None = None, every: int = 100,
                 keep_open: bool = True, background: bool = True, **writer_kwargs):
        self.path = Path(path)
        self.task = task
        self.info = dict(info or {})
        self.every = int(every)
        self.keep_open = keep_open
        self.background = background
        self.writer_kwargs = writer_kwargs
        self._writer: RunLogWriter | BackgroundLogWriter | None = None
        self._plan = None
        self._step: str | None = None
        self._closed_path: Path | None = None
        self._before_open: list[tuple[str, tuple, dict]] = []  # camera calls before the log opened

    # ------------------------------------------------------------------ the Sink protocol

    def begin(self, plan) -> None:
        """Open the log with the plan (planned paths, plan summary); optional, once."""
        self._plan = plan
        if self._writer is None:
            self._open({})

    def write(self, record, start: int, stop: int) -> None:
        w = self._open(record.meta)
        stop = min(stop, *(a.n for a in record.arms.values()))
        if stop <= start:
            return
        arms = {}
        t = None
        for name, rec in record.arms.items():
            sl = slice(start, stop)
            phase = rec.phase[sl]
            t = rec.t[sl].copy()
            p = rec.p[sl].copy()
            ori = _quaternions(rec.R[sl])
            p_ref = rec.p_ref[sl].copy()
            ori_ref = _quaternions(rec.R_ref[sl])
            pe = rec.position_error[sl].copy()
            oe = rec.orientation_error[sl].copy()
            # Rows the loop leaves without task-space values (the joint-space approach, the hold
            # after a stop): no target and no error; the measured pose comes from FK in the writer.
            p[~np.isfinite(ori[:, 0])] = np.nan
            no_target = ~np.isfinite(ori_ref[:, 0]) | (phase == APPROACH)
            if no_target.any():
                p_ref[no_target] = np.nan
                ori_ref[no_target] = np.nan
                pe[no_target] = np.nan
                oe[no_target] = np.nan
            arms[name] = ArmSamples(rec.q[sl].copy(), rec.dq[sl].copy(), rec.tau[sl].copy(), p, ori, p_ref,
                                    ori_ref, pe, oe, rec.step_time[sl] * 1e6, phase == TRACK)
        assert t is not None  # a record has arms
        w.write_samples(SampleChunk(t, arms))

    def event(self, record, event) -> None:
        w = self._open(record.meta)
        kind, msg, t = event.kind, event.message, float(event.t)
        if kind == "phase":
            name = msg.split(" ", 1)[0]
            if self._step is not None:
                w.step_finished(t, self._step, True)
                self._step = None
            if name != "done":
                self._step = name
                w.step_started(t, name)
        elif kind in ("stop", "collision"):
            if self._step is not None:
                w.step_finished(t, self._step, False, msg)
                self._step = None
            w.event(t, kind, msg, level="error", step=event.arm)
        else:
            w.event(t, kind, msg, step=event.arm)

    # The cameras: what comes before the log is open (before begin() gives the plan, e.g. the
    # labels set when the cameras are attached) waits here and goes to the writer when it opens,
    # so that the log still gets the planned paths.

    def write_frame(self, frame, *, copy: bool = True) -> None:
        """A camera's frame (:class:`fondue_cli.geometry.pinhole.Frame`): ``write_frame`` of
        the writer (checked, and copied unless ``copy`` is False, on this thread; encoded in
        the writer's process)."""
        if self._writer is None:
            from fondue_cli.logs.frames import owned  # numpy only

            self._before_open.append(("write_frame", (owned(frame, copy),), {"copy": False}))
        else:
            self._writer.write_frame(frame, copy=copy)

    def set_labels(self, labels) -> None:
        """The segmentation's names (:class:`fondue_cli.geometry.pinhole.Labels`), before the
        first frame that uses them."""
        from fondue_cli.geometry.pinhole import Labels

        labels = Labels(list(labels.names))  # the table as it is now
        if self._writer is None:
            self._before_open.append(("set_labels", (labels,), {}))
        else:
            self._writer.set_labels(labels)

    def close(self, record) -> None:
        if self._writer is None:
            self._open(record.meta)
        if not self.keep_open:
            self.finish()

    # ------------------------------------------------------------------ the end

    def finish(self, report: dict | None = None) -> Path:
        """Close the log, with the run report if given; -> its final path."""
        if self._closed_path is not None:
            return self._closed_path
        if self._writer is None:
            raise RuntimeError("the run wrote nothing to the log")
        self._closed_path = self._writer.close(report)
        return self._closed_path

    def _open(self, meta: dict):
        if self._writer is not None:
            return self._writer
        info = dict(self.info)
        for key in ("backend", "controller", "model_error", "mode"):
            if key in meta:
                info.setdefault(key, meta[key])
        task = self._plan.task if self._plan is not None else self.task
        Writer: type[BackgroundLogWriter] | type[RunLogWriter]
        # lazy: the writer (foxglove, mcap), ~60 ms, for a run with --log only
        if self.background:
            from fondue_cli.logs.background import BackgroundLogWriter as Writer
        else:
            from fondue_cli.logs.writer import RunLogWriter as Writer
        self._writer = Writer(self.path, task, self._plan, info=info, **self.writer_kwargs)
        for name, args, kw in self._before_open:
            getattr(self._writer, name)(*args, **kw)
        self._before_open.clear()
        return self._writer


def _quaternions(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices -> (n, 4) [w, x, y, z]; all-zero (unset) rows -> NaN."""
    out = np.full((len(R), 4), np.nan)
    ok = np.abs(R).reshape(len(R), -1).sum(axis=1) > 0
    if ok.any():
        out[ok] = quat.from_matrix(R[ok])
    return out
