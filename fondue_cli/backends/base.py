"""The backend protocol: what the run loop needs from a simulator or a real robot.

A backend owns one or more Panda arms (indexed 0..n-1 in ``arm_names`` order) and a clock
that advances by ``dt`` per :meth:`Backend.step`. Each control cycle the run loop calls, for
every arm, :meth:`Backend.read` (fills a preallocated :class:`~fondue_cli.tracking.RobotState`)
and :meth:`Backend.write` (one :class:`~fondue_cli.tracking.Command`), then ``step`` once.
None of these may allocate much or print: they run at 1 kHz. The Franka backend implements
the same methods around libfranka's control callback (``step`` then waits for the next tick).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fondue_cli.tracking.reference import Discretization
from fondue_cli.tracking.state import Command, RobotState


@dataclass(frozen=True)
class Contact:
    """A collision the backend detected: ``arm`` touched ``other`` (a body name) at
    ``position`` (world, m) with penetration ``depth`` (m, ≥ 0), at time ``t``."""

    t: float
    arm: str
    link: str
    other: str
    position: tuple[float, float, float]
    depth: float

    def describe(self) -> str:
        x, y, z = self.position
        return (f"arm '{self.arm}' ({self.link}) touched {self.other} at "
                f"({x:.3f}, {y:.3f}, {z:.3f}) m, t = {self.t:.3f} s")


@runtime_checkable
class Backend(Protocol):
    """What :func:`fondue_cli.run.loop.run_plan` drives (see the module docstring)."""

    #: the arms, in index order
    arm_names: tuple[str, ...]
    #: control period (s)
    dt: float
    #: how the measured joint velocity relates to the motion (semi-implicit for PyBullet)
    discretization: Discretization
    #: a short name for reports: "sim", "franka"
    name: str

    @property
    def time(self) -> float:
        """Backend time (s) of the state that :meth:`read` returns now."""
        ...

    def read(self, arm: int, state: RobotState) -> None:
        """Fill ``state`` (t, q, q̇, last applied τ) of arm ``arm`` in place."""
        ...

    def write(self, arm: int, command: Command) -> None:
        """Send this cycle's command of arm ``arm`` (applied during the next step)."""
        ...

    def step(self) -> None:
        """Advance one control period (simulate it, or wait for the robot's next tick)."""
        ...

    def contact(self) -> Contact | None:
        """A collision during the last step, if any (cheap: called every cycle)."""
        ...

    def close(self) -> None:
        """Release the simulator / the robot connection."""
        ...


def finite(x: np.ndarray) -> bool:
    """Whether every entry of x is finite."""
    return bool(np.isfinite(x).all())
