"""The validated task: typed, resolved, in SI units and the world frame.

What :func:`fondue_cli.task.load.load_task` returns. Every value here has been checked;
times are already resolved to knots (k = round(fraction * (K - 1)) or round(t / knot_dt)),
orientations are unit quaternions ``[w, x, y, z]``, poses given ``relative_to`` an object
are already in the world frame, and every item keeps the :class:`Mark` of the YAML it came
from so that later stages (infeasibility, reach) can point at it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fondue_cli.errors import Mark
from fondue_cli.task.cameras import CameraSpec


@dataclass(frozen=True)
class Pose:
    """An end-effector state in the world frame.

    position: (3,) m. orientation: (4,) [w, x, y, z], or None when not given (a goal then
    keeps the start orientation). velocity / angular_velocity: (3,) m/s, rad/s, or None
    when left free (``velocity: free``).
    """

    position: np.ndarray
    orientation: np.ndarray | None
    velocity: np.ndarray | None
    angular_velocity: np.ndarray | None
    mark: Mark | None = None
    orientation_mark: Mark | None = None
    kind: str = "pose"  # "pose" | "home"


@dataclass(frozen=True)
class Arm:
    """One arm: where its base is, where it starts and where it must end.

    ``start`` is None when the task leaves it out: the arm then starts from its current
    pose when run (and `fondue plan` plans from ``home``).
    """

    name: str
    robot: str
    base_position: np.ndarray  # (3,) m, world
    base_orientation: np.ndarray  # (4,) [w, x, y, z], world
    home: Pose  # the ready configuration's tool pose, world frame
    start: Pose | None
    goal: Pose
    mark: Mark | None = None
    address: str | None = None  # the FCI address of this arm's Panda (--backend franka)

    @property
    def planned_start(self) -> Pose:
        """The start used for planning: the given one, else home."""
        return self.start if self.start is not None else self.home


@dataclass(frozen=True)
class Window:
    """Knots k0 .. k1 (both included) and their times t0, t1 in seconds."""

    k0: int
    k1: int
    t0: float
    t1: float


@dataclass(frozen=True)
class Constraint:
    """Base of every constraint: its place in the file's list and in the file."""

    index: int
    mark: Mark | None
    name: str | None = None  # the user's label, for reports

    type = "constraint"

    @property
    def arms(self) -> tuple[str, ...]:
        raise NotImplementedError

    def describe(self) -> str:
        """E.g. ``constraints[2] (via at 1.200 s, line 14)``."""
        when = ""
        t = getattr(self, "t", None)
        w = getattr(self, "window", None)
        if w is not None:
            when = f" during {w.t0:.3f}-{w.t1:.3f} s"
        elif t is not None:
            when = f" at {t:.3f} s"
        line = f", line {self.mark.line}" if self.mark else ""
        label = f" '{self.name}'" if self.name else ""
        return f"constraints[{self.index}]{label} ({self.type}{when}{line})"


@dataclass(frozen=True)
class Via(Constraint):
    """position and/or velocity of ``arm`` at knot k (=, <=, >=) the value, on ``axes``."""

    arm: str = ""
    k: int = 0
    t: float = 0.0
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    axes: tuple[int, ...] = (0, 1, 2)
    sense: str = "eq"  # eq | le | ge
    type = "via"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class Approach(Constraint):
    """position(k) = goal + distance * axis; with ``straight``, knots k..K-1 on that line."""

    arm: str = ""
    k: int = 0
    t: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))  # unit
    distance: float = 0.0
    straight: bool = True
    type = "approach"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class Halfspace(Constraint):
    """normal . position >= offset over the window (normal made unit, offset scaled with it)."""

    arm: str = ""
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    offset: float = 0.0
    window: Window = field(kw_only=True)  # every reader gives one (the whole motion by default)
    type = "halfspace"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class Box(Constraint):
    """Per-axis position bounds and |velocity| bounds over the window (NaN = no bound)."""

    arm: str = ""
    window: Window = field(kw_only=True)  # every reader gives one (the whole motion by default)
    position_min: np.ndarray | None = None  # (3,)
    position_max: np.ndarray | None = None  # (3,)
    speed_max: np.ndarray | None = None  # (3,)
    type = "box"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class Meet(Constraint):
    """position_a - position_b = offset at knot k (and velocity_a = velocity_b if matched)."""

    arm_a: str = ""
    arm_b: str = ""
    k: int = 0
    t: float = 0.0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    match_velocity: bool = False
    type = "meet"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm_a, self.arm_b)


@dataclass(frozen=True)
class KeepOut(Constraint):
    """dist(x, S) >= radius over the window (non-convex: sequential convex steps).

    S is the segment ``center ± half`` (a point, i.e. a sphere, when ``half`` = 0; a
    capsule around a cylinder's axis for ``around:``) and x the hand point
    ``position + R point`` (``point`` in the tool frame; 0: the tool point itself), R the
    planned orientation at that sample.
    """

    arm: str = ""
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0
    window: Window = field(kw_only=True)  # every reader gives one (the whole motion by default)
    half: np.ndarray = field(default_factory=lambda: np.zeros(3))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    around: str | None = None  # the object it was built around, for reports
    type = "keep_out"

    @property
    def on_hand(self) -> bool:
        """Whether the constrained point is off the tool point (it then needs R)."""
        return bool(np.any(self.point != 0.0))

    def distance(self, x: np.ndarray) -> np.ndarray:
        """dist(x, S) for points x (..., 3)."""
        return np.linalg.norm(x - self.closest(x), axis=-1)

    def closest(self, x: np.ndarray) -> np.ndarray:
        """The points of S nearest to x (..., 3)."""
        hh = float(self.half @ self.half)
        if hh == 0.0:
            return np.broadcast_to(self.center, np.shape(x))
        s = np.clip(((x - self.center) @ self.half) / hh, -1.0, 1.0)
        return self.center + s[..., None] * self.half

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class Separation(Constraint):
    """||position_a - position_b|| >= distance over the window (non-convex, like keep_out):
    two arms' tools never closer than ``distance`` (fondue's addition to the format)."""

    arm_a: str = ""
    arm_b: str = ""
    distance: float = 0.0
    window: Window = field(kw_only=True)  # every reader gives one (the whole motion by default)
    type = "separation"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm_a, self.arm_b)


@dataclass(frozen=True)
class OrientationVia(Constraint):
    """The orientation of ``arm`` at knot k equals ``orientation`` ([w, x, y, z])."""

    arm: str = ""
    k: int = 0
    t: float = 0.0
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    type = "orientation_via"

    @property
    def arms(self) -> tuple[str, ...]:
        return (self.arm,)


@dataclass(frozen=True)
class LinearTerm:
    """W s with s the position or velocity of ``arm`` at knot k; W is (m, 3)."""

    arm: str
    k: int
    t: float
    quantity: str  # position | velocity
    W: np.ndarray


@dataclass(frozen=True)
class Linear(Constraint):
    """sum_i W_i s_i (=, <=, >=) rhs: the general form (thesis fig. 4.30)."""

    terms: tuple[LinearTerm, ...] = ()
    sense: str = "eq"
    rhs: np.ndarray = field(default_factory=lambda: np.zeros(3))
    type = "linear"

    @property
    def arms(self) -> tuple[str, ...]:
        seen: list[str] = []
        for term in self.terms:
            if term.arm not in seen:
                seen.append(term.arm)
        return tuple(seen)


@dataclass(frozen=True)
class SceneObject:
    """A named object of the scene: pose in the world, optional shape for display/collision."""

    name: str
    position: np.ndarray
    orientation: np.ndarray
    shape: dict | None = None
    mark: Mark | None = None
    clearance: float | None = None  # m: what every body keeps from this one (None: the task's)


#: The trackers a task (``tracking.controller``) or ``--controller`` may name: joint velocities
#: by IK, operational-space torques, LQT/MPC torques (:data:`fondue_cli.tracking.factory.TRACKERS`).
CONTROLLERS = ("ik", "osc", "mpc")


@dataclass(frozen=True)
class Tracking:
    """How `fondue run` follows the plan (defaults chosen by the project)."""

    controller: str = "osc"  # one of CONTROLLERS
    priority: str = "position"  # position | orientation | none
    horizon: int = 20  # mpc horizon in control steps
    max_position_error: float = 0.01  # m: the run stops beyond this
    max_orientation_error: float = 0.1  # rad
    bandwidth: float = 50.0  # rad/s: closed-loop bandwidth of the tracking LQT (R = Q / bandwidth^4)
    posture: np.ndarray | None = None  # (7,) rad: q_stable of the nullspace posture task; None = start
    integral: float = 25.0  # rad/s: weight ω_I of the LQT's integral state (Q_z = ω_I²); 0 = none


@dataclass(frozen=True)
class Task:
    """A validated motion task (see ``docs/task-format.md``)."""

    file: str
    name: str
    duration: float  # s
    dt: float  # s, control period
    system: str  # single_integrator | double_integrator
    knot_dt: float  # s, planning resolution
    control_weight: float  # R = control_weight I
    arms: dict[str, Arm]
    constraints: tuple[Constraint, ...]
    tracking: Tracking
    objects: dict[str, SceneObject]
    text: str = ""  # the file as read, for logs
    clearance: float | None = None  # m: planner.clearance (None: the planner's default, 2 cm)
    #: pairs of names that may touch (``allow_contact``): objects, ``table``, arms, ``arm:hand``...
    allowed: tuple[tuple[str, str], ...] = ()
    #: the cameras (``cameras:``), by name (:mod:`fondue_cli.task.cameras`)
    cameras: dict[str, CameraSpec] = field(default_factory=dict)

    @property
    def K(self) -> int:
        """Number of knots, both ends included: duration / knot_dt + 1."""
        return int(round(self.duration / self.knot_dt)) + 1

    @property
    def N(self) -> int:
        """Number of control samples, both ends included: duration / dt + 1."""
        return int(round(self.duration / self.dt)) + 1

    @property
    def D(self) -> int:
        """Control samples per knot interval: knot_dt / dt."""
        return int(round(self.knot_dt / self.dt))

    @property
    def order(self) -> int:
        return 1 if self.system == "single_integrator" else 2
