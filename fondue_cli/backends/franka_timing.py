"""The timing of the robots' control cycles, and its statistics for the run report.

:class:`CycleTimes` records, for every cycle k of a motion and every arm i:

* the robot's period (ms) between its states k−1 and k: 1, or more when cycles were missed;
* the robot's command success rate (the fraction of the last cycles it got a command in);
* the compute time (s) from arm i's state to its command: the tracker's step and the backend's
  write, what the thesis budgets to :data:`BUDGET_S` (4.2.4);
* the cycle time (s) from one state of arm 0 to the next.

Real-time discipline: the arrays are preallocated (``capacity`` cycles, grown by doubling);
recording a cycle is a few stores, nothing is formatted. :meth:`CycleTimes.realtime_figures`
(after the motion) makes the statistics: medians, 99th percentiles, missed cycles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: The thesis's per-cycle budget (4.2.4): compute within 0.7 ms, the rest is the network's.
BUDGET_S = 0.7e-3


class CycleTimes:
    """The timing of ``arms`` arms' cycles, ``capacity`` cycles preallocated (see the module
    docstring); ``steps``: the cycles of the motion so far."""

    def __init__(self, arms: int, capacity: int = 1 << 16) -> None:
        self.steps = 0
        self._cap = int(capacity)
        self._period_ms = np.zeros((self._cap, arms), np.int16)
        self._success = np.zeros((self._cap, arms), np.float32)
        self._compute = np.zeros((self._cap, arms), np.float64)
        self._cycle = np.zeros(self._cap, np.float64)

    def state(self, arm: int, period_ms: int, success: float, since_last: float) -> None:
        """Arm ``arm``'s state of this cycle came: the robot's period and success rate, and
        (arm 0) the seconds since its previous state (0 for the first)."""
        k = self.steps
        if k >= self._cap:
            self._grow()
        self._period_ms[k, arm] = period_ms
        self._success[k, arm] = success
        if arm == 0:
            self._cycle[k] = since_last

    def command(self, arm: int, compute_s: float) -> None:
        """Arm ``arm``'s command of this cycle leaves, ``compute_s`` after its state came."""
        k = self.steps
        if k >= self._cap:
            self._grow()
        self._compute[k, arm] = compute_s

    def advance(self) -> None:
        """The next cycle."""
        self.steps += 1

    def _grow(self) -> None:
        self._cap *= 2
        for name in ("_period_ms", "_success", "_compute", "_cycle"):
            old = getattr(self, name)
            new = np.zeros((self._cap,) + old.shape[1:], old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    @property
    def cycle_times(self) -> np.ndarray:
        """Seconds from each cycle's state to the next (arm 0), one per step of the motion so
        far (0 for the first); a read-only view."""
        view = self._cycle[: self.steps]
        view.flags.writeable = False
        return view

    def realtime_figures(self, arm_names: Sequence[str], scheduling: str, scheduling_why: str,
                         steps: slice | None = None) -> dict[str, Any]:
        """Cycle-time distribution, missed cycles and the robot's command success rate of the
        cycles ``steps`` (all by default); ``arm_names`` in the arms' order, ``scheduling``
        and ``scheduling_why``: the real-time scheduling libfranka got, and why."""
        n = self.steps
        sl = steps or slice(0, n)
        cycle = self._cycle[:n][sl]
        cycle = cycle[cycle > 0.0] * 1e6
        compute = self._compute[:n][sl].reshape(-1) * 1e6  # per arm and cycle
        period = self._period_ms[:n][sl]
        success = self._success[:n][sl]

        def stats(x: np.ndarray) -> dict[str, float | None]:
            if x.size == 0:
                return {"median": None, "p99": None, "max": None}
            return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
                    "max": float(np.max(x))}

        missed = {}
        rate = {}
        for index, name in enumerate(arm_names):
            p = period[:, index].astype(np.int64)
            missed[name] = int(np.maximum(p[1:] - 1, 0).sum()) if len(p) > 1 else 0
            s = success[:, index]
            rate[name] = {"min": float(s.min()) if s.size else None,
                          "final": float(s[-1]) if s.size else None}
        return {
            "scheduling": scheduling,
            "scheduling_why": scheduling_why,
            "cycles": int(period.shape[0]),
            "cycle_us": stats(cycle),
            "compute_us": stats(compute),
            "budget_us": BUDGET_S * 1e6,
            "over_budget_cycles": int((compute > BUDGET_S * 1e6).sum()),
            "missed_cycles": missed,
            "command_success_rate": rate,
        }
