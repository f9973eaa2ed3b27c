"""Typed reads of marked YAML nodes that record a diagnostic instead of raising.

Each ``read_*`` returns the value, or None after recording what is wrong and what would be
right, so that a loader can go on and report every mistake of a file at once.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from fondue_cli.errors import Diagnostics, Mark
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, YSeq

#: No number of a task, recipe or scene is larger: ±1e9 (of any unit) keeps squares and
#: products of the planner's rows far from overflow; lengths are bounded more tightly by
#: ``MAX_LENGTH`` (the arms reach about a metre).
MAX_MAGNITUDE = 1e9
MAX_LENGTH = 1e3  # m: positions, centres, offsets, distances
MAX_COUNT = 1_000_000  # a whole number that counts something (repeats, retries)
#: Unknown keys of one mapping reported one by one (with "did you mean"); the rest in one line.
MAX_UNKNOWN_KEYS = 20


class Keys(NamedTuple):
    """The keys of one mapping of a task, recipe or scene: ``r.mapping(node, what, *KEYS)``
    refuses every other key and reports missing required ones; the JSON Schemas
    (:mod:`fondue_cli.task.schema`) are generated from the same tables."""

    required: tuple[str, ...] = ()
    optional: tuple[str, ...] = ()

    @property
    def all(self) -> tuple[str, ...]:
        return self.required + self.optional


class Reader:
    """Reads typed values from nodes, collecting diagnostics in ``diags``."""

    def __init__(self, diags: Diagnostics):
        self.diags = diags

    def error(self, message: str, where: YNode | Mark | None, hint: str | None = None) -> None:
        mark = where.mark if isinstance(where, YNode) else where
        self.diags.error(message, mark, hint)

    # -- structure -------------------------------------------------------------------------

    def mapping(
        self,
        node: YNode | None,
        what: str,
        required: Iterable[str] = (),
        optional: Iterable[str] = (),
        parent: YNode | None = None,
    ) -> YMap | None:
        """A mapping whose keys are all known; missing required keys are reported."""
        if node is None:
            return None
        if not isinstance(node, YMap):
            self.error(f"{what} must be a mapping of keys, not {node.describe()}", node)
            return None
        required, optional = list(required), list(optional)
        known = required + optional
        unknown = [key for key in node.keys() if key not in known]
        for key in unknown[:MAX_UNKNOWN_KEYS]:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean '{close[0]}'?" if close else f"known keys: {', '.join(known)}"
            self.error(f"unknown key '{key}' in {what}", node.key_mark(key), hint)
        if len(unknown) > MAX_UNKNOWN_KEYS:
            rest = unknown[MAX_UNKNOWN_KEYS:]
            self.error(f"{len(rest)} more unknown keys in {what} ('{rest[0]}' … '{rest[-1]}')",
                       node.key_mark(rest[0]), f"known keys: {', '.join(known)}")
        for key in required:
            if key not in node:
                self.error(f"{what} is missing the required key '{key}'", node,
                           f"add `{key}:` to {what}")
        return node

    def sequence(self, node: YNode | None, what: str) -> YSeq | None:
        if node is None:
            return None
        if not isinstance(node, YSeq):
            self.error(f"{what} must be a list, not {node.describe()}", node)
            return None
        return node

    # -- scalars ---------------------------------------------------------------------------

    def number(
        self,
        node: YNode | None,
        what: str,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        lo: float | None = None,
        hi: float | None = None,
        unit: str = "",
        size_unit: str | None = None,
    ) -> float | None:
        """A finite number (and positive, ..., between lo and hi when asked), not larger in
        size than :data:`MAX_LENGTH` for metres or :data:`MAX_MAGNITUDE` otherwise
        (``size_unit``: the unit of that bound when ``unit`` is not given, as for the entries
        of a vector)."""
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.error(f"{what} must be a number{_unit(unit)}, not {node.describe()}", node)
            return None
        size_unit = unit if size_unit is None else size_unit
        limit = _limit(size_unit)
        if isinstance(v, int) and abs(v) > limit:  # also beyond a float: 10**400
            self.error(f"{what} = {_digits(v)} is larger than fondue reads (at most {limit:g}"
                       f"{' ' + size_unit if size_unit else ''} in size)", node)
            return None
        v = float(v)
        if not math.isfinite(v):
            self.error(f"{what} must be a finite number, not {v}", node)
            return None
        if abs(v) > limit:
            self.error(f"{what} = {v:g} is larger than fondue reads (at most {limit:g}"
                       f"{' ' + size_unit if size_unit else ''} in size)", node)
            return None
        if positive and not v > 0:
            self.error(f"{what} must be positive, not {v:g}", node)
            return None
        if nonnegative and v < 0:
            self.error(f"{what} must not be negative, not {v:g}", node)
            return None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.error(f"{what} must be between {lo:g} and {hi:g}{_unit(unit)}, not {v:g}", node)
            return None
        return v

    def integer(self, node: YNode | None, what: str, *, lo: int | None = None,
                hi: int = MAX_COUNT) -> int | None:
        """A whole number in [lo, hi] (a count: at most :data:`MAX_COUNT` unless told)."""
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if isinstance(v, bool) or not isinstance(v, int):
            self.error(f"{what} must be a whole number, not {node.describe()}", node)
            return None
        if lo is not None and v < lo:
            self.error(f"{what} must be at least {lo}, not {_digits(v)}", node)
            return None
        if v > hi:
            self.error(f"{what} must be at most {hi}, not {_digits(v)}", node)
            return None
        return v

    def boolean(self, node: YNode | None, what: str) -> bool | None:
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if not isinstance(v, bool):
            self.error(f"{what} must be true or false, not {node.describe()}", node)
            return None
        return v

    def string(self, node: YNode | None, what: str, choices: Iterable[str] | None = None) -> str | None:
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if not isinstance(v, str) or not v:
            self.error(f"{what} must be a word, not {node.describe()}", node)
            return None
        if choices is not None:
            choices = list(choices)
            if v not in choices:
                close = difflib.get_close_matches(v, choices, n=1)
                hint = f"did you mean '{close[0]}'?" if close else None
                self.error(f"{what} must be one of {', '.join(choices)}; '{v}' is not", node,
                           hint or f"use one of: {', '.join(choices)}")
                return None
        return v

    def vector(
        self, node: YNode | None, what: str, n: int = 3, *, unit: str = "", allow_null: bool = False
    ) -> np.ndarray | None:
        """A list of n numbers (``null`` entries become NaN when ``allow_null``)."""
        if node is None:
            return None
        if not isinstance(node, YSeq) or len(node) != n:
            got = node.describe()
            self.error(f"{what} must be a list of {n} numbers{_unit(unit)}, not {got}", node,
                       f"write it as [{', '.join(['0.0'] * n)}]")
            return None
        out = np.empty(n)
        ok = True
        for i, item in enumerate(node):
            if allow_null and isinstance(item, YScalar) and item.value is None:
                out[i] = np.nan
                continue
            v = self.number(item, f"entry {i + 1} of {what}", size_unit=unit)
            if v is None:
                ok = False
            else:
                out[i] = v
        return out if ok else None

    def matrix(self, node: YNode | None, what: str, cols: int = 3) -> np.ndarray | None:
        """A list of rows of ``cols`` numbers."""
        seq = self.sequence(node, what)
        if seq is None:
            return None
        rows = [self.vector(item, f"row {i + 1} of {what}", cols) for i, item in enumerate(seq)]
        if not rows or any(r is None for r in rows):
            if not rows:
                self.error(f"{what} must have at least one row", node)
            return None
        return np.array(rows)


def _digits(v: int) -> str:
    """A whole number for a message, shortened when it has many digits."""
    if abs(v) < 10 ** 30:
        return str(v)
    return f"{'-' if v < 0 else ''}a number of about {int(abs(v).bit_length() * 0.30103) + 1} digits"


def _limit(unit: str) -> float:
    """The largest magnitude a number of this unit may have."""
    return MAX_LENGTH if unit == "m" else MAX_MAGNITUDE


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""
