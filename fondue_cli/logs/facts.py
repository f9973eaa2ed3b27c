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
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    def as_dict(self) -> dict:
        d = asdict(self)
        d["duration_s"] = self.duration_s
        return d


def decode_metadata(record: dict[str, str]) -> dict:
    """A fondue metadata record's content (its ``json`` key), else the record itself."""
    if "json" in record:
        try:
            return json.loads(record["json"])
        except json.JSONDecodeError:
            pass
    return dict(record)
