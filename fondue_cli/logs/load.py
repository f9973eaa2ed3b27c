"""A fondue log read back into numpy arrays, for ``fondue log plot`` and ``fondue log view``.

Reads records in file order (:func:`fondue_cli.logs.recover.iter_records`), so it works on
complete, truncated and damaged logs alike: a chunk that fails its CRC is left out (the
summary's schemas and channels, when it has an intact one, still decode the chunks after
it), and a channel whose messages do not decode is left out rather than ending the read. ROS 2 JointState /
Temperature messages of one layout are
decoded in one vectorised step (:class:`~fondue_cli.logs.cdr.CdrTemplate` built from the
first message, which ``mcap_ros2`` decodes); Foxglove protobuf messages are decoded with
the schema stored in the file (``mcap_protobuf``). A camera's images are decoded into arrays
(PNG by Pillow, the depth's ROS 2 Image by ``mcap_ros2``); an image that does not decode is
left out and named in ``damaged``, the others kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fondue_cli.geometry import quaternion as quat
from fondue_cli.logs import channels as ch


@dataclass
class ArmData:
    """One arm. Times in s since the run's start; world frame; SI units."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # joint-state times
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # rad
    dq: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # rad/s
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # N m
    t_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    error: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # m, rad
    t_pose: np.ndarray = field(default_factory=lambda: np.zeros(0))
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # measured tool, m
    t_target: np.ndarray = field(default_factory=lambda: np.zeros(0))
    target: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # plan's tool, m
    plan: list[np.ndarray] = field(default_factory=list)  # planned paths (m, 3), one per motion
    joint_names: tuple[str, ...] = ()


@dataclass
class CameraData:
    """One camera: a frame per calibration message. Times in s since the run's start; the
    pose is the optical frame's (x right, y down, z forward) in ``world`` at the frame's time."""

    width: int
    height: int
    K: np.ndarray  # (3, 3) px
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the frames' times
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # m, NaN: no /tf at t
    orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # [w, x, y, z]
    t_rgb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rgb: np.ndarray | None = None  # (n, H, W, 3) uint8 (None: not decoded)
    t_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))
    depth: np.ndarray | None = None  # (n, H, W) float32 m, NaN: nothing
    t_segmentation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    segmentation: np.ndarray | None = None  # (n, H, W) uint16 labels (LogData.labels)


@dataclass
class LocatedData:
    """What a recipe's ``locate`` steps found of one object (``/locate/NAME/*``), in the order
    of the steps: times in s since the run's start, the estimated pose in ``world`` and the
    points each fitted."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # m
    orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # [w, x, y, z]
    t_points: np.ndarray = field(default_factory=lambda: np.zeros(0))
    points: list[np.ndarray] = field(default_factory=list)  # (N, 3) float32, world, m


@dataclass
class LogData:
    path: str
    start_ns: int
    arms: dict[str, ArmData]
    temperatures: dict[str, tuple[np.ndarray, np.ndarray]]  # sensor -> (t s, °C)
    timing: tuple[np.ndarray, np.ndarray, tuple[str, ...]] | None  # t, (n, k) µs, names
    objects: list[dict]  # {name, kind, position, orientation [w,x,y,z], size (3,)}
    events: list[dict]
    truncated: bool  # truncated or damaged: some of it could not be read
    damaged: list = field(default_factory=list)  # what could not (recover.Damage)
    cameras: dict[str, CameraData] = field(default_factory=dict)
    labels: dict[int, str] = field(default_factory=dict)  # segmentation label -> what it shows
    located: dict[str, LocatedData] = field(default_factory=dict)  # object -> what locate found

    def drawable(self) -> bool:
        """Whether anything can be drawn: a path, an error, a torque or a temperature."""
        return bool(self.temperatures) or any(
            len(a.t) or len(a.t_error) or len(a.t_pose) or len(a.t_target) or a.plan for a in self.arms.values())


def load_log(path: str | Path, pose_every: int = 1, images: tuple[str, ...] = ch.CAMERA_IMAGES) -> LogData:
    """Every channel fondue writes, as arrays; measured/target poses every ``pose_every``-th;
    the cameras' ``images`` of these kinds decoded (the others: their times only)."""
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap_protobuf.decoder import DecoderFactory

    from fondue_cli.logs.facts import decode_metadata
    from fondue_cli.logs.info import check_file, summary_index
    from fondue_cli.logs.recover import Recovery, iter_records

    p = check_file(path)
    rec = Recovery()
    schemas: dict[int, Schema] = {}
    chans: dict[int, Channel] = {}
    data: dict[int, list[tuple[int, bytes]]] = {}
    counts: dict[int, int] = {}
    run: dict = {}
    labels: dict[int, str] = {}
    first_ns = None
    pose_topics = set()
    for r in iter_records(p, rec, index=summary_index(p)):
        if isinstance(r, Message):
            c = chans.get(r.channel_id)
            if c is None:
                continue
            first_ns = r.log_time if first_ns is None else min(first_ns, r.log_time)
            if c.topic in pose_topics:
                k = counts.get(r.channel_id, 0)
                counts[r.channel_id] = k + 1
                if k % pose_every:
                    continue
            data.setdefault(r.channel_id, []).append((r.log_time, r.data))
        elif isinstance(r, Schema):
            schemas[r.id] = r
        elif isinstance(r, Channel):
            chans[r.id] = r
            if r.topic.endswith("/pose") or r.topic.endswith("/target"):
                pose_topics.add(r.topic)
        elif isinstance(r, Metadata) and r.name == ch.META_RUN:
            run = decode_metadata(r.metadata)
        elif isinstance(r, Metadata) and r.name == ch.META_SEGMENTATION:
            labels = {int(k): str(v) for k, v in decode_metadata(r.metadata).items() if str(k).isdigit()}
    try:
        start_ns = int(run["start_ns"])
    except (KeyError, TypeError, ValueError):
        start_ns = first_ns or 0
    factory = DecoderFactory()
    arms: dict[str, ArmData] = {}
    temps: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    timing = None
    objects: list[dict] = []
    events: list[dict] = []
    located: dict[str, LocatedData] = {}

    def arm_of(topic: str) -> ArmData:
        return arms.setdefault(topic.split("/")[2], ArmData())

    camera_items = {cid: items for cid, items in data.items() if chans[cid].topic.startswith("/cameras/")}
    cameras = _cameras(chans, schemas, data, camera_items, start_ns, factory, images, rec)
    for cid, items in data.items():
        c = chans[cid]
        if cid in camera_items:
            continue
        try:
            timing_out: list = []
            _decode_channel(c, schemas.get(c.schema_id), items, start_ns, factory, arm_of, temps, objects,
                            events, timing_out, located)
        except Exception as err:
            rec.damaged.append(_undecodable(c.topic, err))
            continue
        if timing_out:
            timing = timing_out[0]
    for a in arms.values():
        order = np.argsort(a.t_pose, kind="stable")
        a.t_pose, a.position = a.t_pose[order], a.position[order]
    events.sort(key=lambda e: e["t_s"])
    return LogData(str(p), start_ns, arms, temps, timing, objects, events,
                   rec.stopped is not None or bool(rec.damaged), list(rec.damaged), cameras, labels, located)


def _undecodable(topic: str, err: Exception, count: int | None = None):
    from fondue_cli.logs.recover import Damage

    what = "the messages" if count is None else f"{count} message{'s' if count != 1 else ''}"
    return Damage("record", 0, 0, f"{what} of {topic} do not decode: {type(err).__name__}: {err}")


def _cameras(chans, schemas, data, camera_items, start_ns, factory, images, rec) -> dict[str, CameraData]:
    """The cameras: their calibrations, poses on /tf at the frames' times and their images."""
    out: dict[str, CameraData] = {}
    by_camera: dict[str, dict[str, tuple]] = {}
    for cid, items in camera_items.items():
        c = chans[cid]
        parts = c.topic.split("/")
        if len(parts) != 4:
            continue
        by_camera.setdefault(parts[2], {})[parts[3]] = (c, schemas.get(c.schema_id), items)
    tf_items = [items for cid, items in data.items() if chans[cid].topic == ch.TF]
    for name, kinds in by_camera.items():
        cal = kinds.get(ch.CALIBRATION)
        meta = next(iter(kinds.values()))[0].metadata
        size = [int(v) if str(v).isdigit() else 0 for v in (meta.get("width"), meta.get("height"))]
        cam = CameraData(size[0], size[1], np.full((3, 3), np.nan))
        if cal is not None:
            t, msgs = _decoded(cal, factory, rec)
            if msgs:
                m = msgs[-1]
                cam.width, cam.height, cam.K = int(m.width), int(m.height), np.array(m.K, float).reshape(3, 3)
            cam.t = (t - start_ns) / 1e9
            cam.position, cam.orientation = _camera_poses(tf_items, ch.camera_frame(name), t, factory, schemas, chans)
        for kind in ch.CAMERA_IMAGES:
            if kind not in kinds:
                continue
            c, schema, items = kinds[kind]
            setattr(cam, f"t_{kind}", (np.array([ns for ns, _ in items], np.int64) - start_ns) / 1e9)
            if kind in images:
                t, arrays = _images(kind, kinds[kind], factory, rec)
                setattr(cam, f"t_{kind}", (t - start_ns) / 1e9)
                shape = (cam.height, cam.width, 3) if kind == "rgb" else (cam.height, cam.width)
                dtype = {"rgb": np.uint8, "depth": np.float32, "segmentation": np.uint16}[kind]
                setattr(cam, kind, np.stack(arrays) if arrays else np.zeros((0, *shape), dtype))
        out[name] = cam
    return out


def _each(topic: str, items, decode, rec) -> tuple[list[int], list]:
    """(log times, ``decode(payload)``) of a channel's messages, leaving out those that do
    not decode (named once in ``rec.damaged`` with their count)."""
    t, out, bad, first = [], [], 0, None
    for ns, b in items:
        try:
            out.append(decode(b))
            t.append(ns)
        except Exception as err:
            bad, first = bad + 1, first or err
    if bad:
        assert first is not None
        rec.damaged.append(_undecodable(topic, first, bad))
    return t, out


def _decoded(entry, factory, rec) -> tuple[np.ndarray, list]:
    """(log times, messages) of a protobuf channel, leaving out those that do not decode."""
    c, schema, items = entry
    decode = factory.decoder_for(c.message_encoding, schema) if schema is not None else None
    if decode is None:
        rec.damaged.append(_undecodable(c.topic, ValueError(f"no decoder for {c.message_encoding}")))
        return np.zeros(0, np.int64), []
    t, msgs = _each(c.topic, items, decode, rec)
    return np.array(t, np.int64), msgs


def _images(kind: str, entry, factory, rec) -> tuple[np.ndarray, list[np.ndarray]]:
    """(log times, arrays) of a camera's images of one kind; one that does not decode left out."""
    c, schema, items = entry
    decode_ros = None
    if kind == "depth" and schema is not None and schema.name == ch.IMAGE:
        from mcap_ros2._dynamic import generate_dynamic

        decode_ros = generate_dynamic(schema.name, schema.data.decode())[schema.name]
    decode_pb = factory.decoder_for(c.message_encoding, schema) if decode_ros is None and schema is not None else None

    def image(b: bytes) -> np.ndarray:
        if decode_ros is not None:
            return _raw_image(decode_ros(b))
        if decode_pb is None:
            raise ValueError(f"no decoder for {c.message_encoding} {schema.name if schema else ''}")
        return _png(decode_pb(b).data) if kind == "rgb" else _raw_image(decode_pb(b))

    t, out = _each(c.topic, items, image, rec)
    if out and len({a.shape for a in out}) > 1:  # sizes that change: the first size's only
        keep = [i for i, a in enumerate(out) if a.shape == out[0].shape]
        t, out = [t[i] for i in keep], [out[i] for i in keep]
    return np.array(t, np.int64), out


_RAW = {"32FC1": "<f4", "16UC1": "<u2", "mono16": "<u2", "8UC1": "u1", "mono8": "u1", "rgb8": "u1"}


def _raw_image(m) -> np.ndarray:
    """A RawImage / sensor_msgs Image as an (H, W) or (H, W, 3) array."""
    enc = str(m.encoding)
    if enc not in _RAW or getattr(m, "is_bigendian", False):
        raise ValueError(f"image encoding {enc!r} is not one fondue reads")
    dt = np.dtype(_RAW[enc])
    channels = 3 if enc == "rgb8" else 1
    h, w, step = int(m.height), int(m.width), int(m.step)
    data = bytes(m.data)
    if step < w * channels * dt.itemsize or len(data) < step * h:
        raise ValueError(f"{len(data)} bytes do not hold {h} rows of step {step} ({w} px of {enc})")
    rows = np.frombuffer(data, np.uint8, count=step * h).reshape(h, step)[:, :w * channels * dt.itemsize]
    image = np.ascontiguousarray(rows).view(dt).reshape((h, w, 3) if channels == 3 else (h, w))
    return image.astype(dt.newbyteorder("="))


def _png(data: bytes) -> np.ndarray:
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        im.load()
        return np.asarray(im.convert("RGB"), np.uint8)


def _camera_poses(tf_items, frame: str, t_ns: np.ndarray, factory, schemas, chans):
    """The optical frame's pose (world) on /tf at each of ``t_ns``; NaN where none is there."""
    position = np.full((len(t_ns), 3), np.nan)
    orientation = np.full((len(t_ns), 4), np.nan)
    wanted = {int(ns): i for i, ns in enumerate(t_ns)}
    tf_chan = next((c for c in chans.values() if c.topic == ch.TF), None)
    schema = schemas.get(tf_chan.schema_id) if tf_chan is not None else None
    if not wanted or tf_chan is None or schema is None:
        return position, orientation
    decode = factory.decoder_for(tf_chan.message_encoding, schema)
    if decode is None:
        return position, orientation
    for items in tf_items:
        for ns, b in items:
            i = wanted.get(ns)
            if i is None:
                continue
            try:
                m = decode(b)
            except Exception:
                continue
            for tr in m.transforms:
                if tr.child_frame_id == frame and tr.parent_frame_id == ch.WORLD:
                    x, r = tr.translation, tr.rotation
                    position[i] = [x.x, x.y, x.z]
                    orientation[i] = quat.from_xyzw([r.x, r.y, r.z, r.w])
    return position, orientation


def _decode_channel(c, schema, items, start_ns, factory, arm_of, temps, objects, events, timing_out,
                    located) -> None:
    """Decode one channel's messages into the arms, temperatures, objects, events and what the
    recipe's locate steps found."""
    topic = c.topic
    if schema is not None and schema.name == ch.JOINT_STATE:
        d = _cdr_many(schema, [b for _, b in items])
        t = (d["stamp_ns"] - start_ns) / 1e9
        if topic.startswith("/arms/") and topic.endswith("/joint_states"):
            a = arm_of(topic)
            a.t, a.q, a.dq, a.tau, a.joint_names = t, d["position"], d["velocity"], d["effort"], d["names"]
        elif topic.startswith("/arms/") and topic.endswith("/tracking_error"):
            a = arm_of(topic)
            a.t_error, a.error = t, d["position"].reshape(len(t), -1)
        elif topic == ch.TIMING:
            timing_out.append((t, d["position"].reshape(len(t), -1), d["names"]))
    elif schema is not None and schema.name == ch.TEMPERATURE:
        d = _cdr_many(schema, [b for _, b in items])
        temps[topic.split("/")[2]] = ((d["stamp_ns"] - start_ns) / 1e9, d["temperature"])
    elif schema is not None and c.message_encoding == "protobuf":
        decode = factory.decoder_for(c.message_encoding, schema)
        if decode is None:
            return
        if schema.name == "foxglove.PoseInFrame" and topic.startswith("/arms/"):
            t = np.array([(ns - start_ns) / 1e9 for ns, _ in items])
            pts = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                            for m in (decode(b) for _, b in items)]).reshape(-1, 3)
            a = arm_of(topic)
            if topic.endswith("/pose"):
                a.t_pose, a.position = t, pts
            else:
                a.t_target, a.target = t, pts
        elif topic.startswith("/locate/") and schema.name in ("foxglove.PoseInFrame", "foxglove.PointCloud"):
            got = located.setdefault(topic.split("/")[2], LocatedData())
            t = np.array([(ns - start_ns) / 1e9 for ns, _ in items])
            msgs = [decode(b) for _, b in items]
            if schema.name == "foxglove.PoseInFrame":
                got.t = t
                got.position = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                                         for m in msgs]).reshape(-1, 3)
                got.orientation = np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y,
                                             m.pose.orientation.z] for m in msgs]).reshape(-1, 4)
            else:
                got.t_points = t
                got.points = [_xyz(m) for m in msgs]
        elif schema.name == "foxglove.PosesInFrame" and topic.endswith("/plan"):
            for _, b in items:
                m = decode(b)
                arm_of(topic).plan.append(np.array([[q.position.x, q.position.y, q.position.z]
                                                    for q in m.poses]).reshape(-1, 3))
        elif schema.name == "foxglove.SceneUpdate":
            for _, b in items:
                objects.extend(_objects(decode(b)))
        elif schema.name == "foxglove.Log":
            for ns, b in items:
                m = decode(b)
                kind, _, text = m.message.partition(": ")
                events.append({"t_s": (ns - start_ns) / 1e9, "level": ch.EVENT_LEVELS.get(int(m.level), "unknown"),
                               "kind": kind, "message": text or kind,
                               "step": m.name if m.name != "fondue" else None})


def _xyz(m) -> np.ndarray:
    """A foxglove.PointCloud of float32 x, y, z (what :meth:`RunLogWriter.write_located`
    writes) as an (N, 3) array in its frame (its pose applied)."""
    offsets = {f.name: f.offset for f in m.fields}
    if set(offsets) < {"x", "y", "z"} or m.point_stride < 12:
        raise ValueError("the point cloud has no float32 x, y, z")
    raw = np.frombuffer(m.data, dtype=np.uint8).reshape(-1, m.point_stride)
    pts = np.stack([raw[:, offsets[k]:offsets[k] + 4].copy().view("<f4")[:, 0] for k in "xyz"], axis=1)
    p = m.pose.position
    q = m.pose.orientation
    R = quat.to_matrix(np.array([q.w, q.x, q.y, q.z])) if (q.w, q.x, q.y, q.z) != (0, 0, 0, 0) else np.eye(3)
    return (pts @ R.T + np.array([p.x, p.y, p.z])).astype(np.float32)


def _cdr_many(schema, payloads: list[bytes]) -> dict:
    """Decode ROS 2 JointState / Temperature payloads at once (one layout) or one by one."""
    from mcap_ros2._dynamic import generate_dynamic

    from fondue_cli.logs.cdr import joint_state_template, temperature_template

    decode = generate_dynamic(schema.name, schema.data.decode())[schema.name]
    first = decode(payloads[0])
    if schema.name == ch.JOINT_STATE:
        names = tuple(first.name)
        tpl = joint_state_template(names, first.header.frame_id, efforts=len(first.effort) == len(names),
                                   velocities=len(first.velocity) == len(names))
    else:
        tpl = temperature_template(first.header.frame_id)
        names = ()
    if all(len(b) == tpl.size for b in payloads):
        out: dict[str, Any] = tpl.decode(b"".join(payloads))  # the arrays, then "names": a tuple
    else:  # another layout somewhere: the library's decoder, one message at a time
        msgs = [decode(b) for b in payloads]
        out = {"stamp_ns": np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs])}
        for key in tpl.fields:
            out[key] = np.array([getattr(m, key) for m in msgs], dtype=float)
    n = len(payloads)
    for key in ("position", "velocity", "effort"):
        if schema.name == ch.JOINT_STATE:
            out[key] = np.asarray(out.get(key, np.full((n, len(names)), np.nan)), float).reshape(n, len(names))
    out["names"] = names
    return out


def _objects(update) -> list[dict]:
    out = []
    for e in update.entities:
        if not e.id.startswith("object/"):
            continue
        for kind, prims in (("box", e.cubes), ("sphere", e.spheres), ("cylinder", e.cylinders)):
            for prim in prims:
                p, o, s = prim.pose.position, prim.pose.orientation, prim.size
                out.append({"name": e.id.split("/", 1)[1], "kind": kind, "position": np.array([p.x, p.y, p.z]),
                            "orientation": quat.from_xyzw([o.x, o.y, o.z, o.w]), "size": np.array([s.x, s.y, s.z])})
    return out
