"""Every exception fondue raises on purpose derives from :class:`FondueException`.

The hierarchy::

    FondueException
    ├── FondueError            (fondue_cli.errors) a mistake the user can act on: diagnostics
    │   │                      with file:line:column and an exit code; the CLI prints them
    │   ├── ProbeError         (fondue_cli.sensors.probe) the PT1000 thermometer: ProbeTimeout,
    │   │                      ProbeGarbled, PortGone, ProbeFault
    │   ├── ToolchainMissing, SimError   (fondue_cli.sensors.simprobe) the simulated probe
    │   └── RobotFault         (fondue_cli.backends.franka_fault) a robot stopped the run
    ├── ExpressionError        a recipe's or scene's expression cannot be read
    ├── PlanningError          no plan: PlanInfeasible, PlanFailed, OrientationFailed,
    │                          JointPlanError (the joints cannot follow the hands' path)
    ├── HandshakeError         the FCI handshake with a robot failed at one step
    └── EmulatorError          `fondue fci-sim` in a child process did not start

The classes defined here carry facts, not sentences for the user: the stage that knows the
user's file catches them and says what is wrong there as a :class:`~fondue_cli.errors.FondueError`
(an infeasible plan names the task's conflicting constraints, a bad expression its column in
the recipe). One that escapes is a bug in fondue; the CLI reports it as an internal error.
``except FondueException`` catches everything fondue raises on purpose and nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class FondueException(Exception):
    """The root of fondue's exceptions (module docstring)."""


class ExpressionError(FondueException):
    """What is wrong with an expression, and the column (1-based) where it is."""

    def __init__(self, message: str, column: int = 1):
        super().__init__(message)
        self.column = column


class PlanningError(FondueException):
    """The planner found no plan."""


class PlanInfeasible(PlanningError):
    """No plan satisfies the items; ``conflict`` is a minimal set that already conflicts
    (:class:`fondue_cli.planning.constraints.Item` s, each with a ``label``).

    ``status`` is the solver's status, ``miss`` the least total violation of the conflicting
    rows (in their units).
    """

    def __init__(self, status: str, conflict: Sequence[Any], arms: list[str],
                 miss: float = float("nan")):
        self.status = status
        self.conflict = conflict
        self.arms = arms
        self.miss = miss
        super().__init__(f"infeasible ({status}): " + "; ".join(i.label for i in conflict))


class PlanFailed(PlanningError):
    """The solver stopped without an answer (not an infeasibility)."""

    def __init__(self, status: str, arms: list[str]):
        self.status = status
        self.arms = arms
        super().__init__(f"the QP solver stopped with status {status} for arms {', '.join(arms)}")


class OrientationFailed(PlanningError):
    """The orientation plan's sequential QP did not converge, or one of its steps has no
    solution."""


class JointPlanError(PlanningError):
    """The arm cannot follow the planned hand path: ``kind`` (unreachable, limits, speed,
    acceleration, jerk, singular, clearance, solver), ``arm``, time ``t`` (s), a
    ``message`` with the figures and ``detail`` (the joint, the pair of bodies, ...)."""

    def __init__(self, kind: str, arm: str, t: float, message: str, detail: dict | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.arm = arm
        self.t = t
        self.message = message
        self.detail = dict(detail or {})


class HandshakeError(FondueException):
    """A failed step of the FCI handshake: ``step`` (connect, handshake, state, model),
    ``message`` (what happened and what to check)."""

    def __init__(self, step: str, message: str) -> None:
        super().__init__(message)
        self.step = step
        self.message = message


class EmulatorError(FondueException):
    """The emulated robots (`fondue fci-sim` in a child process) did not start."""
