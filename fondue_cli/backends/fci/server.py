"""The FCI emulator's network side: what the real libfranka client connects to.

One :class:`FCIServer` serves every arm of a :class:`~.bridge.World` from one thread:
arm ``i`` listens on TCP ``ADDRESS_i:1337`` (libfranka has no port option, so each arm gets
its own loopback address, 127.0.0.1, 127.0.0.2, ...) and streams its UDP state from
``ADDRESS_i`` to the port the client named in Connect.

The clock (one for all arms, so two arms run in lockstep on it):

* ``wall``: a tick every millisecond of wall time, like the robot. A state a client did not
  answer before the next tick is a lost packet; the robot keeps the last command; 20 lost in a
  row abort the motion (``communication_constraints_violation``).
* ``lockstep``: deterministic and as fast as the client. Once an arm's client has sent the
  first command of a motion, the next tick waits for every such arm's answer to the last state
  (or ``lockstep_timeout`` s of wall time, then the tick counts as lost). Without a running
  motion (or before an arm's first command: the other arms' Move handshakes need ticks; no
  lost packets are counted then) the clock ticks at wall rate, so that reads see time pass.
  An arm whose answer came late (a state arrived just after its client read) skips one state:
  libfranka reads the newest state *available*, so the one it had not read is then current
  and the arm is back in step, instead of answering one state late for ever. Each arm's
  ``message_id`` (its robot time) advances by one per state it is sent, so a skipped state is
  no missed cycle.

Per tick: take each moving arm's newest command (the robot's checks in
:meth:`~.bridge.ArmBody.accept`), step the physics, then send every connected arm its state.
The TCP side answers Connect, GetRobotModel, Move (MotionStarted, then Success when the client
finishes, ReflexAborted on a reflex, Preempted on StopMove), StopMove, the setters and
AutomaticErrorRecovery, as the robot does, rejecting what the robot rejects (a Move during a
motion or in reflex, a setter during a motion).

Faults for tests (``--fault``, times in seconds after the first motion started):
``silent@T`` (stop answering and streaming, connections left open: a hung robot),
``drop-tcp@T`` (close every TCP connection), ``ignore:COMMAND`` (never answer that TCP command,
e.g. ``ignore:set_collision_behavior``), ``torque-limit:F`` (the torque reflex at F × the
Panda's limits).
"""

from __future__ import annotations

import errno
import ipaddress
import selectors
import socket
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.errors import FondueError

from . import protocol as P
from .bridge import POSITION_CONTROL, TORQUE_CONTROL, VELOCITY_CONTROL, ArmBody, World
from .robot_model import fci_urdf

LOST_IN_A_ROW_REFLEX = 20
SUCCESS_WINDOW = 100

COMMAND_NAMES = {c: c.name.lower() for c in P.Command}


@dataclass
class Fault:
    """One injected fault (see the module docstring)."""

    kind: str  # silent | drop-tcp | ignore | torque-limit
    at_s: float = 0.0
    arg: str = ""

    @classmethod
    def parse(cls, text: str) -> Fault:
        t = text.strip()
        for kind in ("silent", "drop-tcp"):
            if t == kind or t.startswith(kind + "@"):
                at = t[len(kind) + 1:] if "@" in t else "0"
                try:
                    return cls(kind, float(at))
                except ValueError:
                    break
        if t.startswith("ignore:"):
            name = t.split(":", 1)[1].strip().lower().replace("-", "_")
            if name in COMMAND_NAMES.values():
                return cls("ignore", 0.0, name)
            raise FondueError(f"--fault {text}: unknown command {name!r}; one of "
                              + ", ".join(sorted(COMMAND_NAMES.values())), exit_code=2)
        if t.startswith("torque-limit:"):
            try:
                f = float(t.split(":", 1)[1])
                if 0.0 < f <= 1.0:
                    return cls("torque-limit", 0.0, repr(f))
            except ValueError:
                pass
            raise FondueError(f"--fault {text}: torque-limit takes a fraction in (0, 1], e.g. "
                              "torque-limit:0.3", exit_code=2)
        raise FondueError(f"--fault {text}: not a fault; use silent@SECONDS, drop-tcp@SECONDS, "
                          "ignore:COMMAND or torque-limit:FRACTION", exit_code=2)


@dataclass
class Link:
    """The network side of one arm."""

    index: int
    address: str
    listener: socket.socket
    udp: socket.socket
    conn: socket.socket | None = None
    peer: str = ""
    rbuf: bytearray = field(default_factory=bytearray)
    client_udp: tuple[str, int] | None = None
    move_id: int | None = None
    message_id: int = 0  # of the last state sent (the arm's robot time, ms)
    last_sent_id: int = 0
    awaiting: bool = False  # that state is not answered yet
    commanding: bool = False  # the client sent a command in this motion
    resync: bool = False  # lockstep: a late answer; skip one state so the client catches up
    fresh: bool = False  # a command arrived since the last tick
    fresh_on_time: bool = False  # ... and one of them answered the last state
    finish: bool = False  # ... and it finishes the motion
    last_command_id: int = 0
    lost_in_row: int = 0
    window: np.ndarray = field(default_factory=lambda: np.ones(SUCCESS_WINDOW, bool))
    window_i: int = 0
    commands: int = 0
    lost: int = 0

    def success_rate(self) -> float:
        return float(self.window.mean())

    def mark(self, ok: bool) -> None:
        self.window[self.window_i] = ok
        self.window_i = (self.window_i + 1) % SUCCESS_WINDOW


def is_loopback(address: str) -> bool:
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


class FCIServer:
    """Serves the arms of ``world`` at ``addresses`` (see the module docstring).

    ``log(line)`` receives one line per event (connections, motions, reflexes, faults).
    """

    def __init__(self, world: World, addresses: list[str], clock: str = "lockstep",
                 faults: Sequence[Fault] = (), lockstep_timeout: float = 0.5,
                 log: Callable[[str], None] = print) -> None:
        if clock not in ("lockstep", "wall"):
            raise ValueError(clock)
        if len(addresses) != len(world.arms):
            raise ValueError("one address per arm")
        self.world = world
        self.clock = clock
        self.faults = list(faults)
        self.ignored = {f.arg for f in self.faults if f.kind == "ignore"}
        self.lockstep_timeout = float(lockstep_timeout)
        self.log = log
        # select(2): its timeout has microseconds (epoll's and poll's, as Python rounds them,
        # whole milliseconds: the wall clock would tick every 2 ms)
        self.sel = selectors.SelectSelector()
        self.links: list[Link] = []
        self.tick_id = 0
        self.first_motion_tick: int | None = None
        self.silent = False
        self.force_tick = False  # lockstep: a client finishing a motion waits for this tick only
        self.overruns = 0
        self.running = False
        #: if a list: every message received, as ("udp", size) or ("tcp", command, payload size)
        self.trace: list | None = None
        self._urdfs = [fci_urdf(arm.spec.robot).encode() for arm in world.arms]  # Panda or FR3
        try:
            for i, addr in enumerate(addresses):
                lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                lst.bind((addr, P.COMMAND_PORT))
                lst.listen(4)
                lst.setblocking(False)
                udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                udp.bind((addr, 0))
                udp.setblocking(False)
                link = Link(i, addr, lst, udp)
                self.links.append(link)
                self.sel.register(lst, selectors.EVENT_READ, ("accept", link))
                self.sel.register(udp, selectors.EVENT_READ, ("udp", link))
        except OSError as e:
            self.close()
            what = "is in use (another fci-sim or a robot client?)" if e.errno == errno.EADDRINUSE \
                else f"cannot be used ({e.strerror})"
            raise FondueError(f"fci-sim: {addr}:{P.COMMAND_PORT} {what}; stop the other emulator "
                              "or give other addresses with --address", exit_code=1) from None

    # ------------------------------------------------------------------ the loop

    def serve(self, duration: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration`` s of wall time)."""
        self.running = True
        clock = time.perf_counter
        start = clock()
        next_tick = start + 1e-3
        last_tick = start
        while self.running:
            now = clock()
            if duration is not None and now - start > duration:
                break
            self._apply_timed_faults()
            gating = self._gating()
            if self.silent:
                timeout = 0.05
            elif self.clock == "lockstep" and gating:
                if all(not self.links[i].awaiting for i in gating):
                    timeout = 0.0
                else:
                    timeout = max(0.0, last_tick + self.lockstep_timeout - now)
            else:
                timeout = max(0.0, next_tick - now)
            for key, _ in self.sel.select(timeout):
                kind, link = key.data
                if kind == "accept":
                    self._accept(link)
                elif kind == "tcp":
                    self._tcp(link)
                else:
                    self._udp(link)
            if self.silent:
                continue
            now = clock()
            if self.clock == "lockstep" and gating:
                due = self.force_tick or all(not self.links[i].awaiting for i in gating) \
                    or now - last_tick >= self.lockstep_timeout
            else:
                due = now >= next_tick
            if due:
                self.tick()
                last_tick = now
                if self.clock == "wall" or not gating:
                    next_tick += 1e-3
                    if next_tick < now + 0.5e-3:
                        # the emulator itself fell behind (a loaded machine): its clock stretches
                        # rather than bursting states that no client could answer in time
                        self.overruns += 1
                        next_tick = now + 1e-3
                else:
                    next_tick = now + 1e-3

    def stop(self) -> None:
        self.running = False

    def _gating(self) -> list[int]:
        """The arms whose client is in its command loop (they pace the lockstep clock)."""
        return [link.index for link in self.links
                if link.commanding and self.world.arms[link.index].moving and link.conn is not None]

    # ------------------------------------------------------------------ one tick

    def tick(self) -> None:
        self.tick_id += 1
        self.force_tick = False
        world = self.world
        finishing: list[int] = []
        for link, body in zip(self.links, world.arms):
            if not body.moving:
                continue
            if not link.fresh:  # lost if a state went out unanswered (lockstep: after the first command)
                if link.awaiting and (link.commanding or self.clock == "wall"):
                    self._lost(link, body)
                continue
            link.fresh = False
            if link.fresh_on_time:
                link.lost_in_row = 0
                link.mark(True)
            else:
                self._lost(link, body)
                if not body.moving:
                    continue
            if link.finish:
                link.finish = False
                finishing.append(link.index)
        reasons = world.step()
        for link, body, r in zip(self.links, world.arms, reasons):
            if r is not None and link.move_id is not None:
                self._reflexed(link, body, r)
        for i in finishing:
            link, body = self.links[i], world.arms[i]
            if body.moving:
                body.finish()
                self._end_move(link, P.MoveStatus.SUCCESS)
                self.log(f"arm {i + 1}: motion finished")
        lockstep = self.clock == "lockstep"
        for link, body in zip(self.links, world.arms):
            if link.client_udp is None or link.conn is None:
                continue
            if lockstep and body.moving:
                if link.resync:
                    link.resync = False
                    continue  # it answered late: let it read the state it has not read yet
            if lockstep:  # the arm's own clock: one millisecond per state it was sent
                link.message_id += 1
            else:
                link.message_id = self.tick_id
            rec = body.fill_state(link.message_id, link.success_rate())
            try:
                link.udp.sendto(rec, link.client_udp)  # type: ignore[call-overload]  # numpy declares ndarray a Buffer from Python 3.12 on
            except OSError:
                pass
            link.last_sent_id = link.message_id
            if body.moving:
                link.awaiting = True

    @staticmethod
    def _finished(body: ArmBody, cmd) -> bool:
        if body.mode == TORQUE_CONTROL:
            return bool(cmd["torque_command_finished"]) or bool(cmd["motion_generation_finished"])
        return bool(cmd["motion_generation_finished"])

    def _lost(self, link: Link, body: ArmBody) -> None:
        link.lost += 1
        link.lost_in_row += 1
        link.mark(False)
        if link.lost_in_row >= LOST_IN_A_ROW_REFLEX and body.moving:
            self._reflex(link, body, "communication_constraints_violation")

    def _reflex(self, link: Link, body: ArmBody, reason: str) -> None:
        body.reflex(reason)
        self._reflexed(link, body, reason)

    def _reflexed(self, link: Link, body: ArmBody, reason: str) -> None:
        self.log(f"arm {link.index + 1}: reflex at t = {self.tick_id / 1000:.3f} s: {reason}")
        self._end_move(link, P.MoveStatus.REFLEX_ABORTED)

    def _end_move(self, link: Link, status: P.MoveStatus) -> None:
        if link.move_id is not None:
            self._reply(link, P.Command.MOVE, link.move_id, bytes([int(status)]))
        link.move_id = None
        link.awaiting = link.commanding = False
        link.fresh = link.finish = False

    # ------------------------------------------------------------------ sockets

    def _accept(self, link: Link) -> None:
        try:
            conn, (peer, _) = link.listener.accept()
        except OSError:
            return
        if link.conn is not None:  # a new client replaces the old one
            self.log(f"arm {link.index + 1}: new client {peer}; dropping the previous one")
            self._disconnect(link, "replaced")
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        link.conn, link.peer, link.rbuf = conn, peer, bytearray()
        link.client_udp = None
        link.message_id = max(link.message_id, self.tick_id)
        link.last_command_id = 0
        self.sel.register(conn, selectors.EVENT_READ, ("tcp", link))
        self.log(f"arm {link.index + 1}: client {peer} connected")

    def _disconnect(self, link: Link, why: str) -> None:
        body = self.world.arms[link.index]
        if body.moving:
            self.log(f"arm {link.index + 1}: connection lost during a motion ({why})")
            body.reflex("communication_constraints_violation")
        if link.conn is not None:
            try:
                self.sel.unregister(link.conn)
            except (KeyError, ValueError):
                pass
            try:
                link.conn.close()
            except OSError:
                pass
        link.conn = None
        link.client_udp = None
        link.move_id = None
        link.awaiting = link.commanding = False
        link.fresh = link.finish = False

    def _tcp(self, link: Link) -> None:
        conn = link.conn
        if conn is None:
            return
        try:
            data = conn.recv(65536)
        except BlockingIOError:
            return
        except OSError as e:
            data = b""
            self.log(f"arm {link.index + 1}: connection error: {e.strerror}")
        if not data:
            self.log(f"arm {link.index + 1}: client {link.peer} disconnected")
            self._disconnect(link, "closed by the client")
            return
        if self.silent:
            return
        buf = link.rbuf
        buf += data
        while len(buf) >= P.HEADER.size:
            command, cid, size = P.HEADER.unpack_from(buf)
            if size < P.HEADER.size or size > 1 << 20:
                self.log(f"arm {link.index + 1}: malformed message (size {size}); closing")
                self._disconnect(link, "protocol error")
                return
            if len(buf) < size:
                break
            payload = bytes(buf[P.HEADER.size:size])
            del buf[:size]
            self._command(link, command, cid, payload)
            if link.conn is None:
                return

    def _udp(self, link: Link) -> None:
        while True:
            try:
                data, addr = link.udp.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.trace is not None:
                self.trace.append(("udp", len(data)))
            if self.silent or len(data) != P.ROBOT_COMMAND_SIZE:
                continue
            body = self.world.arms[link.index]
            if not body.moving:
                continue
            cmd = np.frombuffer(data, P.ROBOT_COMMAND)[0]
            mid = int(cmd["message_id"])
            if mid <= link.last_command_id:
                continue  # older than one already taken
            link.last_command_id = mid
            on_time = mid == link.last_sent_id
            link.commands += 1
            link.commanding = True
            # the robot's checks on every command received, in order (the next tick applies
            # the newest one)
            reason = body.accept(cmd)
            finished = self._finished(body, cmd)
            if reason is None and finished and body.mode != TORQUE_CONTROL \
                    and np.abs(body.dq_c).max() > 1e-3:
                reason = "joint_motion_generator_velocity_discontinuity"  # stopped while moving
            if reason is not None:
                self._reflex(link, body, reason)
                continue
            body.commit()
            link.fresh_on_time = on_time or (link.fresh and link.fresh_on_time)
            link.fresh = True
            link.finish = link.finish or finished
            if on_time:
                link.awaiting = False
            elif self.clock == "lockstep" and link.awaiting:
                link.awaiting = False
                link.resync = True
            if finished:  # the client now waits for this arm's next state only
                self.force_tick = True

    def _reply(self, link: Link, command: int, cid: int, payload: bytes) -> None:
        if link.conn is None:
            return
        try:
            link.conn.sendall(P.header(command, cid, len(payload)) + payload)
        except OSError:
            self._disconnect(link, "send failed")

    # ------------------------------------------------------------------ TCP commands

    def _command(self, link: Link, command: int, cid: int, payload: bytes) -> None:
        if self.trace is not None:
            self.trace.append(("tcp", command, len(payload), payload[:8]))
        try:
            cmd = P.Command(command)
        except ValueError:
            self.log(f"arm {link.index + 1}: unknown command {command}; closing")
            self._disconnect(link, "unknown command")
            return
        if COMMAND_NAMES[cmd] in self.ignored:
            self.log(f"arm {link.index + 1}: ignoring {COMMAND_NAMES[cmd]} (fault)")
            return
        body = self.world.arms[link.index]
        C = P.Command
        if cmd == C.CONNECT:
            version, port = P.CONNECT_REQUEST.unpack_from(payload)
            if version != P.VERSION:
                self.log(f"arm {link.index + 1}: client speaks protocol v{version}, not v{P.VERSION}")
                self._reply(link, cmd, cid, P.CONNECT_RESPONSE.pack(
                    P.ConnectStatus.INCOMPATIBLE_LIBRARY_VERSION, P.VERSION))
                return
            link.client_udp = (link.peer, port)
            self._reply(link, cmd, cid, P.CONNECT_RESPONSE.pack(P.ConnectStatus.SUCCESS, P.VERSION))
        elif cmd == C.GET_ROBOT_MODEL:
            self._reply(link, cmd, cid, bytes([0]) + self._urdfs[link.index])
        elif cmd == C.MOVE:
            self._move(link, body, cid, payload)
        elif cmd == C.STOP_MOVE:
            if body.moving:
                body.finish()
                self._end_move(link, P.MoveStatus.PREEMPTED)
                self.log(f"arm {link.index + 1}: motion stopped (StopMove)")
            self._reply(link, cmd, cid, bytes([P.StopMoveStatus.SUCCESS]))
        elif cmd == C.AUTOMATIC_ERROR_RECOVERY:
            if body.moving:
                self._reply(link, cmd, cid, bytes([P.RecoveryStatus.COMMAND_NOT_POSSIBLE_REJECTED]))
                return
            was = body.robot_mode
            body.recover()
            if was == P.RobotMode.REFLEX:
                self.log(f"arm {link.index + 1}: automatic error recovery")
            self._reply(link, cmd, cid, bytes([P.RecoveryStatus.SUCCESS]))
        else:
            self._reply(link, cmd, cid, bytes([self._setter(body, cmd, payload)]))

    def _move(self, link: Link, body: ArmBody, cid: int, payload: bytes) -> None:
        S = P.MoveStatus
        if body.robot_mode == P.RobotMode.REFLEX or body.moving:
            self._reply(link, P.Command.MOVE, cid, bytes([S.COMMAND_NOT_POSSIBLE_REJECTED]))
            return
        try:
            ctrl, mg = struct.unpack_from("<II", payload)
            ctrl, mg = P.MoveControllerMode(ctrl), P.MoveMotionGeneratorMode(mg)
        except (struct.error, ValueError):
            self._reply(link, P.Command.MOVE, cid, bytes([S.INVALID_ARGUMENT_REJECTED]))
            return
        E, MG = P.MoveControllerMode.EXTERNAL_CONTROLLER, P.MoveMotionGeneratorMode
        if ctrl == E and mg == MG.NONE:
            mode = TORQUE_CONTROL
        elif ctrl != E and mg == MG.JOINT_VELOCITY:
            mode = VELOCITY_CONTROL
        elif ctrl != E and mg == MG.JOINT_POSITION:
            mode = POSITION_CONTROL
        else:
            self.log(f"arm {link.index + 1}: Move {ctrl.name}/{mg.name} is not emulated "
                     "(torque, joint velocity and joint position control are)")
            self._reply(link, P.Command.MOVE, cid, bytes([S.INVALID_ARGUMENT_REJECTED]))
            return
        body.start(mode, P.STATE_CONTROLLER_MODE[ctrl], P.STATE_MOTION_MODE[mg])
        link.move_id = cid
        link.awaiting = link.commanding = link.resync = False
        link.fresh = link.finish = False
        link.lost_in_row = 0
        if self.first_motion_tick is None:
            self.first_motion_tick = self.tick_id
        self._reply(link, P.Command.MOVE, cid, bytes([S.MOTION_STARTED]))
        names = {TORQUE_CONTROL: "torque", VELOCITY_CONTROL: "joint velocity",
                 POSITION_CONTROL: "joint position"}
        self.log(f"arm {link.index + 1}: {names[mode]} control started")

    def _setter(self, body: ArmBody, cmd: P.Command, payload: bytes) -> int:
        S = P.SetterStatus
        if body.moving:
            return S.COMMAND_NOT_POSSIBLE_REJECTED
        size = P.SETTER_PAYLOAD.get(cmd)
        if size is None or len(payload) < size:
            return S.INVALID_ARGUMENT_REJECTED
        C = P.Command
        if cmd == C.SET_GUIDING_MODE:
            return S.SUCCESS
        x = np.frombuffer(payload[:size], "<f8")
        if not np.isfinite(x).all():
            return S.INVALID_ARGUMENT_REJECTED
        if cmd == C.SET_COLLISION_BEHAVIOR:
            t = x[:28].reshape(4, 7)
            f = x[28:].reshape(4, 6)
            if (t < 0).any() or (f < 0).any():
                return S.INVALID_ARGUMENT_REJECTED
            body.collision_torque_upper = np.maximum(t[1], t[3])
            body.collision_force_upper = np.maximum(f[1], f[3])
        elif cmd == C.SET_JOINT_IMPEDANCE:
            if (x < 0).any():
                return S.INVALID_ARGUMENT_REJECTED
            body.joint_impedance = x.copy()
        elif cmd == C.SET_CARTESIAN_IMPEDANCE:
            if (x < 0).any():
                return S.INVALID_ARGUMENT_REJECTED
            body.cartesian_impedance = x.copy()
        elif cmd == C.SET_EE_TO_K:
            body.set_ee_to_k(P.from_column_major(x))
        elif cmd == C.SET_NE_TO_EE:
            body.set_ne_to_ee(P.from_column_major(x))
        elif cmd == C.SET_LOAD:
            if x[0] < 0:
                return S.INVALID_ARGUMENT_REJECTED
            body.set_load(x[0], x[1:4], x[4:13].reshape(3, 3).T)
        return S.SUCCESS

    # ------------------------------------------------------------------ faults

    def _apply_timed_faults(self) -> None:
        if self.first_motion_tick is None or not self.faults:
            return
        t = (self.tick_id - self.first_motion_tick) / 1000.0
        keep = []
        for f in self.faults:
            if f.kind == "silent" and t >= f.at_s:
                self.log(f"fault: the robot goes silent at t = {self.tick_id / 1000:.3f} s")
                self.silent = True
            elif f.kind == "drop-tcp" and t >= f.at_s:
                self.log(f"fault: dropping every TCP connection at t = {self.tick_id / 1000:.3f} s")
                for link in self.links:
                    if link.conn is not None:
                        self._disconnect(link, "fault drop-tcp")
            else:
                keep.append(f)
        self.faults = keep

    # ------------------------------------------------------------------ the end

    def stats(self) -> dict:
        return {"ticks": self.tick_id, "overruns": self.overruns,
                "arms": [{"address": link.address, "commands": link.commands, "lost": link.lost}
                         for link in self.links]}

    def close(self) -> None:
        for link in self.links:
            for s in (link.conn, link.listener, link.udp):
                if s is None:
                    continue
                try:
                    self.sel.unregister(s)
                except (KeyError, ValueError):
                    pass
                try:
                    s.close()
                except OSError:
                    pass
            link.conn = None
        self.sel.close()


__all__ = ["FCIServer", "Fault", "is_loopback"]
