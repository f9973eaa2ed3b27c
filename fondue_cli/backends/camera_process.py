"""Cameras rendered off the control loop: a renderer process with its own copy of the world.

Why a process: PyBullet's ``getCameraImage`` holds the GIL while it renders (measured: a
thread spinning beside it stood still for 140 of the 161 ms of five 320×240 frames), so a
rendering thread would stop the 1 kHz loop for tens of milliseconds per frame. The renderer is
a child process (``python -c``, its end of a socket pair inherited as a ``multiprocessing``
Connection) with its own PyBullet ``DIRECT`` client holding the same bodies (:func:`world_copy`:
the arms from the URDF at their bases, the table and every object with its shapes and parts,
each in its own colour), fed with **snapshots** of the state — the time, each
arm's nine joint positions, each body's pose — and rendering the cameras due in them.

The loop's side (:class:`CameraRig`) never waits:

* :meth:`CameraRig.tick` (after every simulator step) compares the time with the next camera's
  due time — camera ``c`` takes its ``k``-th frame at the first step at or after
  ``t_k = k / rate_hz`` — and, when one is due, posts one snapshot for the cameras due then;
* each camera has one slot of shared memory for its images and at most one frame in flight: a
  camera due while its previous frame is not back is **dropped** (counted per camera, in
  :meth:`CameraRig.figures` and the run report), so nothing queues up without bound;
* every 10 ms of simulated time it polls for finished frames (no wait), copies the images out
  of their slot and hands each :class:`~fondue_cli.geometry.pinhole.Frame` to ``sink(frame)``
  — the one place frames leave the rig (:data:`FrameSink`); ``labels_sink(labels)``
  (:data:`LabelsSink`) gets the segmentation's labels once, just before the first frame. Both
  are called on the loop's thread, inside the simulator's step: the sink must only hand the
  frame on (a queue, a writer in another process), never encode it there;
* when the renderer dies or stops answering, the rig warns once and the run goes on without
  cameras; :meth:`CameraRig.close` ends the process (terminated, then killed, if it does not
  stop on its own) and frees the shared memory, also after an error.

:meth:`CameraRig.capture` is the synchronous one-off: "render this camera now, wait for it".

The renderer process runs on what the CPUs have left (Linux's ``SCHED_IDLE``): on a busy
machine it renders less (more frames dropped), never at the loop's expense.

The renderer: PyBullet's CPU renderer (TinyRenderer) or its OpenGL one through the EGL plugin
(``eglRenderer``, found with pkgutil; a display is never needed). Once the plugin is loaded in
a client every image goes through it, so one renderer serves all the cameras of a run:
``renderer="auto"`` times both on the run's cameras when the process starts (the CPU time of
two frames each, after a warm-up) and keeps the cheaper; ``"tiny"`` or ``"opengl"`` forces one.

Segmentation labels are stable (:class:`~fondue_cli.geometry.pinhole.Labels`, :func:`labels`):
``table``, each object by name, each arm link as ``ARM/LINK``.
"""

from __future__ import annotations

import math
import os
import pkgutil
import socket
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import pybullet as pb

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import DEPTH, RGB, SEGMENTATION, Frame, Labels
from fondue_cli.robot import panda
from fondue_cli.task.cameras import CameraSpec

from . import camera as cam

TABLE = "table"  # the table's label
AUTO = "auto"
RENDERERS = (AUTO, cam.TINY, cam.OPENGL)
#: s of wall time: the renderer's start (imports, the world, timing the renderers)
START_TIMEOUT = 120.0
#: s of wall time: a one-off :meth:`CameraRig.capture`, and the frames in flight at the end
CAPTURE_TIMEOUT = 30.0
DRAIN_TIMEOUT = 10.0
#: ``normal`` in the environment: the renderer keeps the ordinary priority (benchmarks only)
PRIORITY_ENV = "FONDUE_RENDERER_PRIORITY"
POLL_EVERY = 0.01  # s of simulated time between two looks for finished frames
JOINTS = list(range(7)) + [10, 11]  # the arm's seven joints and its two fingers (sim.py)
#: ``sink(frame)``: every finished frame (its arrays are the sink's own copies)
FrameSink = Callable[[Frame], None]
#: ``labels_sink(labels)``: the segmentation's labels, once, before the first frame
LabelsSink = Callable[[Labels], None]
#: the objects' colours, in the scene's order (RGBA): distinct under the CPU renderer's light
PALETTE = ((0.85, 0.25, 0.2), (0.2, 0.55, 0.85), (0.95, 0.75, 0.15), (0.3, 0.7, 0.3), (0.6, 0.35, 0.75),
           (0.95, 0.5, 0.1), (0.1, 0.7, 0.7), (0.85, 0.4, 0.6), (0.55, 0.45, 0.3), (0.5, 0.8, 0.2))
TABLE_COLOUR = (0.75, 0.62, 0.47, 1.0)
ARM_COLOUR = (0.88, 0.88, 0.88, 1.0)
HAND_COLOUR = (0.3, 0.3, 0.32, 1.0)


@dataclass(frozen=True)
class Shape:
    """One collision shape of a body, in the body's frame: PyBullet's geometry type, its size
    (radius, half extents, length) and its frame (position, [x, y, z, w])."""

    geometry: int
    radius: float
    half: tuple[float, float, float]
    length: float
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class Body:
    label: str
    shapes: tuple[Shape, ...]
    colour: tuple[float, float, float, float]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # [x, y, z, w]


@dataclass(frozen=True)
class WorldCopy:
    """What the renderer builds: the arms (name, base position, base [x, y, z, w]), the bodies
    (the table first), the cameras and the renderer asked for."""

    arms: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...]
    bodies: tuple[Body, ...]
    cameras: tuple[CameraSpec, ...]
    renderer: str = AUTO


def world_copy(sim: Any, cameras: list[CameraSpec], renderer: str = AUTO) -> WorldCopy:
    """The world of a :class:`~fondue_cli.backends.sim.SimBackend` (or a recipe's world) as
    the renderer rebuilds it: the shapes read back from PyBullet (so a recipe world's parts
    come along), the objects coloured from :data:`PALETTE` in their order."""
    cid = sim.cid
    arms = tuple((a.name, tuple(map(float, a.spec.base_position)),
                  tuple(map(float, quat.to_xyzw(a.spec.base_orientation)))) for a in sim.arms)
    bodies = []
    order = ([(sim.table, TABLE)] if sim.table is not None else []) + list(sim.objects.items())
    for i, (body, name) in enumerate(order):
        shapes = []
        for s in pb.getCollisionShapeData(body, -1, physicsClientId=cid):
            geometry, dims = int(s[2]), s[3]
            radius = float(dims[0]) if geometry == pb.GEOM_SPHERE else float(dims[1])
            half = tuple(0.5 * float(x) for x in dims) if geometry == pb.GEOM_BOX else (0.0, 0.0, 0.0)
            length = float(dims[0]) if geometry == pb.GEOM_CYLINDER else 0.0
            shapes.append(Shape(geometry, radius, half, length, tuple(map(float, s[5])),  # type: ignore[arg-type]
                                tuple(map(float, s[6]))))  # type: ignore[arg-type]
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
        colour = TABLE_COLOUR if name == TABLE else (*PALETTE[(i - (sim.table is not None)) % len(PALETTE)], 1.0)
        bodies.append(Body(name, tuple(shapes), colour, tuple(p), tuple(q)))
    return WorldCopy(arms, tuple(bodies), tuple(cameras), renderer)


def labels(copy: WorldCopy) -> Labels:
    """The segmentation's labels: ``table``, the objects, then ``ARM/LINK`` for every link of
    every arm (:data:`~fondue_cli.robot.panda.LINK_NAMES`), in that order."""
    out = Labels()
    for b in copy.bodies:
        out.add(b.label)
    for name, _, _ in copy.arms:
        for link in panda.LINK_NAMES:
            out.add(f"{name}/{link}")
    return out


def layout(spec: CameraSpec) -> dict[str, tuple[int, tuple[int, ...], Any]]:
    """Where each image of ``spec`` lies in its slot: kind -> (byte offset, shape, dtype)."""
    h, w = spec.intrinsics.height, spec.intrinsics.width
    out: dict[str, tuple[int, tuple[int, ...], Any]] = {}
    at = 0
    for kind, shape, dtype in ((RGB, (h, w, 3), np.uint8), (DEPTH, (h, w), np.float32),
                               (SEGMENTATION, (h, w), np.uint16)):
        if kind in spec.images:
            out[kind] = (at, shape, dtype)
            at += int(np.prod(shape)) * np.dtype(dtype).itemsize
            at = (at + 15) & ~15
    return out


def slot_size(spec: CameraSpec) -> int:
    sizes = [off + int(np.prod(shape)) * np.dtype(dt).itemsize for off, shape, dt in layout(spec).values()]
    return max(sizes + [16])


def egl_plugin() -> str | None:
    """The file of PyBullet's EGL renderer plugin, or None."""
    loader = pkgutil.get_loader("eglRenderer")
    return getattr(loader, "get_filename", lambda: None)() if loader is not None else None


# ---------------------------------------------------------------------------------- the process


class _Renderer:
    """The renderer process's world (runs in the child)."""

    def __init__(self, copy: WorldCopy, slots: list[shared_memory.SharedMemory], renderer: str = cam.TINY) -> None:
        self.copy = copy
        self.slots = slots
        self.renderer = renderer
        self.cid = pb.connect(pb.DIRECT)
        cid = self.cid
        if renderer == cam.OPENGL:  # before the bodies: the plugin renders the visual shapes it saw made
            plugin = egl_plugin()
            if plugin is None or pb.loadPlugin(plugin, "_eglRendererPlugin", physicsClientId=cid) < 0:
                pb.disconnect(cid)
                raise RuntimeError("the EGL renderer plugin of PyBullet is not available")
        table = labels(copy)
        self.labels: dict[tuple[int, int], int] = {}
        self.arms: list[int] = []
        self.link_index: list[dict[str, int]] = []
        for name, p, q in copy.arms:
            body = pb.loadURDF(str(panda.pybullet_urdf_path()), basePosition=p, baseOrientation=q,
                               useFixedBase=True, physicsClientId=cid)
            index = {"panda_link0": -1}
            for j in range(pb.getNumJoints(body, physicsClientId=cid)):
                index[pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()] = j
            for link, j in index.items():
                if link in panda.LINK_NAMES:
                    self.labels[(body, j)] = table.of(f"{name}/{link}")
                    hand = link in ("panda_hand", "panda_leftfinger", "panda_rightfinger")
                    pb.changeVisualShape(body, j, rgbaColor=HAND_COLOUR if hand else ARM_COLOUR, physicsClientId=cid)
            self.arms.append(body)
            self.link_index.append(index)
        self.bodies = []
        for b in copy.bodies:
            kw: dict[str, list] = dict(shapeTypes=[], radii=[], halfExtents=[], lengths=[],
                                       visualFramePositions=[], visualFrameOrientations=[], rgbaColors=[])
            for s in b.shapes:
                kw["shapeTypes"].append(s.geometry)
                kw["radii"].append(s.radius)
                kw["halfExtents"].append(list(s.half))
                kw["lengths"].append(s.length)
                kw["visualFramePositions"].append(list(s.position))
                kw["visualFrameOrientations"].append(list(s.orientation))
                kw["rgbaColors"].append(list(b.colour))
            visual = pb.createVisualShapeArray(physicsClientId=cid, **kw)
            body = pb.createMultiBody(0.0, -1, visual, b.position, b.orientation, physicsClientId=cid)
            self.labels[(body, -1)] = table.of(b.label)
            self.bodies.append(body)

    def time_frames(self) -> float:
        """ms of CPU time (this process's, all its threads) to render one frame of every camera
        (the mean of two, after a warm-up). CPU time, not wall time: the renderer runs on the
        CPU the machine has left, so what a frame costs is what counts, and being preempted
        while timing (a busy machine) does not skew the choice."""
        total = 0.0
        for spec in self.copy.cameras:
            self.render(spec, 0.0)  # warm-up: meshes and buffers
            t0 = time.process_time()
            for _ in range(2):
                self.render(spec, 0.0)
            total += (time.process_time() - t0) / 2
        return 1e3 * total

    def close(self) -> None:
        pb.disconnect(self.cid)


    def apply(self, q: np.ndarray, poses: np.ndarray) -> None:
        """The snapshot's state: each arm's nine joints, each body's pose ([p, x y z w])."""
        cid = self.cid
        for i, body in enumerate(self.arms):
            for k, j in enumerate(JOINTS):
                pb.resetJointState(body, j, float(q[i, k]), physicsClientId=cid)
        for body, pose in zip(self.bodies, poses):
            pb.resetBasePositionAndOrientation(body, pose[:3].tolist(), pose[3:].tolist(), physicsClientId=cid)

    def pose(self, spec: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """The optical frame in the world: the mount link's frame (FK of this copy) ⊗ the mount offset."""
        if spec.arm is None:
            return spec.world_pose()
        i = [a[0] for a in self.copy.arms].index(spec.arm)
        return spec.world_pose(*cam.link_pose(self.cid, self.arms[i], self.link_index[i][spec.link or "panda_hand"]))

    def render(self, spec: CameraSpec, t: float) -> Frame:
        p, q = self.pose(spec)
        return cam.render(self.cid, spec.name, t, p, q, spec.intrinsics, spec.images, self.renderer, self.labels)

    def put(self, index: int, frame: Frame) -> None:
        """The frame's images into camera ``index``'s slot."""
        buf = self.slots[index].buf
        for kind, (off, shape, dtype) in layout(self.copy.cameras[index]).items():
            view = np.ndarray(shape, dtype, buf, off)
            view[...] = getattr(frame, kind)
            del view


def choose(copy: WorldCopy, slots: list[shared_memory.SharedMemory]) -> tuple[_Renderer, dict[str, float]]:
    """The renderer asked for, or with ``auto`` the faster of the two (each in a client of its
    own: once loaded, the EGL plugin renders every image of its client, and unloading it
    leaves the client rendering nothing); the timings (ms for a frame of every camera)."""
    timing: dict[str, float] = {}
    if copy.renderer != AUTO:
        r = _Renderer(copy, slots, copy.renderer)
        return r, {copy.renderer: r.time_frames()}
    best = _Renderer(copy, slots, cam.TINY)
    timing[cam.TINY] = best.time_frames()
    if egl_plugin() is not None:
        try:
            other = _Renderer(copy, slots, cam.OPENGL)
        except RuntimeError:
            return best, timing
        timing[cam.OPENGL] = other.time_frames()
        if timing[cam.OPENGL] < timing[cam.TINY]:
            best, other = other, best
        other.close()
    return best, timing


def idle() -> None:
    """This process runs on what the CPUs have left: Linux's SCHED_IDLE (else the lowest
    priority), so that rendering never takes a core from the control loop."""
    if os.environ.get(PRIORITY_ENV) == "normal":  # benchmarks/camera.py: the renderer's full cost
        return
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        try:
            os.nice(19)
        except OSError:
            pass


def main() -> None:
    """The renderer process (``python -c ... main() FD``): its end of the socket is ``FD``."""
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)  # PyBullet's and the EGL plugin's C output: never on the run's stdout
    os.dup2(null, 2)
    idle()
    conn = Connection(int(sys.argv[1]))
    slots: list[shared_memory.SharedMemory] = []
    try:
        copy, names = conn.recv()
        for name in names:
            slots.append(shared_memory.SharedMemory(name))
            # the run's process owns the memory: this one's resource tracker must not unlink it
            resource_tracker.unregister(slots[-1]._name, "shared_memory")  # type: ignore[attr-defined]
        _serve(conn, copy, slots)
    except (EOFError, BrokenPipeError, ConnectionResetError, KeyboardInterrupt):
        pass
    except Exception:
        try:
            conn.send(("error", traceback.format_exc(limit=4)))
        except (OSError, ValueError):
            pass
    finally:
        for s in slots:
            s.close()


def _serve(conn: Connection, copy: WorldCopy, slots: list[shared_memory.SharedMemory]) -> None:
    """Build the world, answer "ready", then render what is asked until "stop"."""
    r, timing = choose(copy, slots)
    conn.send(("ready", r.renderer, timing))
    while True:
        msg = conn.recv()
        if msg[0] == "stop":
            return
        _, t, cams, q, poses = msg
        r.apply(q, poses)
        for index in cams:
            t0 = time.perf_counter()
            frame = r.render(copy.cameras[index], t)
            r.put(index, frame)
            conn.send(("frame", index, t, frame.position, frame.orientation, time.perf_counter() - t0))


# ---------------------------------------------------------------------------------- the loop's side


class CameraRig:
    """The loop's side of the renderer (module docstring).

    Args:
        sim: the simulator whose state the snapshots read (``cid``, ``arms``, ``table``,
            ``objects``, ``time``).
        copy: the world and the cameras (:func:`world_copy`).
        sink: ``sink(frame)`` for every finished frame (None: kept nowhere), on the loop's
            thread (module docstring).
        labels_sink: ``labels_sink(labels)`` once, just before the first frame goes to ``sink``.
        periodic: take frames at the cameras' rates (False: only :meth:`capture`, and the
            renderer starts with the first one).
        warn: ``warn(message)`` for what goes wrong (the renderer's death), once each.
    """

    def __init__(self, sim: Any, copy: WorldCopy, sink: FrameSink | None = None, *,
                 labels_sink: LabelsSink | None = None, periodic: bool = True,
                 warn: Callable[[str], None] | None = None) -> None:
        self._sim = sim
        self.copy = copy
        self.sink = sink
        self.labels_sink = labels_sink
        self._labelled = False
        self.warn = warn or (lambda message: None)
        self.names = [c.name for c in copy.cameras]
        self.labels = labels(copy)
        n = len(copy.cameras)
        self.periodic = periodic and n > 0
        #: per camera: frames handed to the sink, snapshots dropped (the renderer was behind)
        self.frames = [0] * n
        self.dropped = [0] * n
        self.render_s = [0.0] * n  # the renderer's time for the frames back
        self.renderer: str | None = None
        self.timing: dict[str, float] = {}
        self.stopped: str | None = None  # why the renderer is gone, if it is
        self._k = [0] * n  # the next frame's index: due at k / rate_hz
        self._due = [0.0] * n
        self._next = 0.0 if self.periodic else math.inf  # the earliest due time
        self._next_poll = math.inf
        self._busy = [False] * n
        self._in_flight = 0
        self._slots: list[shared_memory.SharedMemory] = []
        self._conn: Connection | None = None
        self._proc: Any = None
        self._closed = False

    # -------------------------------------------------------------- life

    def start(self) -> CameraRig:
        """Start the renderer and wait until it is ready (FondueError if it cannot start)."""
        if self._closed:
            raise FondueError("the cameras are closed", exit_code=1)
        try:
            self._slots = [shared_memory.SharedMemory(create=True, size=slot_size(c)) for c in self.copy.cameras]
            ours, theirs = socket.socketpair()
            env = dict(os.environ)  # the child imports the fondue this process runs
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from fondue_cli.backends.camera_process import main; main()",
                 str(theirs.fileno())], pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, close_fds=True)
            theirs.close()
            self._conn = Connection(ours.detach())
            self._conn.send((self.copy, [s.name for s in self._slots]))
            if not self._conn.poll(START_TIMEOUT):
                raise RuntimeError(f"it did not start within {START_TIMEOUT:g} s")
            msg = self._conn.recv()
            if msg[0] != "ready":
                raise RuntimeError(msg[1] if msg[0] == "error" else f"it said {msg[0]!r}")
            self.renderer, self.timing = msg[1], msg[2]
        except BaseException as err:
            self.close()
            if isinstance(err, (RuntimeError, OSError, EOFError)):
                why = _last_line(err) if not isinstance(err, EOFError) else "it exited"
                raise FondueError(f"the camera renderer could not start: {why}", exit_code=1) from None
            raise
        return self

    def close(self) -> None:
        """Collect the frames in flight (up to :data:`DRAIN_TIMEOUT`), stop the renderer, free
        the shared memory. Safe to call twice, and after anything went wrong."""
        self._closed = True
        conn, proc = self._conn, self._proc
        if conn is not None and self.stopped is None:
            deadline = time.perf_counter() + DRAIN_TIMEOUT
            while self._in_flight and self.stopped is None and time.perf_counter() < deadline:
                self._collect(wait=max(0.0, deadline - time.perf_counter()))
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
        if proc is not None:
            for end in (None, proc.terminate, proc.kill):
                if end is not None:
                    end()
                try:
                    proc.wait(5.0)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if conn is not None:
            conn.close()
        for s in self._slots:
            s.close()
            try:
                s.unlink()
            except FileNotFoundError:
                pass
        self._conn, self._proc, self._slots = None, None, []
        self._next = self._next_poll = math.inf

    @property
    def pid(self) -> int | None:
        """The renderer's process id (None when it is not running)."""
        return self._proc.pid if self._proc is not None else None

    # -------------------------------------------------------------- the loop

    def tick(self, t: float) -> None:
        """After a step at simulated time ``t``: post the cameras due, look for finished frames
        every :data:`POLL_EVERY` s. Cheap when nothing is due (two comparisons)."""
        if t >= self._next:
            self._post_due(t)
        if t >= self._next_poll:
            self._collect()
            self._next_poll = t + POLL_EVERY if self._in_flight else math.inf

    def _post_due(self, t: float) -> None:
        due = []
        eps = 1e-9
        for i, spec in enumerate(self.copy.cameras):
            if t + eps < self._due[i]:
                continue
            k = max(self._k[i] + 1, int(math.floor((t + eps) * spec.rate_hz)) + 1)  # one frame for a jump
            self._k[i] = k
            self._due[i] = k / spec.rate_hz
            if self._busy[i]:
                self.dropped[i] += 1
            else:
                due.append(i)
        self._next = min(self._due)
        if due:
            self._post(t, due)

    def _post(self, t: float, cams: list[int]) -> bool:
        conn = self._conn
        if conn is None or self.stopped is not None:
            return False
        q, poses = self._state()
        try:
            conn.send(("render", t, cams, q, poses))
        except (OSError, ValueError) as err:
            self._died(f"it cannot be reached ({err})")
            return False
        for i in cams:
            self._busy[i] = True
        self._in_flight += len(cams)
        self._next_poll = min(self._next_poll, t + POLL_EVERY)
        return True

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        """(arms × 9 joint positions, bodies × [p, x y z w]) of the simulator now."""
        sim = self._sim
        cid = sim.cid
        q = np.empty((len(sim.arms), len(JOINTS)))
        for i, a in enumerate(sim.arms):
            for k, s in enumerate(pb.getJointStates(a.body, JOINTS, physicsClientId=cid)):
                q[i, k] = s[0]
        bodies = ([sim.table] if sim.table is not None else []) + list(sim.objects)
        poses = np.empty((len(bodies), 7))
        for n, body in enumerate(bodies):
            p, o = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
            poses[n, :3] = p
            poses[n, 3:] = o
        return q, poses

    def _collect(self, wait: float = 0.0) -> Frame | None:
        """Hand every finished frame to the sink (waiting up to ``wait`` s for the first);
        the last one collected, or None."""
        conn = self._conn
        last = None
        if conn is None or self.stopped is not None:
            return None
        try:
            while conn.poll(wait):
                wait = 0.0
                msg = conn.recv()
                if msg[0] == "error":
                    self._died(f"it failed: {_last_line(msg[1])}")
                    return last
                _, i, t, p, q, seconds = msg
                last = self._frame(i, t, p, q)
                self._busy[i] = False
                self._in_flight -= 1
                self.frames[i] += 1
                self.render_s[i] += seconds
                if self.sink is not None:
                    if not self._labelled:
                        self._labelled = True
                        if self.labels_sink is not None:
                            self.labels_sink(self.labels)
                    self.sink(last)
        except (EOFError, OSError) as err:
            self._died("it stopped" + (f" ({err})" if str(err) else ""))
        return last

    def _frame(self, i: int, t: float, p: np.ndarray, q: np.ndarray) -> Frame:
        spec = self.copy.cameras[i]
        frame = Frame(spec.name, float(t), p, q, spec.intrinsics)
        buf = self._slots[i].buf
        for kind, (off, shape, dtype) in layout(spec).items():
            setattr(frame, kind, np.ndarray(shape, dtype, buf, off).copy())
        return frame

    def _died(self, why: str) -> None:
        if self.stopped is None:
            code = self._proc.poll() if self._proc is not None else None
            self.stopped = why + (f", exit code {code}" if code is not None else "")
            self.warn(f"warning: the camera renderer stopped: {self.stopped}; the run goes on without "
                      "camera images")
        self._next = self._next_poll = math.inf
        self._in_flight = 0

    # -------------------------------------------------------------- one-off

    def capture(self, name: str) -> Frame:
        """Render camera ``name`` now and wait for it (its frame also goes to the sink)."""
        if name not in self.names:
            raise FondueError(f"there is no camera '{name}' (the cameras: {', '.join(self.names) or 'none'})",
                              exit_code=2)
        if self._conn is None and self.stopped is None and not self._closed:
            self.start()
        if self.stopped is not None or self._conn is None:
            raise FondueError(f"camera '{name}': the camera renderer is not running ({self.stopped or 'closed'})",
                              exit_code=1)
        i = self.names.index(name)
        deadline = time.perf_counter() + CAPTURE_TIMEOUT
        while self._busy[i] and self.stopped is None and time.perf_counter() < deadline:
            self._collect(wait=0.05)  # its periodic frame first
        if self._busy[i] or not self._post(self._sim.time, [i]):
            raise FondueError(f"camera '{name}': the camera renderer did not answer "
                              f"({self.stopped or f'within {CAPTURE_TIMEOUT:g} s'})", exit_code=1)
        while self._busy[i] and self.stopped is None and time.perf_counter() < deadline:
            frame = self._collect(wait=max(0.0, deadline - time.perf_counter()))
            if frame is not None and frame.camera == name and not self._busy[i]:
                return frame
        raise FondueError(f"camera '{name}': no image from the camera renderer "
                          f"({self.stopped or f'within {CAPTURE_TIMEOUT:g} s'})", exit_code=1)

    # -------------------------------------------------------------- figures

    def figures(self) -> dict[str, Any]:
        """The run report's ``cameras`` (docs/run-report.md)."""
        cams = {}
        for i, (name, spec) in enumerate(zip(self.names, self.copy.cameras)):
            ms = round(1e3 * self.render_s[i] / self.frames[i], 2) if self.frames[i] else None
            cams[name] = {"rate_hz": spec.rate_hz, "frames": self.frames[i], "dropped": self.dropped[i],
                          "render_ms": ms}
        return {"renderer": self.renderer, "stopped": self.stopped,
                "timing_ms": {k: round(v, 2) for k, v in self.timing.items()}, "cameras": cams}


def _last_line(err: BaseException | str) -> str:
    text = str(err).strip()
    return text.splitlines()[-1] if text else type(err).__name__
