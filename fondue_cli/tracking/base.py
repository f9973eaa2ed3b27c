"""What every task-space tracker shares: the reference, the model update, the errors.

A tracker follows one arm's :class:`~.reference.Reference` from the time given to
:meth:`TaskTracker.start`; :meth:`TaskTracker.step` reads a :class:`~.state.RobotState`
and returns the tracker's own preallocated :class:`~.state.Command`. ``step`` does no I/O,
formats nothing and allocates (almost) nothing: the same object runs on the simulator and
on the real robot. After each step, ``k`` (sample of the reference), ``position_error`` (m)
and ``orientation_error`` (rad, the angle of R_plan Rᵀ) describe the cycle, and
``model.pose()`` is the tool pose used.

Per cycle, with ``e = [p_plan − p; φ]``, ``φ = log(R_plan Rᵀ)`` (world axes: the rotation
vector of ε_plan ⊗ ε*, i.e. the orientation error in the chart of the current orientation,
see :mod:`.orientation`) and the measured task velocity ``ν = J q̇ − lag J̇ q̇``
(:class:`~.reference.Discretization`), a subclass turns (e, ν) into the task command
``self.task`` and the joint command.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.panda import READY_Q

from .orientation import OrientationPreview
from .posture import Posture
from .priority import Resolver
from .reference import Reference
from .state import Command, RobotState

_log3 = pin.log3


class TaskTracker:
    """Base class: see the module docstring. Subclasses implement :meth:`_command`."""

    name = "tracker"
    mode = 0
    order = 2

    def __init__(self, model: PandaModel, reference: Reference, *, priority: str = "position",
                 bandwidth: float = 50.0, horizon: int = 20, posture: np.ndarray | None = None,
                 posture_bandwidth: float = 5.0) -> None:
        self.model = model
        self.ref = reference
        self.disc = reference.disc
        self.dt = reference.dt
        self.bandwidth = float(bandwidth)
        self.horizon = int(horizon)
        self.resolver = Resolver(priority)
        self.posture = Posture(posture if posture is not None else np.array(READY_Q), posture_bandwidth)
        self.command = Command(mode=self.mode)
        self.t0 = 0.0
        self.k = 0
        self.position_error = 0.0
        self.orientation_error = 0.0
        self.e = np.zeros(6)  # [p_plan − p; φ]
        self.phi = self.e[3:]
        self.nu = np.zeros(6)  # measured task velocity (lag-corrected)
        self.task = np.zeros(6)  # the task command: acceleration or velocity [linear; angular]
        self._RRt = np.zeros((3, 3))
        self._skew = np.zeros((3, 3))
        self.preview: OrientationPreview | None = None

    def set_reference(self, reference: Reference) -> None:
        """Follow another reference (same discretisation), e.g. after settling."""
        self.ref = reference
        self._on_reference()

    def _on_reference(self) -> None:
        """Hook: precompute what depends on the reference."""

    def start(self, t0: float) -> None:
        """Sample 0 of the reference is at backend time ``t0`` (s)."""
        self.t0 = float(t0)

    def sample(self, t: float) -> int:
        """Reference sample for backend time t (clipped to the held end)."""
        return self.ref.index(int(math.floor((t - self.t0) / self.dt + 0.5)))

    def step(self, state: RobotState) -> Command:
        """One control cycle: update the model at (q, q̇), compute errors, command."""
        m = self.model
        m.update(state.q, state.dq)
        k = self.k = self.sample(state.t)
        ref = self.ref
        p, R = m.pose()
        e = self.e
        np.subtract(ref.p[k], p, out=e[:3])
        np.matmul(ref.R[k], R.T, out=self._RRt)
        e[3:] = _log3(self._RRt)
        self.position_error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        self.orientation_error = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        np.matmul(m.jacobian(), state.dq, out=self.nu)
        if self.order == 2 and self.disc.semi_implicit:
            self.nu -= self.disc.lag * m.jdot_qdot()
        self._command(state, k)
        return self.command

    def _command(self, state: RobotState, k: int) -> None:
        raise NotImplementedError

    def half_phi_cross(self, W: np.ndarray) -> np.ndarray:
        """``½ φ × W`` for the columns of W (3, n): the first-order parallel transport of
        reference angular vectors from the planned to the current orientation's tangent
        space on S³ is ``w − ½ φ × w`` (see :mod:`.orientation`)."""
        S = self._skew
        x, y, z = 0.5 * self.e[3], 0.5 * self.e[4], 0.5 * self.e[5]
        S[0, 1], S[0, 2], S[1, 2] = -z, y, -x
        S[1, 0], S[2, 0], S[2, 1] = z, -y, x
        return S @ W
