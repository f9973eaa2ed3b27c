"""The backend protocol: what a run needs from a simulator or a real robot, and the words
they share.

A backend owns one or more Panda arms (indexed 0..n-1 in ``arm_names`` order) and a clock
that advances by ``dt`` per :meth:`Backend.step`. Each control cycle the run
(:class:`fondue_cli.run.loop.Run`) calls, for every arm, :meth:`Backend.read` (fills a
preallocated :class:`RobotState`) and :meth:`Backend.write` (one :class:`Command`), then
``step`` once. None of these may allocate much or print: they run at 1 kHz. The Franka
backend implements the same methods around libfranka's control callback (``step`` then waits
for the next tick).

The words: :class:`RobotState` and :class:`Command` (what a tracker reads and returns),
:class:`Discretization` (how the measured velocity relates to the motion), :class:`Contact`
(a collision the backend saw), :class:`Stop` (why a run stops) and :class:`BackendFault` (the
backend, not the run, ended the motion: a reflex, a lost connection).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from fondue_cli.errors import FondueError

#: Command modes: joint torques (τ, N m) or joint velocities (q̇, rad/s).
TORQUE = 0
VELOCITY = 1
MODE_NAMES = {TORQUE: "torque", VELOCITY: "velocity"}

NQ = 7


def _zeros() -> np.ndarray:
    return np.zeros(NQ)


@dataclass
class RobotState:
    """The measured state of one arm at time ``t``.

    Mutable and preallocated, like :class:`Command`: a backend fills it in place, so that the
    control cycle allocates nothing (copy the arrays to keep them past the cycle).

    t: s since the backend started. q: (7,) rad, joint positions. dq: (7,) rad/s, joint
    velocities (in PyBullet: the mean velocity over the last step, see
    :class:`Discretization`). tau: (7,) N m, the joint torque applied during the last step
    (commanded torque, or what the joint velocity servo used).
    """

    t: float = 0.0
    q: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)
    tau: np.ndarray = field(default_factory=_zeros)


@dataclass
class Command:
    """One cycle's command for one arm: ``mode`` is :data:`TORQUE` or :data:`VELOCITY`.

    A tracker overwrites its own Command in place and returns it. tau: (7,) N m, used in
    torque mode (gravity and Coriolis included: the backend applies it as is). dq: (7,)
    rad/s, used in velocity mode.
    """

    mode: int = TORQUE
    tau: np.ndarray = field(default_factory=_zeros)
    dq: np.ndarray = field(default_factory=_zeros)

    @property
    def values(self) -> np.ndarray:
        """The array that is sent: ``tau`` in torque mode, ``dq`` in velocity mode."""
        return self.tau if self.mode == TORQUE else self.dq


@dataclass(frozen=True)
class Discretization:
    """How the backend's measured velocity relates to the motion.

    semi_implicit: True for PyBullet (semi-implicit Euler: the velocity is the mean over the
    last step, its age ``lag`` = dt/2), False for a continuous robot (``lag`` = 0). dt: the
    control period (s). The trackers' conventions for both cases are in
    :mod:`fondue_cli.tracking.reference`.
    """

    dt: float
    semi_implicit: bool = False

    @property
    def lag(self) -> float:
        """Age of the measured velocity (s): dt/2 for semi-implicit Euler, else 0."""
        return 0.5 * self.dt if self.semi_implicit else 0.0


@dataclass(frozen=True)
class Contact:
    """A collision the backend detected: ``arm`` touched ``other`` (a body name) at
    ``position`` (world, m) with penetration ``depth`` (m, ≥ 0), at time ``t``."""

    t: float
    arm: str
    link: str
    other: str
    position: tuple[float, ...]  # (x, y, z)
    depth: float

    def describe(self) -> str:
        x, y, z = self.position
        return (f"arm '{self.arm}' ({self.link}) touched {self.other} at "
                f"({x:.3f}, {y:.3f}, {z:.3f}) m, t = {self.t:.3f} s")


class Stop(Enum):
    """Why a run stops, or :attr:`OK`: it goes on. What a control cycle returns, and how a
    run ended (:class:`fondue_cli.run.outcome.Outcome`); the value is the run report's
    ``stop_kind``.

    The guard's findings (:class:`fondue_cli.tracking.safety.Guard`): NAN, POSITION_LIMIT,
    VELOCITY_LIMIT, SATURATION, POSITION_ERROR, ORIENTATION_ERROR; the run's own bound on the
    approach: JOINT_ERROR; the backend's: COLLISION (:meth:`Backend.contact`) and the kinds of
    a :class:`BackendFault` (REFLEX, NETWORK, TIMEOUT, COMMAND, CONTROL, FAULT for any other);
    Ctrl-C: INTERRUPTED.
    """

    OK = "ok"
    NAN = "nan"
    POSITION_LIMIT = "joint_position_limit"
    VELOCITY_LIMIT = "joint_velocity_limit"
    SATURATION = "saturation"
    POSITION_ERROR = "position_error"
    ORIENTATION_ERROR = "orientation_error"
    JOINT_ERROR = "joint_error"
    COLLISION = "collision"
    REFLEX = "reflex"
    NETWORK = "network"
    TIMEOUT = "timeout"
    COMMAND = "command"
    CONTROL = "control"
    FAULT = "error"
    INTERRUPTED = "interrupted"


class BackendFault(FondueError):
    """The backend ended the motion: a reflex, a lost connection, a robot that stopped
    answering (exit code 4 unless ``exit_code`` says otherwise).

    ``message`` (the sentence for people, with the robot's own reason); ``arm`` (its name, or
    "all"); ``kind`` (a :class:`Stop` value: reflex, network, timeout, command, control,
    error, interrupted); ``t`` (control time, s); ``stopped``: whether the arms are known to
    have stopped; ``address``, ``robot_message`` (the robot's words), ``errors`` (its error
    flags, for a reflex).
    """

    def __init__(self, message: str, *, arm: str, kind: str, t: float = 0.0, stopped: bool = False,
                 address: str = "", robot_message: str = "", errors: list[str] | None = None,
                 exit_code: int = 4) -> None:
        super().__init__(message, exit_code=exit_code)
        self.message = message
        self.arm = arm
        self.kind = kind
        self.t = t
        self.stopped = stopped
        self.address = address
        self.robot_message = robot_message
        self.errors = list(errors or [])

    @property
    def stop(self) -> Stop:
        """The fault's :class:`Stop` (FAULT for a kind the enum does not name)."""
        try:
            return Stop(self.kind)
        except ValueError:
            return Stop.FAULT


@runtime_checkable
class Backend(Protocol):
    """What :class:`fondue_cli.run.loop.Run` drives (see the module docstring).

    ``read``, ``write`` and ``step`` may raise :class:`BackendFault`: the run then ends with
    the fault's :class:`Stop` and keeps its record up to then.
    """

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
