r"""The sweep's statistics: the success rate, its Wilson interval, the failures grouped.

**Wilson score interval** (Wilson 1927): with s successes in n trials, p̂ = s/n and z the
standard normal quantile (1.96 for 95 %),

.. math::

    \frac{\hat p + z^2/2n}{1 + z^2/n} \pm \frac{z}{1 + z^2/n}
    \sqrt{\frac{\hat p (1 - \hat p)}{n} + \frac{z^2}{4 n^2}}

which, unlike p̂ ± z √(p̂(1 − p̂)/n), stays within [0, 1] and is not empty at s = n: 20 of 20
gives [0.839, 1.0], 190 of 200 gives [0.910, 0.973]. With n = 0 it is [0, 1] (nothing known).

**Failure groups**: rollouts that failed at the same step for the same kind of reason. The
kind of a reason is its text with every number masked (``closed 2.3 cm and 17 degrees
from`` and ``closed 1.1 cm and 40 degrees from`` are one kind), so a group reads as
"grasp the bottle: the hand closed # cm ... (3)" and keeps one rollout's seed as its example.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from typing import Any

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval [low, high] of a success rate (see the module docstring)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def reason_kind(reason: str | None) -> str:
    """A reason with its numbers masked as ``#`` (the grouping key)."""
    return _NUMBER.sub("#", reason or "no reason given")


def groups(rows: Iterable[dict[str, Any]], outcomes: tuple[str, ...]) -> list[dict[str, Any]]:
    """Rows of the given outcomes grouped by (step, kind of reason), the largest group first.

    Each group: ``step``, ``path``, ``reason`` (the kind), ``count``, ``seeds`` (all of them)
    and ``example`` (the first seed's row: its ``reason`` verbatim)."""
    found: dict[tuple[str, str], dict[str, Any]] = {}
    for row in sorted(rows, key=lambda r: r["seed"]):
        if row["outcome"] not in outcomes:
            continue
        key = (row.get("step") or "", reason_kind(row.get("reason")))
        g = found.setdefault(key, {"outcome": row["outcome"], "step": row.get("step"), "path": row.get("path"),
                                   "reason": key[1], "count": 0, "seeds": [],
                                   "example": {"seed": row["seed"], "reason": row.get("reason")}})
        g["count"] += 1
        g["seeds"].append(row["seed"])
    return sorted(found.values(), key=lambda g: (-g["count"], g["seeds"][0]))
