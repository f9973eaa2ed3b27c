"""A fondue log read back into numpy arrays, for ``fondue log plot`` and ``fondue log view``.

Reads records in file order (:func:`fondue_cli.logs.recover.iter_records`), so it works on
complete, truncated and damaged logs alike: a chunk that fails its CRC is left out (the
summary's schemas and channels, when it has an intact one, still decode the chunks after
it), and a channel whose messages do not decode is left out rather than ending the read. ROS 2 JointState /
Temperature messages of one layout are
decoded in one vectorised step (:class:`~fondue_cli.logs.cdr.CdrTemplate` built from the
first message, which ``mcap_ros2`` decodes); Foxglove protobuf messages are decoded with
the schema stored in the file (``mcap_protobuf``).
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

    def drawable(self) -> bool:
        """Whether anything can be drawn: a path, an error, a torque or a temperature."""
        return bool(self.temperatures) or any(
            len(a.t) or len(a.t_error) or len(a.t_pose) or len(a.t_target) or a.plan for a in self.arms.values())


def load_log(path: str | Path, pose_every: int = 1) -> LogData:
    """Every channel fondue writes, as arrays; measured/target poses every ``pose_every``-th."""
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

    def arm_of(topic: str) -> ArmData:
        return arms.setdefault(topic.split("/")[2], ArmData())

    for cid, items in data.items():
        c = chans[cid]
        try:
            timing_out: list = []
            _decode_channel(c, schemas.get(c.schema_id), items, start_ns, factory, arm_of, temps, objects,
                            events, timing_out)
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
                   rec.stopped is not None or bool(rec.damaged), list(rec.damaged))


def _undecodable(topic: str, err: Exception):
    from fondue_cli.logs.recover import Damage

    return Damage("record", 0, 0, f"the messages of {topic} do not decode: {type(err).__name__}: {err}")


def _decode_channel(c, schema, items, start_ns, factory, arm_of, temps, objects, events, timing_out) -> None:
    """Decode one channel's messages into the arms, temperatures, objects and events."""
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
