"""What a running recipe tells people: events for a progress display (no printing here).

The runner (:class:`~fondue_cli.recipe.runner.RecipeRunner`) hands a :class:`Progress` to
its observer when a top-level step starts or ends, while a wait goes on, and after each
round of a repeat (its sub-steps are not reported one by one). The command layer turns them
into lines or bars (:mod:`fondue_cli.commands.progress`).

A wait's bar measures how far its condition has come, not how much of the timeout is used:
for a single ordering ``a >= b`` (or ``>``, ``<=``, ``<``) :class:`Gauge` gives

    fraction = clip((a(t) − a(t₀)) / (b(t₀) − a(t₀)), 0, 1)

with t₀ the wait's start (e.g. the pot from 20.3 °C to 73 °C: 0.5 at 46.65 °C); the
condition holding gives 1. Any other condition (and / or, a side without a value) has no
fraction (None): the display then shows the time waited against the timeout only.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass

from fondue_cli.task import expressions as ex


@dataclass(frozen=True)
class Progress:
    """One event of a recipe run.

    kind: ``step`` (a top-level step starts), ``done``, ``fail`` (a step, top-level or a
    repeat's sub-step, failed: ``reason``), ``wait`` (a wait or a repeat's condition
    moved on), ``round`` (a repeat finished a round), ``grasp`` (a motion chose among a
    frame's candidates: ``note`` says which).
    index, total: the top-level step (1-based) and the recipe's number of steps.
    kitchen_s: the simulated time since the recipe started (s).
    """

    kind: str
    index: int
    total: int
    path: str
    name: str
    kitchen_s: float
    duration_s: float | None = None  # done / fail: the step's simulated time
    reason: str | None = None
    attempt: int = 1
    fraction: float | None = None  # wait / round: towards the condition (Gauge)
    value: float | None = None  # wait / round: the condition's left side now ...
    target: float | None = None  # ... and its right side
    quantity: str | None = None  # the left side's text (e.g. pot_temperature)
    waited_s: float | None = None  # wait: s since the wait started
    timeout_s: float | None = None
    rounds: int | None = None  # round: rounds done
    times: int | None = None  # round: the repeat's ``times`` when it has one
    note: str | None = None  # grasp: e.g. "arm 'right' takes wine_bottle.grasp turned -90 degrees (margin 0.06)"


class Gauge:
    """How far a condition has come since ``start(env)`` (see the module docstring)."""

    def __init__(self, condition: ex.Expression | None) -> None:
        self.condition = condition
        self.quantity: str | None = None
        self.a0: float | None = None
        self.b0: float | None = None
        tree = condition.tree if condition is not None else None
        if isinstance(tree, ast.Compare) and len(tree.ops) == 1:
            self.quantity = ast.unparse(tree.left)

    def start(self, env: dict[str, float]) -> None:
        sides = self.condition.sides(env) if self.condition is not None else None
        self.a0, self.b0 = sides if sides is not None else (None, None)

    def read(self, env: dict[str, float]) -> tuple[float | None, float | None, float | None]:
        """(fraction, a, b) now; (None, None, None) without a single ordering."""
        if self.condition is None or self.a0 is None or self.b0 is None:
            return None, None, None
        sides = self.condition.sides(env)
        if sides is None:
            return None, None, None
        a, b = sides
        return fraction(self.a0, self.b0, a, held=bool(self.condition.evaluate(env))), a, b

    def __bool__(self) -> bool:
        return self.condition is not None


def fraction(a0: float, target: float, a: float, held: bool = False) -> float:
    """``clip((a − a0) / (target − a0), 0, 1)``; 1 when the condition holds (or the start
    was already on the target)."""
    if held:
        return 1.0
    span = target - a0
    if span == 0.0:
        return 1.0
    return min(1.0, max(0.0, (a - a0) / span))
