"""The PyBullet backend: one or two simulated Pandas at 1 kHz, headless by default.

Set up so that PyBullet and the controller's Pinocchio model are the same robot (see
:mod:`fondue_cli.robot.panda` and ``tests/test_robot_model.py``): the PyBullet copy of the
URDF loaded with ``URDF_USE_INERTIA_FROM_FILE``; the default joint motors off and every
link and joint damping zeroed; the fingers held open by stiff position motors (the arm
model has them locked; measured: one step then matches ABA of the locked model to 1e-9).

* torque control: the command is applied as is (clipped to the Panda's torque limits);
* velocity control (``ik``): PyBullet's own VELOCITY_CONTROL motor misses its target by
  ~5e-4 rad/s in a step, so the simulator emulates the robot's joint velocity interface
  with a servo on the *simulator's* exact model: ``τ = M (q̇_cmd − q̇)/dt + h``, clipped to
  the torque limits (the velocity after the step is the command when nothing disturbs it);
* the world: a table whose top is at the lowest arm base, under every arm (the bases stand
  on it), and the task's objects with a shape as static collision bodies, centred on their
  position. A contact with penetration between an arm and anything but the table under its
  own base is a collision (:meth:`SimBackend.contact`);
* ``model_error``: friction and torque noise on the joints
  (:class:`~fondue_cli.robot.model_error.JointDisturbance`; the controller's inertias are
  perturbed by the run, :func:`~fondue_cli.robot.model_error.perturb_inertias`);
* pushes (:meth:`SimBackend.push`): an external force on the tool for a while;
* cameras (:meth:`SimBackend.attach_cameras`): rendered by another process
  (:mod:`.camera_process`), fed at the start of every step with the state the last one left
  (:meth:`~.camera_process.CameraRig.tick`: two comparisons when no camera is due);
  :meth:`SimBackend.capture` takes one image now.
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Self

import numpy as np
import pinocchio as pin
import pybullet as pb

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import Frame
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.model_error import JointDisturbance
from fondue_cli.task.cameras import CameraSpec

from .base import TORQUE, VELOCITY, Command, Contact, Discretization, RobotState
from .camera_process import AUTO, CameraRig, FrameSink, LabelsSink, world_copy

ARM_JOINTS = list(range(7))
FINGER_JOINTS = [10, 11]
TCP_LINK = 9
FINGER = panda.FINGER_MAX
#: The clearance watch (:meth:`SimBackend.watch_clearance`): every 10 steps (10 ms), pairs
#: within 10 cm.
WATCH_EVERY = 10
WATCH_REACH = 0.10
_rnea = pin.rnea


@dataclass(frozen=True)
class ArmSpec:
    """Where an arm stands: ``base_position`` (3,) m and ``base_orientation`` [w, x, y, z]."""

    name: str
    base_position: np.ndarray
    base_orientation: np.ndarray
    q0: np.ndarray | None = None  # initial configuration (default READY_Q)
    robot: str = "panda"  # panda or fr3: the same kinematics, the robot's joint limits


@dataclass
class _Push:
    arm: int
    t0: float
    t1: float
    force: np.ndarray


class _Arm:
    def __init__(self, cid: int, spec: ArmSpec, level: float, seed: int) -> None:
        self.spec = spec
        self.name = spec.name
        R = quat.to_matrix(spec.base_orientation)
        self.model = PandaModel(base=(np.asarray(spec.base_position, float), R), robot=spec.robot)  # the truth
        self.body = pb.loadURDF(
            str(panda.pybullet_urdf_path()), basePosition=list(map(float, spec.base_position)),
            baseOrientation=list(map(float, quat.to_xyzw(spec.base_orientation))),
            useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        body = self.body
        n = pb.getNumJoints(body, physicsClientId=cid)
        self.link_names = {-1: "panda_link0"}
        for j in range(n):
            self.link_names[j] = pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()
        pb.setJointMotorControlArray(body, ARM_JOINTS + FINGER_JOINTS, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * 9, physicsClientId=cid)
        for link in range(-1, n):
            pb.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              physicsClientId=cid)
        pb.setJointMotorControlArray(body, FINGER_JOINTS, pb.POSITION_CONTROL,
                                     targetPositions=[FINGER, FINGER], forces=[100.0, 100.0],
                                     physicsClientId=cid)
        self.mode = TORQUE
        self.tau = np.zeros(7)  # motor torque of the last step
        self.dq_cmd = np.zeros(7)
        self.acc = np.zeros(7)
        self.disturbance = JointDisturbance(level, seed)
        self.q = np.zeros(7)
        self.dq = np.zeros(7)
        self.read_at = -1  # the step count when q, dq were last read (they are the state then)
        self.tau_max = np.asarray(panda.TAU_MAX, float)
        self.neg_tau_max = -self.tau_max


class SimBackend:
    """PyBullet world with the task's arms, a table and the scene objects.

    Args:
        arms: where each arm stands (:class:`ArmSpec`), in index order.
        dt: simulation and control period (s).
        objects: the task's :class:`~fondue_cli.task.model.SceneObject` (those with a shape
            become collision bodies).
        gui: open a PyBullet window (needs a display) and run at real time.
        model_error: the simulator side of ``--model-error`` (friction, torque noise).
        seed: for the noise.
        table: put a table under the bases.
    """

    name = "sim"

    def __init__(self, arms: list[ArmSpec], dt: float = 1e-3, objects=(), gui: bool = False,
                 model_error: float = 0.0, seed: int = 0, table: bool = True) -> None:
        if gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise FondueError("--gui needs a display (DISPLAY is not set); run without --gui for "
                              "a headless simulation", exit_code=2)
        self.gui = gui
        self.cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.cid < 0:
            raise FondueError("could not start PyBullet" + (" with a window" if gui else ""), exit_code=1)
        cid = self.cid
        if gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        pb.setTimeStep(dt, physicsClientId=cid)
        self.dt = float(dt)
        self.discretization = Discretization(self.dt, semi_implicit=True)
        self._t = 0.0
        self._steps = 0
        self.arms = [_Arm(cid, spec, model_error, seed + 17 * i) for i, spec in enumerate(arms)]
        self.arm_names = tuple(a.name for a in self.arms)
        self.body_names = {a.body: f"arm '{a.name}'" for a in self.arms}
        self.table = None
        if table:
            self.table = self._add_table()
        self.objects: dict[int, str] = {}
        for obj in objects:
            if obj.shape is not None:
                self.objects[self._add_object(obj)] = obj.name
        for a in self.arms:
            q0 = a.spec.q0 if a.spec.q0 is not None else panda.READY_Q
            self.reset(self.arms.index(a), q0)
        self._pushes: list[_Push] = []
        self._watch_every = 0
        self._watch_reach = WATCH_REACH
        self._seen: tuple[float, str, str, float] | None = None
        self._arm_bodies = {a.body for a in self.arms}
        self._links: dict[int, tuple[int, ...]] = {}  # a body's link indices, for _aabb
        self._wall0 = _time.perf_counter()
        #: the cameras' renderer (:meth:`attach_cameras`), None without cameras
        self.cameras: CameraRig | None = None

    # ------------------------------------------------------------------ world

    def _add_table(self) -> int:
        cid = self.cid
        bases = np.array([a.spec.base_position for a in self.arms], float)
        top = float(bases[:, 2].min())
        lo, hi = bases[:, :2].min(0) - 1.2, bases[:, :2].max(0) + 1.2
        half = [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.025]
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        visual = -1
        if self.gui:
            visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.75, 0.6, 0.45, 1],
                                          physicsClientId=cid)
        centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), top - 0.025]
        body = pb.createMultiBody(0.0, shape, visual, centre, physicsClientId=cid)
        for a in self.arms:  # each base stands on the table
            pb.setCollisionFilterPair(a.body, body, -1, -1, 0, physicsClientId=cid)
        self.body_names[body] = "the table"
        return body

    def _add_object(self, obj) -> int:
        cid = self.cid
        s = obj.shape
        kind = s["type"]
        color = [0.3, 0.5, 0.8, 1.0]
        if kind == "sphere":
            args = dict(shapeType=pb.GEOM_SPHERE, radius=float(s["radius"]))
        elif kind == "box":
            args = dict(shapeType=pb.GEOM_BOX, halfExtents=[0.5 * float(x) for x in s["size"]])
        elif kind == "cylinder":
            args = dict(shapeType=pb.GEOM_CYLINDER, radius=float(s["radius"]))
        else:
            raise ValueError(f"unknown shape {kind!r}")
        if kind == "cylinder":
            shape = pb.createCollisionShape(height=float(s["height"]), physicsClientId=cid, **args)
        else:
            shape = pb.createCollisionShape(physicsClientId=cid, **args)
        visual = -1
        if self.gui:
            vargs = dict(args)
            if kind == "cylinder":
                vargs["length"] = float(s["height"])
            visual = pb.createVisualShape(rgbaColor=color, physicsClientId=cid, **vargs)
        body = pb.createMultiBody(0.0, shape, visual, list(map(float, obj.position)),
                                  list(map(float, quat.to_xyzw(obj.orientation))), physicsClientId=cid)
        self.body_names[body] = f"object '{obj.name}'"
        return body

    # ------------------------------------------------------------------ protocol

    @property
    def time(self) -> float:
        return self._t

    def reset(self, arm: int, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Put arm ``arm`` at (q, q̇) (fingers open, at rest)."""
        a = self.arms[arm]
        dq = np.zeros(7) if dq is None else dq
        for j in range(7):
            pb.resetJointState(a.body, j, float(q[j]), float(dq[j]), physicsClientId=self.cid)
        for j in FINGER_JOINTS:
            pb.resetJointState(a.body, j, FINGER, 0.0, physicsClientId=self.cid)
        a.q[:] = q
        a.dq[:] = dq
        a.read_at = self._steps

    def _joint_states(self, a: _Arm) -> None:
        """a.q, a.dq from PyBullet, unless already read since the last step."""
        if a.read_at == self._steps:
            return
        states = pb.getJointStates(a.body, ARM_JOINTS, physicsClientId=self.cid)
        q, dq = a.q, a.dq
        for j in range(7):
            s = states[j]
            q[j] = s[0]
            dq[j] = s[1]
        a.read_at = self._steps

    def read(self, arm: int, state: RobotState) -> None:
        a = self.arms[arm]
        self._joint_states(a)
        state.q[:] = a.q
        state.dq[:] = a.dq
        state.tau[:] = a.tau
        state.t = self._t

    def write(self, arm: int, command: Command) -> None:
        a = self.arms[arm]
        a.mode = command.mode
        if command.mode == TORQUE:
            np.minimum(command.tau, a.tau_max, out=a.tau)
            np.maximum(a.tau, a.neg_tau_max, out=a.tau)
        else:
            a.dq_cmd[:] = command.dq

    def step(self) -> None:
        cid = self.cid
        if self.cameras is not None:  # the state the last step left, at its time
            self.cameras.tick(self.time)
        for a in self.arms:
            if a.mode == VELOCITY:
                self._servo(a)
            if a.disturbance.level > 0.0:
                self._joint_states(a)
                applied = a.tau + a.disturbance.torque(a.dq)
            else:
                applied = a.tau
            pb.setJointMotorControlArray(a.body, ARM_JOINTS, pb.TORQUE_CONTROL, forces=applied.tolist(),
                                         physicsClientId=cid)
        if self._pushes:
            self._apply_pushes()
        pb.stepSimulation(physicsClientId=cid)
        self._steps += 1
        self._t = self._steps * self.dt
        if self._watch_every and self._steps % self._watch_every == 0:
            self._watch()
        if self.gui:
            ahead = self._t - (_time.perf_counter() - self._wall0)
            if ahead > 0.0:
                _time.sleep(ahead)

    # ------------------------------------------------------------------ kinematic runs

    def place(self, arm: int, q: np.ndarray, dq: np.ndarray) -> None:
        """Put arm ``arm``'s seven joints at (q, q̇) without dynamics (its fingers as they are):
        a kinematic run (:mod:`fondue_cli.run.kinematic`)."""
        a = self.arms[arm]
        body, cid = a.body, self.cid
        for j in range(7):
            pb.resetJointState(body, j, float(q[j]), float(dq[j]), physicsClientId=cid)
        a.q[:] = q
        a.dq[:] = dq
        a.read_at = self._steps

    def coast(self, steps: int) -> None:
        """Let ``steps`` control periods pass without integrating the dynamics (the arms stay
        where :meth:`place` put them)."""
        if self.cameras is not None:  # the state the last placement left, at its time
            self.cameras.tick(self.time)
        self._steps += int(steps)
        self._t = self._steps * self.dt

    def settle_contacts(self) -> None:
        """Find the contacts of the bodies where they are now (for :meth:`contact`), without a
        physics step."""
        pb.performCollisionDetection(physicsClientId=self.cid)

    def _servo(self, a: _Arm) -> None:
        """The joint velocity interface: τ = M (q̇_cmd − q̇)/dt + h on the true model, i.e.
        the inverse dynamics ``τ = RNEA(q, q̇, (q̇_cmd − q̇)/dt)`` (one Pinocchio pass)."""
        self._joint_states(a)
        acc = a.acc
        np.subtract(a.dq_cmd, a.dq, out=acc)
        acc *= 1.0 / self.dt
        np.copyto(a.tau, _rnea(a.model.model, a.model.data, a.q, a.dq, acc))
        np.minimum(a.tau, a.tau_max, out=a.tau)
        np.maximum(a.tau, a.neg_tau_max, out=a.tau)

    def contact(self) -> Contact | None:
        cid = self.cid
        for a in self.arms:
            for c in pb.getContactPoints(bodyA=a.body, physicsClientId=cid):
                if c[8] < 0.0:
                    other = self.body_names.get(c[2], f"body {c[2]}")
                    return Contact(self._t, a.name, a.link_names.get(c[3], str(c[3])), other,
                                   tuple(float(x) for x in c[5]), float(-c[8]))
        return None

    def close(self) -> None:
        if self.cameras is not None:
            try:
                self.cameras.close()
            finally:
                self.cameras = None
        if self.cid is not None and self.cid >= 0:
            try:
                pb.disconnect(physicsClientId=self.cid)
            except pb.error:
                pass
            self.cid = -1

    # ------------------------------------------------------------------ extras of the simulator

    def attach_cameras(self, cameras: Mapping[str, CameraSpec], sink: FrameSink | None = None, *,
                       labels_sink: LabelsSink | None = None, periodic: bool = True, renderer: str = AUTO,
                       warn: Callable[[str], None] | None = None) -> CameraRig:
        """Render ``cameras`` (a scene's or a task's) in another process and hand every frame
        to ``sink(frame)``: at their rates (``periodic``), else only when :meth:`capture`
        asks (the renderer then starts with the first); ``labels_sink(labels)`` (the
        segmentation's :class:`~fondue_cli.geometry.pinhole.Labels`) once, just before the
        first frame. Both are called on the loop's thread: they must only hand on. A renderer
        that cannot start or dies is a warning (``warn``): the run goes on without images."""
        for spec in cameras.values():
            if spec.arm is not None and spec.arm not in self.arm_names:
                raise FondueError(f"camera '{spec.name}' is mounted on arm '{spec.arm}', which this "
                                  f"simulation has not (its arms: {', '.join(self.arm_names)})", exit_code=2)
        rig = CameraRig(self, world_copy(self, list(cameras.values()), renderer), sink, labels_sink=labels_sink,
                        periodic=periodic, warn=warn)
        self.cameras = rig
        if periodic and cameras:
            try:
                rig.start()
            except FondueError as err:
                rig.stopped = str(err)
                rig.close()
                (warn or (lambda m: None))(f"warning: {err}; the run goes on without camera images")
        return rig

    def capture(self, name: str) -> Frame:
        """An image of camera ``name`` now, waited for (:meth:`attach_cameras` first)."""
        if self.cameras is None:
            raise FondueError(f"there is no camera '{name}': this simulation has no cameras", exit_code=2)
        return self.cameras.capture(name)

    def watch_clearance(self, every: int = WATCH_EVERY, reach: float = WATCH_REACH) -> None:
        """Measure, every ``every`` steps, the smallest distance PyBullet sees (its closest
        points, on the meshes) between each arm and the other arms, the objects and the table
        (not an arm's own links, nor its base on the table): :meth:`clearance_seen`. Pairs
        farther than ``reach`` (m) are not measured."""
        self._watch_every = int(every)
        self._watch_reach = float(reach)
        self._seen = None

    def clearance_seen(self) -> tuple[float, str, str, float] | None:
        """(distance m, arm body, other body, t s) of the closest pair seen, or None."""
        return self._seen

    def _ignored(self, arm: int, other: int, link: int) -> bool:
        """Pairs the watch leaves out (a subclass adds its own: what a hand holds)."""
        return other == self.table and link in (-1, 0, 1)

    def _aabb(self, body: int) -> tuple[float, float, float, float, float, float]:
        """The box around every link of ``body`` that has a collision shape, now (PyBullet's
        AABBs, which contain each shape with its margin): (x0, y0, z0, x1, y1, z1)."""
        cid = self.cid
        links = self._links.get(body)
        if links is None:
            links = self._links[body] = tuple(  # those with a collision shape
                link for link in range(-1, pb.getNumJoints(body, physicsClientId=cid))
                if pb.getCollisionShapeData(body, link, physicsClientId=cid)) or (-1,)
        x0 = y0 = z0 = math.inf
        x1 = y1 = z1 = -math.inf
        for link in links:
            lo, hi = pb.getAABB(body, link, physicsClientId=cid)
            x0, y0, z0 = min(x0, lo[0]), min(y0, lo[1]), min(z0, lo[2])
            x1, y1, z1 = max(x1, hi[0]), max(y1, hi[1]), max(z1, hi[2])
        return x0, y0, z0, x1, y1, z1

    def _watch(self) -> None:
        """The closest points PyBullet finds within the reach r between each arm and every
        other body. A pair of bodies whose boxes (:meth:`_aabb`) are more than r apart along
        some axis, e.g. x₀(B) − x₁(A) > r, is farther than r apart: it is not asked (the boxes
        cost ~1 µs per link, a closest-points query ~20 µs per pair of bodies)."""
        cid = self.cid
        r = self._watch_reach
        boxes = {b: self._aabb(b) for b in self.body_names}
        for i, a in enumerate(self.arms):
            A = boxes[a.body]
            for other, B in boxes.items():
                if other == a.body or (other in self._arm_bodies and other < a.body):
                    continue
                if (B[0] - A[3] > r or A[0] - B[3] > r or B[1] - A[4] > r or A[1] - B[4] > r
                        or B[2] - A[5] > r or A[2] - B[5] > r):
                    continue
                for c in pb.getClosestPoints(a.body, other, r, physicsClientId=cid):
                    d = float(c[8])
                    if self._seen is not None and d >= self._seen[0]:
                        continue
                    if self._ignored(i, other, c[3]):
                        continue
                    name_b = self.body_names.get(other, f"body {other}")
                    if other in self._arm_bodies:
                        name_b += " " + self._link_name(other, c[4])
                    self._seen = (d, f"arm '{a.name}' {a.link_names.get(c[3], str(c[3]))}", name_b, self._t)

    def _link_name(self, body: int, link: int) -> str:
        for a in self.arms:
            if a.body == body:
                return a.link_names.get(link, str(link))
        return str(link)

    def push(self, arm: int, force: np.ndarray, t_start: float, duration: float) -> None:
        """Apply ``force`` (3,) N, world frame, at the tool of arm ``arm`` during
        [t_start, t_start + duration) (backend time)."""
        self._pushes.append(_Push(arm, float(t_start), float(t_start + duration),
                                  np.asarray(force, float)))

    def _apply_pushes(self) -> None:
        t = self._t
        keep = []
        for p in self._pushes:
            if t >= p.t1:
                continue
            keep.append(p)
            if t >= p.t0:
                a = self.arms[p.arm]
                where = pb.getLinkState(a.body, TCP_LINK, computeForwardKinematics=True,
                                        physicsClientId=self.cid)[4]
                pb.applyExternalForce(a.body, TCP_LINK, p.force.tolist(), where, pb.WORLD_FRAME,
                                      physicsClientId=self.cid)
        self._pushes = keep

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close must not leak a PyBullet client
        try:
            self.close()
        except Exception:
            pass
