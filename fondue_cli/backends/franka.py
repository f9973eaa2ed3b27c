"""The real-robot backend: Franka Pandas through pylibfranka (libfranka 0.21) at 1 kHz.

:class:`FrankaBackend` implements the backend protocol (:mod:`.base`) around libfranka's
"active control" interface: ``ctrl = robot.start_torque_control()`` (osc, mpc) or
``start_joint_velocity_control`` (ik), then per cycle ``writeOnce`` and ``readOnce``. The run
loop's cycle maps onto it as:

* ``read(i)``: the state of arm i that the last ``readOnce`` returned (before the motion
  starts, a fresh ``read_once``). ``t`` is the backend's control time: 0 at the first cycle,
  then advanced by the robot's own period each step (1 ms, 2 ms when a cycle was missed), so
  the trackers sample the plan at the robot's time;
* ``write(i, cmd)``: the first one starts the motion of *every* arm (in the command's mode),
  so that all arms begin together; then the Panda's limits are enforced before anything leaves
  (torque: |τ| ≤ τ_max on the total joint torque, then the robot's gravity removed — the robot
  adds g(q) itself, computed here with fondue's own Pinocchio model of the arm — and the change
  per cycle kept within 1000 N m/s; velocity: |q̇| ≤ 95 % of the limit and slowing down
  near a position limit, acceleration ≤ 95 % and jerk ≤ 95 % of the Panda's);
* ``step()``: ``writeOnce`` every arm's command, then ``readOnce`` every arm: two arms advance
  together, on one cycle of this loop;
* ``close()``: winds down what still moves, finishes each motion (``motion_finished``) and
  disconnects.

Before moving, every arm is checked (reachable, FCI answers, not in reflex — ``recover=True``
runs the automatic error recovery —, gravity as the task mounts the arm, libfranka's model
against fondue's) and given safe collision thresholds.

Real-time discipline: the per-cycle work is the tracker step (the run loop's) and this
module's write — a few array operations (:mod:`.franka_limits`) and one Pinocchio gravity
call; timing goes into preallocated arrays (:mod:`.franka_timing`), nothing is formatted or
allocated per cycle. Every pylibfranka call runs under a deadline of the :mod:`.fci.watchdog`
process (pylibfranka blocks without a deadline and keeps the GIL). A reflex, a lost connection
or a silent robot raises :class:`~.franka_fault.RobotFault` (exit code 4) whose message
carries the robot's own reason (:mod:`.franka_fault`).

Real-time scheduling (:func:`.franka_link.scheduling`): libfranka's
``RealtimeConfig.kEnforce`` (SCHED_FIFO, needs a PREEMPT_RT kernel and rtprio rights) for
robots on the network; ``kIgnore`` for loopback addresses (the emulator) or with
``realtime="ignore"``.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from fondue_cli.errors import FondueError
from fondue_cli.robot.model import PandaModel, identify

from .base import TORQUE, VELOCITY, Command, Contact, Discretization, RobotState
from .fci.client import HandshakeError, probe
from .fci.protocol import SERVER_VERSIONS, VERSION
from .fci.watchdog import Watchdog
from .franka_fault import RobotFault, one_line, reflex_errors, robot_fault
from .franka_limits import CommandLimits
from .franka_link import peer_closed, pylibfranka, restore_scheduler, scheduling, tcp_fds, thread_scheduler
from .franka_timing import CycleTimes

_clock = time.perf_counter

#: Collision thresholds set before moving (libfranka's examples' defaults, N m and N): the
#: robot reflexes when the estimated external torque / force exceeds the upper ones.
COLLISION_TORQUE = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
COLLISION_FORCE = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
#: Joint impedance of the robot's internal controller in joint velocity control (N m/rad).
JOINT_IMPEDANCE = (3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0)

#: Deadlines (s) of the pylibfranka calls (the watchdog aborts the connection after them).
TIMEOUT_CONNECT = 10.0
TIMEOUT_COMMAND = 3.0
TIMEOUT_CYCLE = 1.5

_GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass
class _Arm:
    """One robot: its connection, state cache and command path."""

    index: int
    name: str
    address: str
    model: PandaModel
    limits: CommandLimits
    data: Any = None
    robot: Any = None
    ctrl: Any = None
    slot: int = -1
    tcp_fd: int = -1
    mode: int | None = None
    server_version: int | None = None
    start_mode: str = ""
    recovered: bool = False
    gravity_difference: float | None = None
    faulted: bool = False
    finished: bool = False
    q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(7))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(7))
    g: np.ndarray = field(default_factory=lambda: np.zeros(7))
    damping: np.ndarray = field(default_factory=lambda: np.zeros(7))  # the wind-down's torque
    command: Any = None
    answered: bool = False  # the state last read has been answered by a command
    t_read: float = 0.0  # when it came (perf_counter)
    success: float = 1.0
    robot_ms: int = 0


class FrankaBackend:
    """One or two (or more) Pandas through pylibfranka (see the module docstring).

    Args:
        robots: ``{arm name: address}`` in the task's arm order.
        models: fondue's model of each arm at its base (the task's placement), nominal: its
            gravity is what the robot adds, and what is taken out of the commanded torque.
        realtime: ``"enforce"``, ``"ignore"`` or ``"auto"`` (ignore for loopback addresses).
        recover: run the automatic error recovery of an arm found in reflex at the start.
        check_mounting: refuse an arm whose gravity (O_ddP_O) is not where its model's base
            placement puts it (off for ``fondue check``, which knows no task).
        log: ``log(line)`` for what happens once (connections, recoveries): not per cycle.
        capacity: cycles of timing statistics preallocated (grows by doubling).
    """

    name = "franka"

    def __init__(self, robots: dict[str, str], models: dict[str, PandaModel], *, dt: float = 1e-3,
                 realtime: str = "auto", recover: bool = False, log=None,
                 capacity: int = 1 << 16, probe_timeout: float = 2.0, check_mounting: bool = True) -> None:
        if abs(dt - 1e-3) > 1e-12:
            raise FondueError(f"the Franka backend runs at the robot's 1 kHz: the task's dt must be "
                              f"0.001 s, not {dt:g} s", exit_code=2)
        self.dt = 1e-3
        self.discretization = Discretization(self.dt, semi_implicit=False)
        self.arm_names = tuple(robots)
        self._log = log or (lambda line: None)
        self.recover_on_start = recover
        self.check_mounting = check_mounting
        self.realtime, self.realtime_why = scheduling(realtime, robots.values())
        self.arms = [_Arm(i, n, a, models[n], CommandLimits(self.dt, models[n].limits))  # the robot's limits
                     for i, (n, a) in enumerate(robots.items())]
        for a in self.arms:
            a.data = a.model.model.createData()
        self._t = 0.0
        self._running = False
        self._closed = False
        self.fault: RobotFault | None = None
        self._timing = CycleTimes(len(self.arms), capacity)
        self._wd = Watchdog()
        self._scheduler = thread_scheduler()  # put back at teardown (libfranka may raise it)
        try:
            self._connect(probe_timeout)
        except BaseException:
            self._teardown()
            raise

    # ------------------------------------------------------------------ connection

    def _connect(self, probe_timeout: float) -> None:
        fr = pylibfranka()
        rt = fr.RealtimeConfig.kEnforce if self.realtime == "enforce" else fr.RealtimeConfig.kIgnore
        for a in self.arms:
            who = f"arm '{a.name}' ({a.address})"
            try:
                p = probe(a.address, timeout=probe_timeout)
            except HandshakeError as e:
                raise FondueError(f"{who}: {e.message}", exit_code=1) from None
            a.server_version = p.server_version
            if not p.compatible:
                theirs = SERVER_VERSIONS.get(p.server_version, "not in libfranka's compatibility table")
                raise FondueError(
                    f"{who}: the robot speaks FCI protocol version {p.server_version} ({theirs}); "
                    f"pylibfranka {fr.__version__} speaks {VERSION} only ({SERVER_VERSIONS[VERSION]}): "
                    "update the robot's system in Desk; fondue pins this pylibfranka (docs/franka.md, "
                    "'Which robots')", exit_code=1)
            found = identify(p.limits["q_min"], p.limits["q_max"], p.limits["dq_max"]) if p.limits else None
            if found is not None and found != a.model.robot:
                raise FondueError(
                    f"{who}: the robot is {'an FR3' if found == 'fr3' else 'a Panda'} (its URDF's joint limits), "
                    f"the task's arm is robot: {a.model.robot}: write robot: {found} on arm '{a.name}' in the "
                    "task, so that fondue keeps the robot's own limits", exit_code=1)
            if found is None:
                self._log(f"{who}: warning: its URDF's joint limits are neither a Panda's nor an FR3's; "
                          f"fondue keeps the {a.model.robot}'s")
            a.slot = self._wd.slot(who)
            before = set(tcp_fds(a.address))
            self._wd.arm(a.slot, TIMEOUT_CONNECT)
            try:
                a.robot = fr.Robot(a.address, rt)
            except fr.RealtimeException as e:
                raise FondueError(
                    f"{who}: real-time scheduling is enforced ({self.realtime_why}) and libfranka "
                    f"could not get it ({one_line(e)}): run on a PREEMPT_RT kernel as a user allowed real-time "
                    "priority (docs/franka.md), or pass --realtime ignore to run without it "
                    "(cycles may then be missed)", exit_code=1) from None
            except (fr.NetworkException, fr.FrankaException, RuntimeError) as e:
                raise FondueError(f"{who}: libfranka could not connect: {one_line(e)}",
                                  exit_code=1) from None
            finally:
                self._wd.disarm(a.slot)
            new = [fd for fd in tcp_fds(a.address) if fd not in before]
            if new:
                a.tcp_fd = new[0]
                self._wd.register(a.slot, new[0])
            self._log(f"{who}: connected (FCI protocol v{p.server_version}, real-time "
                      f"scheduling {self.realtime}: {self.realtime_why})")
        for a in self.arms:
            self._prepare(a)

    def _call(self, a: _Arm, what: str, fn, *args, timeout: float | None = None):
        """``fn(*args)`` under the watchdog; a failure becomes a :class:`RobotFault`."""
        timeout = TIMEOUT_COMMAND if timeout is None else timeout
        self._wd.arm(a.slot, timeout)
        try:
            return fn(*args)
        except Exception as e:  # pylibfranka's exceptions, turned into messages
            raise self._fault(a, e, what, timeout) from None
        finally:
            self._wd.disarm(a.slot)

    def _prepare(self, a: _Arm) -> None:
        """Check one arm before moving it and configure it (see the module docstring)."""
        fr = pylibfranka()
        who = f"arm '{a.name}' ({a.address})"
        st = self._call(a, "reading the state", a.robot.read_once)
        mode = st.robot_mode
        a.start_mode = str(mode.name).lower()
        errors = str(st.current_errors) if st.current_errors else ""
        if mode == fr.RobotMode.Reflex or (errors and mode != fr.RobotMode.Move):
            last = str(st.last_motion_errors) if st.last_motion_errors else errors
            if not self.recover_on_start:
                raise FondueError(f"{who}: the robot is in reflex mode after its last motion "
                                  f"(errors: {last or 'none reported'}): run with --recover to run "
                                  "the automatic error recovery, or clear it in Desk", exit_code=4)
            self._call(a, "the automatic error recovery", a.robot.automatic_error_recovery)
            a.recovered = True
            self._log(f"{who}: automatic error recovery done (was: {last})")
            st = self._call(a, "reading the state", a.robot.read_once)
            mode = st.robot_mode
        if mode == fr.RobotMode.UserStopped:
            raise FondueError(f"{who}: the user stop is pressed: release it before running",
                              exit_code=4)
        if mode == fr.RobotMode.Guiding:
            raise FondueError(f"{who}: the robot is in guiding mode (hand guiding): release the "
                              "pilot buttons and let it return to idle", exit_code=4)
        if mode == fr.RobotMode.Move:
            raise FondueError(f"{who}: the robot is already moving (another client is controlling "
                              "it?)", exit_code=4)
        if mode != fr.RobotMode.Idle:
            raise FondueError(f"{who}: the robot is not ready (mode {mode.name}): open the brakes "
                              "and activate FCI in Desk", exit_code=4)
        self._cache(a, st)
        # the arm's mounting: the robot's gravity must be where the task mounts the arm
        g_robot = np.asarray(st.O_ddP_O, float)
        base_R = a.model.base.rotation
        g_task = base_R.T @ _GRAVITY
        if self.check_mounting and (np.linalg.norm(g_robot) < 1.0 or np.dot(g_robot, g_task) / (
                np.linalg.norm(g_robot) * 9.81) < math.cos(math.radians(5.0))):
            raise FondueError(
                f"{who}: the robot reports gravity ({_vec(g_robot)}) m/s² in its base frame, but "
                f"the task mounts the arm so that it is ({_vec(g_task)}): fix the arm's base "
                "orientation in the task, or the mounting in Desk", exit_code=2)
        # libfranka's dynamics (the robot's URDF and end-effector load) against fondue's model
        lib = self._call(a, "loading the model", a.robot.load_model)
        g_lib = np.asarray(lib.gravity(st), float)
        a.gravity_difference = float(np.abs(g_lib - self._gravity(a, a.q)).max())
        if a.gravity_difference > 0.5:
            self._log(f"{who}: warning: libfranka's gravity model differs from fondue's by up to "
                      f"{a.gravity_difference:.2f} N m (another end effector or load configured in "
                      "Desk?); the robot compensates its own, fondue's trackers use fondue's")
        self._call(a, "setting the collision behaviour", a.robot.set_collision_behavior,
                   list(COLLISION_TORQUE), list(COLLISION_TORQUE), list(COLLISION_FORCE),
                   list(COLLISION_FORCE))
        self._call(a, "setting the joint impedance", a.robot.set_joint_impedance, list(JOINT_IMPEDANCE))

    # ------------------------------------------------------------------ protocol

    @property
    def time(self) -> float:
        return self._t

    def read(self, arm: int, state: RobotState) -> None:
        """Arm ``arm``'s newest state: once its last state was answered, this waits for the
        next one (``readOnce``); before the motion, a fresh ``read_once``."""
        a = self.arms[arm]
        if not self._running:
            st = self._call(a, "reading the state", a.robot.read_once)
            self._cache(a, st)
        elif a.answered:
            self._read_once(a)
        state.q[:] = a.q
        state.dq[:] = a.dq
        state.tau[:] = a.tau
        state.t = self._t

    def write(self, arm: int, command: Command) -> None:
        """Check the command against the Panda's limits and send it at once (``writeOnce``):
        each arm's command answers its own newest state."""
        if not self._running:
            self._start(command.mode)
        a = self.arms[arm]
        if command.mode != a.mode:
            raise FondueError(f"arm '{a.name}': the controller changed from "
                              f"{'torque' if a.mode == TORQUE else 'velocity'} to another mode "
                              "during a motion", exit_code=70)
        if a.mode == TORQUE:
            self._torque(a, command.tau)
        else:
            self._velocity(a, command.dq)
        self._send(a)

    def _read_once(self, a: _Arm) -> None:
        """``readOnce`` of a running arm, with its period, success rate and timing."""
        wd = self._wd
        wd.arm(a.slot, TIMEOUT_CYCLE)
        try:
            st, period = a.ctrl.readOnce()
        except Exception as e:
            raise self._fault(a, e, "waiting for the next state", TIMEOUT_CYCLE) from None
        finally:
            wd.disarm(a.slot)
        now = _clock()
        a.q[:] = st.q
        a.dq[:] = st.dq
        a.tau[:] = st.tau_J
        a.success = st.control_command_success_rate
        a.answered = False
        ms = int(period.to_sec() * 1000.0 + 0.5)
        self._timing.state(a.index, ms, a.success, now - a.t_read if a.t_read > 0.0 else 0.0)
        if a.index == 0 and ms > 1:  # missed cycles: the robot's time went on (step() counted one)
            self._t += (ms - 1) * self.dt
        a.t_read = now

    def _send(self, a: _Arm) -> None:
        """``writeOnce`` of the arm's command (the work since its state came is timed)."""
        wd = self._wd
        self._timing.command(a.index, _clock() - a.t_read)
        wd.arm(a.slot, TIMEOUT_CYCLE)
        try:
            a.ctrl.writeOnce(a.command)
        except Exception as e:
            raise self._fault(a, e, "sending a command", TIMEOUT_CYCLE) from None
        finally:
            wd.disarm(a.slot)
        a.answered = True

    def _torque(self, a: _Arm, tau: np.ndarray) -> None:
        """τ within the Panda's torque limits, the robot's gravity taken out (:mod:`.franka_limits`)."""
        a.command.tau_J = a.limits.torque(tau, self._gravity(a, a.q))

    def _velocity(self, a: _Arm, dq: np.ndarray) -> None:
        """q̇ within the Panda's velocity, acceleration and jerk limits (:mod:`.franka_limits`)."""
        a.command.dq = a.limits.velocity(a.q, dq)

    def step(self) -> None:
        """One control period: the commands are out (:meth:`write`); the next :meth:`read` of
        each arm waits for its next state."""
        self._t += self.dt
        if self._running:
            self._timing.advance()

    def contact(self) -> Contact | None:
        return None  # the robot's own collision detection reflexes (RobotFault)

    def close(self, recover: bool = False) -> None:
        """Wind down and finish every motion, then disconnect; ``recover``: the automatic error
        recovery of an arm that a reflex stopped (before disconnecting)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._running:
                self._wind_down()
                for a in self.arms:
                    if a.ctrl is not None and not a.faulted and not a.finished:
                        self._finish(a)
            if recover:
                for a in self.arms:
                    if a.faulted and a.robot is not None and self.fault is not None \
                            and self.fault.kind == "reflex" and self.fault.arm == a.name:
                        self._recover(a)
        finally:
            self._teardown()
            if getattr(self, "_gc_was_enabled", False):
                gc.enable()

    # ------------------------------------------------------------------ motions

    def _start(self, mode: int) -> None:
        """Start the motion of every arm in ``mode``, then read each one's state (the first
        command answers it, as libfranka's read-then-write loop does)."""
        fr = pylibfranka()
        # no cyclic garbage collection during the motion: a full collection can take tens of
        # milliseconds (20 missed commands stop the robot); reference counting goes on
        self._gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.disable()
        for a in self.arms:
            a.mode = mode
            if mode == TORQUE:
                a.command = fr.Torques([0.0] * 7)
                a.ctrl = self._call(a, "starting torque control", a.robot.start_torque_control)
            elif mode == VELOCITY:
                a.command = fr.JointVelocities([0.0] * 7)
                a.ctrl = self._call(a, "starting joint velocity control",
                                    a.robot.start_joint_velocity_control, fr.ControllerMode.JointImpedance)
            else:
                raise ValueError(mode)
        for a in self.arms:
            st, _ = self._call(a, "reading the first state of the motion", a.ctrl.readOnce,
                               timeout=TIMEOUT_CYCLE)
            self._cache(a, st)
            a.t_read = _clock()
            a.answered = False
            a.limits.reset()  # the robot's command before the motion
        self._running = True

    def _wind_down(self, seconds: float = 1.0) -> None:
        """Bring the arms that still run to rest (after a fault of another arm, or a close in
        the middle of a motion): damping torque / velocity ramp, then they can finish."""
        live = [a for a in self.arms if a.ctrl is not None and not a.faulted and not a.finished]
        zero = np.zeros(7)
        for _ in range(int(seconds / self.dt)):
            live = [a for a in live if not a.faulted]
            if not live or all(np.abs(a.dq).max() < 1e-3 and (a.mode == TORQUE or np.abs(a.limits.v_prev).max() < 1e-6)
                               for a in live):
                return
            for a in live:
                try:
                    if a.answered:
                        self._read_once(a)
                    if a.mode == TORQUE:
                        a.damping[:] = self._gravity(a, a.q) - 20.0 * (a.model.limits.tau_max / 87.0) * a.dq
                        self._torque(a, a.damping)
                    else:
                        self._velocity(a, zero)
                    self._send(a)
                except RobotFault as f:
                    self._log(f.message)

    def _finish(self, a: _Arm) -> None:
        """The last command, with ``motion_finished``: the robot ends the motion and holds."""
        try:
            if a.answered:  # the last command answers the newest state
                self._read_once(a)
            if a.mode == VELOCITY:
                a.command.dq = [0.0] * 7
            a.command.motion_finished = True
            self._call(a, "finishing the motion", a.ctrl.writeOnce, a.command)
            a.finished = True
        except RobotFault as f:
            if self.fault is None:
                self.fault = f
            self._log(f.message)

    def _recover(self, a: _Arm) -> None:
        who = f"arm '{a.name}' ({a.address})"
        a.ctrl = None  # the aborted motion (its destructor has nothing left to stop)
        try:
            self._call(a, "the automatic error recovery", a.robot.automatic_error_recovery)
            a.recovered = True
            self._log(f"{who}: automatic error recovery done: the robot is ready again")
        except RobotFault as f:
            self._log(f"{who}: the automatic error recovery failed: {f.robot_message or f.message}")

    def _teardown(self) -> None:
        for a in self.arms:
            if a.slot < 0:
                continue
            self._wd.arm(a.slot, TIMEOUT_COMMAND)
            try:
                a.ctrl = None  # an unfinished motion is cancelled here (StopMove)
                a.robot = None
            except Exception:  # nothing more to do with a dead connection
                pass
            finally:
                self._wd.disarm(a.slot)
        self._wd.close()
        restore_scheduler(self._scheduler)

    def __del__(self) -> None:
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ helpers

    def _cache(self, a: _Arm, st) -> None:
        a.q[:] = st.q
        a.dq[:] = st.dq
        a.tau[:] = st.tau_J
        a.success = st.control_command_success_rate
        a.robot_ms = int(st.time.to_sec() * 1000.0 + 0.5)

    def _gravity(self, a: _Arm, q: np.ndarray) -> np.ndarray:
        np.copyto(a.g, pin.computeGeneralizedGravity(a.model.model, a.data, q))
        return a.g

    def _fault(self, a: _Arm, exc: Exception, what: str, timeout: float, record: bool = True) -> RobotFault:
        """The exception of a pylibfranka call as a :class:`RobotFault` (robot's words kept,
        :func:`.franka_fault.robot_fault`); the arm has faulted, and (``record``) the backend
        with it unless it had already."""
        f = robot_fault(pylibfranka(), exc, arm=a.name, address=a.address, what=what, t=self._t,
                        running=self._running, timeout=timeout,
                        tripped=a.slot >= 0 and self._wd.tripped(a.slot),
                        peer_closed=lambda: (a.slot >= 0 and self._wd.peer_closed(a.slot)) or peer_closed(a.tcp_fd),
                        last_errors=lambda: self._last_motion_errors(a))
        a.faulted = True
        if record and self.fault is None:
            self.fault = f
        return f

    def _last_motion_errors(self, a: _Arm) -> list[str]:
        """The reflex's reason from the robot's state (when libfranka's message has none)."""
        if a.robot is None:
            return []
        self._wd.arm(a.slot, 1.0)
        try:
            st = a.robot.read_once()
            return reflex_errors(str(st.last_motion_errors))
        except Exception:  # only a better message was at stake
            return []
        finally:
            self._wd.disarm(a.slot)

    # ------------------------------------------------------------------ figures

    @property
    def cycle_times(self) -> np.ndarray:
        """Seconds from each cycle's state to the next (arm 0), one per step of the motion so
        far (0 for the first); a read-only view."""
        return self._timing.cycle_times

    def realtime_figures(self, steps: slice | None = None) -> dict[str, Any]:
        """Cycle-time distribution, missed cycles and the robot's command success rate
        (:meth:`.franka_timing.CycleTimes.realtime_figures`)."""
        return self._timing.realtime_figures(self.arm_names, self.realtime, self.realtime_why, steps)

    def robots_figures(self) -> dict[str, Any]:
        return {a.name: {"address": a.address, "fci_protocol": a.server_version,
                         "mode_at_start": a.start_mode, "recovered": a.recovered,
                         "gravity_model_difference_nm": a.gravity_difference}
                for a in self.arms}


def _vec(v) -> str:
    return ", ".join(f"{float(x):.2f}" for x in v)
