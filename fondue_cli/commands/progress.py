"""Progress of long commands for people: a recipe's steps and waits, a sweep's runs.

On a terminal, rich draws live bars (one line per finished step above them); anywhere else
(a pipe, a file, the tests) the same events become plain lines, one per step, plus a line
when a wait or a repeat passes a quarter of the way to its condition — no carriage returns,
no escape codes. The events come from the recipe runner
(:class:`~fondue_cli.recipe.progress.Progress`), between control phases.

A sweep's remaining time is the mean wall time per run so far, applied to what is left:
with d runs done in this session (a run under way counts by its share of steps, i/N; a
resumed sweep's runs are done but not counted) and D done in all

    remaining = elapsed · (n − D) / d,   rate = 60 · d / elapsed runs per minute.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from fondue_cli.recipe.progress import Progress as Event


def console(file=None) -> Console:
    """A console on ``file`` (stdout): no markup, highlighting or wrapping, so that lines
    are the text given."""
    return Console(file=file or sys.stdout, markup=False, highlight=False, emoji=False, soft_wrap=True)


def clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour)."""
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def bar(fraction: float, width: int = 20) -> str:
    n = int(round(width * min(1.0, max(0.0, fraction))))
    return "[" + "#" * n + "-" * (width - n) + "]"


def condition_text(e: Event) -> str:
    """``pot_temperature 45.2 of 73``, or nothing for a condition without a single ordering."""
    if e.value is None or e.target is None:
        return ""
    return f"{e.quantity or 'value'} {e.value:.4g} of {e.target:.4g}"


def timeout_text(e: Event) -> str:
    if e.waited_s is None:
        return ""
    if e.timeout_s is None:
        return f"{e.waited_s:.0f} s"
    return f"{e.waited_s:.0f} s of {e.timeout_s:g} s timeout"


def rounds_text(e: Event) -> str:
    """``round 12/30``, or ``round 12 of ~15`` for a repeat until a condition (the rounds
    so far over the condition's fraction)."""
    n = e.rounds or 0
    if e.times is not None:
        return f"round {n}/{e.times}"
    if e.fraction is not None and 0.0 < e.fraction < 1.0:
        return f"round {n} of ~{math.ceil(n / e.fraction)}"
    return f"round {n}"


def detail(e: Event) -> str:
    """The wait's or the round's line after its name."""
    parts = [rounds_text(e)] if e.kind == "round" else []
    parts += [t for t in (condition_text(e), timeout_text(e)) if t]
    return ", ".join(parts)


class RecipeProgress:
    """An observer of a recipe run (``runner.progress``) that shows it on ``out``.

    Use as a context manager around the run; ``wall`` is the clock of the elapsed time.
    """

    def __init__(self, out: Console | None = None, wall: Callable[[], float] = time.monotonic,
                 prefix: str = "") -> None:
        self.out = out or console()
        self.live = self.out.is_terminal
        self.wall = wall
        self.w0 = wall()
        self.prefix = prefix
        self._bucket: tuple[str, int] | None = None
        self._bars: Progress | None = None
        self._overall: TaskID | None = None
        self._cond: TaskID | None = None

    # ------------------------------------------------------------------ context
    def __enter__(self) -> RecipeProgress:
        if self.live:
            self._bars = Progress(TextColumn("{task.description}"), BarColumn(),
                                  TextColumn("{task.percentage:>3.0f} %"), TextColumn("{task.fields[info]}"),
                                  TimeElapsedColumn(), console=self.out, transient=True)
            self._bars.start()
            self._overall = self._bars.add_task("recipe", total=None, info="")
        return self

    def __exit__(self, *exc) -> None:
        if self._bars is not None:
            self._bars.stop()
            self._bars = None

    # ------------------------------------------------------------------ events
    def head(self, e: Event) -> str:
        again = f" (attempt {e.attempt})" if e.attempt > 1 else ""
        return (f"{self.prefix}step {e.index}/{e.total} {e.name}{again}  "
                f"[kitchen {e.kitchen_s:.1f} s, elapsed {clock(self.wall() - self.w0)}]")

    def __call__(self, e: Event) -> None:
        if e.kind == "step":
            self._bucket = None
            self._print(self.head(e))
            self._update_overall(e, done=e.index - 1)
            self._drop_condition()
        elif e.kind == "done":
            self._update_overall(e, done=e.index)
            self._drop_condition()
        elif e.kind == "fail":
            self._print(f"{self.prefix}    failed: {e.path} {e.name}: {e.reason}")
        elif e.kind == "grasp":
            self._print(f"{self.prefix}    {e.note}")
        elif e.kind in ("wait", "round"):
            self._condition(e)

    def _print(self, line: str) -> None:
        self.out.print(line)

    def _update_overall(self, e: Event, done: int) -> None:
        if self._bars is not None and self._overall is not None:
            self._bars.update(self._overall, total=e.total, completed=done,
                              description=f"{self.prefix}step {e.index}/{e.total} {e.name}",
                              info=f"kitchen {e.kitchen_s:.0f} s")

    def _drop_condition(self) -> None:
        if self._bars is not None and self._cond is not None:
            self._bars.remove_task(self._cond)
            self._cond = None

    def _condition(self, e: Event) -> None:
        """A wait's or a repeat's progress: a bar of the condition's fraction (of the
        timeout used when the condition has none); plain: a line per quarter."""
        frac, of = e.fraction, ""
        if frac is None and e.times:
            frac = min(1.0, (e.rounds or 0) / e.times)
        elif frac is None and e.timeout_s:  # no ordering to measure: the timeout used, said so
            frac, of = min(1.0, (e.waited_s or 0.0) / e.timeout_s), " of the timeout"
        if self._bars is not None:
            desc = f"    {e.name}" if e.kind == "wait" else f"    {e.name}: {rounds_text(e)}"
            desc += of
            info = ", ".join(t for t in (condition_text(e), timeout_text(e)) if t)
            if self._cond is None:
                self._cond = self._bars.add_task(desc, total=1.0, info=info)
            self._bars.update(self._cond, completed=frac or 0.0, description=desc, info=info)
            return
        # plain: a line when the fraction passes a quarter (rounds without one: every 10th)
        key = int(4 * frac) if frac is not None else (e.rounds or 0) // 10
        if self._bucket == (e.path, key):
            return
        self._bucket = (e.path, key)
        shown = bar(frac) + f" {100 * frac:3.0f} %{of}, " if frac is not None else ""
        self._print(f"{self.prefix}    {e.name}: {shown}{detail(e)}")


class SweepProgress:
    """The sweep's bar: runs done, how many succeeded, the remaining time (module
    docstring); the running recipe's step beside it. Plain: a line per run."""

    def __init__(self, n: int, out: Console | None = None, wall: Callable[[], float] = time.monotonic,
                 done: int = 0, ok: int = 0) -> None:
        self.n = n
        self.out = out or console()
        self.live = self.out.is_terminal
        self.wall = wall
        self.w0 = wall()
        self.done = done  # a resumed sweep's runs count as done, not in the rate
        self.ok = ok
        self.first = done
        self.share = 0.0  # of the run under way
        self._bars: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> SweepProgress:
        if self.live:
            self._bars = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                                  console=self.out, transient=True)
            self._bars.start()
            self._task = self._bars.add_task(self.title(), total=self.n, completed=self.done, info="")
        return self

    def __exit__(self, *exc) -> None:
        if self._bars is not None:
            self._bars.stop()
            self._bars = None

    def remaining(self) -> float | None:
        """s left by the mean so far (None before any progress)."""
        d = self.done - self.first + self.share
        if d <= 0.0:
            return None
        return (self.wall() - self.w0) * (self.n - self.done - self.share) / d

    def rate(self) -> float | None:
        """Runs finished per minute in this session (None before the first)."""
        elapsed = self.wall() - self.w0
        runs = self.done - self.first
        return 60.0 * runs / elapsed if runs and elapsed > 0 else None

    def title(self) -> str:
        return f"sweep {self.done}/{self.n}, {self.ok} ok"

    def times(self) -> str:
        left = self.remaining()
        est = f", ~{clock(left)} left" if left is not None else ""
        rate = self.rate()
        per = f", {rate:.1f} per min" if rate is not None else ""
        return f"elapsed {clock(self.wall() - self.w0)}{per}{est}"

    def run_started(self, seed: int, what: str) -> None:
        self.share = 0.0
        if not self.live:
            self.out.print(f"run {self.done + 1}/{self.n} seed {seed}: {what}")

    def step(self, e: Event) -> None:
        """A recipe event of the run under way (its share of steps moves the estimate)."""
        if e.kind not in ("step", "done"):
            return
        self.share = (e.index - (e.kind == "step")) / e.total if e.total else 0.0
        if self._bars is not None and self._task is not None:
            self._bars.update(self._task, completed=self.done + self.share, description=self.title(),
                              info=f"step {e.index}/{e.total} {e.name}, {self.times()}")

    def run_finished(self, run: dict) -> None:
        self.done += 1
        self.ok += bool(run["ok"])
        self.share = 0.0
        status = "ok  " if run["ok"] else "FAIL"
        self.out.print(f"{status} seed {run['seed']}: {run['perturbation']}  "
                       f"[{self.ok} of {self.done} ok, {self.times()}]")
        if not run["ok"]:
            self.out.print(f"       {run['reason']}")
        if self._bars is not None and self._task is not None:
            self._bars.update(self._task, completed=self.done, description=self.title(), info=self.times())
