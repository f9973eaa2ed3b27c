"""One MCAP log for a whole recipe: every motion's samples, the steps, the temperatures.

The recipe's steps are the log's steps (``fondue log inspect`` lists them with their
outcome); each motion streams its samples through a :class:`~fondue_cli.logs.run_sink.
McapSink` that shares the recipe's writer, with its approach / settle / track phases as
events inside the step; waits add the pot's temperature as they fast-forward.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fondue_cli.logs.run_sink import McapSink
from fondue_cli.task import model as m

if TYPE_CHECKING:
    from fondue_cli.logs.background import BackgroundLogWriter
    from fondue_cli.logs.writer import RunLogWriter


class _StepSink(McapSink):
    """A motion's sink writing into the recipe's open writer (phases as plain events)."""

    def __init__(self, writer: RunLogWriter | BackgroundLogWriter, step: str, task) -> None:
        super().__init__(Path("unused"), task, keep_open=True)
        self._writer: RunLogWriter | BackgroundLogWriter = writer
        self._step_name = step

    def begin(self, plan) -> None:
        self._plan = plan

    def event(self, record, event) -> None:
        level = "error" if event.kind in ("stop", "collision") else "info"
        self._writer.event(float(event.t), event.kind, f"{self._step_name}: {event.message}", level=level)

    def close(self, record) -> None:
        self._writer.flush()


class RecipeLog:
    """The recipe's log; ``background`` writes in another process (the default for runs)."""

    def __init__(self, path: str | Path, recipe, task: m.Task, info: dict, background: bool = True) -> None:
        Writer: type[BackgroundLogWriter] | type[RunLogWriter]
        # lazy: the writer (foxglove, mcap), ~60 ms, for a recipe run with --log only
        if background:
            from fondue_cli.logs.background import BackgroundLogWriter as Writer
        else:
            from fondue_cli.logs.writer import RunLogWriter as Writer
        self.writer = Writer(Path(path), task, None, info=info)
        self.recipe = recipe
        self._temps_written = 0

    def step_started(self, t: float, name: str) -> None:
        self.writer.step_started(t, name)

    def step_finished(self, t: float, name: str, ok: bool, reason: str | None) -> None:
        self.writer.step_finished(t, name, ok, reason)

    def motion_sink(self, step: str, plan) -> _StepSink:
        self.writer.write_plan(plan, float(plan.arms[next(iter(plan.arms))].samples.t[0]), step)
        sink = _StepSink(self.writer, step, plan.task)
        sink.begin(plan)
        return sink

    def temperatures(self, samples: list[tuple[float, float]], sensor: str = "pot_temperature") -> None:
        new = samples[self._temps_written:]
        if not new:
            return
        arr = np.array(new, float)
        self.writer.write_temperatures(sensor, arr[:, 0], arr[:, 1])
        self._temps_written = len(samples)

    def event(self, t: float, kind: str, message: str, level: str = "info", step: str | None = None) -> None:
        self.writer.event(t, kind, message, level=level, step=step)

    def located(self, t: float, name: str, points: np.ndarray, position: np.ndarray, orientation: np.ndarray) -> None:
        """What a locate step found of object ``name``: its points and its estimated pose
        (/locate/NAME/points and /pose, docs/log-format.md)."""
        self.writer.write_located(t, name, points, position, orientation)

    def close(self, report: dict | None = None) -> Path:
        return self.writer.close(report)
