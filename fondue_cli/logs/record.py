"""RunRecord: everything a run measured, sample by sample, in preallocated arrays.

The run (:class:`fondue_cli.run.loop.Run`) writes one row per control cycle and arm (no
allocation, no string); the record is what the report is computed from and what the MCAP
writer consumes: data the log holds, so it lives here, below the run that fills it. A writer
that streams while the run goes on implements :class:`Sink`: the loop calls
``write(record, start, stop)`` with the rows [start, stop) at most every ``every`` samples
(and once at the end), ``event`` for each :class:`Event` and ``close`` once. A failing run
loses nothing: the record up to the stop is kept, then the hold after it.

Per arm (:class:`ArmRecord`), ``n`` rows: ``t`` (s, backend time), ``phase`` (0 approach to
the start, 1 settle at the start, 2 tracking the plan, 3 hold after a stop), ``k`` (plan
sample), ``q``, ``dq`` (rad, rad/s), ``command`` (N m or rad/s, the mode's), ``tau`` (N m,
applied by the backend during the previous step), ``p``, ``p_ref`` (m), ``R``, ``R_ref``
(rotation matrices; :meth:`ArmRecord.quaternions` gives [w, x, y, z]), ``position_error``
(m), ``orientation_error`` (rad) and ``step_time`` (s, the controller's computation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from fondue_cli.geometry import quaternion as quat

APPROACH, SETTLE, TRACK, HOLD = 0, 1, 2, 3
PHASES = {APPROACH: "approach", SETTLE: "settle", TRACK: "track", HOLD: "hold"}


@dataclass(frozen=True)
class Event:
    """Something that happened once: ``kind`` (phase, stop, collision, ...) at time ``t``."""

    t: float
    kind: str
    arm: str | None
    message: str


class ArmRecord:
    """One arm's rows (see the module docstring); ``capacity`` rows preallocated."""

    def __init__(self, name: str, capacity: int, mode: int) -> None:
        self.name = name
        self.mode = mode
        c = capacity
        self.t = np.zeros(c)
        self.phase = np.zeros(c, np.int8)
        self.k = np.zeros(c, np.int64)
        self.q = np.zeros((c, 7))
        self.dq = np.zeros((c, 7))
        self.command = np.zeros((c, 7))
        self.tau = np.zeros((c, 7))
        self.p = np.zeros((c, 3))
        self.p_ref = np.zeros((c, 3))
        self.R = np.zeros((c, 3, 3))
        self.R_ref = np.zeros((c, 3, 3))
        self.position_error = np.zeros(c)
        self.orientation_error = np.zeros(c)
        self.step_time = np.zeros(c)
        self.n = 0

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every per-sample array (views)."""
        n = self.n
        names = ("t", "phase", "k", "q", "dq", "command", "tau", "p", "p_ref", "R", "R_ref",
                 "position_error", "orientation_error", "step_time")
        return {name: getattr(self, name)[:n] for name in names}

    def quaternions(self, reference: bool = False) -> np.ndarray:
        """(n, 4) [w, x, y, z] of the measured (or planned) tool orientation, continuous."""
        R = (self.R_ref if reference else self.R)[: self.n]
        if len(R) == 0:
            return np.zeros((0, 4))
        return quat.make_continuous(quat.from_matrix(R))


class Sink(Protocol):
    """A consumer of a run's record while it is written (the MCAP writer, see module doc)."""

    every: int

    def write(self, record: RunRecord, start: int, stop: int) -> None: ...

    def event(self, record: RunRecord, event: Event) -> None: ...

    def close(self, record: RunRecord) -> None: ...


@dataclass
class RunRecord:
    """All arms' rows, the events and what the run was (``meta``: task, controller, ...)."""

    arms: dict[str, ArmRecord]
    dt: float
    meta: dict[str, Any] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)

    @property
    def n(self) -> int:
        return min((a.n for a in self.arms.values()), default=0)

    def add_event(self, t: float, kind: str, arm: str | None, message: str) -> Event:
        e = Event(float(t), kind, arm, message)
        self.events.append(e)
        return e

    def save_npz(self, path: str) -> None:
        """Write every array and the events to a NumPy ``.npz`` archive (until the MCAP log)."""
        import json

        data: dict[str, np.ndarray] = {}
        for name, arm in self.arms.items():
            for key, arr in arm.arrays().items():
                data[f"{name}/{key}"] = arr
        meta = dict(self.meta, dt=self.dt,
                    events=[e.__dict__ for e in self.events])
        data["meta"] = np.array(json.dumps(meta, default=str))
        from fondue_cli.output.atomic import atomic_path

        with atomic_path(path) as tmp:
            # the keys are "arm/array" and "meta", never savez_compressed's allow_pickle
            np.savez_compressed(tmp, **data)  # type: ignore[arg-type]
