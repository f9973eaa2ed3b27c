"""ROS 2 CDR messages of a fixed layout, encoded for a whole chunk of samples at once.

A ``sensor_msgs/msg/JointState`` with the same 7 joint names and arrays of the same length
has the same bytes in every message except the stamp and the float64 values, at the same
offsets. :class:`CdrTemplate` lets ``mcap_ros2`` (the MCAP project's own CDR encoder) encode
one example message whose stamp and values are distinct sentinels, finds where each of them
landed, and then fills a numpy array of n messages in a few vectorised assignments: ~0.1 µs
per message instead of ~30 µs for ``mcap_ros2``'s per-message encoder. The bytes are the
library's; only the copies are ours, and the tests decode them with ``mcap_ros2`` and Rerun.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from mcap_ros2._dynamic import serialize_dynamic

from fondue_cli.logs import channels as ch

_SEC, _NSEC = 0x5A5A_0101, 0x3B9A_C9FE  # sentinels for the stamp (int32 sec, uint32 nanosec)


def _sentinel(k: int) -> float:
    """A float64 that no real message field holds and whose 8 bytes are unique per k."""
    return struct.unpack("<d", struct.pack("<Q", 0x7FE5_A5A5_0000_0000 + 0x1_0001 * (k + 1)))[0]


@dataclass(frozen=True)
class _Field:
    name: str
    offset: int  # byte offset of the first value in the message
    count: int  # contiguous float64 values


class CdrTemplate:
    """n messages of one schema and layout -> one ``(n, size)`` uint8 array.

    ``example`` is the message as ``mcap_ros2`` encodes it (a dict) with the stamp at
    ``header.stamp``; ``fields`` names its float64 fields (scalars or fixed-length arrays)
    that change from message to message, e.g. ``{"position": 7, "velocity": 7, "effort": 7}``.
    Everything else (names, frame_id, array lengths) is fixed by ``example``.
    """

    def __init__(self, schema_name: str, schema_text: str, example: dict, fields: dict[str, int]):
        encode = serialize_dynamic(schema_name, schema_text)[schema_name]
        msg = dict(example)
        msg["header"] = {**example.get("header", {}), "stamp": {"sec": _SEC, "nanosec": _NSEC}}
        k = 0
        for name, count in fields.items():
            if name not in example:
                raise ValueError(f"{schema_name}: no field {name!r} in the example")
            scalar = not isinstance(example[name], (list, tuple))
            if scalar and count != 1:
                raise ValueError(f"{schema_name}.{name} is a scalar: count must be 1")
            values = [_sentinel(k + i) for i in range(count)]
            msg[name] = values[0] if scalar else values
            k += count
        data = encode(msg)
        self.schema_name = schema_name
        self.template = np.frombuffer(data, dtype=np.uint8).copy()
        self.size = len(data)
        self._sec = self._find(struct.pack("<i", _SEC))
        self._nsec = self._find(struct.pack("<I", _NSEC))
        self.fields: dict[str, _Field] = {}
        k = 0
        for name, count in fields.items():
            start = self._find(struct.pack("<d", _sentinel(k)))
            for i in range(1, count):
                if self._find(struct.pack("<d", _sentinel(k + i))) != start + 8 * i:
                    raise ValueError(f"{schema_name}.{name}: values are not contiguous")
            self.fields[name] = _Field(name, start, count)
            k += count
        formats: dict[str, tuple[object, int]] = {"sec": ("<i4", self._sec), "nsec": ("<u4", self._nsec)}
        for f in self.fields.values():
            formats[f.name] = (("<f8", (f.count,)) if f.count > 1 else "<f8", f.offset)
        self._dtype = np.dtype({
            "names": list(formats),
            "formats": [v[0] for v in formats.values()],
            "offsets": [v[1] for v in formats.values()],
            "itemsize": self.size,
        })

    def _find(self, pattern: bytes) -> int:
        data = self.template.tobytes()
        at = data.find(pattern)
        if at < 0 or data.find(pattern, at + 1) >= 0:
            raise ValueError(f"{self.schema_name}: sentinel not found exactly once")
        return at

    def encode(self, stamp_ns: np.ndarray, **values: np.ndarray) -> np.ndarray:
        """``(n, size)`` uint8: message i has stamp ``stamp_ns[i]`` (ns since the epoch).

        Each keyword gives one field's values, shape ``(n,)`` or ``(n, count)``.
        """
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        n = stamp_ns.shape[0]
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = self.template
        rec = out.reshape(-1).view(self._dtype)
        rec["sec"] = stamp_ns // 1_000_000_000
        rec["nsec"] = stamp_ns % 1_000_000_000
        for name, v in values.items():
            f = self.fields[name]
            rec[name] = np.asarray(v, dtype=np.float64).reshape((n, f.count) if f.count > 1 else (n,))
        return out

    def decode(self, data: bytes | np.ndarray) -> dict[str, np.ndarray]:
        """The inverse of :meth:`encode` for messages of exactly this layout.

        ``data`` is the concatenation of n messages; returns ``stamp_ns`` and every field.
        Raises ValueError when the bytes are not n whole messages of this template.
        """
        buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1)
        if buf.size % self.size:
            raise ValueError(f"{self.schema_name}: {buf.size} bytes are not whole messages")
        rec = buf.view(self._dtype)
        out = {"stamp_ns": rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"]}
        for name in self.fields:
            out[name] = np.array(rec[name])
        return out


def joint_state_template(names: tuple[str, ...], frame_id: str = "", efforts: bool = True,
                         velocities: bool = True) -> CdrTemplate:
    """A JointState with these ``names``; ``position`` always, ``velocity``/``effort`` if asked."""
    n = len(names)
    example = {"header": {"frame_id": frame_id}, "name": list(names), "position": [0.0] * n,
               "velocity": [0.0] * n if velocities else [], "effort": [0.0] * n if efforts else []}
    fields = {"position": n}
    if velocities:
        fields["velocity"] = n
    if efforts:
        fields["effort"] = n
    return CdrTemplate(ch.JOINT_STATE, ch.JOINT_STATE_DEF, example, fields)


def temperature_template(frame_id: str) -> CdrTemplate:
    """A sensor_msgs/msg/Temperature (°C; variance in °C², 0 = unknown)."""
    example = {"header": {"frame_id": frame_id}, "temperature": 0.0, "variance": 0.0}
    return CdrTemplate(ch.TEMPERATURE, ch.TEMPERATURE_DEF, example, {"temperature": 1, "variance": 1})
