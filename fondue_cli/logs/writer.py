"""RunLogWriter: one zstd MCAP per run (or plan), fed chunks of samples, never one sample.

The file is written with foxglove-sdk's MCAP writer (Rust): chunked, zstd-compressed,
with message indexes, chunk indexes, statistics, summary offsets and CRCs of chunks, data
and summary. It is written as ``NAME.partial.mcap`` and renamed to ``NAME.mcap`` by
:meth:`RunLogWriter.close`; a process killed mid-run leaves the partial file, which
``fondue log inspect`` reports as truncated and ``fondue log repair`` makes valid.

Durability: the open chunk is closed and written (``flush``) at least every
``flush_interval`` seconds of wall time and at every step event, so a crash loses at most
about a second. Chunks are cut at ``chunk_size`` bytes (uncompressed, 1 MiB) otherwise.

Channels, frames and units: :mod:`fondue_cli.logs.channels` and ``docs/log-format.md``.
Times: ``log_time`` = ``start_ns`` (ns since the Unix epoch) + t (s since the start).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import foxglove
import numpy as np
from foxglove import channels as fc
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    PoseInFrame,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from fondue_cli.errors import FondueError
from fondue_cli.geometry import quaternion as quat
from fondue_cli.geometry.pinhole import Frame, Intrinsics, Labels
from fondue_cli.logs import channels as ch
from fondue_cli.logs import meta
from fondue_cli.logs.camera_log import CameraChannels
from fondue_cli.logs.cdr import CdrTemplate, joint_state_template, temperature_template
from fondue_cli.logs.frames import owned, same_intrinsics
from fondue_cli.logs.samples import SampleChunk
from fondue_cli.logs.stats import ArmStats, RunStats
from fondue_cli.output.planfile import plan_dict
from fondue_cli.output.summary import plan_summary
from fondue_cli.robot import panda
from fondue_cli.robot.model import PandaModel

CHUNK_SIZE = 1 << 20  # bytes, uncompressed
FLUSH_INTERVAL = 1.0  # s of wall time
MAX_PENDING_FRAMES = 8  # camera frames waiting for the encoder thread before write_frame waits
PLAN_PATH_POINTS = 1000  # at most this many poses per planned path message

_LEVELS = ("debug", "info", "warning", "error", "fatal")


def partial_path(path: str | os.PathLike) -> Path:
    """Where a log is written until it is closed: ``run.mcap`` -> ``run.partial.mcap``."""
    p = Path(path)
    if p.suffix == ".mcap":
        return p.with_name(p.stem + ".partial.mcap")
    return p.with_name(p.name + ".partial")


class RunLogWriter:
    """Writes one log. Call order::

        w = RunLogWriter(path, task, plan=plan, info={"backend": "sim", ...})
        w.step_started(t, name)                  # per recipe step (a motion task: one step)
        w.write_samples(chunk)                   # every N samples, SampleChunk
        w.write_temperatures(sensor, t, celsius) # whenever readings arrive
        w.set_labels(labels)                     # the segmentation's names (pinhole.Labels)
        w.write_frame(frame)                     # a camera's images (pinhole.Frame)
        w.event(t, kind, message, level=...)     # anything worth a log line
        w.step_finished(t, name, ok, reason)
        w.close(report=run_report_dict)          # -> the final path

    ``task`` (a :class:`fondue_cli.task.model.Task`) places the arm bases and the scene;
    ``plan`` (a :class:`fondue_cli.planning.plan.Plan`) adds the planned paths, the plan
    summary and the plan file. ``start_ns`` is the run's start on the wall clock (ns since
    the Unix epoch), now by default. Not thread-safe: one thread feeds it (see
    :mod:`fondue_cli.logs.background` for a writer in its own process). Camera frames are
    encoded and written by a worker thread of the writer (:meth:`write_frame`).
    """

    def __init__(self, path: str | os.PathLike, task, plan=None, *, info: dict | None = None,
                 start_ns: int | None = None, chunk_size: int = CHUNK_SIZE,
                 flush_interval: float = FLUSH_INTERVAL, compression_threads: int = 0,
                 command_line: str | None = None):
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.start_ns = time.time_ns() if start_ns is None else int(start_ns)
        self.flush_interval = flush_interval
        self.arms: tuple[str, ...] = tuple(task.arms)
        self.stats = RunStats(arms={a: ArmStats() for a in self.arms})
        self._closed = False
        self._last_flush = time.monotonic()
        self._t_last = 0.0
        if self.path.parent and not self.path.parent.exists():
            raise FondueError(f"cannot write the log {self.path}: directory {self.path.parent} "
                              "does not exist", exit_code=2)
        if self.partial.exists():
            self.partial.unlink()
        self._ctx = foxglove.Context()
        opts = MCAPWriteOptions(
            compression=MCAPCompression.Zstd, profile=ch.PROFILE, chunk_size=chunk_size,
            use_chunks=True, emit_statistics=True, emit_summary_offsets=True,
            emit_message_indexes=True, emit_chunk_indexes=True, repeat_channels=True,
            repeat_schemas=True, calculate_chunk_crcs=True, calculate_data_section_crc=True,
            calculate_summary_section_crc=True, calculate_attachment_crcs=True,
            compression_threads=compression_threads)
        try:
            self._mcap = foxglove.open_mcap(str(self.partial), allow_overwrite=True,
                                            context=self._ctx, writer_options=opts)
        except Exception as err:  # foxglove raises its own error types for I/O
            raise FondueError(f"cannot write the log {self.partial}: {err}", exit_code=1) from None
        self._channels()
        self._write_inputs(task, plan, info or {}, command_line)
        self._write_static(task)
        if plan is not None:
            self.write_plan(plan, 0.0)
        self.event(0.0, "run_started", f"log of {task.name} started", level="info")
        self.flush()

    # ------------------------------------------------------------------ setup

    def _channels(self) -> None:
        ctx = self._ctx

        def cdr(topic: str, tpl: CdrTemplate, definition: str, units: str) -> foxglove.Channel:
            schema = foxglove.Schema(name=tpl.schema_name, encoding="ros2msg", data=definition.encode())
            return foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=ctx,
                                    metadata={"units": units})

        self._tf_static = fc.FrameTransformsChannel(ch.TF_STATIC, context=ctx)
        self._tf = fc.FrameTransformsChannel(ch.TF, context=ctx, metadata={"units": "m"})
        self._scene = fc.SceneUpdateChannel(ch.SCENE, context=ctx, metadata={"units": "m"})
        self._events = fc.LogChannel(ch.EVENTS, context=ctx)
        self._timing_tpl = joint_state_template(tuple(ch.timing_name(a) for a in self.arms),
                                                velocities=False, efforts=False)
        self._models: dict = {}
        self._timing = cdr(ch.TIMING, self._timing_tpl, ch.JOINT_STATE_DEF, "us")
        self._pose, self._target, self._plan, self._joints, self._error = {}, {}, {}, {}, {}
        self._joint_tpl, self._error_tpl = {}, {}
        for arm in self.arms:
            self._pose[arm] = fc.PoseInFrameChannel(ch.pose_topic(arm), context=ctx, metadata={"units": "m"})
            self._target[arm] = fc.PoseInFrameChannel(ch.target_topic(arm), context=ctx, metadata={"units": "m"})
            self._plan[arm] = fc.PosesInFrameChannel(ch.plan_topic(arm), context=ctx, metadata={"units": "m"})
            self._joint_tpl[arm] = joint_state_template(panda.JOINT_NAMES, ch.base_frame(arm))
            self._joints[arm] = cdr(ch.joints_topic(arm), self._joint_tpl[arm], ch.JOINT_STATE_DEF,
                                    "position: rad, velocity: rad/s, effort: N m")
            self._error_tpl[arm] = joint_state_template(ch.ERROR_NAMES, velocities=False, efforts=False)
            self._error[arm] = cdr(ch.error_topic(arm), self._error_tpl[arm], ch.JOINT_STATE_DEF,
                                   "position_error_m: m, orientation_error_rad: rad")
        self._temperature: dict[str, tuple] = {}
        self._cameras: dict[str, CameraChannels] = {}
        self._images: ThreadPoolExecutor | None = None  # the frames' encoder, started by the first frame
        self._pending: deque[Future] = deque()  # the frames given to the encoder, oldest first
        self._failed: list[str] = []  # the frames it could not write (appended on its thread)
        self._labels: list[str] | None = None
        self._located: dict[str, tuple] = {}

    def _write_inputs(self, task, plan, info: dict, command_line: str | None) -> None:
        run = {
            "log_format": ch.LOG_FORMAT_VERSION,
            "task": task.name,
            "task_file": str(task.file),
            "arms": list(self.arms),
            "start_ns": str(self.start_ns),
            "start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.start_ns / 1e9)),
            "command_line": command_line if command_line is not None else meta.command_line(),
            "git_commit": meta.git_commit() or "",
            "versions": meta.versions(),
            "dt": task.dt,
            "duration": task.duration,
            **info,
        }
        self._mcap.write_metadata(ch.META_RUN, meta.record(run))
        self._mcap.write_metadata(ch.META_TASK, {"file": str(task.file), "text": task.text or ""})
        if plan is not None:
            self._mcap.write_metadata(ch.META_PLAN, {"summary": plan_summary(plan),
                                                     "satisfied": json.dumps(bool(plan.satisfied))})
            data = json.dumps(plan_dict(plan, knots=True)).encode()
            self._mcap.attach(log_time=self.start_ns, create_time=self.start_ns, name=ch.PLAN_ATTACHMENT,
                              media_type="application/json", data=data)

    def _write_static(self, task) -> None:
        ts = _stamp(self.start_ns)
        tfs = []
        for arm, a in task.arms.items():
            tfs.append(FrameTransform(timestamp=ts, parent_frame_id=ch.WORLD, child_frame_id=ch.base_frame(arm),
                                      translation=_vec(a.base_position), rotation=_quat(a.base_orientation)))
        self._tf_static.log(FrameTransforms(transforms=tfs), log_time=self.start_ns)
        self._base = {arm: (np.asarray(a.base_position, float), np.asarray(a.base_orientation, float))
                      for arm, a in task.arms.items()}
        entities = [_object_entity(o, ts) for o in task.objects.values()]
        if entities:
            self._scene.log(SceneUpdate(entities=entities), log_time=self.start_ns)

    # ------------------------------------------------------------------ data

    def write_plan(self, plan, t: float, step: str | None = None) -> None:
        """The planned paths of ``plan`` (whose time 0 is t s into the run), world frame."""
        ns = self._ns(t)
        ts = _stamp(ns)
        entities = []
        for arm, ap in plan.arms.items():
            tr = ap.knots
            idx = np.unique(np.linspace(0, len(tr.t) - 1, min(len(tr.t), PLAN_PATH_POINTS)).round().astype(int))
            poses = [_pose(p, q) for p, q in zip(tr.position[idx], tr.orientation[idx])]
            if arm in self._plan:
                self._plan[arm].log(PosesInFrame(timestamp=ts, frame_id=ch.WORLD, poses=poses), log_time=ns)
            entities.append(_path_entity(f"plan/{arm}" + (f"/{step}" if step else ""), tr.position[idx], ts))
        self._scene.log(SceneUpdate(entities=entities), log_time=ns)
        self._maybe_flush()

    def write_samples(self, chunk: SampleChunk) -> None:
        """Log n control samples of every arm (see :class:`SampleChunk` for units/frames)."""
        c = chunk.checked()
        n = len(c)
        if n == 0:
            return
        unknown = set(c.arms) - set(self.arms)
        if unknown:
            raise ValueError(f"arms {sorted(unknown)} are not in the task ({', '.join(self.arms)})")
        ns = self._ns_array(c.t)
        ns_list = ns.tolist()
        stamps = [_stamp(v) for v in ns_list]
        per_arm = []
        timing_values = np.full((n, len(self.arms)), np.nan)
        for arm, s in c.arms.items():
            position, orientation = self._measured(arm, s)
            assert s.position_error is not None and s.orientation_error is not None  # checked() fills them in
            has_target = np.isfinite(s.target_position).all(axis=1) & np.isfinite(s.target_orientation).all(axis=1)
            has_error = np.isfinite(s.position_error) & np.isfinite(s.orientation_error)
            js = self._joint_tpl[arm].encode(ns, position=s.q, velocity=s.dq, effort=s.tau).tobytes()
            er = self._error_tpl[arm].encode(
                ns, position=np.stack([s.position_error, s.orientation_error], axis=1)).tobytes()
            bp, bq = self._base[arm]
            # base-relative tool and target poses for /tf: p_b = R_b^T (p - b), q_b = q_base^* (x) q
            bq_c = quat.conjugate(bq)
            tgt_pos = np.where(has_target[:, None], s.target_position, 0.0)
            tgt_ori = np.where(has_target[:, None], s.target_orientation, quat.IDENTITY)
            per_arm.append((
                self._joints[arm], self._joint_tpl[arm].size, js,
                self._error[arm], self._error_tpl[arm].size, er, has_error.tolist(),
                self._pose[arm], position.tolist(), quat.to_xyzw(orientation).tolist(),
                self._target[arm], tgt_pos.tolist(), quat.to_xyzw(tgt_ori).tolist(), has_target.tolist(),
                (ch.base_frame(arm), ch.tool_frame(arm), ch.target_frame(arm)),
                quat.rotate(bq_c, position - bp).tolist(), quat.to_xyzw(quat.multiply(bq_c, orientation)).tolist(),
                quat.rotate(bq_c, tgt_pos - bp).tolist(), quat.to_xyzw(quat.multiply(bq_c, tgt_ori)).tolist(),
            ))
            mask = has_error if s.tracking is None else (np.asarray(s.tracking, bool) & has_error)
            self.stats.arms[arm].add(s.position_error[mask], s.orientation_error[mask], s.tau, s.dq)
            if s.control_us is not None:
                timing_values[:, self.arms.index(arm)] = s.control_us
        timing = None
        if np.isfinite(timing_values).any():
            timing = self._timing_tpl.encode(ns, position=timing_values).tobytes()
        tsz = self._timing_tpl.size
        world = ch.WORLD
        tf_log, tf_msg = self._tf.log, FrameTransforms
        for i in range(n):
            t_ns, st = ns_list[i], stamps[i]
            tfs = []
            for (jch, jsz, js, ech, esz, er, he, pch, pp, pq, tch, tp, tq, ht, frames, bp_, bq_, gp, gq) in per_arm:
                jch.log(js[i * jsz:(i + 1) * jsz], log_time=t_ns)
                if he[i]:
                    ech.log(er[i * esz:(i + 1) * esz], log_time=t_ns)
                x, r = pp[i], pq[i]
                pch.log(PoseInFrame(timestamp=st, frame_id=world, pose=Pose(
                    position=Vector3(x=x[0], y=x[1], z=x[2]),
                    orientation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]))), log_time=t_ns)
                x, r = bp_[i], bq_[i]
                tfs.append(FrameTransform(timestamp=st, parent_frame_id=frames[0], child_frame_id=frames[1],
                                          translation=Vector3(x=x[0], y=x[1], z=x[2]),
                                          rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3])))
                if ht[i]:
                    x, r = tp[i], tq[i]
                    tch.log(PoseInFrame(timestamp=st, frame_id=world, pose=Pose(
                        position=Vector3(x=x[0], y=x[1], z=x[2]),
                        orientation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]))), log_time=t_ns)
                    x, r = gp[i], gq[i]
                    tfs.append(FrameTransform(timestamp=st, parent_frame_id=frames[0], child_frame_id=frames[2],
                                              translation=Vector3(x=x[0], y=x[1], z=x[2]),
                                              rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3])))
            tf_log(tf_msg(transforms=tfs), log_time=t_ns)
            if timing is not None:
                self._timing.log(timing[i * tsz:(i + 1) * tsz], log_time=t_ns)
        self.stats.add_time(c.t)
        self._t_last = max(self._t_last, float(c.t[-1]))
        self._maybe_flush()

    def _measured(self, arm: str, s) -> tuple[np.ndarray, np.ndarray]:
        """The measured tool pose; rows given as NaN by forward kinematics of q (world frame)."""
        p = np.array(s.position, dtype=float)
        q = np.array(s.orientation, dtype=float)
        missing = ~(np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1))
        if missing.any():
            if arm not in self._models:
                bp, bq = self._base[arm]
                self._models[arm] = PandaModel(base=(bp, quat.to_matrix(bq)))
            model = self._models[arm]
            for i in np.flatnonzero(missing):
                pi, Ri = model.tool_pose(s.q[i])
                p[i] = pi
                q[i] = quat.from_matrix(Ri)
        return p, q

    def write_targets(self, t: np.ndarray, targets: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Only the plan's poses (a plan log): arm -> (position (n, 3) m, orientation (n, 4) wxyz)."""
        t = np.asarray(t, float)
        ns_list = self._ns_array(t).tolist()
        rows = []
        for arm, (p, q) in targets.items():
            bp, bq = self._base[arm]
            bq_c = quat.conjugate(bq)
            rows.append((arm, np.asarray(p).tolist(), quat.to_xyzw(q).tolist(),
                         quat.rotate(bq_c, p - bp).tolist(), quat.to_xyzw(quat.multiply(bq_c, q)).tolist()))
        for i, t_ns in enumerate(ns_list):
            st = _stamp(t_ns)
            tfs = []
            for arm, p, q, bp_, bq_ in rows:
                self._target[arm].log(PoseInFrame(timestamp=st, frame_id=ch.WORLD, pose=_pose_xyzw(p[i], q[i])),
                                      log_time=t_ns)
                tfs.append(FrameTransform(timestamp=st, parent_frame_id=ch.base_frame(arm),
                                          child_frame_id=ch.target_frame(arm), translation=_vec(bp_[i]),
                                          rotation=_quat_xyzw(bq_[i])))
            self._tf.log(FrameTransforms(transforms=tfs), log_time=t_ns)
            if i % 1000 == 999:
                self._maybe_flush()
        if len(t):
            self._t_last = max(self._t_last, float(t[-1]))
            self.stats.add_time(t)
        self._maybe_flush()

    def write_temperatures(self, sensor: str, t: np.ndarray, celsius: np.ndarray,
                           variance: np.ndarray | None = None) -> None:
        """Readings of one thermometer: t (n,) s since the start, celsius (n,) °C."""
        t = np.atleast_1d(np.asarray(t, float))
        celsius = np.atleast_1d(np.asarray(celsius, float))
        if sensor not in self._temperature:
            tpl = temperature_template(sensor)
            schema = foxglove.Schema(name=tpl.schema_name, encoding="ros2msg", data=ch.TEMPERATURE_DEF.encode())
            self._temperature[sensor] = (tpl, foxglove.Channel(
                ch.temperature_topic(sensor), message_encoding="cdr", schema=schema, context=self._ctx,
                metadata={"units": "degC"}))
        tpl, chan = self._temperature[sensor]
        ns = self._ns_array(t)
        var = np.zeros_like(celsius) if variance is None else np.asarray(variance, float)
        data = tpl.encode(ns, temperature=celsius, variance=var).tobytes()
        for i, t_ns in enumerate(ns.tolist()):
            chan.log(data[i * tpl.size:(i + 1) * tpl.size], log_time=t_ns)
        self.stats.add_temperature(sensor, celsius)
        self._maybe_flush()

    # ------------------------------------------------------------------ cameras

    def _camera(self, name: str, k: Intrinsics) -> CameraChannels:
        cam = self._cameras.get(name)
        if cam is None:
            cam = self._cameras[name] = CameraChannels(self._ctx, name, k, self._tf)
        same_intrinsics({name: cam.k}, name, k)
        return cam

    def write_frame(self, frame: Frame, *, copy: bool = True) -> None:
        """Log a camera's images at ``frame.t`` (s since the start) with its calibration and its
        optical frame in /tf (:mod:`fondue_cli.logs.camera_log`).

        On the caller's thread: checks (ValueError: shape, dtype, name, time, pose, intrinsics
        other than the camera's) and one copy of the images (:func:`~fondue_cli.logs.frames.owned`;
        ``copy`` False: none, the caller hands its arrays over and no longer changes them); the
        PNG and CDR encoding and the writing happen on the writer's worker thread, in order.
        At most :data:`MAX_PENDING_FRAMES` frames wait for it: one more waits here for the
        oldest. A frame that fails there is not written and counted: one ``error`` event at
        :meth:`close`. :meth:`flush` and :meth:`close` wait for the frames given before.
        """
        f = owned(frame, copy)
        cam = self._camera(f.camera, f.intrinsics)
        if self._images is None:
            self._images = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fondue-log-images")
        while len(self._pending) >= MAX_PENDING_FRAMES:
            self._pending.popleft().result()
        self._pending.append(self._images.submit(self._encode, cam, f, self._ns(f.t)))
        self._t_last = max(self._t_last, f.t)

    def _encode(self, cam: CameraChannels, frame: Frame, ns: int) -> None:
        """On the worker thread: one frame's messages; a failure is kept for :meth:`close`."""
        try:
            cam.write(frame, ns)
        except Exception as err:  # any: a frame lost must not end the run's log
            self._failed.append(f"camera {cam.name} at t = {frame.t:.3f} s: {type(err).__name__}: {err}")

    def _wait_frames(self) -> None:
        """Until the frames given so far are written."""
        while self._pending:
            self._pending.popleft().result()

    def set_labels(self, labels: Labels) -> None:
        """The segmentation's names: metadata ``fondue.segmentation``, ``"label": "name"`` for
        every label (0: nothing). Written when the table changed since the last call (labels
        only grow during a run: the last record holds for every image)."""
        names = list(labels.names)
        if names == self._labels:
            return
        self._labels = names
        self._mcap.write_metadata(ch.META_SEGMENTATION, meta.record({str(i): n for i, n in enumerate(names)}))

    def write_located(self, t: float, name: str, points: np.ndarray, position: np.ndarray,
                      orientation: np.ndarray) -> None:
        """What a recipe's ``locate`` step found of object ``name`` at ``t`` (s since the start):
        ``/locate/NAME/points``, the (N, 3) world points it fitted, as a foxglove.PointCloud in
        ``world`` (float32 x, y, z, stride 12); ``/locate/NAME/pose``, the estimate
        (``position`` m, ``orientation`` [w, x, y, z]) as a foxglove.PoseInFrame in ``world``
        (the step's ``locate`` event says the rest: its residual, pixels, error). ValueError for
        points not (N, 3) or not finite."""
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
            raise ValueError(f"the points of {name!r} must be finite, (N, 3); got shape {pts.shape}")
        p, q = np.asarray(position, float), quat.normalize(np.asarray(orientation, float))
        chans = self._located.get(name)
        if chans is None:
            md = {"object": name, "units": "m"}
            chans = self._located[name] = (
                fc.PointCloudChannel(ch.located_topic(name, "points"), context=self._ctx, metadata=md),
                fc.PoseInFrameChannel(ch.located_topic(name, "pose"), context=self._ctx, metadata=md))
        ns = self._ns(t)
        f32 = PackedElementFieldNumericType.Float32
        fields = [PackedElementField(name=n, offset=4 * i, type=f32) for i, n in enumerate("xyz")]
        chans[0].log(PointCloud(timestamp=_stamp(ns), frame_id=ch.WORLD, pose=_pose(np.zeros(3), quat.IDENTITY),
                                point_stride=12, fields=fields, data=np.ascontiguousarray(pts).tobytes()),
                     log_time=ns)
        chans[1].log(PoseInFrame(timestamp=_stamp(ns), frame_id=ch.WORLD, pose=_pose(p, q)), log_time=ns)
        self._t_last = max(self._t_last, t)

    # ------------------------------------------------------------------ events

    def event(self, t: float, kind: str, message: str = "", *, level: str = "info",
              step: str | None = None) -> None:
        """A log line on /events: ``KIND: message``, name = the step (or ``fondue``)."""
        if level not in _LEVELS:
            raise ValueError(f"level must be one of {_LEVELS}")
        ns = self._ns(t)
        lvl = {"debug": LogLevel.Debug, "info": LogLevel.Info, "warning": LogLevel.Warning,
               "error": LogLevel.Error, "fatal": LogLevel.Fatal}[level]
        text = f"{kind}: {message}" if message else kind
        self._events.log(Log(timestamp=_stamp(ns), level=lvl, message=text, name=step or "fondue"), log_time=ns)
        if level in ("error", "fatal"):
            self.stats.errors.append({"t_s": float(t), "message": text, **({"step": step} if step else {})})
        elif level == "warning":
            self.stats.warnings += 1

    def step_started(self, t: float, name: str) -> None:
        self.stats.step_started(name, t)
        self.event(t, "step_started", f"step '{name}' started", step=name)
        self.flush()

    def step_finished(self, t: float, name: str, ok: bool = True, reason: str | None = None) -> None:
        """The end of a step: ``ok`` False with ``reason`` (a sentence) when it failed."""
        self.stats.step_finished(name, t, ok, reason)
        if ok:
            self.event(t, "step_finished", f"step '{name}' finished", step=name)
        else:
            self.event(t, "step_failed", f"step '{name}' failed: {reason or 'no reason given'}",
                       level="error", step=name)
        self.flush()

    # ------------------------------------------------------------------ end

    def flush(self) -> None:
        """Close the open chunk and write it out (a crash after this loses nothing before),
        after the frames given so far are written."""
        self._wait_frames()
        self._mcap.flush()
        self._last_flush = time.monotonic()

    def _maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self._mcap.flush()  # without waiting for frames being encoded
            self._last_flush = time.monotonic()

    def summary(self, ended: str = "closed") -> dict:
        return self.stats.as_dict(ended)

    def close(self, report: dict | None = None, *, ended: str = "closed", rename: bool = True) -> Path:
        """Write the summary (and the run report), close the file, rename it; -> its path.

        ``rename`` False keeps the partial name (the writer of a run that died uses it).
        """
        if self._closed:
            return self.path if rename else self.partial
        if self._images is not None:  # the frames given so far; those that failed: one error event
            self._wait_frames()
            self._images.shutdown(wait=True)
            self._images = None
            if self._failed:
                n = len(self._failed)
                self.event(self._t_last, "error", f"{n} camera frame{'s were' if n != 1 else ' was'} not written; "
                           f"the first: {self._failed[0]}", level="error")
        self.event(self._t_last, "run_finished" if ended == "closed" else "run_aborted",
                   "log closed" if ended == "closed" else ended,
                   level="info" if ended == "closed" else "error")
        self._mcap.write_metadata(ch.META_SUMMARY, meta.record(_clean(self.summary(ended))))
        if report is not None:
            self._mcap.write_metadata(ch.META_REPORT, {"json": json.dumps(_clean(report), default=meta._jsonable)})
        self._mcap.close()
        self._closed = True
        if rename:
            os.replace(self.partial, self.path)
            return self.path
        return self.partial

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._closed:
            return
        if exc is not None:
            self.event(self._t_last, "error", f"{type(exc).__name__}: {exc}", level="error")
        self.close()

    # ------------------------------------------------------------------ time

    def _ns(self, t: float) -> int:
        return self.start_ns + int(round(float(t) * 1e9))

    def _ns_array(self, t: np.ndarray) -> np.ndarray:
        return self.start_ns + np.round(np.asarray(t, float) * 1e9).astype(np.int64)


# ---------------------------------------------------------------------- message helpers


def _stamp(ns: int):
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _vec(v):
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(q_wxyz):
    """A fondue [w, x, y, z] quaternion as a Foxglove Quaternion (x, y, z, w fields)."""
    return _quat_xyzw(quat.to_xyzw(q_wxyz))


def _quat_xyzw(r):
    return Quaternion(x=float(r[0]), y=float(r[1]), z=float(r[2]), w=float(r[3]))


def _pose(p, q_wxyz):
    return Pose(position=_vec(p), orientation=_quat(q_wxyz))


def _pose_xyzw(p, r):
    return Pose(position=_vec(p), orientation=_quat_xyzw(r))


_GREY = dict(r=0.6, g=0.6, b=0.65, a=0.6)


def _object_entity(obj, ts):
    """A scene object as a Foxglove SceneEntity (frame ``world``); no shape: a 2 cm marker."""
    shape = obj.shape or {}
    kind = shape.get("type")
    pose = _pose(obj.position, obj.orientation)
    color = Color(**_GREY)
    prims: dict = {}
    if kind == "box":
        s = shape["size"]
        prims["cubes"] = [CubePrimitive(pose=pose, size=_vec(s), color=color)]
    elif kind == "cylinder":
        d, h = 2 * float(shape["radius"]), float(shape["height"])
        prims["cylinders"] = [CylinderPrimitive(pose=pose, size=Vector3(x=d, y=d, z=h), bottom_scale=1.0,
                                                top_scale=1.0, color=color)]
    else:
        d = 2 * float(shape["radius"]) if kind == "sphere" else 0.02
        prims["spheres"] = [SpherePrimitive(pose=pose, size=Vector3(x=d, y=d, z=d), color=color)]
    info = {"shape": kind or "point"}
    for k, v in shape.items():
        if k != "type":
            info[k] = str(np.asarray(v).tolist())
    return SceneEntity(timestamp=ts, frame_id=ch.WORLD, id=f"object/{obj.name}",
                       metadata=[KeyValuePair(key=k, value=v) for k, v in info.items()], **prims)


def _path_entity(entity_id: str, points: np.ndarray, ts):
    line = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose([0, 0, 0], quat.IDENTITY),
                         thickness=0.004, scale_invariant=False,
                         points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points],
                         color=Color(r=0.1, g=0.5, b=1.0, a=1.0))
    return SceneEntity(timestamp=ts, frame_id=ch.WORLD, id=entity_id, lines=[line])


def _clean(v):
    """NaN/inf -> None so that the JSON is standard."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
