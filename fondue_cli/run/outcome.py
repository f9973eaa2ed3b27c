"""How a run ended (:class:`Outcome`) and what it did (:class:`RunResult`).

Like Ruckig's ``Result`` or qpsolvers' ``Solution``, a run reports its outcome as a value:
:attr:`Outcome.stop` is a :class:`~fondue_cli.backends.base.Stop` (OK, or why it stopped),
with the sentence for people (``reason``), the arm, the time and the exit code of `fondue
run` (0, 4 for a stop, the fault's own: 130 for Ctrl-C). A stop the run found (a limit, the
tracking bound, NaN, a collision) holds the arms still; a
:class:`~fondue_cli.backends.base.BackendFault` (the robot's reflex, a lost connection) or an
interrupt ends the run where it was and is kept as ``fault``.

The report's keys (``ok``, ``stopped``, ``reason``, ``stop_kind``) are read from the outcome:
``stop_kind`` is ``stop.value``, None for a run that was not stopped.
"""

from __future__ import annotations

from dataclasses import dataclass

from fondue_cli.backends.base import BackendFault, Stop
from fondue_cli.logs.record import RunRecord
from fondue_cli.planning.plan import Plan
from fondue_cli.task import model as tm

STOPPED_EXIT = 4  # `fondue run`'s exit code for a run that was stopped


@dataclass(frozen=True)
class Outcome:
    """How a run ended: :attr:`stop` (:data:`Stop.OK` = the whole plan was tracked) and why.

    ``reason``: the sentence (None when OK); ``arm``: the arm that stopped (or "all", None);
    ``t``: backend time of the stop (s); ``stopped``: the arms were brought to rest (held
    after a stop, or the robot stopped itself); ``exit_code``: `fondue run`'s;
    ``fault``: the backend's fault that ended the run, if one did.
    """

    stop: Stop = Stop.OK
    reason: str | None = None
    arm: str | None = None
    t: float = 0.0
    stopped: bool = False
    exit_code: int = 0
    fault: BackendFault | None = None

    @property
    def ok(self) -> bool:
        return self.stop is Stop.OK

    @property
    def kind(self) -> str | None:
        """The report's ``stop_kind``: the stop's value, None for a run that went through."""
        return None if self.stop is Stop.OK else self.stop.value

    @classmethod
    def of_fault(cls, fault: BackendFault, stopped: bool | None = None) -> Outcome:
        """The outcome of a run that ``fault`` ended (``stopped``: default the fault's)."""
        return cls(fault.stop, fault.message, fault.arm, fault.t,
                   fault.stopped if stopped is None else stopped, fault.exit_code, fault)


def interrupted(t: float) -> BackendFault:
    """Ctrl-C at backend time ``t`` as a fault: the backend's close brings the arms to rest."""
    return BackendFault(f"run interrupted (Ctrl-C) at t = {t:.3f} s: the arms were brought to rest "
                        "and their motions finished", arm="all", kind=Stop.INTERRUPTED.value, t=t,
                        stopped=True, exit_code=130)


@dataclass
class RunResult:
    """What a run did: the record, the plan and the :class:`Outcome` (see :mod:`.report`)."""

    task: tm.Task
    plan: Plan
    record: RunRecord
    controller: str
    backend: str
    model_error: float
    outcome: Outcome
    duration_s: float  # tracked motion time (s)
    wall_s: float  # wall time of the tracked motion (s)
    #: the simulator's closest pair while tracking (distance m, body, body, t s), if it watched
    clearance_seen: tuple[float, str, str, float] | None = None

    @property
    def ok(self) -> bool:
        return self.outcome.ok

    @property
    def stopped(self) -> bool:
        return self.outcome.stopped

    @property
    def reason(self) -> str | None:
        return self.outcome.reason

    @property
    def stop_kind(self) -> str | None:
        return self.outcome.kind
