"""The emulated robots' bodies: fondue's PyBullet simulation behind the FCI, one tick at a time.

:class:`World` owns one :class:`~fondue_cli.backends.sim.SimBackend` (the same physics as
``fondue run --backend sim``: every arm in one world, the table, the task's objects) and an
:class:`ArmBody` per arm, which does what the robot's firmware does around its joints:

* **gravity compensation**: in torque control the robot adds g(q) to the commanded torque
  (libfranka's ``tau_J_d`` excludes gravity); in joint velocity / position control its
  internal controller tracks the motion generator's command (the simulator's exact servo,
  see :mod:`fondue_cli.backends.sim`);
* **continuous joints**: PyBullet integrates with semi-implicit Euler (``q⁺ = q + dt q̇⁺``,
  :mod:`fondue_cli.tracking.reference`); a real arm under a torque held for the millisecond
  moves ``q + dt (q̇ + q̇⁺)/2`` to O(dt³). In torque control the emulator keeps PyBullet's
  velocity and acceleration and corrects the position to that after each step, so that the
  state is the one of a continuous robot (the backend declares ``semi_implicit=False``; without
  the correction the tracking error against the emulator was 15× larger: reach 0.53 µm
  median instead of 0.04). Joint
  velocity and position control need none: the internal controller makes the step's
  velocity the command, ``q⁺ = q + dt q̇_c`` is exact;
* **brakes**: an arm that is not in a motion (idle, after a reflex) is held exactly where it is;
* **reflexes**, each naming the robot's own reason (the error flags of the state):

  ================================================  ===================================================
  torque command with ``|tau_J_d + g| > tau_max``   ``tau_J_range_violation``
  torque command jump ``> 1000 N m/s · dt``         ``controller_torque_discontinuity``
  velocity command beyond the joint velocity limit  ``joint_motion_generator_velocity_limits_violation``
  velocity command jump beyond the acceleration     ``joint_motion_generator_velocity_discontinuity``
  acceleration jump beyond the jerk limit           ``joint_motion_generator_acceleration_discontinuity``
  a joint beyond its position limit                 ``joint_position_limits_violation``
  a joint faster than its velocity limit            ``joint_velocity_violation``
  a first position command away from the arm        ``joint_position_motion_generator_start_pose_invalid``
  a contact force above the collision threshold     ``cartesian_reflex``
  20 ticks in a row without a command               ``communication_constraints_violation``
  ================================================  ===================================================

  (the lost-packet count is the server's, :mod:`.server`; a reflex stops the arm at once);
* the **state** each tick (:meth:`ArmBody.fill_state`): q, q̇, τ_J, the end-effector pose
  O_T_EE by forward kinematics in the arm's base frame, gravity O_ddP_O in the base frame
  (from the arm's mounting), the end-effector load (fondue's hand, :mod:`.robot_model`),
  the modes, the errors, the command success rate. All float32 on the wire.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb

from fondue_cli.backends.base import TORQUE, VELOCITY, Command, RobotState
from fondue_cli.backends.sim import ArmSpec, SimBackend
from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot import panda
from fondue_cli.robot.model import build_arm_model, limits_of

from . import protocol as P
from .robot_model import end_effector_load, flange_to_tool

GRAVITY = np.array([0.0, 0.0, -9.81])
#: Relative slack of the firmware's checks on the limits (numerical noise, not a margin).
TOLERANCE = 1e-6

#: what an arm is doing
IDLE, TORQUE_CONTROL, VELOCITY_CONTROL, POSITION_CONTROL = 0, 1, 2, 3


class ArmBody:
    """One emulated Panda: its firmware-side state, commands, checks and wire state."""

    def __init__(self, index: int, spec: ArmSpec, torque_limit_scale: float = 1.0) -> None:
        self.index = index
        self.spec = spec
        R = quat.to_matrix(spec.base_orientation)
        self.gravity_base = R.T @ GRAVITY  # O_ddP_O: gravity in the arm's base frame
        self.model = build_arm_model()  # in the arm's base frame (the robot's "O")
        self.model.gravity.linear = self.gravity_base
        self.data = self.model.createData()
        self.tool = self.model.getFrameId(panda.TOOL_FRAME)
        self.flange = self.model.getFrameId("panda_link8")
        lim = limits_of(spec.robot)  # the emulated robot's (Panda or FR3) limits
        self.tau_max = np.asarray(lim.tau_max, float)
        self.tau_limit = self.tau_max * float(torque_limit_scale)
        self.dq_max = np.asarray(lim.dq_max, float)
        self.ddq_max = np.asarray(lim.ddq_max, float)
        self.dddq_max = np.asarray(lim.dddq_max, float)
        self.dtau_max = np.asarray(panda.DTAU_MAX, float)
        self.q_min, self.q_max = np.asarray(lim.q_min, float), np.asarray(lim.q_max, float)
        self.mode = IDLE
        self.robot_mode = P.RobotMode.IDLE
        self.motion_mode = P.MotionGeneratorMode.IDLE
        self.controller_mode = P.ControllerMode.JOINT_IMPEDANCE
        self.errors = np.zeros(P.N_ERRORS, np.uint8)
        self.reflex_reason = np.zeros(P.N_ERRORS, np.uint8)
        self.q = np.zeros(7)
        self.dq = np.zeros(7)
        self.q_before = np.zeros(7)
        self.dq_before = np.zeros(7)
        self.q_hold = np.zeros(7)
        self.tau_J = np.zeros(7)
        self.tau_J_prev = np.zeros(7)
        self.tau_d = np.zeros(7)
        self.tau_d_prev = np.zeros(7)
        self.dq_c = np.zeros(7)
        self.dq_c_prev = np.zeros(7)
        self.ddq_c_prev = np.zeros(7)
        self.q_c = np.zeros(7)
        self.q_d = np.zeros(7)
        self.g = np.zeros(7)
        self.command = Command(mode=TORQUE)
        self.state = RobotState()
        self.first_command = True
        # configuration the client may set (echoed in the state)
        self.load = end_effector_load()
        self.F_T_NE = flange_to_tool()
        self.NE_T_EE = np.eye(4)
        self.EE_T_K = np.eye(4)
        self.m_load = 0.0
        self.F_x_Cload = np.zeros(3)
        self.I_load = np.zeros((3, 3))
        self.collision_force_upper = np.full(6, 20.0)
        self.collision_torque_upper = np.array([20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0])
        self.joint_impedance = np.array([3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0])
        self.cartesian_impedance = np.array([3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0])
        self.success = 1.0
        self._record = np.zeros(1, P.ROBOT_STATE)
        # writable views of the record's fields (arrays: the field; scalars: a (1,) array)
        self._v = {name: self._record[name][0] if P.ROBOT_STATE[name].shape
                   else self._record[name] for name in P.ROBOT_STATE.names or ()}
        self._static_fields()

    # ------------------------------------------------------------------ configuration

    def _static_fields(self) -> None:
        v = self._v
        L = self.load
        v["m_ee"][...] = L.mass
        v["F_x_Cee"][:] = L.com
        v["I_ee"][:] = L.inertia.T.reshape(9)
        v["F_T_NE"][:] = P.column_major(self.F_T_NE)
        v["NE_T_EE"][:] = P.column_major(self.NE_T_EE)
        v["F_T_EE"][:] = P.column_major(self.F_T_NE @ self.NE_T_EE)
        v["EE_T_K"][:] = P.column_major(self.EE_T_K)
        v["m_load"][...] = self.m_load
        v["F_x_Cload"][:] = self.F_x_Cload
        v["I_load"][:] = self.I_load.T.reshape(9)
        v["O_ddP_O"][:] = self.gravity_base

    def set_load(self, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
        self.m_load, self.F_x_Cload, self.I_load = float(mass), np.asarray(com, float), np.asarray(inertia, float)
        self._static_fields()

    def set_ne_to_ee(self, T: np.ndarray) -> None:
        self.NE_T_EE = np.asarray(T, float)
        self._static_fields()

    def set_ee_to_k(self, T: np.ndarray) -> None:
        self.EE_T_K = np.asarray(T, float)
        self._static_fields()

    # ------------------------------------------------------------------ motions

    @property
    def moving(self) -> bool:
        return self.mode != IDLE

    def start(self, mode: int, controller: P.ControllerMode, motion: P.MotionGeneratorMode) -> None:
        """A Move was accepted: from the next tick the arm follows the commands."""
        self.mode = mode
        self.robot_mode = P.RobotMode.MOVE
        self.motion_mode = motion
        self.controller_mode = controller
        self.reflex_reason[:] = 0
        self.first_command = True
        self.tau_d[:] = 0.0
        self.tau_d_prev[:] = 0.0
        self.dq_c[:] = 0.0
        self.dq_c_prev[:] = self.dq
        self.ddq_c_prev[:] = 0.0
        self.q_c[:] = self.q
        self.q_d[:] = self.q

    def finish(self) -> None:
        """The motion ended (finished, stopped): the brakes hold the arm where it is."""
        self._idle(P.RobotMode.IDLE)

    def reflex(self, error: str) -> None:
        """Abort the motion with the robot's own reason; the arm stops where it is."""
        i = P.ERROR_INDEX[error]
        self.errors[i] = 1
        self.reflex_reason[:] = self.errors
        self._idle(P.RobotMode.REFLEX)

    def recover(self) -> None:
        """Automatic error recovery: clear the errors, back to idle."""
        self.errors[:] = 0
        if self.robot_mode == P.RobotMode.REFLEX:
            self.robot_mode = P.RobotMode.IDLE

    def _idle(self, robot_mode: P.RobotMode) -> None:
        self.mode = IDLE
        self.robot_mode = robot_mode
        self.motion_mode = P.MotionGeneratorMode.IDLE
        self.controller_mode = P.ControllerMode.JOINT_IMPEDANCE
        self.q_hold[:] = self.q
        self.dq[:] = 0.0
        self.tau_d[:] = 0.0

    def accept(self, cmd: np.void) -> str | None:
        """Check one received command against the limits; returns a reflex reason or None.

        ``cmd`` is a :data:`~.protocol.ROBOT_COMMAND` record. On success the command is what
        the next step applies.
        """
        dt = 1e-3
        tol = 1.0 + TOLERANCE
        if self.mode == TORQUE_CONTROL:
            tau = cmd["tau_J_d"]
            if not np.isfinite(tau).all():
                return "tau_J_range_violation"
            if (np.abs(tau - self.tau_d_prev) > self.dtau_max * dt * tol + 1e-9).any():
                return "controller_torque_discontinuity"
            self.tau_d[:] = tau
            return None
        if self.mode == VELOCITY_CONTROL:
            dq_c = cmd["dq_c"]
        else:
            q_c = cmd["q_c"]
            if not np.isfinite(q_c).all():
                return "joint_motion_generator_position_limits_violation"
            if (q_c < self.q_min).any() or (q_c > self.q_max).any():
                return "joint_motion_generator_position_limits_violation"
            if self.first_command and (np.abs(q_c - self.q) > 1e-3).any():
                return "joint_position_motion_generator_start_pose_invalid"
            dq_c = (q_c - self.q_c) / dt if not self.first_command else np.zeros(7)
        if not np.isfinite(dq_c).all() or (np.abs(dq_c) > self.dq_max * tol).any():
            return "joint_motion_generator_velocity_limits_violation"
        ddq = (dq_c - self.dq_c_prev) / dt
        if (np.abs(ddq) > self.ddq_max * tol + 1e-6).any():
            return "joint_motion_generator_velocity_discontinuity"
        if (np.abs(ddq - self.ddq_c_prev) > self.dddq_max * dt * tol + 1e-6).any():
            return "joint_motion_generator_acceleration_discontinuity"
        q_d = self.q_d + dq_c * dt
        if (q_d < self.q_min).any() or (q_d > self.q_max).any():
            return "joint_motion_generator_position_limits_violation"
        self.q_d[:] = q_d
        self.dq_c[:] = dq_c
        if self.mode == POSITION_CONTROL:
            self.q_c[:] = cmd["q_c"]
        return None

    def commit(self) -> None:
        """The accepted command becomes the reference of the next rate checks."""
        self.first_command = False
        if self.mode == TORQUE_CONTROL:
            self.tau_d_prev[:] = self.tau_d
        else:
            self.ddq_c_prev[:] = (self.dq_c - self.dq_c_prev) / 1e-3
            self.dq_c_prev[:] = self.dq_c

    # ------------------------------------------------------------------ physics

    def gravity(self, q: np.ndarray) -> np.ndarray:
        np.copyto(self.g, pin.computeGeneralizedGravity(self.model, self.data, q))
        return self.g

    def prepare(self, sim: SimBackend) -> str | None:
        """Before the step: what the joints get (torque, servo, brakes); a reflex or None."""
        cmd = self.command
        if self.mode == TORQUE_CONTROL:
            tau = self.tau_d + self.gravity(self.q)
            if (np.abs(tau) > self.tau_limit * (1.0 + TOLERANCE)).any():
                return "tau_J_range_violation"
            cmd.mode = TORQUE
            cmd.tau[:] = tau
        elif self.mode in (VELOCITY_CONTROL, POSITION_CONTROL):
            cmd.mode = VELOCITY
            if self.mode == VELOCITY_CONTROL:
                cmd.dq[:] = self.dq_c
            else:  # the joint position interface: reach q_c at the end of the step
                np.subtract(self.q_c, self.q, out=cmd.dq)
                cmd.dq /= 1e-3
        else:  # brakes: hold (gravity compensated for the step, then reset exactly)
            cmd.mode = TORQUE
            cmd.tau[:] = self.gravity(self.q_hold)
        sim.write(self.index, cmd)
        np.copyto(self.q_before, self.q)
        np.copyto(self.dq_before, self.dq)
        return None

    def after(self, sim: SimBackend) -> str | None:
        """After the step: read the joints, check the limits; a reflex or None."""
        st = self.state
        if self.mode == IDLE:
            sim.reset(self.index, self.q_hold)
        elif self.mode == TORQUE_CONTROL:  # continuous joints (see the module docstring)
            sim.read(self.index, st)
            st.q[:] = self.dq_before
            st.q += st.dq
            st.q *= 0.5e-3
            st.q += self.q_before
            sim.reset(self.index, st.q, st.dq)
        sim.read(self.index, st)
        np.copyto(self.tau_J_prev, self.tau_J)
        np.copyto(self.q, st.q)
        np.copyto(self.dq, st.dq)
        if self.mode == IDLE:
            self.tau_J[:] = self.gravity(self.q)
            return None
        np.copyto(self.tau_J, st.tau)
        if (self.q < self.q_min).any() or (self.q > self.q_max).any():
            return "joint_position_limits_violation"
        if (np.abs(self.dq) > self.dq_max * (1.0 + 1e-3)).any():
            return "joint_velocity_violation"
        return None

    def contact_force(self, sim: SimBackend) -> float:
        """The largest normal force (N) of a contact of this arm with anything (0 if none)."""
        body = sim.arms[self.index].body
        best = 0.0
        for c in pb.getContactPoints(bodyA=body, physicsClientId=sim.cid):
            if c[9] > best and c[2] != body:
                best = c[9]
        return best

    # ------------------------------------------------------------------ the wire

    def fill_state(self, message_id: int, success_rate: float) -> np.ndarray:
        """The UDP state of this tick (a 1-element :data:`~.protocol.ROBOT_STATE` array)."""
        v = self._v
        q, dq = self.q, self.dq
        v["message_id"][...] = message_id
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        T_flange = pin.updateFramePlacement(model, data, self.flange).homogeneous
        T_ee = T_flange @ self.F_T_NE @ self.NE_T_EE
        O_T_EE = P.column_major(T_ee)
        v["O_T_EE"][:] = O_T_EE
        v["O_T_EE_d"][:] = O_T_EE
        v["O_T_EE_c"][:] = O_T_EE
        v["q"][:] = q
        v["dq"][:] = dq
        v["theta"][:] = q
        v["dtheta"][:] = dq
        v["tau_J"][:] = self.tau_J
        v["dtau_J"][:] = (self.tau_J - self.tau_J_prev) / 1e-3
        if self.mode == VELOCITY_CONTROL or self.mode == POSITION_CONTROL:
            v["q_d"][:] = self.q_d
            v["dq_d"][:] = self.dq_c
            v["ddq_d"][:] = self.ddq_c_prev
        else:
            v["q_d"][:] = q
            v["dq_d"][:] = dq
            v["ddq_d"][:] = 0.0
        v["tau_J_d"][:] = self.tau_d
        v["elbow"][:] = (q[2], -1.0 if q[3] < 0 else 1.0)
        v["elbow_d"][:] = v["elbow"]
        v["elbow_c"][:] = v["elbow"]
        v["motion_generator_mode"][...] = int(self.motion_mode)
        v["controller_mode"][...] = int(self.controller_mode)
        v["robot_mode"][...] = int(self.robot_mode)
        v["errors"][:] = self.errors
        v["reflex_reason"][:] = self.reflex_reason
        v["control_command_success_rate"][...] = success_rate
        return self._record


class World:
    """The emulated arms in one PyBullet world (see the module docstring).

    Args:
        specs: where each arm stands (the task's bases, or a default layout).
        objects: scene objects that become collision bodies (the task's).
        q0: initial configuration of every arm (default: the Panda's ready pose).
        torque_limit_scale: the torque reflex fires at this fraction of the Panda's torque
            limits (1.0 = the robot's; smaller to provoke the reflex in tests).
        model_error, seed: the simulator's joint friction and torque noise (``--model-error``).
    """

    def __init__(self, specs: list[ArmSpec], objects=(), q0: np.ndarray | None = None,
                 torque_limit_scale: float = 1.0, model_error: float = 0.0, seed: int = 0) -> None:
        self.sim = SimBackend(specs, dt=1e-3, objects=objects, model_error=model_error, seed=seed)
        self.arms = [ArmBody(i, spec, torque_limit_scale) for i, spec in enumerate(specs)]
        q0 = panda.READY_Q if q0 is None else q0
        for a in self.arms:
            self.sim.reset(a.index, np.asarray(q0, float))
            a.q[:] = q0
            a.q_hold[:] = q0
            a.tau_J[:] = a.gravity(a.q)

    def step(self) -> list[str | None]:
        """Advance 1 ms; per arm, the reflex reason that stopped it during this tick, or None."""
        sim = self.sim
        reasons: list[str | None] = [a.prepare(sim) for a in self.arms]
        for a, r in zip(self.arms, reasons):
            if r is not None:  # never applied: hold it instead
                a.reflex(r)
                a.prepare(sim)
        sim.step()
        for i, a in enumerate(self.arms):
            moving = a.moving
            r = a.after(sim)
            if r is None and moving:
                force = a.contact_force(sim)
                if force > float(np.max(a.collision_force_upper[:3])):
                    r = "cartesian_reflex"
            if r is not None and reasons[i] is None:
                a.reflex(r)
                reasons[i] = r
        return reasons

    def close(self) -> None:
        self.sim.close()


def default_layout(n: int) -> list[ArmSpec]:
    """Where the emulated arms stand without a task: one at the origin, or side by side like
    the FondueBot (0.9 m apart along y), all upright."""
    if n == 1:
        positions = [np.zeros(3)]
    else:
        positions = [np.array([0.0, 0.45 - 0.9 * i, 0.0]) for i in range(n)]
    return [ArmSpec(f"arm{i + 1}", p, np.array([1.0, 0.0, 0.0, 0.0])) for i, p in enumerate(positions)]

