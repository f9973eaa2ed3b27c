"""What the log writer is fed: chunks of control samples as numpy arrays, never one sample.

The run side fills preallocated per-sample arrays at the control rate and hands the writer
a slice every N samples (e.g. 100 = 0.1 s at 1 kHz); :class:`SampleChunk` is that slice.
All poses are of the tool frame (``panda_hand_tcp``) in the **world** frame, orientations
``[w, x, y, z]`` (fondue's order; the writer converts to Foxglove's x, y, z, w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fondue_cli.geometry import quaternion as quat


@dataclass
class ArmSamples:
    """One arm over the chunk's n samples.

    q (n, 7) rad, dq (n, 7) rad/s, tau (n, 7) N m: measured joint state and applied torque.
    position (n, 3) m, orientation (n, 4) [w, x, y, z]: measured tool pose, world frame.
    target_position / target_orientation: the plan's tool pose at the same instants.
    position_error (n,) m = ‖p_target − p‖, orientation_error (n,) rad = geodesic angle
    between the two orientations; computed from the poses when left None.

    Rows without a task-space target (the joint-space approach to the plan's start) have
    NaN target poses and errors: the writer logs no target, /tf target or error for them.
    Rows with a NaN measured pose get it by forward kinematics of ``q`` in the writer.
    control_us (n,) µs: the controller's computation of each step (optional).
    tracking (n,) bool: the rows the error figures of ``fondue.summary`` are taken over
    (the tracked motion); all rows with a finite error when None.
    """

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    target_position: np.ndarray
    target_orientation: np.ndarray
    position_error: np.ndarray | None = None
    orientation_error: np.ndarray | None = None
    control_us: np.ndarray | None = None
    tracking: np.ndarray | None = None

    def checked(self, n: int, arm: str) -> ArmSamples:
        """Shapes checked against n samples; errors filled in if missing."""
        shapes = {"q": 7, "dq": 7, "tau": 7, "position": 3, "orientation": 4,
                  "target_position": 3, "target_orientation": 4}
        for name, width in shapes.items():
            a = getattr(self, name)
            if np.shape(a) != (n, width):
                raise ValueError(f"arm {arm!r}: {name} has shape {np.shape(a)}, expected ({n}, {width})")
        pe, oe = self.position_error, self.orientation_error
        if pe is None:
            pe = np.linalg.norm(np.asarray(self.target_position) - self.position, axis=1)
        if oe is None:
            oe = np.asarray(quat.angle_between(self.target_orientation, self.orientation)).reshape(n)
        for name, a in (("position_error", pe), ("orientation_error", oe),
                        ("control_us", self.control_us), ("tracking", self.tracking)):
            if a is not None and np.shape(a) != (n,):
                raise ValueError(f"arm {arm!r}: {name} has shape {np.shape(a)}, expected ({n},)")
        return ArmSamples(self.q, self.dq, self.tau, self.position, self.orientation,
                          self.target_position, self.target_orientation, np.asarray(pe, float),
                          np.asarray(oe, float), self.control_us, self.tracking)


@dataclass
class SampleChunk:
    """n consecutive control samples of every arm.

    t (n,) s since the run's start (the writer's ``start_ns``), the same for every arm.
    """

    t: np.ndarray
    arms: dict[str, ArmSamples]

    def __len__(self) -> int:
        return int(np.shape(self.t)[0])

    def checked(self) -> SampleChunk:
        n = len(self)
        if np.ndim(self.t) != 1:
            raise ValueError(f"t must be 1-D, got shape {np.shape(self.t)}")
        return SampleChunk(np.asarray(self.t, dtype=float), {a: s.checked(n, a) for a, s in self.arms.items()})
