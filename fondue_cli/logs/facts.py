"""A log's facts, as ``fondue log inspect`` shows them: :class:`LogInfo`.

Read from a complete log's summary section (:func:`fondue_cli.logs.info.read_info`) or
from the records a scan of a truncated log finds (:func:`fondue_cli.logs.recover.scan`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    messages: int
    rate_hz: float | None  # messages / duration of the log
    metadata: dict[str, str] = field(default_factory=dict)  # the channel record's (camera, image, width, ...)


@dataclass
class CameraInfo:
    """A camera of the log, from its channels' metadata: its images (rgb, depth,
    segmentation, calibration) and their channels."""

    name: str
    width: int | None
    height: int | None
    images: dict[str, ChannelInfo] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """Frames written: one calibration message per frame."""
        c = self.images.get("calibration")
        return c.messages if c is not None else max((i.messages for i in self.images.values()), default=0)


def cameras(channels: list[ChannelInfo]) -> list[CameraInfo]:
    """The cameras named by the channels' ``camera`` metadata, in the order they appear."""
    out: dict[str, CameraInfo] = {}
    for c in channels:
        name, image = c.metadata.get("camera"), c.metadata.get("image")
        if not name or not image:
            continue
        cam = out.setdefault(name, CameraInfo(name, _int(c.metadata.get("width")), _int(c.metadata.get("height"))))
        cam.images[image] = c
    return list(out.values())


def _int(text: str | None) -> int | None:
    try:
        return int(text) if text is not None else None
    except ValueError:
        return None


@dataclass
class LogInfo:
    """A log's facts. ``truncated`` logs have ``recovered`` figures from a scan instead."""

    path: str
    size_bytes: int
    profile: str
    complete: bool  # footer, summary and statistics present
    truncated: bool
    problem: str | None  # why it is truncated, in a sentence
    start_ns: int | None
    end_ns: int | None
    messages: int
    chunks: int | None
    channels: list[ChannelInfo] = field(default_factory=list)
    metadata: dict[str, dict] = field(default_factory=dict)  # fondue records, decoded
    attachments: list[str] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)  # from a scan only (truncated logs)
    recovered: dict | None = None  # what a scan of a truncated log found
    #: damaged parts (chunks failing their CRC, records that do not parse, a summary failing
    #: its CRC): :meth:`fondue_cli.logs.recover.Damage.as_dict` each; empty when none was found
    damaged: list[dict] = field(default_factory=list)
    verified: bool = False  # every chunk's CRC (or the data section's) was checked

    @property
    def intact(self) -> bool:
        """Complete, and nothing found damaged."""
        return self.complete and not self.truncated and not self.damaged

    @property
    def cameras(self) -> list[CameraInfo]:
        """The cameras whose images the log holds (``/cameras/NAME/...``)."""
        return cameras(self.channels)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    def as_dict(self) -> dict:
        d = asdict(self)
        d["duration_s"] = self.duration_s
        d["cameras"] = [{"name": c.name, "width": c.width, "height": c.height, "frames": c.frames,
                         "images": {k: {"topic": i.topic, "schema": i.schema, "messages": i.messages,
                                        "rate_hz": i.rate_hz} for k, i in c.images.items()}}
                        for c in self.cameras]
        return d


def decode_metadata(record: dict[str, str]) -> dict:
    """A fondue metadata record's content (its ``json`` key), else the record itself."""
    if "json" in record:
        try:
            return json.loads(record["json"])
        except json.JSONDecodeError:
            pass
    return dict(record)
