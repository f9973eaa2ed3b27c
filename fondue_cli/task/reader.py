"""Typed reads of marked YAML nodes that record a diagnostic instead of raising.

Each ``read_*`` returns the value, or None after recording what is wrong and what would be
right, so that a loader can go on and report every mistake of a file at once.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable

import numpy as np

from fondue_cli.errors import Diagnostics, Mark
from fondue_cli.task.yamlnodes import YMap, YNode, YScalar, YSeq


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
        for key in node.keys():
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f"did you mean '{close[0]}'?" if close else f"known keys: {', '.join(known)}"
                self.error(f"unknown key '{key}' in {what}", node.key_mark(key), hint)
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
    ) -> float | None:
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.error(f"{what} must be a number{_unit(unit)}, not {node.describe()}", node)
            return None
        v = float(v)
        if not math.isfinite(v):
            self.error(f"{what} must be a finite number, not {v}", node)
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

    def integer(self, node: YNode | None, what: str, *, lo: int | None = None) -> int | None:
        if node is None:
            return None
        v = node.value if isinstance(node, YScalar) else None
        if isinstance(v, bool) or not isinstance(v, int):
            self.error(f"{what} must be a whole number, not {node.describe()}", node)
            return None
        if lo is not None and v < lo:
            self.error(f"{what} must be at least {lo}, not {v}", node)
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
            v = self.number(item, f"entry {i + 1} of {what}")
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


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""
